"""Minimum time through the corridor of eq. (44), per actuator configuration (beyond the
paper: its stated future work, "minimum-time problems").

The course is the double lane change of :mod:`bptt.study.manoeuvres.lane_change`: the
car enters at ``U0`` at ``X = 0`` and must reach ``X_end`` while staying within the
corridor ``|Y - Y_R(X)| <= Y_offset`` (44) (the super-Gaussian (42) is a function of
the position ``X``, so the corridor does not move with time; it ends at ``X_end``). The problem on
``[0, T]`` is

    min T + int_0^T (R_u |u|^2 + K_g g(x, u)^2 H+(g)) dt + K_b (X(T) - X_end)^2,

with the running cost 1 (its integral is ``T``), the corridor and control bounds as the
penalties of eq. (8) and a final condition on ``X`` (eq. (9)); the free
final time enters through :func:`bptt.free_final_time` (``t = T s``) and the joint
optimisation over the controls and ``T`` is ``bptt.minimize(..., design=[T index],
method="l-bfgs-b")``. The car coasts (no drive torque, as the paper's car), so the
time is decided by how much speed the cornering costs.

The driver (``"driver"``) steers the front wheels; a car with actuators (``"ARS"``,
``"TVD"``, ``"ARS+TVD"``) replays the driver's minimum-time front steering ``delta_f(t)``
open loop, as Figs. 2-5 of the paper replay that of Fig. 1, and uses its actuators to get
through faster. :func:`bisect_fixed_T` is the independent check: the smallest fixed
``T`` at which a fixed-``T`` solve (same cost) still meets the corridor and reaches
``X_end``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ... import vehicle
from ...discrete import discretize
from ...freetime import free_final_time
from ...optimize import minimize
from ...problem import Problem
from ...vehicle import IX, jac10, params_end, rhs10
from ..case import record
from ..manoeuvres import DoubleLaneChange, corridor_and_bounds, corridor_and_bounds_jacobian
from ..manoeuvres.lane_change import M_RU0, M_RU1

__all__ = ["Course", "unit_cost", "unit_cost_gradient", "reach_end", "at_end", "course_problem",
           "solve_minimum_time", "fixed_T_solve", "bisect_fixed_T", "retimed", "limits",
           "course_constraints", "course_constraints_jacobian", "FADE",
           "CONFIGURATIONS"]

#: the configurations of the study: the driver alone, then the actuators
CONFIGURATIONS = ("driver", "ARS", "TVD", "ARS+TVD")



@njit(cache=True)
def unit_cost(x, u, t, p):
    """Running cost ``1 + R_u0 u0^2 + R_u1 u1^2``: its integral is the final time plus a tiny
    effort (which makes the optimum unique where a control does not matter)."""
    o = params_end(p)
    return 1.0 + p[o + M_RU0] * u[0] * u[0] + p[o + M_RU1] * u[1] * u[1]


@njit(cache=True)
def unit_cost_gradient(x, u, t, p):
    """``[dF0/dx, dF0/du]`` of :func:`unit_cost`."""
    o = params_end(p)
    d = np.zeros(x.size + 2)
    d[x.size] = 2.0 * p[o + M_RU0] * u[0]
    d[x.size + 1] = 2.0 * p[o + M_RU1] * u[1]
    return d


@njit(cache=True)
def at_end(x, p):
    """Final condition ``X(T) - X_end = 0`` of the minimum-time problem (two-sided and smooth:
    a car that coasts never gains by reaching further, and the penalty in ``T`` is then a
    parabola rather than a kink, which L-BFGS-B's line search needs); ``X_end`` is the last
    entry of ``p``."""
    b = np.empty(1)
    b[0] = x[IX] - p[p.size - 1]
    return b


@njit(cache=True)
def reach_end(x, p):
    """One-sided final condition ``min(X(T) - X_end, 0) = 0`` (C1 as a squared penalty);
    ``X_end`` is the last entry of ``p`` (before ``T`` of the time-scaled problem)."""
    b = np.empty(1)
    b[0] = min(x[IX] - p[p.size - 1], 0.0)
    return b


#: length over which the corridor fades out past X_end, m (a C1 gate: no jump in J as the
#: last grid point crosses the end)
FADE = 2.0


@njit(cache=True)
def _gate(X, X_end):
    # 1 before X_end, 0 after X_end + FADE, a cubic smoothstep in between; and its derivative
    z = (X - X_end) / FADE
    if z <= 0.0:
        return 1.0, 0.0
    if z >= 1.0:
        return 0.0, 0.0
    return 1.0 - z * z * (3.0 - 2.0 * z), -6.0 * z * (1.0 - z) / FADE


@njit(cache=True)
def course_constraints(x, u, t, p):
    """Corridor (44) and control bounds (:func:`corridor_and_bounds`); the corridor entries
    are multiplied by a C1 gate that fades them out over ``FADE`` metres past ``X_end``
    (the course ends there; ``H+(w g) = H+(g)`` for ``w > 0``)."""
    g = corridor_and_bounds(x, u, t, p)
    w = _gate(x[IX], p[p.size - 1])[0]
    g[0] *= w
    g[1] *= w
    return g


@njit(cache=True)
def course_constraints_jacobian(x, u, t, p):
    """``[dg/dx, dg/du]`` of :func:`course_constraints`."""
    J = corridor_and_bounds_jacobian(x, u, t, p)
    g = corridor_and_bounds(x, u, t, p)
    w, dw = _gate(x[IX], p[p.size - 1])
    for j in range(2):
        J[j, :] *= w
        J[j, IX] += g[j] * dw
    return J


class Course:
    """The course: manoeuvre (entry speed ``U0``, corridor), ``X_end``, road ``mu``,
    the penalty weights of the corridor ``K_g`` and of the final condition ``K_b``.

    Defaults: ``U0 = 28`` m/s on ``mu = 0.6`` (the road of the paper's actuator cases):
    fast enough that the corridor asks for about 0.4 g (at 22 m/s the quickest path
    needs only 0.3 g and the actuators change the time by milliseconds, measured);
    ``X_end = 132`` m, twice the centre ``X0`` of (42), where ``Y_R`` is back at 0."""

    def __init__(self, U0=28.0, X_end=132.0, mu=0.6, corridor_weight=1e4, end_weight=1e4,
                 vehicle_params=None):
        self.manoeuvre = DoubleLaneChange(U0=U0, corridor_weight=corridor_weight)
        if not (np.isfinite(X_end) and X_end > 0):
            raise ValueError(f"X_end must be a finite float > 0, got {X_end!r}")
        self.X_end, self.mu, self.end_weight = float(X_end), float(mu), float(end_weight)
        self.vp = vehicle_params or vehicle.VehicleParams()

    def as_dict(self):
        m = self.manoeuvre
        return {"U0": m.U0, "X_end": self.X_end, "mu": self.mu, "Y_offset": m.Y_offset,
                "corridor_weight": m.corridor_weight, "end_weight": self.end_weight}


def course_problem(course: Course, actuators: str, delta_f=None, dt_f=None,
                   tf: float = 6.0, end: str = "reach") -> Problem:
    """The fixed-``tf`` problem of the course for ``actuators``; ``delta_f`` (rad samples
    on the grid ``k dt_f``) is the replayed front steering of a car with actuators;
    ``end``: ``"reach"`` (:func:`reach_end`, ``X(T) >= X_end``, the fixed-``T`` check) or
    ``"at"`` (:func:`at_end`, the minimum-time problem)."""
    if end not in ("reach", "at"):
        raise ValueError(f"end must be 'reach' or 'at', got {end!r}")
    if (delta_f is None) != (actuators == "driver"):
        raise ValueError("delta_f must be None for the driver and the replayed front steering "
                         f"(rad samples) for a car with actuators, got {actuators!r}")
    man = course.manoeuvre.for_actuators(actuators)
    if delta_f is None:
        pv = course.vp.to_array(mu=course.mu, actuators=actuators)
    else:
        pv = course.vp.to_array(mu=course.mu, actuators=actuators,
                                delta_f=np.ascontiguousarray(delta_f, float), dt=float(dt_f))
    p = np.concatenate([pv, man.block(1.0), [course.X_end]])
    w = man.constraints("roll")[2]
    return Problem(rhs10, vehicle.initial_state(man.U0, course.vp), tf, man.n_u,
                   running_cost=unit_cost, running_cost_gradient=unit_cost_gradient,
                   inequality=course_constraints, inequality_jacobian=course_constraints_jacobian,
                   inequality_weight=w,
                   final=reach_end if end == "reach" else at_end,
                   final_weight=course.end_weight, params=p,
                   dynamics_jacobian=jac10)


def _solve(disc, u0, max_iter, design=None, bounds=None, restarts=2):
    """L-BFGS-B, restarted from its best point when it stops without progress (its
    memory then holds curvature from across the corner of a penalty)."""
    kw = {} if design is None else {"design": design, "design_bounds": bounds}
    res = minimize(disc, u0, method="l-bfgs-b", max_iter=max_iter, **kw)
    runs = [res]
    for _ in range(restarts):
        if res.status == "converged":
            break
        if design is not None:
            disc = disc.with_params(res.params)
        nxt = minimize(disc, res.u, method="l-bfgs-b", max_iter=max_iter, **kw)
        runs.append(nxt)
        if nxt.cost >= res.cost * (1 - 1e-12):
            break
        res = nxt
    return res, runs


def limits(course: Course, actuators, x, u, t, p) -> dict:
    """Where the car is at the limit: peak ``|a_y|`` (in g), peak ``|beta|`` (deg), the
    smallest margin to each corridor edge (m; < 0 is a violation), where it occurs (X),
    ``X(T) - X_end`` and the final speed."""
    N = u.shape[0]
    g = np.array([course_constraints(x[i], u[min(i, N - 1)], t[i], p) for i in range(N + 1)])
    rec = record(x, u, t, p, actuators)
    out = {"ay_peak_g": float(np.max(np.abs(rec["ay"])) / course.vp.g),
           "beta_peak_deg": float(np.degrees(np.max(np.abs(rec["beta"])))),
           "U_end": float(x[-1, vehicle.layout.IU]),
           "X_margin": float(x[-1, IX] - course.X_end)}
    for j, edge in enumerate(("upper", "lower")):
        i = int(np.argmax(g[:, j]))
        out[f"margin_{edge}"] = float(-g[i, j])
        out[f"X_{edge}"] = float(x[i, IX])
    return out


def solve_minimum_time(course: Course, actuators: str, N: int, T_bounds=(4.3, 5.4), T0=5.0,
                       delta_f=None, dt_f=None, u0=None, max_iter=400, restarts=2) -> dict:
    """Controls and ``T`` jointly (L-BFGS-B with the bounds of ``T``): the minimum time.
    ``"problem"`` of the result is the fixed-``T`` problem of the check (``end="reach"``)."""
    pr = course_problem(course, actuators, delta_f, dt_f, end="at")
    ft = free_final_time(pr, tuple(T_bounds), T0)
    disc = discretize(ft, N, jacobian="analytic")
    iT = pr.params.size
    u0 = np.zeros((N, vehicle.actuators.WIDTH)) if u0 is None else u0
    res, runs = _solve(disc, u0, max_iter, design=[iT], bounds=tuple(T_bounds),
                       restarts=restarts)
    T = float(res.design[0])
    t = T * disc.t
    return {"T": T, "cost": float(res.cost), "status": str(res.status),
            "iterations": int(sum(r.n_iter for r in runs)), "u": res.u, "x": res.states,
            "t": t, "params": pr.params, "dJdT": _dJdT(disc, res),
            "problem": course_problem(course, actuators, delta_f, dt_f),
            "limits": limits(course, actuators, res.states, res.u, t, pr.params)}


def _dJdT(disc, res):
    d = disc.with_params(res.params)
    return float(d.param_gradient(res.u, [res.params.size - 1])[2][0])


def fixed_T_solve(pr: Problem, T: float, N: int, u0, max_iter=300, tol=0.01):
    """The same cost at a fixed ``T`` (the existing fixed-horizon solver); ``feasible``:
    the corridor is met and ``X_end`` reached, both to ``tol`` metres."""
    disc = discretize(pr.replace(tf=float(T)), N, jacobian="analytic")
    res, _ = _solve(disc, u0, max_iter)
    x, u, p = res.states, res.u, pr.params
    g = np.array([course_constraints(x[i], u[min(i, N - 1)], 0.0, p)[:2]
                  for i in range(N + 1)])
    viol = float(max(g.max(), 0.0))
    short = float(max(p[-1] - x[-1, IX], 0.0))
    return {"T": float(T), "feasible": bool(viol <= tol and short <= tol),
            "corridor_violation": viol, "X_short": short, "u": u}


def retimed(u_star, T_star, T):
    """The minimum-time controls ``u*(t)`` in real time on the grid ``k T / N`` (held after
    ``T*``): at ``T >= T*`` the car drives the minimum-time path and then on past the end."""
    N = u_star.shape[0]
    t_star, t = np.arange(N) * (T_star / N), np.arange(N) * (T / N)
    return np.column_stack([np.interp(t, t_star, u_star[:, j]) for j in range(u_star.shape[1])])


def bisect_fixed_T(pr: Problem, T_star: float, N: int, u_star, rel=0.01, steps=4,
                   max_iter=300, tol=0.01) -> dict:
    """The smallest fixed ``T`` at which :func:`fixed_T_solve` is feasible, by bisection in
    ``[T* (1 - rel), T* (1 + rel)]`` (both ends checked first), each solve warm-started from
    the minimum-time controls in real time (:func:`retimed`)."""
    lo, hi = T_star * (1 - rel), T_star * (1 + rel)
    visits = []
    r_hi = fixed_T_solve(pr, hi, N, retimed(u_star, T_star, hi), max_iter, tol)
    r_lo = fixed_T_solve(pr, lo, N, retimed(u_star, T_star, lo), max_iter, tol)
    visits += [r_hi, r_lo]
    bracket = r_hi["feasible"] and not r_lo["feasible"]
    if bracket:
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            r = fixed_T_solve(pr, mid, N, retimed(u_star, T_star, mid), max_iter, tol)
            visits.append(r)
            if r["feasible"]:
                hi = mid
            else:
                lo = mid
    return {"bracketed": bool(bracket), "T_lo": lo, "T_hi": hi, "T_sweep": 0.5 * (lo + hi),
            "visits": [{k: v for k, v in r.items() if k != "u"} for r in visits]}
