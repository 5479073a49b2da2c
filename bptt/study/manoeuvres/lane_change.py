"""The manoeuvre of Sec. V.B: double-lane-change reference, tracking and roll costs, corridor.

Everything here is a problem *definition* for the vehicle model: running
costs, constraints and final conditions as numba callables with the package's
signatures, handed out through the manoeuvre protocol
(:class:`~bptt.study.manoeuvres.base.Manoeuvre`), which assembles the
:class:`bptt.Problem` (:func:`vehicle_problem`). No optimiser code lives here.

The four running costs (two tasks, with or without the driver's steering lag) and
their four gradients are written out by hand rather than composed at run time: a
jitted closure over jitted functions cannot be cached by numba, and each would then
compile anew in every process.

Parameter layout. The vehicle's parameter array ends with its front-steer
samples (``bptt.vehicle.params_end(p)``); the manoeuvre block :data:`BLOCK`
is appended after them, declared once below (``BLOCK.table()`` prints it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ... import vehicle
from ...layout import ParamLayout
from ...problem import Problem
from ...vehicle import IPHI, IX, IY, ground_velocity10, jac10, params_end, rhs10
from .base import Manoeuvre

__all__ = ["DoubleLaneChange", "reference_Y", "tracking_cost", "roll_cost",
           "control_bounds", "corridor_and_bounds", "exit_conditions", "vehicle_problem",
           "manoeuvre_block", "lateral_velocity", "BLOCK", "IS", "driver_rhs", "driver_jac",
           "driver_tracking_cost", "driver_roll_cost", "steer_signals",
           "tracking_cost_gradient", "roll_cost_gradient", "driver_tracking_cost_gradient",
           "driver_roll_cost_gradient", "control_bounds_jacobian",
           "corridor_and_bounds_jacobian", "tracking_cost_hessian", "roll_cost_hessian",
           "driver_tracking_cost_hessian", "driver_roll_cost_hessian", "corridor",
           "corridor_jacobian"]

#: index of the driver's steering state s (appended after the car's 18 states)
IS = vehicle.layout.N_STATES

# the effort weights and bounds below are written for the two control columns the vehicle
# declares; a wider control array needs them extended first
if vehicle.actuators.WIDTH != 2:
    raise ImportError(f"the double lane change is written for 2 control columns, the vehicle "
                      f"declares {vehicle.actuators.WIDTH}")

#: the manoeuvre's block of the parameter array, after the vehicle's part
BLOCK = ParamLayout("manoeuvre")
M_KX = BLOCK.add("K_x", "weight of (X - X_R)^2, eq. (40), 1/(m^2 s)")
M_KY = BLOCK.add("K_y", "weight of (Y - Y_R)^2, eq. (40), 1/(m^2 s)")
M_KPHI = BLOCK.add("K_phi", "weight of phi^2, eq. (43), 1/(rad^2 s)")
M_RU0 = BLOCK.add("R_u0", "effort weight of u[0]^2, 1/s")
M_RU1 = BLOCK.add("R_u1", "effort weight of u[1]^2, 1/s")
M_YMAX = BLOCK.add("Y_max", "amplitude of the super-Gaussian (42), m")
M_X0 = BLOCK.add("X0", "centre of (42), m")
M_SIGMA = BLOCK.add("sigma", "width of (42), m")
M_EPS = BLOCK.add("epsilon", "exponent of (42)")
M_YOFF = BLOCK.add("Y_offset", "corridor half-width of (44), m (0: no corridor)")
M_U0MAX = BLOCK.add("u0_max", "bound |u[0]| <= u0_max, control units")
M_U1MAX = BLOCK.add("u1_max", "bound |u[1]| <= u1_max, control units")
M_NREF = BLOCK.add("n_ref", "number of tracking-reference samples")
M_DTREF = BLOCK.add("dt_ref", "spacing of the reference samples, s")
M_TSTEER = BLOCK.add("T_steer", "driver's steering lag: delta_f follows u[0] through "
                     "d s/dt = (u[0] - s) / T_steer, s")
M_RRATE = BLOCK.add("R_rate", "weight of the driver's steering rate ((u[0] - s) / T_steer)^2, "
                    "1/((unit/s)^2 s)")
M_REF = BLOCK.size   # X_R samples, then Y_R samples (linear interpolation in t)


@dataclass(frozen=True)
class DoubleLaneChange(Manoeuvre):
    """Reference (41)–(42) and the weights of the paper's two tasks: ``"tracking"``,
    cost (40) with the control bounds, and ``"roll"``, cost (43) with the corridor (44),
    the exit conditions (45) and the control bounds.

    Defaults and why:

    - ``U0 = 22`` m/s: the paper's figures start at about 22 m/s.
    - ``Y_max = 4`` m: the figures' lateral offset is about 4 m.
    - ``X0 = 66`` m ``= U0 * 3`` s: the manoeuvre is centred in the 6 s window, so
      the car drives straight at both ends (it coasts, so it ends short of U0 * 6 s).
    - ``sigma = 20`` m, ``epsilon = 4``: judged so that the reference asks for a
      peak lateral acceleration ``U0^2 Y''`` of about 1.9 g, more than the tyres
      give at mu = 1, so that the ideal driver has to work near the limit as in
      Fig. 1 (sigma = 26 m asks for about 1.1 g, and its optimum peaks at 0.76 g
      with a third of the RMS error: chapter 6; a larger epsilon gives a flatter
      top and steeper flanks).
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
      (judged from typical ARS and TVD hardware), as penalties with weight 1e3
      (eq. (8), the paper's form), or with ``limits="box"`` as bounds on the controls
      (``Problem(u_bounds=)``, for the bounded Riccati sweeps and L-BFGS-B).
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
    T_steer: float = 0.05
    R_rate: float = 1e-5

    @property
    def tasks(self):
        return ("tracking", "roll")

    def for_actuators(self, actuators):
        # the driver's control is the front road-wheel angle: allow more than a rear steer
        return self.replace(u0_max=10.0) if actuators == "driver" else self

    def __post_init__(self):
        for name in ("U0", "sigma", "epsilon", "u0_max", "u1_max", "T_steer"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a finite float > 0, got {v!r}")
        for name in ("K_x", "K_y", "K_phi", "R_u0", "R_u1", "Y_offset", "bound_weight",
                     "corridor_weight", "exit_weight", "R_rate"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite float >= 0, got {v!r}")

    def Y_R(self, X):
        """Super-Gaussian lateral reference (42) at longitudinal position(s) ``X``."""
        return self.Y_max * np.exp(-np.abs((np.asarray(X) - self.X0) / self.sigma) ** self.epsilon)

    def reference(self, t):
        """``(X_R(t), Y_R(X_R(t)))`` of eqs. (41)–(42)."""
        XR = self.U0 * np.asarray(t, dtype=float)
        return XR, self.Y_R(XR)

    @property
    def t_split(self):
        """The centre of the manoeuvre, ``X0 / U0``: the first lane change, then the return."""
        return self.X0 / self.U0

    def block(self, tf, t_ref=None, X_ref=None, Y_ref=None):
        """:func:`manoeuvre_block`; the reference (41)–(42) on a 1 ms grid by default."""
        if t_ref is None:
            t_ref = np.linspace(0.0, tf, int(round(tf / 1e-3)) + 1)
            X_ref, Y_ref = self.reference(t_ref)
        return manoeuvre_block(self, t_ref, X_ref, Y_ref)

    def running_cost(self, task, lag=False):
        return {("tracking", False): (tracking_cost, tracking_cost_gradient),
                ("tracking", True): (driver_tracking_cost, driver_tracking_cost_gradient),
                ("roll", False): (roll_cost, roll_cost_gradient),
                ("roll", True): (driver_roll_cost, driver_roll_cost_gradient)}[
                    self.check_task(task), bool(lag)]

    def running_cost_hessian(self, task, lag=False):
        return {("tracking", False): tracking_cost_hessian,
                ("tracking", True): driver_tracking_cost_hessian,
                ("roll", False): roll_cost_hessian,
                ("roll", True): driver_roll_cost_hessian}[self.check_task(task), bool(lag)]

    def constraints(self, task, limits="penalty"):
        box = self.check_limits(limits) == "box"
        if self.check_task(task) == "tracking":
            return (None, None, 0.0) if box else \
                (control_bounds, control_bounds_jacobian, self.bound_weight)
        if box:
            return corridor, corridor_jacobian, self.corridor_weight
        w = np.array([self.corridor_weight] * 2 + [self.bound_weight] * 4)
        return corridor_and_bounds, corridor_and_bounds_jacobian, w

    def control_limits(self):
        """``|u[0]| <= u0_max``, ``|u[1]| <= u1_max`` as ``(lo, hi)``."""
        hi = np.array([self.u0_max, self.u1_max])
        return -hi, hi

    def final(self, task, exit=True):
        if self.check_task(task) == "roll" and exit:
            return exit_conditions, self.exit_weight
        return None, 0.0

    def lagged(self, dynamics):
        # the driver steers through a first-order lag: one state appended
        return (driver_rhs, driver_jac, 1) if dynamics is driver_rhs else None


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
    head = BLOCK.pack({"n_ref": t_ref.size, "dt_ref": dt}, source=m)
    return np.concatenate([head, X_ref, Y_ref])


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
    z = abs((X - p[o + M_X0]) / p[o + M_SIGMA])
    return p[o + M_YMAX] * np.exp(-z ** p[o + M_EPS])


@njit(cache=True)
def reference_Y(X, p):
    """Super-Gaussian (42) at position ``X``, with the manoeuvre block of ``p``."""
    return _reference_Y(X, p, params_end(p))


@njit(cache=True)
def _effort(u, p, o):
    return p[o + M_RU0] * u[0] * u[0] + p[o + M_RU1] * u[1] * u[1]


@njit(cache=True)
def tracking_cost(x, u, t, p):
    """Tracking integrand (40), ``K_x (X - X_R)^2 + K_y (Y - Y_R)^2``, plus tiny effort."""
    o = params_end(p)
    n = int(p[o + M_NREF])
    dt = p[o + M_DTREF]
    ex = x[IX] - _interp(p, o + M_REF, n, dt, t)
    ey = x[IY] - _interp(p, o + M_REF + n, n, dt, t)
    return p[o + M_KX] * ex * ex + p[o + M_KY] * ey * ey + _effort(u, p, o)


@njit(cache=True)
def roll_cost(x, u, t, p):
    """Roll integrand (43), ``K_phi phi^2``, plus tiny effort."""
    o = params_end(p)
    return p[o + M_KPHI] * x[IPHI] * x[IPHI] + _effort(u, p, o)


@njit(cache=True)
def _bounds_into(g, j, u, p, o):
    # |u_k| <= u_k,max as g[j..j+3] <= 0
    g[j] = u[0] - p[o + M_U0MAX]
    g[j + 1] = -u[0] - p[o + M_U0MAX]
    g[j + 2] = u[1] - p[o + M_U1MAX]
    g[j + 3] = -u[1] - p[o + M_U1MAX]


@njit(cache=True)
def control_bounds(x, u, t, p):
    """``|u_j| <= u_j,max`` as four inequalities ``g <= 0`` (eq. (4))."""
    g = np.empty(4)
    _bounds_into(g, 0, u, p, params_end(p))
    return g


@njit(cache=True)
def _corridor_into(g, x, p, o):
    yr = _reference_Y(x[IX], p, o)
    g[0] = x[IY] - (yr + p[o + M_YOFF])
    g[1] = (yr - p[o + M_YOFF]) - x[IY]


@njit(cache=True)
def corridor_and_bounds(x, u, t, p):
    """Corridor (44) ``|Y - Y_R(X)| <= Y_offset`` and the control bounds: six ``g <= 0``."""
    o = params_end(p)
    g = np.empty(6)
    _corridor_into(g, x, p, o)
    _bounds_into(g, 2, u, p, o)
    return g


@njit(cache=True)
def corridor(x, u, t, p):
    """Corridor (44) alone, two ``g <= 0`` (the control limits kept as bounds)."""
    g = np.empty(2)
    _corridor_into(g, x, p, params_end(p))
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
    b[0] = x[IY]
    b[1] = lateral_velocity(x, p)
    return b


@njit(cache=True)
def _steered(x, u):
    # the car sees the lagged steering s as its front-steer command
    ue = np.empty(2)
    ue[0] = x[IS]
    ue[1] = u[1]
    return ue


@njit(cache=True)
def driver_rhs(x, u, t, p):
    """The car (:func:`bptt.vehicle.rhs10`) steered by a driver with a first-order lag:
    state ``IS`` is the front-steer command ``s`` the car sees,
    ``ds/dt = (u[0] - s) / T_steer``; ``u[0]`` is what the driver asks for."""
    o = params_end(p)
    xd = np.empty(IS + 1)
    xd[:IS] = rhs10(x[:IS], _steered(x, u), t, p)
    xd[IS] = (u[0] - x[IS]) / p[o + M_TSTEER]
    return xd


@njit(cache=True)
def driver_jac(x, u, t, p):
    """Exact ``[d phi/dx, d phi/du]`` of :func:`driver_rhs` from :func:`bptt.vehicle.jac10`."""
    o = params_end(p)
    J10 = jac10(x[:IS], _steered(x, u), t, p)
    J = np.zeros((IS + 1, IS + 3))
    J[:IS, :IS] = J10[:, :IS]
    J[:IS, IS] = J10[:, IS]           # d/ds = the car's d/du[0]
    J[:IS, IS + 2] = J10[:, IS + 1]   # u[1]
    J[IS, IS] = -1.0 / p[o + M_TSTEER]
    J[IS, IS + 1] = 1.0 / p[o + M_TSTEER]
    return J


@njit(cache=True)
def _rate_cost(x, u, p, o):
    r = (u[0] - x[IS]) / p[o + M_TSTEER]
    return p[o + M_RRATE] * r * r


@njit(cache=True)
def driver_tracking_cost(x, u, t, p):
    """Tracking integrand (40) plus the steering-rate cost ``R_rate (ds/dt)^2``."""
    return tracking_cost(x, u, t, p) + _rate_cost(x, u, p, params_end(p))


@njit(cache=True)
def driver_roll_cost(x, u, t, p):
    """Roll integrand (43) plus the steering-rate cost ``R_rate (ds/dt)^2``."""
    return roll_cost(x, u, t, p) + _rate_cost(x, u, p, params_end(p))


def steer_signals(x, u):
    """``(x_car, u_car)``: the car's 18 states and the controls it sees (for outputs)."""
    x = np.asarray(x)
    u = np.asarray(u)
    if x.shape[1] == IS:
        return x, u
    uc = u.copy()
    uc[:, 0] = x[:u.shape[0], IS]
    return np.ascontiguousarray(x[:, :IS]), uc


# -- exact derivatives of the costs and constraints above, for jacobian="analytic" (the
#    cost row of eq. (36)); each is checked against central differences in
#    tests/test_parallel.py
@njit(cache=True)
def _effort_gradient_into(d, nx, u, p, o):
    d[nx] = 2.0 * p[o + M_RU0] * u[0]
    d[nx + 1] = 2.0 * p[o + M_RU1] * u[1]


@njit(cache=True)
def tracking_cost_gradient(x, u, t, p):
    """``[dF0/dx, dF0/du]`` of :func:`tracking_cost`."""
    o = params_end(p)
    n = int(p[o + M_NREF])
    dt = p[o + M_DTREF]
    d = np.zeros(x.size + 2)
    d[IX] = 2.0 * p[o + M_KX] * (x[IX] - _interp(p, o + M_REF, n, dt, t))
    d[IY] = 2.0 * p[o + M_KY] * (x[IY] - _interp(p, o + M_REF + n, n, dt, t))
    _effort_gradient_into(d, x.size, u, p, o)
    return d


@njit(cache=True)
def roll_cost_gradient(x, u, t, p):
    """``[dF0/dx, dF0/du]`` of :func:`roll_cost`."""
    o = params_end(p)
    d = np.zeros(x.size + 2)
    d[IPHI] = 2.0 * p[o + M_KPHI] * x[IPHI]
    _effort_gradient_into(d, x.size, u, p, o)
    return d


@njit(cache=True)
def _add_rate_gradient(d, x, u, p, o):
    # d/du[0] and d/ds of R_rate ((u[0] - s) / T_steer)^2
    T = p[o + M_TSTEER]
    c = 2.0 * p[o + M_RRATE] * (u[0] - x[IS]) / (T * T)
    d[x.size] += c
    d[IS] -= c
    return d


@njit(cache=True)
def driver_tracking_cost_gradient(x, u, t, p):
    """``[dF0/dx, dF0/du]`` of :func:`driver_tracking_cost`."""
    return _add_rate_gradient(tracking_cost_gradient(x, u, t, p), x, u, p, params_end(p))


@njit(cache=True)
def driver_roll_cost_gradient(x, u, t, p):
    """``[dF0/dx, dF0/du]`` of :func:`driver_roll_cost`."""
    return _add_rate_gradient(roll_cost_gradient(x, u, t, p), x, u, p, params_end(p))


# -- exact second derivatives of the costs above (the stage model of the Riccati sweeps,
#    Problem(running_cost_hessian=)): the integrands are quadratic in the states they read,
#    the reference being a function of time
@njit(cache=True)
def _effort_hessian_into(H, nx, p, o):
    H[nx, nx] = 2.0 * p[o + M_RU0]
    H[nx + 1, nx + 1] = 2.0 * p[o + M_RU1]


@njit(cache=True)
def tracking_cost_hessian(x, u, t, p):
    """Second derivatives in ``[x; u]`` of :func:`tracking_cost` (constant, diagonal)."""
    o = params_end(p)
    H = np.zeros((x.size + 2, x.size + 2))
    H[IX, IX] = 2.0 * p[o + M_KX]
    H[IY, IY] = 2.0 * p[o + M_KY]
    _effort_hessian_into(H, x.size, p, o)
    return H


@njit(cache=True)
def roll_cost_hessian(x, u, t, p):
    """Second derivatives in ``[x; u]`` of :func:`roll_cost` (constant, diagonal)."""
    o = params_end(p)
    H = np.zeros((x.size + 2, x.size + 2))
    H[IPHI, IPHI] = 2.0 * p[o + M_KPHI]
    _effort_hessian_into(H, x.size, p, o)
    return H


@njit(cache=True)
def _add_rate_hessian(H, x, p, o):
    # R_rate ((u[0] - s) / T_steer)^2 in (s, u[0])
    T = p[o + M_TSTEER]
    c = 2.0 * p[o + M_RRATE] / (T * T)
    j = x.size
    H[j, j] += c
    H[IS, IS] += c
    H[j, IS] -= c
    H[IS, j] -= c
    return H


@njit(cache=True)
def driver_tracking_cost_hessian(x, u, t, p):
    """Second derivatives in ``[x; u]`` of :func:`driver_tracking_cost`."""
    return _add_rate_hessian(tracking_cost_hessian(x, u, t, p), x, p, params_end(p))


@njit(cache=True)
def driver_roll_cost_hessian(x, u, t, p):
    """Second derivatives in ``[x; u]`` of :func:`driver_roll_cost`."""
    return _add_rate_hessian(roll_cost_hessian(x, u, t, p), x, p, params_end(p))


@njit(cache=True)
def _bounds_jacobian_into(J, j, nx):
    J[j, nx] = 1.0
    J[j + 1, nx] = -1.0
    J[j + 2, nx + 1] = 1.0
    J[j + 3, nx + 1] = -1.0


@njit(cache=True)
def _constraints_jacobian(x, p, corridor, bounds):
    # rows: the corridor's two (if corridor), then the four control bounds (if bounds)
    J = np.zeros((2 * corridor + 4 * bounds, x.size + 2))
    if corridor:
        _corridor_jacobian_into(J, x, p, params_end(p))
    if bounds:
        _bounds_jacobian_into(J, 2 * corridor, x.size)
    return J


@njit(cache=True)
def control_bounds_jacobian(x, u, t, p):
    """``[dg/dx, dg/du]`` of :func:`control_bounds`."""
    return _constraints_jacobian(x, p, 0, 1)


@njit(cache=True)
def corridor_and_bounds_jacobian(x, u, t, p):
    """``[dg/dx, dg/du]`` of :func:`corridor_and_bounds`."""
    return _constraints_jacobian(x, p, 1, 1)


@njit(cache=True)
def corridor_jacobian(x, u, t, p):
    """``[dg/dx, dg/du]`` of :func:`corridor`."""
    return _constraints_jacobian(x, p, 1, 0)


@njit(cache=True)
def _corridor_jacobian_into(J, x, p, o):
    X0, sigma, eps = p[o + M_X0], p[o + M_SIGMA], p[o + M_EPS]
    z = abs((x[IX] - X0) / sigma)
    dyr = 0.0
    if z > 0.0:     # d/dX of Y_max exp(-z^eps), z = |X - X0| / sigma
        dyr = (-_reference_Y(x[IX], p, o) * eps * z ** (eps - 1.0) * np.sign(x[IX] - X0)
               / sigma)
    J[0, IX] = -dyr
    J[0, IY] = 1.0
    J[1, IX] = dyr
    J[1, IY] = -1.0


def vehicle_problem(dynamics, x0, tf, vehicle_params: np.ndarray, manoeuvre: DoubleLaneChange,
                    task: str = "tracking", t_ref=None, X_ref=None, Y_ref=None,
                    exit: bool = True, exact: bool = True, limits: str = "penalty") -> Problem:
    """Assemble a :class:`Problem` for the vehicle (:meth:`Manoeuvre.problem`).

    ``dynamics``: :func:`bptt.vehicle.rhs10` (exact Jacobian ``jac10`` attached), or
    :func:`driver_rhs` for the driver with a steering lag (state ``IS`` appended to
    ``x0`` at 0, running cost with the steering-rate term, Jacobian :func:`driver_jac`).

    ``task="tracking"``: cost (40) with the control bounds; the reference is
    ``(X_ref, Y_ref)`` on ``t_ref`` (default: eqs. (41)–(42) on a 1 ms grid).
    ``task="roll"``: cost (43) with corridor (44), exit conditions (45) (unless
    ``exit=False``) and the control bounds.
    ``exact``: attach the exact derivatives for ``jacobian="analytic"`` (the
    dynamics' Jacobian, the running cost's gradient and the constraints' Jacobian);
    False for finite differences only (nothing more to compile).
    ``limits``: the control limits as penalties (``"penalty"``) or bounds (``"box"``).
    """
    return manoeuvre.problem(dynamics, x0, tf, vehicle_params, task, t_ref, X_ref, Y_ref,
                             exit=exit, exact=exact, limits=limits)
