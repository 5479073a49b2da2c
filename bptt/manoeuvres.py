"""Manoeuvres of Sec. V.B: double-lane-change reference, tracking and roll costs, corridor.

Everything here is a problem *definition* for the vehicle model: running
costs, constraints and final conditions as numba callables with the package's
signatures, and :func:`vehicle_problem` which assembles a
:class:`bptt.Problem`. No optimiser code lives here.

Parameter layout. The vehicle's parameter array (``bptt.vehicle.layout``)
ends with the front-steer samples; the manoeuvre block is appended after
them, so every callable finds it at ``P_DF0 + n_samples``:

==========  ==========================================================
``o+0..4``  K_x, K_y (eq. (40), 1/m^2 s), K_phi (eq. (43), 1/rad^2 s),
            effort weights R_dr, R_dT (per unit control^2 per s)
``o+5..8``  Y_max, X0, sigma, epsilon of the super-Gaussian (42)
``o+9``     corridor half-width Y_offset of (44), m (0: no corridor)
``o+10,11`` control bounds |u0| <= u0_max, |u1| <= u1_max (control units)
``o+12,13`` number and spacing of the tracking-reference samples
``o+14..``  X_R samples, then Y_R samples (linear interpolation in t)
==========  ==========================================================
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from .problem import Problem
from .vehicle import layout as L
from .vehicle.model10 import ground_velocity10

__all__ = ["DoubleLaneChange", "reference_Y", "tracking_cost", "roll_cost",
           "control_bounds", "corridor_and_bounds", "exit_conditions", "vehicle_problem",
           "manoeuvre_block", "lateral_velocity"]

_NM = 14  # fixed entries of the manoeuvre block


@dataclass(frozen=True)
class DoubleLaneChange:
    """Reference (41)–(42) and the weights of the paper's two tasks.

    Defaults and why:

    - ``U0 = 22`` m/s: the paper's figures start at about 22 m/s.
    - ``Y_max = 4`` m: the figures' lateral offset is about 4 m.
    - ``X0 = 66`` m ``= U0 * 3`` s: the manoeuvre is centred in the 6 s window, so
      the car drives straight at both ends (X reaches about 130–140 m).
    - ``sigma = 20`` m, ``epsilon = 4``: judged so that the reference asks for a
      peak lateral acceleration ``U0^2 Y''`` of about 1.9 g, more than the tyres
      give at mu = 1, so that the ideal driver has to work near the limit as in
      Fig. 1 (wider bumps, e.g. sigma = 26 m, were tracked at under 0.5 g; a
      larger epsilon gives a flatter top and steeper flanks).
    - ``K_x = 0``, ``K_y = 1``: the car coasts (22 -> ~20 m/s) and no control
      can hold its speed, so ``X - X_R`` grows whatever the steering does; with
      ``K_x > 0`` the optimum steers *less*, to lose less speed to cornering
      drag (measured: K_x = 0.05 halves the peak a_y). ``X_R = U0 t`` still
      times the lateral reference, eq. (41).
    - ``K_phi = 1e3`` 1/rad^2 s for roll (43) (judged: roll of ~0.05 rad gives
      a cost of order 1, like a tracking error of ~1 m).
    - ``Y_offset = 1.25`` m: corridor half-width of (44) (judged: a lane of
      2.5 m, a little wider than the car; with 1 m the roll-minimising driver
      still cut the roll by half but violated the corridor at four places, with
      1.5 m it drove an almost straight diagonal touching it once).
    - effort weights ``R = 1e-4`` per unit^2 s: tiny, only to make the optimum
      unique where the tracking error does not depend on a control.
    - bounds: ``|delta_r| <= 5`` deg, ``|dT| <= 1.5`` kN m, ``|delta_f| <= 10`` deg
      (judged from typical ARS and TVD hardware), as penalties with weight 1e3.
    """
    U0: float = 22.0
    Y_max: float = 4.0
    X0: float = 66.0
    sigma: float = 20.0
    epsilon: float = 4.0
    K_x: float = 0.0
    K_y: float = 1.0
    K_phi: float = 1e3
    R_u0: float = 1e-4
    R_u1: float = 1e-4
    Y_offset: float = 1.25
    u0_max: float = 5.0
    u1_max: float = 1.5
    bound_weight: float = 1e3
    corridor_weight: float = 1e3
    exit_weight: float = 1e3

    def __post_init__(self):
        for name in ("U0", "sigma", "epsilon", "u0_max", "u1_max"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a finite float > 0, got {v!r}")
        for name in ("K_x", "K_y", "K_phi", "R_u0", "R_u1", "Y_offset", "bound_weight",
                     "corridor_weight", "exit_weight"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite float >= 0, got {v!r}")

    def replace(self, **changes) -> "DoubleLaneChange":
        return DoubleLaneChange(**{**asdict(self), **changes})

    def Y_R(self, X):
        """Super-Gaussian lateral reference (42) at longitudinal position(s) ``X``."""
        return self.Y_max * np.exp(-np.abs((np.asarray(X) - self.X0) / self.sigma) ** self.epsilon)

    def reference(self, t):
        """``(X_R(t), Y_R(X_R(t)))`` of eqs. (41)–(42)."""
        XR = self.U0 * np.asarray(t, dtype=float)
        return XR, self.Y_R(XR)


def manoeuvre_block(m: DoubleLaneChange, t_ref, X_ref, Y_ref) -> np.ndarray:
    """The manoeuvre's part of the parameter array (layout in the module docstring)."""
    t_ref = np.asarray(t_ref, float)
    if t_ref.ndim != 1 or t_ref.size < 2:
        raise ValueError("t_ref must be a 1-D grid with at least 2 points")
    dt = t_ref[1] - t_ref[0]
    if not np.allclose(np.diff(t_ref), dt) or abs(t_ref[0]) > 1e-12:
        raise ValueError("t_ref must be an equally spaced grid starting at 0")
    X_ref = np.asarray(X_ref, float)
    Y_ref = np.asarray(Y_ref, float)
    if not (np.all(np.isfinite(X_ref)) and np.all(np.isfinite(Y_ref))):
        raise ValueError("X_ref and Y_ref must be finite")
    if X_ref.shape != t_ref.shape or Y_ref.shape != t_ref.shape:
        raise ValueError(f"X_ref and Y_ref must have the shape of t_ref {t_ref.shape}, got "
                         f"{X_ref.shape} and {Y_ref.shape}")
    head = [m.K_x, m.K_y, m.K_phi, m.R_u0, m.R_u1, m.Y_max, m.X0, m.sigma, m.epsilon,
            m.Y_offset, m.u0_max, m.u1_max, t_ref.size, dt]
    return np.concatenate([head, X_ref, Y_ref])


@njit(cache=True)
def _offset(p):
    return L.P_DF0 + int(p[L.P_DF_N])


@njit(cache=True)
def _interp(p, start, n, dt, t):
    s = t / dt
    if s <= 0.0:
        return p[start]
    i = int(s)
    if i >= n - 1:
        return p[start + n - 1]
    w = s - i
    return (1.0 - w) * p[start + i] + w * p[start + i + 1]


@njit(cache=True)
def _reference_Y(X, p, o):
    z = abs((X - p[o + 6]) / p[o + 7])
    return p[o + 5] * np.exp(-z ** p[o + 8])


@njit(cache=True)
def reference_Y(X, p):
    """Super-Gaussian (42) at position ``X``, with the manoeuvre block of ``p``."""
    return _reference_Y(X, p, _offset(p))


@njit(cache=True)
def _effort(u, p, o):
    return p[o + 3] * u[0] * u[0] + p[o + 4] * u[1] * u[1]


@njit(cache=True)
def tracking_cost(x, u, t, p):
    """Tracking integrand (40), ``K_x (X - X_R)^2 + K_y (Y - Y_R)^2``, plus tiny effort."""
    o = _offset(p)
    n = int(p[o + 12])
    dt = p[o + 13]
    ex = x[L.IX] - _interp(p, o + _NM, n, dt, t)
    ey = x[L.IY] - _interp(p, o + _NM + n, n, dt, t)
    return p[o] * ex * ex + p[o + 1] * ey * ey + _effort(u, p, o)


@njit(cache=True)
def roll_cost(x, u, t, p):
    """Roll integrand (43), ``K_phi phi^2``, plus tiny effort."""
    o = _offset(p)
    return p[o + 2] * x[L.IPHI] * x[L.IPHI] + _effort(u, p, o)


@njit(cache=True)
def _bounds_into(g, j, u, p, o):
    # |u_k| <= u_k,max as g[j..j+3] <= 0
    g[j] = u[0] - p[o + 10]
    g[j + 1] = -u[0] - p[o + 10]
    g[j + 2] = u[1] - p[o + 11]
    g[j + 3] = -u[1] - p[o + 11]


@njit(cache=True)
def control_bounds(x, u, t, p):
    """``|u_j| <= u_j,max`` as four inequalities ``g <= 0`` (eq. (4))."""
    g = np.empty(4)
    _bounds_into(g, 0, u, p, _offset(p))
    return g


@njit(cache=True)
def corridor_and_bounds(x, u, t, p):
    """Corridor (44) ``|Y - Y_R(X)| <= Y_offset`` and the control bounds: six ``g <= 0``."""
    o = _offset(p)
    g = np.empty(6)
    yr = _reference_Y(x[L.IX], p, o)
    g[0] = x[L.IY] - (yr + p[o + 9])
    g[1] = (yr - p[o + 9]) - x[L.IY]
    _bounds_into(g, 2, u, p, o)
    return g


@njit(cache=True)
def lateral_velocity(x, p):
    """``dY/dt`` of the ground point, with the model's own kinematics (roll and pitch included)."""
    return ground_velocity10(x, p)[1]


@njit(cache=True)
def exit_conditions(x, p):
    """Exit conditions (45): ``Y(t_f) = Y(0)`` and ``dY/dt(t_f) = 0``.

    ``Y(0) = 0`` for every start made by ``bptt.vehicle.initial_state``.
    """
    b = np.empty(2)
    b[0] = x[L.IY]
    b[1] = lateral_velocity(x, p)
    return b


def vehicle_problem(dynamics, x0, tf, vehicle_params: np.ndarray, manoeuvre: DoubleLaneChange,
                    task: str = "tracking", t_ref=None, X_ref=None, Y_ref=None,
                    exit: bool = True) -> Problem:
    """Assemble a :class:`Problem` for the vehicle.

    ``task="tracking"``: cost (40) with the control bounds; the reference is
    ``(X_ref, Y_ref)`` on ``t_ref`` (default: eqs. (41)–(42) on a 1 ms grid).
    ``task="roll"``: cost (43) with corridor (44), exit conditions (45) (unless
    ``exit=False``) and the control bounds.
    """
    if task not in ("tracking", "roll"):
        raise ValueError(f'task must be "tracking" or "roll", got {task!r}')
    vp = np.asarray(vehicle_params, float)
    n_df = int(vp[L.P_DF_N])
    if vp.size != L.P_DF0 + n_df:
        raise ValueError("vehicle_params must be a bare vehicle parameter array "
                         f"(length {L.P_DF0 + n_df}), got length {vp.size}")
    if t_ref is None:
        t_ref = np.linspace(0.0, tf, int(round(tf / 1e-3)) + 1)
        X_ref, Y_ref = manoeuvre.reference(t_ref)
    p = np.concatenate([vp, manoeuvre_block(manoeuvre, t_ref, X_ref, Y_ref)])
    if task == "tracking":
        return Problem(dynamics, x0, tf, 2, running_cost=tracking_cost,
                       inequality=control_bounds, inequality_weight=manoeuvre.bound_weight,
                       params=p)
    w = np.array([manoeuvre.corridor_weight] * 2 + [manoeuvre.bound_weight] * 4)
    return Problem(dynamics, x0, tf, 2, running_cost=roll_cost, inequality=corridor_and_bounds,
                   inequality_weight=w, final=exit_conditions if exit else None,
                   final_weight=manoeuvre.exit_weight if exit else 0.0, params=p)
