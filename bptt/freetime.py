"""Free final time by time scaling (beyond the paper: its stated future work, "minimum-time
problems").

With ``t = T s``, ``s in [0, 1]``, the Bolza problem of eqs. (1)-(10) on ``[0, T]``
becomes one on the fixed interval ``[0, 1]`` whose dynamics and running cost are
multiplied by ``T``:

    dx/ds = T phi(x, u, T s, p),    J = Phi(x(1)) + int_0^1 T F(x, u, T s, p) ds,

with ``F`` the penalised running cost of eq. (8). ``T`` is appended to the
parameter array, so the gradient with respect to it is the parameter gradient of
the adjoint (:meth:`bptt.Discretization.param_gradient`, eq. (15) weights) and a
minimum-time problem is a joint control-and-design problem:
``minimize(discretize(free_final_time(pr, (lo, hi), T0), N), u0,
design=[len(pr.params)], design_bounds=(lo, hi), method="l-bfgs-b")`` with a
running cost of 1 (its integral is ``T``) and the final conditions as the
penalties of eq. (9).
"""

from __future__ import annotations

import numbers

import numpy as np
from numba import njit

from .problem import Problem

__all__ = ["free_final_time"]


def _scaled_fns(pr):
    """The time-scaled callables (and derivatives) of ``pr``, as Problem keywords."""
    kw = {}
    phi = pr.dynamics

    @njit
    def dynamics(x, u, s, p):
        T = p[p.size - 1]
        return T * phi(x, u, T * s, p[:p.size - 1])
    kw["dynamics"] = dynamics

    if pr.dynamics_jacobian is not None:
        dphi = pr.dynamics_jacobian

        @njit
        def dynamics_jacobian(x, u, s, p):
            T = p[p.size - 1]
            return T * dphi(x, u, T * s, p[:p.size - 1])
        kw["dynamics_jacobian"] = dynamics_jacobian

    if pr.running_cost is not None:
        F0 = pr.running_cost

        @njit
        def running_cost(x, u, s, p):
            T = p[p.size - 1]
            return T * F0(x, u, T * s, p[:p.size - 1])
        kw["running_cost"] = running_cost
        if pr.running_cost_gradient is not None:
            dF0 = pr.running_cost_gradient

            @njit
            def running_cost_gradient(x, u, s, p):
                T = p[p.size - 1]
                return T * dF0(x, u, T * s, p[:p.size - 1])
            kw["running_cost_gradient"] = running_cost_gradient

    # the penalties K g^2 H+(g), K h^2 of eq. (8) are scaled by T through sqrt(T) g,
    # sqrt(T) h (H+(sqrt(T) g) = H+(g) for T > 0)
    for name, jname in (("inequality", "inequality_jacobian"), ("equality", "equality_jacobian")):
        c = getattr(pr, name)
        if c is None:
            continue
        kw[name] = _sqrt_scaled(c)
        dc = getattr(pr, jname)
        if dc is not None:
            kw[jname] = _sqrt_scaled(dc)

    if pr.terminal_cost is not None:
        Phi0 = pr.terminal_cost

        @njit
        def terminal_cost(x, p):
            return Phi0(x, p[:p.size - 1])
        kw["terminal_cost"] = terminal_cost
    if pr.final is not None:
        b = pr.final

        @njit
        def final(x, p):
            return b(x, p[:p.size - 1])
        kw["final"] = final
    return kw


def _sqrt_scaled(c):
    @njit
    def scaled(x, u, s, p):
        T = p[p.size - 1]
        return np.sqrt(T) * c(x, u, T * s, p[:p.size - 1])
    return scaled


def _check_T(T_bounds, T0):
    def real(v):
        return not isinstance(v, bool) and isinstance(v, numbers.Real) and np.isfinite(v)
    if not isinstance(T_bounds, (tuple, list)) or len(T_bounds) != 2 \
            or not all(real(v) for v in T_bounds):
        raise TypeError(f"T_bounds must be a pair (lo, hi) of finite floats, got {T_bounds!r}")
    lo, hi = float(T_bounds[0]), float(T_bounds[1])
    if not 0.0 < lo <= hi:
        raise ValueError(f"T_bounds must satisfy 0 < lo <= hi (the final time is positive), "
                         f"got {T_bounds!r}")
    if not real(T0) or not lo <= T0 <= hi:
        raise ValueError(f"T0 must be a finite float within T_bounds = ({lo:g}, {hi:g}), "
                         f"got {T0!r}")
    return lo, hi, float(T0)


def free_final_time(problem: Problem, T_bounds, T0) -> Problem:
    """The time-scaled problem on ``s in [0, 1]`` with the final time ``T`` as the last
    parameter: ``params = [problem.params, T0]``, ``tf = 1``.

    Dynamics and running cost are multiplied by ``T`` and evaluated at ``t = T s``;
    the penalties of eq. (8) are integrated over ``dt = T ds`` too (the constraints
    become ``sqrt(T) g``, ``sqrt(T) h``); the terminal cost and final conditions of
    eqs. (3), (9) are unchanged. The user's derivative callables with respect to
    ``x, u`` are scaled alike (``jacobian="analytic"`` keeps working); ``dJ/dT`` is
    by central differences in :meth:`bptt.Discretization.param_gradient` (the
    derivatives with respect to ``p`` are not carried over: ``d/dT`` would need
    ``d phi/dt``). ``T_bounds = (lo, hi)``, ``0 < lo <= hi``, is what the design
    bounds of ``minimize(..., design=[len(problem.params)], design_bounds=T_bounds)``
    should be (``T <= 0`` is meaningless); ``T0`` must lie within it. Control bounds
    must be constant in time (a float or an ``(n_u,)`` array per side: a grid- or
    time-dependent bound would move with ``T``); a ``step_check`` is called with the
    longest step ``hi * tau``.
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a bptt.Problem, got {type(problem).__name__}")
    lo, hi, T0 = _check_T(T_bounds, T0)
    if problem.u_bounds is not None:
        for side in problem.u_bounds:
            if callable(side) or np.ndim(side) != 1:
                raise ValueError("problem.u_bounds must be constant in time (floats or (n_u,) "
                                 "arrays) for free_final_time: a bound given per grid step or "
                                 "as a function of t would move with T")
    kw = _scaled_fns(problem)
    step_check = None
    if problem.step_check is not None:
        user_check = problem.step_check

        def step_check(tau, order):
            user_check(hi * tau, order)
    return Problem(x0=problem.x0, tf=1.0, n_u=problem.n_u,
                   inequality_weight=problem.inequality_weight,
                   equality_weight=problem.equality_weight, final_weight=problem.final_weight,
                   params=np.append(problem.params, T0), step_check=step_check,
                   u_bounds=problem.u_bounds, **kw)
