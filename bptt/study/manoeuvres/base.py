"""The manoeuvre protocol: what a manoeuvre gives to build an optimal-control problem.

A manoeuvre is what the car is asked to do on top of the vehicle model
(:mod:`bptt.vehicle`): a reference path, the running cost of each task with its exact
derivative, the path constraints (eq. (4)) with their Jacobian and weights, and the
final conditions (eq. (5)). It keeps its numbers in a block of the parameter array
after the vehicle's (``bptt.vehicle.params_end(p)`` is where the block starts), so its
numba callables read them from ``p``. :meth:`Manoeuvre.problem` assembles the
:class:`bptt.Problem` from those pieces; a new manoeuvre is one module with one
subclass, and a row of :data:`bptt.study.case.CASES` that names it.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from ... import vehicle
from ...problem import Problem
from ...vehicle import DESIGN_PARAMS, jac10, jac10_params, params_end, rhs10

__all__ = ["Manoeuvre", "vehicle_params_array"]


def vehicle_params_array(vehicle_params) -> np.ndarray:
    """``vehicle_params`` as a bare vehicle parameter array (no manoeuvre block yet)."""
    vp = np.ascontiguousarray(vehicle_params, dtype=np.float64)
    if vp.ndim != 1 or vp.size < vehicle.layout.P_DF0 or vp.size != params_end(vp):
        raise ValueError("vehicle_params must be a bare vehicle parameter array "
                         "(bptt.vehicle.make_params / VehicleParams.to_array), got length "
                         f"{vp.size}")
    return vp


class Manoeuvre:
    """Base of the manoeuvres (a frozen dataclass in each subclass).

    A subclass sets :attr:`tasks` and :attr:`U0` (the entry speed, m/s) and implements
    :meth:`reference`, :meth:`block`, :meth:`running_cost`; :meth:`constraints` and
    :meth:`final` default to none. Each callable has the package's signatures
    (``f(x, u, t, p)``; final ``phi(x, p)``) and each derivative is the exact
    ``[d/dx, d/du]`` row or matrix for ``jacobian="analytic"`` (eq. (36)).
    """

    #: the tasks this manoeuvre poses (the ``task`` of a case)
    tasks: tuple = ()

    @property
    def n_u(self) -> int:
        """Columns of the control array: the vehicle's declared width
        (:data:`bptt.vehicle.actuators.WIDTH`, the same for every configuration)."""
        return vehicle.actuators.WIDTH

    def replace(self, **changes):
        """A copy with ``changes`` (checked as at construction)."""
        return type(self)(**{**asdict(self), **changes})

    def check_task(self, task):
        if task not in self.tasks:
            raise ValueError(f"task of {type(self).__name__} must be one of {self.tasks}, "
                             f"got {task!r}")
        return task

    def for_actuators(self, actuators):
        """The manoeuvre as posed to a car with ``actuators`` (a name of
        :data:`bptt.vehicle.ACTUATOR_CONFIGS`); by default itself."""
        return self

    def reference(self, t):
        """``(X_R(t), Y_R(t))``: the reference path over time (also where tracking errors
        are measured from)."""
        raise NotImplementedError

    @property
    def t_split(self):
        """Time splitting the manoeuvre into two parts for the error metrics (None: half)."""
        return None

    def block(self, tf, t_ref=None, X_ref=None, Y_ref=None) -> np.ndarray:
        """The manoeuvre's block of the parameter array; ``(t_ref, X_ref, Y_ref)`` a path
        to track instead of :meth:`reference` (for tasks that track one)."""
        raise NotImplementedError

    def running_cost(self, task, lag=False):
        """``(F0, dF0)``: running cost of ``task`` and its exact gradient; ``lag``: the
        variant for :meth:`lagged` dynamics (a state appended)."""
        raise NotImplementedError

    def running_cost_hessian(self, task, lag=False):
        """The exact second derivatives in ``[x; u]`` of :meth:`running_cost` (for the
        Riccati sweeps' stage model, ``Problem(running_cost_hessian=)``), or None: those
        methods then take differences of the gradient."""
        return None

    #: how the control limits are posed: penalties of eq. (8) (the paper) or bounds
    LIMITS = ("penalty", "box")

    def check_limits(self, limits):
        if limits not in self.LIMITS:
            raise ValueError(f"limits must be one of {self.LIMITS}, got {limits!r}")
        return limits

    def constraints(self, task, limits="penalty"):
        """``(g, dg, weights)`` of the path inequalities ``g <= 0`` (eq. (4)), or
        ``(None, None, 0.0)``; with ``limits="box"`` without the control limits (then
        :meth:`control_limits`)."""
        self.check_limits(limits)
        return None, None, 0.0

    def control_limits(self):
        """``(lo, hi)`` of the controls (``n_u`` each) for ``limits="box"``, or None."""
        return None

    def final(self, task, exit=True):
        """``(phi, weight)`` of the final conditions ``phi(x(t_f)) = 0`` (eq. (5)), or
        ``(None, 0.0)``."""
        return None, 0.0

    def lagged(self, dynamics):
        """``(dynamics, jacobian)`` if ``dynamics`` is this manoeuvre's lagged variant of the
        car (it appends states), else None."""
        return None

    def problem(self, dynamics, x0, tf, vehicle_params, task, t_ref=None, X_ref=None,
                Y_ref=None, exit=True, exact=True, limits="penalty") -> Problem:
        """The :class:`bptt.Problem` of ``task`` for the car ``dynamics`` (``rhs10``, its
        exact Jacobian ``jac10`` and parameter Jacobian ``jac10_params`` of the design
        parameters ``DESIGN_PARAMS`` attached, or a :meth:`lagged` variant) from ``x0``;
        ``exact=False``: no derivative callables (finite differences only).
        ``limits``: the control limits as penalties of eq. (8) (``"penalty"``, the
        paper's) or as ``u_bounds`` (``"box"``: kept exactly by the bounded solvers; the
        paper's CG methods refuse such a problem)."""
        self.check_task(task)
        box = self.check_limits(limits) == "box"
        u_bounds = self.control_limits() if box else None
        if box and u_bounds is None:
            raise ValueError(f"{type(self).__name__} declares no control limits for "
                             f"limits='box'")
        vp = vehicle_params_array(vehicle_params)
        p = np.concatenate([vp, self.block(tf, t_ref, X_ref, Y_ref)])
        lag = self.lagged(dynamics)
        x0 = np.asarray(x0, float)
        if lag is not None:
            x0 = np.concatenate([x0, np.zeros(lag[2])])
        jac = lag[1] if lag is not None else (jac10 if dynamics is rhs10 else None)
        # exact d phi/dp of the car's design parameters (for param_gradient, co-design)
        pjac = {"dynamics_param_jacobian": jac10_params,
                "param_derivative_columns": DESIGN_PARAMS} \
            if exact and dynamics is rhs10 else {}
        F0, dF0 = self.running_cost(task, lag is not None)
        d2F0 = self.running_cost_hessian(task, lag is not None)
        g, dg, w = self.constraints(task, limits)
        phi, w_phi = self.final(task, exit)
        if not exact:
            jac = dF0 = d2F0 = dg = None
        return Problem(dynamics, x0, tf, self.n_u, running_cost=F0, inequality=g,
                       inequality_weight=w, final=phi, final_weight=w_phi, params=p,
                       dynamics_jacobian=jac, running_cost_gradient=dF0,
                       running_cost_hessian=d2F0, inequality_jacobian=dg, u_bounds=u_bounds,
                       **pjac)
