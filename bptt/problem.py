"""The Bolza problem with penalty functions, eqs. (1)–(13).

A :class:`Problem` holds the user's numba-jitted callables and the penalty
weights. The package turns it into the augmented Mayer system (11)–(13):
the running cost with penalties, eq. (8),

    F = F0 + sum_k K_hk h_k^2 + sum_k K_gk g_k^2 H+(g_k),

becomes the extra state ``x_{n+1}`` and the cost is ``J = Phi + x_{n+1}(t_f)``
with ``Phi = Phi0 + sum_k K_bk b_k^2``, eq. (9). The user never writes the
augmented system.
"""

from __future__ import annotations

import numbers
from collections import namedtuple

import numpy as np

from . import _bounds, _checks
from . import _signatures as sig

__all__ = ["Problem"]

#: optional derivative callable -> the callable it differentiates
DERIVATIVES = {"running_cost_gradient": "running_cost", "inequality_jacobian": "inequality",
               "equality_jacobian": "equality", "running_cost_param_gradient": "running_cost",
               "terminal_cost_param_gradient": "terminal_cost",
               "running_cost_hessian": "running_cost_gradient"}

#: the seven callables, in the order the kernels take them
Functions = namedtuple("Functions", ("dynamics", "running_cost", "inequality", "equality",
                                     "terminal_cost", "final", "dynamics_jacobian"))
#: the derivative callables of the running cost, in the order the kernels take them
Derivatives = namedtuple("Derivatives", ("running_cost_gradient", "inequality_jacobian",
                                         "equality_jacobian"))
#: the derivative callables with respect to the parameters ``p``, in kernel order
ParamDerivatives = namedtuple("ParamDerivatives", ("dynamics_param_jacobian",
                                                   "running_cost_param_gradient",
                                                   "terminal_cost_param_gradient"))


def _as_finite_vector(value, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True, order="C")
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a 1-D array of floats, got {type(value).__name__}") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def _columns(value, n_p: int) -> np.ndarray:
    """``param_derivative_columns`` as distinct int64 indices into params (None: all)."""
    if value is None:
        return np.arange(n_p, dtype=np.int64)
    arr = np.asarray(value) if not isinstance(value, (str, bytes)) else np.asarray(0.5)
    if arr.ndim != 1 or (arr.size and (arr.dtype == np.bool_
                                       or not np.issubdtype(arr.dtype, np.integer))):
        raise TypeError(f"param_derivative_columns must be a 1-D sequence of integer indices "
                        f"into params, got {value!r}")
    arr = arr.astype(np.int64)
    if np.any((arr < 0) | (arr >= n_p)) or np.unique(arr).size != arr.size:
        raise ValueError(f"param_derivative_columns must be distinct indices from 0 to "
                         f"len(params) - 1 = {n_p - 1}, got {arr.tolist()}")
    return arr


def _check_jitted(fn, name: str):
    if fn is None:
        return None
    if not hasattr(fn, "py_func") or not hasattr(fn, "compile"):
        raise TypeError(
            f"{name} must be a numba @njit function with signature matching bptt's "
            f"(see bptt.Problem), got {type(fn).__name__}")
    return fn


def _weights(value, count: int, name: str) -> np.ndarray:
    if isinstance(value, numbers.Real):
        w = np.full(count, float(value))
    else:
        w = np.array(value, dtype=np.float64, copy=True, order="C")
        if w.shape != (count,):
            raise ValueError(
                f"{name} must be a scalar or an array of shape ({count},), got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"{name} must be finite and >= 0, got {w}")
    return w


class Problem:
    """An optimal control problem in Bolza form with penalties, eqs. (1)–(10).

    Parameters
    ----------
    dynamics : numba function ``phi(x, u, t, p) -> dx/dt``
        Plant, eq. (2); ``x`` has ``n_x = len(x0)`` entries, ``u`` has ``n_u``.
    x0 : array (n_x,)
        Initial state ``x(0)``.
    tf : float
        Final time, > 0.
    n_u : int
        Number of controls ``m``.
    running_cost : numba function ``F0(x, u, t, p) -> float``, optional
        Integrand of eq. (1). Time enters through ``t`` (e.g. a reference
        trajectory ``X_R(t)``).
    terminal_cost : numba function ``Phi0(x, p) -> float``, optional
    inequality : numba function ``g(x, u, t, p) -> array (n_g,)``, optional
        Constraints ``g <= 0``, eq. (4), penalised by ``K_g g^2 H+(g)``.
    equality : numba function ``h(x, u, t, p) -> array (n_h,)``, optional
        Constraints ``h = 0``, eq. (5), penalised by ``K_h h^2``.
    final : numba function ``b(x, p) -> array (n_b,)``, optional
        Final conditions ``b(x(t_f)) = 0``, eq. (3), penalised by ``K_b b^2``.
    inequality_weight, equality_weight, final_weight : float or array
        Penalty weights ``K_g, K_h, K_b`` of eqs. (8)–(9), scalar or one per
        constraint.
    params : 1-D float array, optional
        Passed unchanged as ``p`` to every callable (numba-friendly
        parameters: the kernels are compiled for ``float64[::1]``).
    dynamics_jacobian : numba function ``(x, u, t, p) -> array (n_x, n_x + n_u)``, optional
        Analytic ``[d phi/dx, d phi/du]`` for ``discretize(..., jacobian="analytic")``.
    running_cost_gradient : numba function ``(x, u, t, p) -> array (n_x + n_u,)``, optional
        Exact ``[dF0/dx, dF0/du]`` of the integrand of eq. (1).
    inequality_jacobian, equality_jacobian : numba functions ``(x, u, t, p) -> array
        (n_g, n_x + n_u)`` and ``(n_h, n_x + n_u)``, optional
        Exact ``[dg/dx, dg/du]`` and ``[dh/dx, dh/du]`` of the constraints.
        With ``jacobian="analytic"`` the cost row of the basic Jacobians (eq. (36):
        the gradient of the penalised F of eq. (8)) is then assembled exactly,
        ``dF0 + sum 2 K_h h dh + sum 2 K_g g H+(g) dg``; a piece (F0, the equality
        or the inequality penalty) without its derivative is differentiated by
        central differences. Each needs the function it differentiates.
    running_cost_hessian : numba function ``(x, u, t, p) -> array (n_x + n_u, n_x + n_u)``, optional
        Exact second derivatives of ``F0`` in ``z = [x; u]`` (beyond the paper: the
        quadratic stage model of ``"ilqr"``/``"ddp"``/``"fddp"``). Needs
        ``running_cost_gradient`` (it differentiates it, and is checked against its
        central differences). Without it those methods take forward differences of
        ``running_cost_gradient`` when given, else second differences of ``F0``.
    u_bounds : pair ``(lo, hi)``, optional
        Control bounds ``lo <= u(t) <= hi`` as *bounds* (beyond the paper, which
        writes actuator limits as the inequality penalties of eq. (8)). Each
        side: a float, an array ``(n_u,)``, an array ``(N, n_u)`` (one row per
        grid step ``t_i = i tau``, checked when discretised) or a callable
        ``t -> float or (n_u,)`` evaluated on the grid; ``-inf``/``+inf`` leave a
        side open, NaN is refused, ``lo <= hi`` is required. Honoured by
        ``"ilqr"``, ``"ddp"`` (box QP per step) and ``"l-bfgs-b"``; the paper's
        CG/GD methods reject a bounded problem. The discretisation exposes them as
        ``u_lower``, ``u_upper`` (N, n_u).
    dynamics_param_jacobian : numba function ``(x, u, t, p) -> array (n_x, n_c)``, optional
        Exact ``d phi/dp`` for the ``n_c`` entries ``param_derivative_columns`` of ``p``
        (column ``c`` for ``p[param_derivative_columns[c]]``), for
        :meth:`bptt.Discretization.param_gradient`.
    running_cost_param_gradient : numba function ``(x, u, t, p) -> array (n_c,)``, optional
        Exact ``dF0/dp`` of the integrand of eq. (1) for those entries (needs
        ``running_cost``).
    terminal_cost_param_gradient : numba function ``(x, p) -> array (n_c,)``, optional
        Exact ``dPhi0/dp`` for those entries (needs ``terminal_cost``). The parameter
        derivatives of the penalties ``g, h, b`` of eqs. (8)-(9), of a piece without
        its derivative and of the entries outside ``param_derivative_columns`` are
        central differences.
    param_derivative_columns : sequence of int, optional
        The entries of ``params`` the three callables above differentiate, in their
        column order; default all (``n_c = len(params)``). For a long parameter array
        (a model's tables) name just the design parameters.

    All callables must be ``@numba.njit`` functions taking C-contiguous
    float64 arrays (and ``t`` a float64) and returning a float64 or a fresh
    C-contiguous float64 array. They are checked here (:mod:`bptt._checks`):
    their numba return types, then a probe run at ``x0`` with ``u = 0, t = 0``
    and ``u = 0.1, t = tf/2, tf``, with bounds checking, which must give finite
    values at ``t = 0``, the same output lengths everywhere, no out-of-range
    index and no write into ``x``, ``u`` or ``p``. The kernels check every output length
    at every call and give the callables copies of ``x``, ``u`` and ``p``; the path an
    optimiser actually visits is verified by :meth:`bptt.Discretization.verify`.

    check_derivatives : bool, default True
        Compare each given derivative callable (``dynamics_jacobian``,
        ``running_cost_gradient``, ``inequality_jacobian``, ``equality_jacobian``)
        with central differences of the function it differentiates at the probe
        points; a mismatch is a ValueError naming the callable, the entry and both
        values. False skips this.
    step_check : callable ``(tau, order)``, optional
        Called by :func:`bptt.discretize` with the step ``tau = tf / N`` and the
        Adams order ``k`` of eq. (15) before anything is computed on the grid, so a
        model that knows its own stiffness can warn or refuse there (the vehicle's
        :func:`bptt.vehicle.check_step_size`): a plain Python callable, not jitted.

    A Problem is immutable after construction (its arrays are read-only and its
    attributes cannot be set): discretisations and the checks above rely on it.
    Use :meth:`with_params` or :meth:`replace` for a changed problem.
    """

    def __init__(self, dynamics, x0, tf, n_u, running_cost=None, terminal_cost=None,
                 inequality=None, equality=None, final=None, inequality_weight=1e3,
                 equality_weight=1e3, final_weight=1e3, params=None,
                 dynamics_jacobian=None, running_cost_gradient=None, inequality_jacobian=None,
                 equality_jacobian=None, check_derivatives=True, step_check=None,
                 u_bounds=None, dynamics_param_jacobian=None, running_cost_param_gradient=None,
                 terminal_cost_param_gradient=None, param_derivative_columns=None,
                 running_cost_hessian=None):
        self.x0 = _as_finite_vector(x0, "x0")
        if self.x0.size == 0:
            raise ValueError("x0 must have at least one state, got an empty array")
        if isinstance(tf, bool) or not isinstance(tf, numbers.Real) or not np.isfinite(tf) \
                or tf <= 0:
            raise ValueError(f"tf must be a finite float > 0, got {tf!r}")
        self.tf = float(tf)
        if isinstance(n_u, bool) or not isinstance(n_u, numbers.Integral) or n_u < 1:
            raise ValueError(f"n_u must be a positive integer, got {n_u!r}")
        self.n_u = int(n_u)
        self.n_x = self.x0.size
        if params is None:
            params = np.zeros(0)
        try:
            self.params = np.array(params, dtype=np.float64, copy=True, order="C")
        except (TypeError, ValueError) as exc:
            raise TypeError("params must be a 1-D float array (the kernels are compiled "
                            f"for float64[::1]), got {type(params).__name__}") from exc
        if self.params.ndim != 1:
            raise ValueError(f"params must be a 1-D float array, got shape {self.params.shape}")
        if not np.all(np.isfinite(self.params)):
            raise ValueError("params must be finite, got NaN or inf entries")

        if dynamics is None:
            raise TypeError("dynamics is required: a numba function phi(x, u, t, p) -> dx/dt")
        self.dynamics = _check_jitted(dynamics, "dynamics")
        self.running_cost = _check_jitted(running_cost, "running_cost")
        self.terminal_cost = _check_jitted(terminal_cost, "terminal_cost")
        self.inequality = _check_jitted(inequality, "inequality")
        self.equality = _check_jitted(equality, "equality")
        self.final = _check_jitted(final, "final")
        self.dynamics_jacobian = _check_jitted(dynamics_jacobian, "dynamics_jacobian")
        self.running_cost_gradient = _check_jitted(running_cost_gradient,
                                                   "running_cost_gradient")
        self.inequality_jacobian = _check_jitted(inequality_jacobian, "inequality_jacobian")
        self.equality_jacobian = _check_jitted(equality_jacobian, "equality_jacobian")
        self.dynamics_param_jacobian = _check_jitted(dynamics_param_jacobian,
                                                     "dynamics_param_jacobian")
        self.running_cost_param_gradient = _check_jitted(running_cost_param_gradient,
                                                         "running_cost_param_gradient")
        self.terminal_cost_param_gradient = _check_jitted(terminal_cost_param_gradient,
                                                          "terminal_cost_param_gradient")
        self.running_cost_hessian = _check_jitted(running_cost_hessian, "running_cost_hessian")
        for deriv, base in DERIVATIVES.items():
            if getattr(self, deriv) is not None and getattr(self, base) is None:
                raise ValueError(f"{deriv} is given but {base} is not: it differentiates "
                                 f"{base}; pass {base}= too, or drop {deriv}")

        self.param_derivative_columns = _columns(param_derivative_columns, self.params.size)
        # as given (None: all entries, whatever the length of params after a replace)
        self._columns_given = (None if param_derivative_columns is None
                               else self.param_derivative_columns.copy())
        for name in _checks.ROLES:
            fn = getattr(self, name)
            if fn is not None:
                _checks.check_signature(fn, name)
        self.n_g, self.n_h, self.n_b = _checks.probe(self)

        self.inequality_weight = _weights(inequality_weight, self.n_g, "inequality_weight")
        self.equality_weight = _weights(equality_weight, self.n_h, "equality_weight")
        self.final_weight = _weights(final_weight, self.n_b, "final_weight")
        self.u_bounds = _bounds.check(u_bounds, self.n_u)
        if not isinstance(check_derivatives, (bool, np.bool_)):
            raise TypeError(f"check_derivatives must be True or False, got "
                            f"{check_derivatives!r}")
        if check_derivatives:
            _checks.check_derivatives(self)
        if step_check is not None and not callable(step_check):
            raise TypeError(f"step_check must be a callable (tau, order) or None, got "
                            f"{type(step_check).__name__}")
        self.step_check = step_check
        for name in ("x0", "params", "inequality_weight", "equality_weight", "final_weight",
                     "param_derivative_columns"):
            getattr(self, name).flags.writeable = False
        self._frozen = True

    def __setattr__(self, name, value):
        if getattr(self, "_frozen", False):
            raise AttributeError(
                f"Problem is immutable (its callables were checked and discretisations read "
                f"it): cannot set {name}; build a new Problem, e.g. problem.with_params(p) or "
                f"problem.replace({name}=...)")
        object.__setattr__(self, name, value)

    def __delattr__(self, name):
        raise AttributeError(f"Problem is immutable: cannot delete {name}")

    def functions(self):
        """The seven callables in kernel order, a :data:`Functions` named tuple (fields named
        as the constructor arguments), with package defaults for absent ones."""
        def pick(fn, default):
            return default if fn is None else fn
        return Functions(self.dynamics,
                         pick(self.running_cost, sig.no_running_cost),
                         pick(self.inequality, sig.no_constraint),
                         pick(self.equality, sig.no_constraint),
                         pick(self.terminal_cost, sig.no_terminal_cost),
                         pick(self.final, sig.no_final),
                         pick(self.dynamics_jacobian, sig.no_jacobian))

    def derivatives(self):
        """The derivative callables of the running cost, ``(dF0, dg, dh)`` in kernel
        order, a :data:`Derivatives` named tuple, with package defaults (never called) for
        absent ones."""
        def pick(fn, default):
            return default if fn is None else fn
        return Derivatives(pick(self.running_cost_gradient, sig.no_constraint),
                           pick(self.inequality_jacobian, sig.no_jacobian),
                           pick(self.equality_jacobian, sig.no_jacobian))

    def param_derivatives(self):
        """The derivative callables with respect to ``p``, ``(d phi/dp, dF0/dp,
        dPhi0/dp)`` in kernel order, a :data:`ParamDerivatives` named tuple, with package
        defaults (never called) for absent ones."""
        def pick(fn, default):
            return default if fn is None else fn
        return ParamDerivatives(pick(self.dynamics_param_jacobian, sig.no_jacobian),
                                pick(self.running_cost_param_gradient, sig.no_constraint),
                                pick(self.terminal_cost_param_gradient, sig.no_final))

    def hessian(self):
        """The running cost's Hessian callable for the second-order sweeps, with the
        package default (never called) when absent."""
        return sig.no_jacobian if self.running_cost_hessian is None else \
            self.running_cost_hessian

    #: constructor arguments, in order, as stored attributes
    _FIELDS = ("dynamics", "x0", "tf", "n_u", "running_cost", "terminal_cost", "inequality",
               "equality", "final", "inequality_weight", "equality_weight", "final_weight",
               "params", "dynamics_jacobian", "running_cost_gradient", "inequality_jacobian",
               "equality_jacobian", "step_check", "u_bounds", "dynamics_param_jacobian",
               "running_cost_param_gradient", "terminal_cost_param_gradient",
               "param_derivative_columns", "running_cost_hessian")

    def replace(self, **changes) -> "Problem":
        """A new, fully checked Problem with some constructor arguments changed, e.g.
        ``problem.replace(tf=2.0, final_weight=1e4)``; the others are this problem's."""
        unknown = set(changes) - set(self._FIELDS) - {"check_derivatives"}
        if unknown:
            raise TypeError(f"replace() got unknown Problem arguments {sorted(unknown)} "
                            f"(known: {', '.join(self._FIELDS)}, check_derivatives)")
        kw = {name: getattr(self, name) for name in self._FIELDS}
        kw["param_derivative_columns"] = self._columns_given
        kw.update(changes)
        return Problem(**kw)

    def with_params(self, params) -> "Problem":
        """A copy of this problem with other parameters (same callables and weights)."""
        return self.replace(params=params)

    def __repr__(self):
        return (f"Problem(n_x={self.n_x}, n_u={self.n_u}, tf={self.tf}, n_g={self.n_g}, "
                f"n_h={self.n_h}, n_b={self.n_b})")
