"""Initial states, problem construction and simulation of the vehicle models."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from numba import njit

from . import layout as L
from .model7 import outputs7, rhs7
from .model10 import outputs10, rhs10
from .params import VehicleParams

__all__ = ["initial_state", "initial_state7", "make_params", "make_problem", "simulate",
           "trajectory_outputs", "delta_f_samples"]


def _rolling_start(n, i_u, i_om, U0, params):
    vp = VehicleParams() if params is None else params
    if not np.isfinite(U0) or U0 <= 0:
        raise ValueError(f"U0 must be > 0, got {U0}")
    x = np.zeros(n)
    x[i_u] = U0
    x[i_om:i_om + 4] = U0 / vp.R_wheel
    return x


def initial_state(U0: float = 22.0, params: VehicleParams | None = None) -> np.ndarray:
    """10-DOF state driving straight at U0 (m/s): wheels rolling at U0/R, body in
    its static suspension equilibrium (zero deflections, no initial bounce)."""
    return _rolling_start(L.N_STATES, L.IU, L.IOM_FL, U0, params)


def initial_state7(U0: float = 22.0, params: VehicleParams | None = None) -> np.ndarray:
    """7-DOF state driving straight at U0 (m/s), wheels rolling at U0/R."""
    return _rolling_start(L.N_STATES_7, L.J_U, L.J_OM_FL, U0, params)


def delta_f_samples(delta_f, N: int, dt: float) -> np.ndarray:
    """Front road-wheel angle samples (rad) on the grid t_k = k dt, k = 0..N."""
    if callable(delta_f):
        t = np.arange(N + 1) * dt
        vals = np.array([float(delta_f(tk)) for tk in t])
    else:
        vals = np.ascontiguousarray(delta_f, dtype=np.float64).ravel()
        if vals.size == N:            # one value per step: hold the last one
            vals = np.append(vals, vals[-1])
        if vals.size != N + 1:
            raise ValueError(
                f"delta_f must be a callable of t or an array of N={N} or N+1={N + 1} "
                f"samples, got {vals.size}")
    if not np.all(np.isfinite(vals)):
        raise ValueError("delta_f must be finite")
    return vals


def make_params(delta_f=None, tf: float = 6.0, dt: float = 0.003, mu: float = 1.0,
                actuators: str = "none", params: VehicleParams | None = None):
    """Parameter array p for a manoeuvre of ``N = round(tf/dt)`` steps."""
    vp = VehicleParams() if params is None else params
    N = _steps(tf, dt)
    df = None if delta_f is None else delta_f_samples(delta_f, N, dt)
    return vp.to_array(mu=mu, actuators=actuators, delta_f=df, dt=dt)


def _steps(tf, dt):
    if not (np.isfinite(tf) and tf > 0):
        raise ValueError(f"tf must be > 0, got {tf}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0, got {dt}")
    N = int(round(tf / dt))
    if N < 1 or abs(N * dt - tf) > 1e-9 * max(1.0, tf):
        raise ValueError(f"tf/dt must be a whole number of steps, got tf={tf}, dt={dt}")
    return N


def make_problem(delta_f, tf: float = 6.0, dt: float = 0.003, mu: float = 1.0,
                 U0: float = 22.0, actuators: str = "none", params=None, model: str = "10dof",
                 **problem_kwargs):
    """A :class:`bptt.Problem` for the vehicle with the given steering and configuration.

    Extra keyword arguments (running_cost, terminal_cost, ...) go to the Problem.
    Returns ``(problem, N)``.
    """
    import bptt
    vp = VehicleParams() if params is None else params
    N = _steps(tf, dt)
    p = make_params(delta_f, tf, dt, mu, actuators, vp)
    if model == "10dof":
        f, x0 = rhs10, initial_state(U0, vp)
    elif model == "7dof":
        f, x0 = rhs7, initial_state7(U0, vp)
    else:
        raise ValueError(f"model must be '10dof' or '7dof', got {model!r}")
    return bptt.Problem(dynamics=f, x0=x0, tf=tf, n_u=2, params=p, **problem_kwargs), N


# The model is chosen by a flag, not passed as a function: a cached kernel with a
# dispatcher argument breaks numba's on-disk cache across processes.
@njit(cache=True)
def _traj_out(ten_dof, X, Uc, t, p):
    n = X.shape[0]
    out = np.empty((n, L.N_OUTPUTS))
    for i in range(n):
        j = i if i < Uc.shape[0] else Uc.shape[0] - 1
        if ten_dof:
            out[i] = outputs10(X[i], Uc[j], t[i], p)
        else:
            out[i] = outputs7(X[i], Uc[j], t[i], p)
    return out


def trajectory_outputs(x, u, t, p, model: str = "10dof") -> np.ndarray:
    """Derived outputs (N+1, N_OUTPUTS) along a trajectory (controls held at the end)."""
    if model not in ("10dof", "7dof"):
        raise ValueError(f"model must be '10dof' or '7dof', got {model!r}")
    return _traj_out(model == "10dof", np.ascontiguousarray(x, float),
                     np.ascontiguousarray(u, float), np.ascontiguousarray(t, float),
                     np.ascontiguousarray(p, float))


def simulate(delta_f, tf: float = 6.0, dt: float = 0.003, mu: float = 1.0, U0: float = 22.0,
             actuators: str = "none", controls=None, params: VehicleParams | None = None,
             order: int = 1, model: str = "10dof"):
    """Simulate the vehicle with the optimiser's integrator.

    Parameters
    ----------
    delta_f : callable ``delta_f(t)`` (rad) or array of N or N+1 samples on the grid
    tf, dt : final time and step tau (s); N = tf/dt steps.
    mu : road friction; actuators : "none", "ARS", "TVD", "ALSD", "ARS+TVD" or "driver"
        (front steering = delta_f(t) + u[0] in units of scale_delta_f, the paper's ideal driver).
    controls : None (zeros) or array (N, 2) of [delta_r command, dT command] in the
        scaled units (default 1 deg and 1000 N m per unit).
    order : Adams-Bashforth order of :func:`bptt.discretize` (1 = explicit Euler).
    model : "10dof" (default) or "7dof".

    Returns a namespace with t, x (N+1, n_x), u, p and the named signals
    X, Y, U, V, r, psi, phi, theta, beta, ay, ax, delta_f, delta_r, dT, dT_eff,
    omega (N+1, 4), Fz, Fx, Fy, kappa, alpha (N+1, 4) and out (all outputs).
    """
    vp = VehicleParams() if params is None else params
    N = _steps(tf, dt)
    u = np.zeros((N, 2)) if controls is None else np.ascontiguousarray(controls, float)
    if u.shape != (N, 2):
        raise ValueError(f"controls must have shape ({N}, 2), got {u.shape}")
    import bptt
    prob, _ = make_problem(delta_f, tf, dt, mu, U0, actuators, vp, model)
    disc = bptt.discretize(prob, N, order=order)
    x = np.asarray(disc.simulate(u))
    p = prob.params
    t = np.asarray(disc.t)
    out = trajectory_outputs(x, u, t, p, model)
    rec = SimpleNamespace(t=t, x=x, u=u, p=p, out=out, model=model, mu=mu,
                          actuators=actuators)
    if model == "10dof":
        names = dict(U=L.IU, V=L.IV, W=L.IW, r=L.IR, phi=L.IPHI, theta=L.ITHETA, psi=L.IPSI,
                     z=L.IZ, X=L.IX, Y=L.IY, delta_r=L.IDR, dT=L.IDT)
        om = slice(L.IOM_FL, L.IOM_RR + 1)
    else:
        names = dict(U=L.J_U, V=L.J_V, r=L.J_R, psi=L.J_PSI, X=L.J_X, Y=L.J_Y,
                     delta_r=L.J_DR, dT=L.J_DT)
        om = slice(L.J_OM_FL, L.J_OM_RR + 1)
    for k, i in names.items():
        setattr(rec, k, x[:, i])
    if model == "7dof":
        rec.phi = np.zeros_like(t)
    rec.omega = x[:, om]
    rec.ax = out[:, L.O_AX]
    rec.ay = out[:, L.O_AY]
    rec.beta = out[:, L.O_BETA]
    rec.delta_f = out[:, L.O_DF]
    rec.dT_eff = out[:, L.O_DTEFF]
    rec.Fz = out[:, L.O_FZ:L.O_FZ + 4]
    rec.Fx = out[:, L.O_FX:L.O_FX + 4]
    rec.Fy = out[:, L.O_FY:L.O_FY + 4]
    rec.kappa = out[:, L.O_KAPPA:L.O_KAPPA + 4]
    rec.alpha = out[:, L.O_ALPHA:L.O_ALPHA + 4]
    return rec
