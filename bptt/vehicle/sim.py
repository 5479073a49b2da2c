"""Initial states, problem construction and simulation of the vehicle models."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
from numba import njit

from . import layout as L
from .model7 import outputs7, rhs7
from .model10 import outputs10, rhs10
from .._checks import available_memory
from .actuators import WIDTH, configuration
from .params import VehicleParams, check_mu, check_U0

__all__ = ["initial_state", "initial_state7", "make_params", "make_problem", "simulate",
           "trajectory_outputs", "delta_f_samples", "step_stability", "check_step_size",
           "StepStabilityWarning"]


class StepStabilityWarning(RuntimeWarning):
    """The step is beyond the stability limit of the Adams–Bashforth order on this car."""


def _rolling_start(n, i_u, i_om, U0, params):
    vp = VehicleParams() if params is None else params
    U0 = check_U0(U0)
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
    _check_size(N, L.N_STATES, tf, dt)      # before sampling delta_f (a Python loop)
    df = None if delta_f is None else delta_f_samples(delta_f, N, dt)
    return vp.to_array(mu=mu, actuators=actuators, delta_f=df, dt=dt)


def _check_size(N, n_x, tf, dt, outputs=False):
    """MemoryError, with the numbers, if a run of N steps cannot fit in memory: checked
    before the steering function is sampled or any array is allocated."""
    # the optimiser's buffers (states, slopes, adjoints, cost, controls, gradient), the
    # steer samples in p and, for simulate, the derived outputs and the named signals
    per_step = 3 * n_x + 2 + 4 * 2 + 1 + (2 * L.N_OUTPUTS + n_x if outputs else 0)
    need = 8 * (N + 1) * per_step
    avail = available_memory()
    if avail is not None and need > avail:
        raise MemoryError(
            f"tf = {tf:g} s at dt = {dt:g} s is N = {N} steps, which need {need / 2**30:.3g} "
            f"GiB ({need} bytes) for the run, more than the {avail / 2**30:.3g} GiB of memory "
            f"available: choose a shorter tf or a larger dt")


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
                 order: int = 1, **problem_kwargs):
    """A :class:`bptt.Problem` for the vehicle with the given steering and configuration.

    ``order`` is the Adams–Bashforth order (eq. (15)) the problem will be discretised
    with (``bptt.discretize(problem, round(tf / dt), order=order)``): the step ``dt`` is
    checked for it on this car by :func:`check_step_size`, which warns
    (:class:`StepStabilityWarning`) before any optimisation if it is beyond the stability
    limit. The problem also carries the check as its ``step_check``, so
    :func:`bptt.discretize` repeats it for the step and order actually used (another
    ``N``, or ``order=2`` on a problem made for order 1); each (step, order) is judged
    once. Extra keyword arguments (running_cost, terminal_cost, ...) go to the Problem.
    Returns the :class:`bptt.Problem` (``N = round(tf / dt)`` steps, as ``vehicle_problem``
    of :mod:`bptt.study.manoeuvres` it returns the problem alone).
    """
    vp = VehicleParams() if params is None else params
    if "step_check" in problem_kwargs:
        raise TypeError("make_problem sets the Problem's step_check itself (check_step_size)")
    check = StepCheck(tf, U0=U0, mu=mu, actuators=actuators, params=vp, model=model)
    prob = _problem(delta_f, tf, dt, mu, U0, actuators, vp, model, step_check=check,
                    **problem_kwargs)
    check.delta_f = prob.params
    check(dt, order)
    return prob


class StepCheck:
    """A vehicle problem's ``step_check`` (see :class:`bptt.Problem`): runs
    :func:`check_step_size` for each ``(tau, order)`` a discretisation asks for, once."""

    def __init__(self, tf, **kw):
        self.tf, self.kw, self.delta_f, self.seen = float(tf), kw, None, set()

    def __call__(self, tau, order):
        key = (float(f"{tau:.12g}"), int(order))   # tf / N and dt agree to rounding
        if key not in self.seen:
            self.seen.add(key)
            check_step_size(tau, order, delta_f=self.delta_f,
                            steps=max(1, int(round(self.tf / tau))), **self.kw)


def _problem(delta_f, tf, dt, mu, U0, actuators, vp, model, **problem_kwargs):
    import bptt
    _steps(tf, dt)                     # checks that tf / dt is a whole number of steps
    f, x0 = _model(model, U0, vp)
    p = make_params(delta_f, tf, dt, mu, actuators, vp)
    return bptt.Problem(dynamics=f, x0=x0, tf=tf, n_u=configuration(actuators).width, params=p,
                        **problem_kwargs)


def _model(model, U0, vp):
    if model == "10dof":
        return rhs10, initial_state(U0, vp)
    if model == "7dof":
        return rhs7, initial_state7(U0, vp)
    raise ValueError(f"model must be '10dof' or '7dof', got {model!r}")


#: the probe manoeuvre of :func:`check_step_size`: a steering ramp over RAMP_T s to
#: RAMP_AY mu g (kinematic steer times 1.5 for the understeer), held to PROBE_T s
RAMP_T, RAMP_AY, PROBE_T = 2.0, 0.7, 3.0


def check_step_size(dt: float, order: int = 1, *, U0: float = 22.0, mu: float = 1.0,
                    actuators: str = "none", params: VehicleParams | None = None,
                    model: str = "10dof", delta_f=None, steps: int = 2000, warn: bool = True):
    """Is the step ``dt`` stable for Adams–Bashforth ``order`` (eq. (15)) on this car?

    Judged before any run, for the optimiser's path (:func:`make_problem` calls it; a
    study that builds its own vehicle problem calls it with its ``dt`` and ``order``):
    :func:`step_stability` (threshold ``|zeta|^steps > 2``) at the rolling start ``x0``
    and along two passive probe runs with explicit Euler at ``min(dt, 1 ms)`` (linearisation
    points only), a steering ramp to ``RAMP_AY mu g`` at ``U0`` (cornering loads stiffen
    the wheel-spin modes: AB2 at 3 ms is stable at the start at 22 m/s but not in a
    0.4 g turn) and, if ``delta_f`` is given (a parameter array ``p`` of :func:`make_params`
    or what :func:`make_params` accepts), the car with that front steering.
    Controls and the trajectory an optimiser will find are unknown here: it can still
    reach stiffer states (e.g. a TVD at its speed-ratio limit); :func:`simulate` checks
    the actual run.

    Returns the worst :func:`step_stability` namespace; warns
    (:class:`StepStabilityWarning`) if it is unstable and ``warn``.
    """
    import bptt
    from ..adams import check_order
    order = check_order(order)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0, got {dt}")
    vp = VehicleParams() if params is None else params
    f, x0 = _model(model, U0, vp)
    h = min(float(dt), 1e-3)
    n = int(round(PROBE_T / h))
    steer = vp.wheelbase * RAMP_AY * check_mu(mu) * vp.g / check_U0(U0) ** 2 * 1.5
    t = np.arange(n + 1) * h
    probes = [vp.to_array(mu, actuators, steer * np.minimum(t / RAMP_T, 1.0), h)]
    if delta_f is not None:
        if isinstance(delta_f, np.ndarray) and delta_f.size >= L.P_DF0 \
                and delta_f.size == L.P_DF0 + int(delta_f[L.P_DF_N]):
            probes.append(delta_f)
        else:
            probes.append(make_params(delta_f, PROBE_T, h, mu, actuators, vp))
    worst = step_stability(x0[None, :], np.zeros((1, WIDTH)), np.zeros(1), probes[0], dt, order,
                           model, steps=steps)
    for p in probes:
        n_df = int(p[L.P_DF_N])
        horizon = PROBE_T if n_df < 2 else p[L.P_DF_DT] * (n_df - 1)
        m = max(1, int(round(horizon / h)))
        disc = bptt.discretize(bptt.Problem(dynamics=f, x0=x0, tf=m * h, n_u=WIDTH, params=p),
                               m)
        u = np.zeros((m, WIDTH))
        s = step_stability(disc.simulate(u), u, disc.t, p, dt, order, model, steps=steps)
        if s.zeta > worst.zeta:
            worst = s
    if warn and not worst.stable:
        _warn_unstable(worst, dt, order)
    return worst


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


def _stage_roots(mu, a):
    """Largest |zeta| of the Adams–Bashforth characteristic polynomial
    ``zeta^k - zeta^(k-1) - mu sum_j a_j zeta^(k-j)`` (eq. (15) applied to
    ``x' = lambda x``, ``mu = tau lambda``), for an array of ``mu``."""
    mu = np.asarray(mu, dtype=complex).ravel()
    k = a.size
    C = np.zeros((mu.size, k, k), dtype=complex)
    C[:, 0, :] = mu[:, None] * a[None, :]
    C[:, 0, 0] += 1.0
    if k > 1:
        C[:, np.arange(1, k), np.arange(k - 1)] = 1.0
    return np.abs(np.linalg.eigvals(C)).max(axis=1)


def step_stability(x, u, t, p, dt: float, order: int = 1, model: str = "10dof",
                   samples: int = 13, steps: int | None = None):
    """Is the step ``dt`` stable for Adams–Bashforth ``order`` along a trajectory?

    At ``samples`` states of ``x`` (rows; ``u`` the controls, ``t`` the times)
    the model is linearised by central differences, and every *decaying* mode
    (``Re lambda < 0``) is mapped through the AB-k recursion of eq. (15): the
    step is called unstable where a decaying mode grows by more than a factor
    2 over ``steps`` steps (default ``len(x) - 1``): ``|zeta|^steps > 2``.
    Returns a namespace:
    ``stable``, ``t`` (the worst time), ``lam`` (its eigenvalue), ``zeta``
    (largest ``|zeta|``) and ``dt_max`` (about the largest stable step there).
    """
    from ..adams import adams_bashforth_coefficients
    from ..differences import fd_jacobian
    fn = {"10dof": rhs10, "7dof": rhs7}[model]
    a = adams_bashforth_coefficients(order)
    x = np.atleast_2d(np.asarray(x, dtype=float))
    u = np.atleast_2d(np.asarray(u, dtype=float))
    t = np.atleast_1d(np.asarray(t, dtype=float))
    N = max(x.shape[0] - 1 if steps is None else int(steps), 1)
    limit = 2.0 ** (1.0 / N)
    rows = np.unique(np.linspace(0, x.shape[0] - 1, min(samples, x.shape[0])).astype(int))
    worst = SimpleNamespace(stable=True, t=t[0], lam=0.0, zeta=0.0, dt_max=np.inf)
    for i in rows:
        n = x.shape[1]
        J = fd_jacobian(fn, x[i], u[min(i, u.shape[0] - 1)], t[i], p)[:, :n]
        lam = np.linalg.eigvals(J)
        lam = lam[lam.real < -1e-9 * max(1.0, np.abs(lam).max())]
        if lam.size == 0:
            continue
        z = _stage_roots(dt * lam, a)
        j = int(np.argmax(z))
        if z[j] > worst.zeta:
            worst.t, worst.lam, worst.zeta = t[i], lam[j], z[j]
            if z[j] > limit:
                lo, hi = 0.0, dt        # bisection on the step for this state's modes
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if _stage_roots(mid * lam, a).max() <= limit else (lo, mid)
                worst.dt_max = lo
    worst.stable = bool(worst.zeta <= limit)
    return worst


def _complex(z, digits):
    txt = f"{z.real:.{digits}g}"
    if abs(z.imag) > 1e-12 * max(1.0, abs(z)):
        txt += f" {'+-'[int(z.imag < 0)]} {abs(z.imag):.3g}j"
    return txt


def _warn_unstable(s, dt, order):
    warnings.warn(
        f"dt = {dt * 1e3:g} ms is beyond the stability limit of Adams-Bashforth order {order} "
        f"on this car: at t = {s.t:.3g} s the linearised model has a decaying mode lambda = "
        f"{_complex(s.lam, 4)} 1/s, but in the discrete map (eq. (15)) it grows by |zeta| = "
        f"{s.zeta:.4g} per step (tau lambda = {_complex(dt * s.lam, 3)} lies outside the "
        f"AB{order} stability region); the largest stable step there is about "
        f"{s.dt_max * 1e3:.3g} ms: use a "
        f"smaller dt or a lower order (chapter 5: the wheel spins are the stiffest modes of "
        f"this car)",
        StepStabilityWarning, stacklevel=3)


def _check_controls(u, actuators, vp):
    """Non-zero controls for a car without actuators would be ignored: an error; so is a
    command beyond its channel's bound (:mod:`bptt.vehicle.actuators`).

    (Every configuration has the two control columns of the optimiser; one that a
    configuration does not read, e.g. u[:, 1] in "driver", is left alone by design.)"""
    config = configuration(actuators)
    if config.n_u == 0 and np.any(u != 0.0):
        raise ValueError(f"controls are non-zero, but actuators={actuators!r} has no actuator "
                         "and would ignore them: choose actuators from 'ARS', 'TVD', 'ALSD', "
                         "'ARS+TVD' or 'driver', or pass controls=None")
    config.check_controls(u, vp)


def simulate(delta_f, tf: float = 6.0, dt: float = 0.003, mu: float = 1.0, U0: float = 22.0,
             actuators: str = "none", controls=None, params: VehicleParams | None = None,
             order: int = 1, model: str = "10dof", check_step: bool = True):
    """Simulate the vehicle with the optimiser's integrator.

    Parameters
    ----------
    delta_f : callable ``delta_f(t)`` (rad) or array of N or N+1 samples on the grid
    tf, dt : final time and step tau (s); N = tf/dt steps.
    mu : road friction; actuators : "none", "ARS", "TVD", "ALSD", "ARS+TVD" or "driver"
        (front steering = delta_f(t) + u[0] in units of scale_delta_f, the paper's ideal driver).
    controls : None (zeros) or array (N, 2): the control array of
        :mod:`bptt.vehicle.actuators` (column 0 the rear-steer command, or the front
        steer command of "driver"; column 1 the torque-transfer command; default units
        1 deg and 1000 N m); each command within its channel's bound.
    order : Adams-Bashforth order of :func:`bptt.discretize` (1 = explicit Euler).
    model : "10dof" (default) or "7dof".
    check_step : warn (:class:`StepStabilityWarning`) if ``dt`` is beyond the stability
        limit of ``order`` on this car, at the initial state (before the run) or along
        the trajectory (:func:`step_stability`).

    Non-zero controls with ``actuators="none"`` (which would ignore them) raise
    ValueError; so do commands beyond their channel's bound, ``mu`` outside (0, 1.5] and
    ``U0`` outside (0, 70] m/s, and a run that would not fit in memory (MemoryError,
    before the steering function is called).

    Returns a namespace with t, states (N+1, n_x; as ``OptimizeResult.states``), u, p and the
    named signals
    X, Y, U, V, r, psi, phi, theta, beta, ay, ax, delta_f, delta_r, dT, dT_eff,
    omega (N+1, 4), Fz, Fx, Fy, kappa, alpha (N+1, 4) and out (all outputs).
    """
    vp = VehicleParams() if params is None else params
    N = _steps(tf, dt)
    _check_size(N, L.N_STATES if model != "7dof" else L.N_STATES_7, tf, dt, outputs=True)
    u = np.zeros((N, WIDTH)) if controls is None else np.ascontiguousarray(controls, float)
    if u.shape != (N, WIDTH):
        raise ValueError(f"controls must have shape ({N}, {WIDTH}), got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError("controls must be finite, got NaN or inf entries")
    _check_controls(u, actuators, vp)
    import bptt
    prob = _problem(delta_f, tf, dt, mu, U0, actuators, vp, model)
    disc = bptt.discretize(prob, N, order=order)
    p = prob.params
    t = np.asarray(disc.t)
    if check_step:      # before the run too: a blow-up may end it with an exception
        s = step_stability(prob.x0[None, :], u[:1], t[:1], p, dt, order, model, steps=N)
        if not s.stable:
            _warn_unstable(s, dt, order)
    x = np.asarray(disc.simulate(u))
    if check_step and s.stable:
        s = step_stability(x, u, t, p, dt, order, model)
        if not s.stable:
            _warn_unstable(s, dt, order)
    out = trajectory_outputs(x, u, t, p, model)
    rec = SimpleNamespace(t=t, states=x, u=u, p=p, out=out, model=model, mu=mu,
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
