"""Feedback laws and scenario sets (beyond the paper: its stated future work, "feedback
controller parameter optimisation for an optimal or robust formulation").

A feedback law ``u = kappa(x, t; theta)`` is a numba function of the state, the time and
the gains ``theta``. :func:`closed_loop` closes it around the plant of a
:class:`~bptt.problem.Problem`: the closed-loop problem has the gains appended to its
parameter array, ``p~ = [p, theta]``, and the applied control ``kappa(x, t; theta) + v``
with ``v`` a feedforward control (the problem's ``u`` slot). The gradient with respect
to the gains is then the parameter gradient of the adjoint,
:meth:`bptt.Discretization.param_gradient` (Sec. III's sweep, eq. (15) weights), and

- gains and a feedforward together, one scenario: ``minimize(disc, v0,
  design=gains_index(...), method="l-bfgs-b")``;
- gains alone (``v = 0``) over a set of scenarios (initial states and parameter arrays)
  with their costs aggregated by the mean, the worst case or a smooth maximum:
  :class:`Scenarios`, itself an objective :func:`bptt.minimize` accepts (its decision
  vector is the gain row ``theta``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .design import JointDesign
from .discrete import Discretization, control_array, discretize, vector_array
from .problem import Problem

__all__ = ["closed_loop", "gains_index", "Scenarios", "AGGREGATES"]

#: how :class:`Scenarios` combines the scenario costs J_k (weights w_k, sum 1)
AGGREGATES = ("mean", "worst", "smooth-max")


#: closed-loop callables already built, by (plant callables, law, n_p): closing the same
#: law around the same plant again (another scenario, another start) reuses them and their
#: compiled code instead of compiling new closures
_CLOSED = {}


def _closed_fns(pr, kappa, n_p):
    """The closed-loop callables of ``pr`` (control ``kappa(x, t, theta) + v``), memoised."""
    key = (pr.dynamics, pr.running_cost, pr.inequality, pr.equality, pr.terminal_cost,
           pr.final, kappa, int(n_p))
    try:
        return dict(_CLOSED[key])
    except (KeyError, TypeError):
        pass
    kw = _build_closed_fns(pr, kappa, n_p)
    try:
        _CLOSED[key] = dict(kw)
    except TypeError:           # an unhashable callable: no memo
        pass
    return kw


def _build_closed_fns(pr, kappa, n_p):
    kw = {}
    phi = pr.dynamics

    @njit
    def dynamics(x, v, t, p):
        return phi(x, kappa(x, t, p[n_p:]) + v, t, p[:n_p])
    kw["dynamics"] = dynamics
    for name in ("running_cost", "inequality", "equality"):
        fn = getattr(pr, name)
        if fn is not None:
            kw[name] = _closed4(fn, kappa, n_p)
    for name in ("terminal_cost", "final"):
        fn = getattr(pr, name)
        if fn is not None:
            kw[name] = _closed2(fn, n_p)
    return kw


def _closed4(fn, kappa, n_p):
    @njit
    def closed(x, v, t, p):
        return fn(x, kappa(x, t, p[n_p:]) + v, t, p[:n_p])
    return closed


def _closed2(fn, n_p):
    @njit
    def closed(x, p):
        return fn(x, p[:n_p])
    return closed


def gains_index(problem: Problem, n_theta: int) -> list:
    """Indices of the gains in the parameter array of ``closed_loop(problem, ...)``."""
    return list(range(problem.params.size, problem.params.size + int(n_theta)))


def closed_loop(problem: Problem, control, theta0) -> Problem:
    """The problem with the feedback law ``control(x, t, theta) -> u`` (a numba function
    returning a float64 array of length ``n_u``) closed around its plant.

    Returns a Problem with ``params = [problem.params, theta0]`` whose control ``v`` is
    added to the feedback, ``u = control(x, t, theta) + v``, in the dynamics, the running
    cost and the constraints (eqs. (1)-(8) at the applied control); terminal cost and
    final conditions are unchanged. The gains are entries
    :func:`gains_index` of its parameters. Derivative callables of ``problem`` are not
    carried over (the closed loop is differentiated by differences), and control bounds
    are refused (they would bound ``v``, not the applied control: write actuator limits
    as the penalties of eq. (8)).
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a bptt.Problem, got {type(problem).__name__}")
    if not hasattr(control, "py_func") or not hasattr(control, "compile"):
        raise TypeError(f"control must be a numba @njit function kappa(x, t, theta) -> "
                        f"float64[::1] of length n_u, got {type(control).__name__}")
    theta0 = vector_array(theta0, np.size(theta0), "theta0") \
        if not isinstance(theta0, (str, bytes)) and theta0 is not None else None
    if theta0 is None or theta0.size == 0:
        raise ValueError("theta0 must be a non-empty 1-D array of finite gains")
    if problem.u_bounds is not None:
        raise ValueError("problem.u_bounds cannot be kept by closed_loop (they would bound the "
                         "feedforward v, not the applied control): write the actuator limits "
                         "as inequality penalties of eq. (8)")
    try:
        u = np.asarray(control(problem.x0.copy(), 0.0, theta0.copy()))
    except Exception as exc:   # noqa: BLE001 - reported with the callable's name
        raise TypeError(f"control(x0, 0.0, theta0) failed: {type(exc).__name__}: {exc} "
                        f"(control must be kappa(x, t, theta) -> float64[::1] of length "
                        f"n_u = {problem.n_u})") from exc
    if u.dtype != np.float64 or u.shape != (problem.n_u,):
        raise ValueError(f"control(x0, 0.0, theta0) must return a float64 array of shape "
                         f"({problem.n_u},) (n_u), got {u.dtype} {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"control(x0, 0.0, theta0) must be finite, got {u}")
    n_p = problem.params.size
    kw = _closed_fns(problem, control, n_p)
    return Problem(x0=problem.x0, tf=problem.tf, n_u=problem.n_u,
                   inequality_weight=problem.inequality_weight,
                   equality_weight=problem.equality_weight, final_weight=problem.final_weight,
                   params=np.concatenate([problem.params, theta0]),
                   step_check=problem.step_check, **kw)


class Scenarios:
    """Shared gains ``theta = p[gains]`` of one closed-loop discretisation over a set of
    scenarios, their costs aggregated; an objective for :func:`bptt.minimize`.

    Parameters
    ----------
    disc : Discretization
        Of a closed-loop problem (:func:`closed_loop`); its grid, order, cost rule and
        Jacobian mode are used for every scenario.
    gains : sequence of int
        Indices of the shared, optimised entries of ``p`` (e.g. :func:`gains_index`).
    scenarios : sequence of ``(x0, params)`` pairs
        Initial state and full parameter array of each scenario (``None``: the
        discretisation's); the gains entries of ``params`` are replaced by ``theta``.
    aggregate : {"mean", "worst", "smooth-max"}
        ``sum w_k J_k``; ``max J_k`` (the gradient of a maximising scenario, a
        subgradient where several tie); ``(1/beta) log sum w_k exp(beta J_k)``, whose
        gradient is ``sum_k s_k dJ_k/dtheta`` with the softmax weights ``s_k``.
    weights : sequence of floats, optional
        Scenario weights ``w_k >= 0`` (normalised to sum 1); default equal.
    sharpness : float
        ``beta > 0`` of the smooth maximum, required for ``"smooth-max"`` only (the
        aggregate exceeds ``max J_k`` by at most ``log(K) / beta``).
    gain_bounds : pair ``(lo, hi)``, optional
        Bounds of the gains (floats or one per gain), kept by ``"l-bfgs-b"``.

    The feedforward is zero: the controls applied are the feedback law's alone.
    Interface of :func:`bptt.minimize`: ``N = 1``, ``n_u = len(gains)``, the decision
    row is ``theta``; ``value_and_gradient`` sums the scenario gradients
    (:meth:`~bptt.Discretization.param_gradient`, one forward and one backward pass per
    scenario, the Jacobians of each on the discretisation's threads); ``simulate``
    returns the states of every scenario, shape ``(K, N+1, n_x)``.
    """

    def __init__(self, disc: Discretization, gains, scenarios, aggregate: str = "mean",
                 weights=None, sharpness=None, gain_bounds=None):
        if not isinstance(disc, Discretization):
            raise TypeError(f"disc must be a bptt.Discretization, got {type(disc).__name__}")
        self.gains = disc.check_select(gains, "gains")
        if self.gains.size == 0:
            raise ValueError("gains must name at least one entry of params, got none")
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}")
        self.aggregate = aggregate
        if aggregate == "smooth-max":
            if isinstance(sharpness, bool) or not isinstance(sharpness, (int, float)) \
                    or not np.isfinite(sharpness) or sharpness <= 0:
                raise ValueError(f'sharpness must be a finite float > 0 for aggregate '
                                 f'"smooth-max", got {sharpness!r}')
        elif sharpness is not None:
            raise TypeError(f'sharpness is used only by aggregate "smooth-max", not '
                            f'{aggregate!r}')
        self.sharpness = None if sharpness is None else float(sharpness)
        if isinstance(scenarios, (str, bytes)) or not hasattr(scenarios, "__len__") \
                or len(scenarios) == 0:
            raise TypeError("scenarios must be a non-empty sequence of (x0, params) pairs")
        pr = disc.problem
        self._discs = []
        for k, sc in enumerate(scenarios):
            if not isinstance(sc, (tuple, list)) or len(sc) != 2:
                raise TypeError(f"scenarios[{k}] must be a pair (x0, params), got {sc!r}")
            x0 = pr.x0 if sc[0] is None else vector_array(sc[0], pr.n_x, f"scenarios[{k}] x0")
            p = pr.params if sc[1] is None else vector_array(sc[1], pr.params.size,
                                                            f"scenarios[{k}] params")
            d = disc if sc[0] is None and sc[1] is None else discretize(
                pr.replace(x0=x0, params=p), disc.N, disc.order, disc.jacobian, disc.threads,
                disc.cost_rule, disc.check)
            self._discs.append(d)
        K = len(self._discs)
        if weights is None:
            w = np.full(K, 1.0 / K)
        else:
            w = np.array(weights, dtype=np.float64)
            if w.shape != (K,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
                raise ValueError(f"weights must be {K} finite floats >= 0 with a positive sum, "
                                 f"got {weights!r}")
            w = w / w.sum()
        self.weights = w
        self.N, self.n_u, self.n_x = 1, self.gains.size, disc.n_x
        self._u = np.zeros((disc.N, disc.n_u))
        self.theta0 = disc.params[self.gains]
        if gain_bounds is None:
            self.u_lower = self.u_upper = None
        else:
            jd = JointDesign(disc, self.gains, gain_bounds)   # the same checks of (lo, hi)
            self.u_lower = jd.design_lower[None, :]
            self.u_upper = jd.design_upper[None, :]

    def __len__(self):
        return len(self._discs)

    def check_u(self, w) -> np.ndarray:
        """The gain row ``theta`` as a C-contiguous ``(1, len(gains))`` array."""
        return control_array(w, 1, self.n_u, name="theta", what="1")

    def _at(self, w):
        theta = self.check_u(w)[0]
        out = []
        for d in self._discs:
            p = d.params
            p[self.gains] = theta
            out.append(d.with_params(p))
        return out

    def costs(self, w) -> np.ndarray:
        """The scenario costs ``J_k(theta)``."""
        return np.array([d.cost(self._u) for d in self._at(w)])

    def _combine(self, J):
        """The aggregate of the costs ``J`` and the weight of each scenario's gradient."""
        w = self.weights
        if self.aggregate == "mean":
            return float(w @ J), w
        if self.aggregate == "worst":
            k = int(np.argmax(np.where(w > 0, J, -np.inf)))
            s = np.zeros_like(w)
            s[k] = 1.0
            return float(J[k]), s
        b = self.sharpness
        z = b * J + np.log(np.where(w > 0, w, 1.0))
        z = np.where(w > 0, z, -np.inf)
        top = np.max(z)
        e = np.exp(z - top)
        return float((top + np.log(e.sum())) / b), e / e.sum()

    def cost(self, w) -> float:
        return self._combine(self.costs(w))[0]

    def value_and_gradient(self, w):
        """``(aggregate J, dJ/dtheta)``, the gradient as a row (1, len(gains))."""
        Js, Gs = [], []
        for d in self._at(w):
            J, _, dp = d.param_gradient(self._u, self.gains)
            Js.append(J)
            Gs.append(dp)
        val, s = self._combine(np.array(Js))
        return val, (s @ np.array(Gs))[None, :]

    def simulate(self, w, include_cost: bool = False) -> np.ndarray:
        """States of every scenario under the gains ``w``, shape ``(K, N+1, n_x)``."""
        return np.stack([d.simulate(self._u, include_cost) for d in self._at(w)])

    def __repr__(self):
        return (f"Scenarios(K={len(self)}, gains={self.gains.tolist()}, "
                f"aggregate={self.aggregate!r})")
