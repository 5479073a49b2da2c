"""The discretised problem: Adams–Bashforth forward map and its exact gradient (Secs. II.C, III)."""

from __future__ import annotations

import copy
from contextlib import contextmanager
from dataclasses import dataclass

import numba
import numpy as np

from . import _bounds, _checks
from ._checks import NonFiniteError
from . import _kernels as K
from .adams import adams_bashforth_coefficients, check_order, cost_weights
from .problem import Problem

__all__ = ["Discretization", "Trajectory", "discretize", "NonFiniteError"]

_JACOBIANS = {"forward": K.FORWARD, "central": K.CENTRAL, "analytic": K.ANALYTIC}
COST_RULES = ("adams", "gregory")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One forward pass of the discrete map, eqs. (11), (15)–(16).

    Attributes
    ----------
    u : (N, n_u)     the controls that produced it
    x : (N+1, n_x)   states ``x(0..N)``
    c : (N+1,)       cost state ``x_{n+1}`` of eq. (11) (``cost_rule="gregory"``:
                     the running sums ``tau sum_{l<i} w(l) F(l)``)
    f : (N+1, n_x)   slopes ``phi(x(i), u(i), t_i)``; row ``N`` is unused (zero)
    fc : (N+1,)      penalised running cost ``F(x(i), u(i), t_i)`` of eq. (8)
    cost : float     ``J = Phi(x(N)) + x_{n+1}(N)``, eqs. (12), (19)

    Every call of :meth:`Discretization.trajectory` returns fresh arrays, so a
    trajectory stays valid whatever is computed afterwards.
    """
    u: np.ndarray
    x: np.ndarray
    c: np.ndarray
    f: np.ndarray
    fc: np.ndarray
    cost: float


def discretize(problem: Problem, N: int, order: int = 1, jacobian: str = "forward",
               threads=None, cost_rule: str = "adams", check=True):
    """Discretise ``problem`` on ``N`` equal steps ``tau = tf / N``.

    Parameters
    ----------
    problem : Problem
    N : int
        Number of steps; the control is piecewise constant, ``u`` of shape
        ``(N, n_u)``. Must be at least ``order``.
    order : int, 1..6
        Adams–Bashforth order ``k`` of eq. (15); the first ``k-1`` steps are
        classical RK4.
    jacobian : {"forward", "central", "analytic"}
        How the basic Jacobians ``X(i), U(i)`` of eq. (36) are formed:
        finite differences, or ``problem.dynamics_jacobian`` for the dynamics
        rows and, for the cost row, ``problem.running_cost_gradient``,
        ``inequality_jacobian`` and ``equality_jacobian`` where given (central
        differences of the pieces of F without one).
    threads : int or None
        Threads that evaluate the basic Jacobians of a gradient in parallel
        (the backward sweep itself is serial). None: numba's current thread
        count (``numba.get_num_threads()``, all cores unless ``NUMBA_NUM_THREADS``
        or ``numba.set_num_threads`` say otherwise). Results are bitwise the
        same for every thread count. (With numba's OpenMP layer, idle threads
        sleep between gradients: ``OMP_WAIT_POLICY=PASSIVE`` unless already set.)
    cost_rule : {"adams", "gregory"}
        How the running cost is integrated. ``"adams"`` (the paper): as the
        state ``x_{n+1}`` of eq. (11), by the same RK4 start-up and eq. (15)
        as the plant; for ``order >= 4`` some of its weights are negative
        (:func:`bptt.adams.tail_weights`) and the discrete problem can be
        unbounded below. ``"gregory"`` (beyond the paper):
        ``tau * sum_l w(l) F(l)`` with the non-negative weights of order
        ``order`` of :func:`bptt.adams.cost_weights`, the plant still by eq. (15).
        Identical for ``order = 1``.
    check : {True, False, "always"}
        Verification of the visited path (:meth:`Discretization.verify`): the
        forward pass (and, at the first gradient, the backward pass) is replayed
        with ``boundscheck=True`` compilations of the user's callables and with
        write detection before the fast kernels run it. ``True`` (default): the
        first ``trajectory``/``cost`` and the first gradient of this
        discretisation; ``"always"``: every call (about twice the time);
        ``False``: never (call ``verify`` yourself).
    """
    return Discretization(problem, N, order, jacobian, threads, cost_rule, check)


class Discretization:
    """A problem on a time grid: ``simulate``, ``cost`` and ``gradient`` of the discrete map.

    The gradient is exact for the map the code computes (RK4 start-up and
    penalty terms included), up to the finite-difference error of the basic
    Jacobians. Every method computes from its own arguments only: results do
    not depend on which method ran before.
    """

    def __init__(self, problem: Problem, N: int, order: int = 1, jacobian: str = "forward",
                 threads=None, cost_rule: str = "adams", check=True):
        if not isinstance(problem, Problem):
            raise TypeError(f"problem must be a bptt.Problem, got {type(problem).__name__}")
        self.order = check_order(order)
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)):
            raise TypeError(f"N must be an integer, got {N!r}")
        if N < self.order:
            raise ValueError(f"N must be >= order = {self.order}, got N = {N}")
        if jacobian not in _JACOBIANS:
            raise ValueError(f"jacobian must be one of {sorted(_JACOBIANS)}, got {jacobian!r}")
        if jacobian == "analytic" and problem.dynamics_jacobian is None:
            raise ValueError('jacobian="analytic" needs Problem(dynamics_jacobian=...)')
        if cost_rule not in COST_RULES:
            raise ValueError(f"cost_rule must be one of {COST_RULES}, got {cost_rule!r}")
        if not (check is True or check is False or check == "always"):
            raise ValueError(f'check must be True, False or "always", got {check!r}')
        self.problem = problem
        self.check = check
        #: which passes still need their first verification (check=True)
        self._unverified = {"forward", "adjoint"} if check else set()
        self.N = int(N)
        self.cost_rule = cost_rule
        #: weights w(l) of the running cost (units of tau); empty: eq. (15) (cost_rule "adams")
        self.cost_weights = (cost_weights(self.order, self.N) if cost_rule == "gregory"
                             else np.empty(0))
        self.jacobian = jacobian
        self._mode = _JACOBIANS[jacobian]
        self.threads = threads
        _checks.check_memory(self.N, problem.n_x, problem.n_u)
        self.tau = problem.tf / self.N
        self.t = np.arange(self.N + 1) * self.tau
        if problem.step_check is not None:
            problem.step_check(self.tau, self.order)
        self.coefficients = adams_bashforth_coefficients(self.order)
        self.n_x, self.n_u = problem.n_x, problem.n_u
        #: control bounds on the grid, (N, n_u) each, or None (Problem(u_bounds=...))
        self.u_lower, self.u_upper = _bounds.on_grid(problem.u_bounds, self.t[:-1], self.n_u)
        self._fns = problem.functions()
        self._derivs = problem.derivatives()
        # the kernels' own writable copies (the Problem's arrays are read-only)
        self._p = problem.params.copy()
        self._x0 = problem.x0.copy()
        self._wg = problem.inequality_weight.copy()
        self._wh = problem.equality_weight.copy()
        self._wb = problem.final_weight.copy()
        # pieces of F (eq. (8)) with an exact derivative / by central differences (analytic)
        exact = fd = 0
        for part, fn, deriv in ((K.PART_F0, problem.running_cost, problem.running_cost_gradient),
                                (K.PART_H, problem.equality, problem.equality_jacobian),
                                (K.PART_G, problem.inequality, problem.inequality_jacobian)):
            if fn is not None:
                exact, fd = (exact | part, fd) if deriv is not None else (exact, fd | part)
        self._parts = (exact, fd)
        # steps per chunk of the Jacobian buffer (n + m columns of n + 1 entries per step)
        self._chunk = max(1, K.BUFFER_FLOATS // ((self.n_x + self.n_u) * (self.n_x + 1)))

    # -- inputs --------------------------------------------------------------
    def check_u(self, u) -> np.ndarray:
        """``u`` as a C-contiguous float64 array of shape ``(N, n_u)`` (a flat
        ``(N * n_u,)`` vector is reshaped); raises on a wrong shape or NaN/inf."""
        return control_array(u, self.N, self.n_u)

    def _vector(self, v, size, name):
        """``v`` as a fresh writable float64 vector of length ``size``, or a one-sentence error."""
        return vector_array(v, size, name)

    def _time(self, t, name="t"):
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) \
                or not np.isfinite(t):
            raise TypeError(f"{name} must be a finite float, got {t!r}")
        return float(t)

    def _trajectory_arg(self, tr, name="tr"):
        """A :class:`Trajectory` of this grid, with finite writable arrays of its shapes."""
        if not isinstance(tr, Trajectory):
            raise TypeError(f"{name} must be a bptt.Trajectory (from disc.trajectory(u)), got "
                            f"{type(tr).__name__}")
        N, n, m = self.N, self.n_x, self.n_u
        shapes = {"u": (N, m), "x": (N + 1, n), "c": (N + 1,), "f": (N + 1, n),
                  "fc": (N + 1,)}
        for field, shape in shapes.items():
            arr = getattr(tr, field)
            if not isinstance(arr, np.ndarray) or arr.shape != shape \
                    or arr.dtype != np.float64:
                raise ValueError(f"{name}.{field} must be a float64 array of shape {shape} "
                                 f"(a Trajectory of this grid, N = {N}), got "
                                 f"{getattr(arr, 'shape', type(arr).__name__)}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}.{field} must be finite, got NaN or inf entries")
        if not all(getattr(tr, f).flags.writeable and getattr(tr, f).flags.c_contiguous
                   for f in shapes):   # the kernels are compiled for writable C arrays
            tr = Trajectory(**{f: np.array(getattr(tr, f), order="C") for f in shapes},
                            cost=tr.cost)
        return tr

    def _args(self):
        # the four running-cost callables, the parameters and their weights, in kernel order
        f = self._fns
        return f.dynamics, f.running_cost, f.inequality, f.equality, self._p, self._wg, self._wh

    # -- verification of the visited path -------------------------------------------
    def _checked_fns(self):
        """The callables compiled with ``boundscheck=True`` (package defaults unchanged)."""
        try:
            return self._checked
        except AttributeError:
            pass
        pr = self.problem

        def checked(fns):
            # same named tuple, the user's callables replaced by their checked copies
            return fns._replace(**{nm: _checks.bounds_checked(fn, nm)
                                   for nm, fn in fns._asdict().items()
                                   if getattr(pr, nm) is not None})
        self._checked = (checked(self._fns), checked(self._derivs))
        return self._checked

    def verify(self, u, gradient: bool = True) -> None:
        """Replay the path that ``u`` visits with bounds-checked, write-detecting callables.

        The forward pass (and with ``gradient=True`` the backward pass, all its
        finite-difference and RK4 stage points included) runs once more with every
        user callable compiled with ``boundscheck=True`` and with each call's
        arguments compared afterwards with what it was given. An out-of-range index
        or a write into ``x``, ``u`` or ``p`` at any point of that path raises an
        error naming the callable, the argument and index, the step and the time,
        before the fast kernels run the path (where an out-of-range write would
        corrupt memory). Returns None. Branches of a callable that this path does
        not take, and indexing inside functions the callable calls (which the bounds
        check does not reach), remain unchecked.
        """
        u = self.check_u(u)
        fns, derivs = self._checked_fns()
        tr = self._forward(u, fns, chk=1)
        if gradient:
            self._adjoint(tr, fns, derivs, chk=1)

    def _verify_first(self, u, gradient):
        if self.check == "always" or "forward" in self._unverified \
                or (gradient and "adjoint" in self._unverified):
            self.verify(u, gradient)
            self._unverified.discard("forward")
            if gradient:
                self._unverified.discard("adjoint")

    # -- forward pass ----------------------------------------------------------
    def _forward(self, u, fns, chk=0) -> Trajectory:
        N, n = self.N, self.n_x
        x, c = np.empty((N + 1, n)), np.empty(N + 1)
        f, fc = np.zeros((N + 1, n)), np.zeros(N + 1)
        phi, F0, g, h = fns.dynamics, fns.running_cost, fns.inequality, fns.equality
        status = K.forward(phi, F0, g, h, self._p, self._wg, self._wh, chk, self._x0, u,
                           self.tau, self.coefficients, self.cost_weights, x, c, f, fc)
        if status >= 0:
            raise _checks.nonfinite_failure(self, "forward", status, x, u)
        if status != K.OK:
            raise _checks.step_failure(self, "forward", K.failure_step(status), x, u,
                                       checked=bool(chk))
        try:
            J = c[N] + K.terminal(fns.terminal_cost, fns.final, self._p, self._wb, chk, x[N])
        except Exception as exc:
            raise _checks.step_failure(self, "terminal", N, x, u, checked=bool(chk)) from exc
        if not np.isfinite(J):
            raise _checks.nonfinite_failure(self, "terminal", N, x, u)
        return Trajectory(u=u, x=x, c=c, f=f, fc=fc, cost=float(J))

    def trajectory(self, u) -> Trajectory:
        """One forward pass, eqs. (15)–(16): states, cost state, slopes and ``J``."""
        u = self.check_u(u)
        self._verify_first(u, gradient=False)
        return self._forward(u, self._fns)

    def simulate(self, u, include_cost: bool = False) -> np.ndarray:
        """States ``x(0..N)``, shape ``(N+1, n_x)`` (eqs. (15)–(16)).

        With ``include_cost=True`` the cost state ``x_{n+1}`` of eq. (11) is
        appended as a last column.
        """
        if not isinstance(include_cost, (bool, np.bool_)):
            raise TypeError(f"include_cost must be True or False, got {include_cost!r}")
        tr = self.trajectory(u)
        return np.column_stack([tr.x, tr.c]) if include_cost else tr.x

    def slopes(self, u) -> np.ndarray:
        """Slopes ``f(i) = phi(x(i), u(i), t_i)``, ``i = 0..N-1``, shape ``(N, n_x)``."""
        return self.trajectory(u).f[:self.N].copy()

    def cost(self, u) -> float:
        """Discrete cost ``J = Phi(x(N)) + x_{n+1}(N)``, eqs. (12), (19)."""
        return self.trajectory(u).cost

    # -- backward pass -----------------------------------------------------------
    @property
    def threads(self):
        """Threads of the parallel Jacobians (None: numba's current count); settable."""
        return self._threads

    @threads.setter
    def threads(self, value):
        self._threads = _check_threads(value)

    def _workers(self) -> int:
        """Threads for the parallel Jacobians: ``threads``, or numba's current count."""
        return self._threads if self._threads is not None else numba.get_num_threads()

    @contextmanager
    def _parallel(self):
        """numba's thread count set to the worker count for one kernel call (no idle
        threads waiting in the pool), restored afterwards; yields the worker count."""
        old = numba.get_num_threads()
        workers = self._workers()
        if workers == old:
            yield workers
            return
        numba.set_num_threads(workers)
        try:
            yield workers
        finally:
            numba.set_num_threads(old)

    def _adjoint(self, tr: Trajectory, fns=None, derivs=None, chk=0, weights=None):
        # weights: None, or the (W, WS) arrays the sweep fills with the slope adjoints
        fns = self._fns if fns is None else fns
        derivs = self._derivs if derivs is None else derivs
        G = np.empty((self.N, self.n_u))
        lam = np.empty((self.N + 1, self.n_x))
        W, WS = weights if weights is not None else (np.empty((0, 0)), np.empty((0, 0)))
        phi, F0, g, h, Phi0, b, jac = fns
        with self._parallel() as workers:
            status = K.adjoint(phi, F0, g, h, Phi0, b, jac, *derivs, self._p, self._wg,
                               self._wh, self._wb, self._mode, *self._parts, chk, tr.u,
                               self.tau, self.coefficients, self.cost_weights, tr.x, tr.f,
                               tr.fc, lam, G, W, WS, workers, self._chunk)
        if status >= 0:
            raise _checks.nonfinite_failure(self, "adjoint", status, tr.x, tr.u)
        if status != K.OK:
            raise _checks.step_failure(self, "adjoint", K.failure_step(status), tr.x, tr.u,
                                       checked=bool(chk))
        return G, lam

    def value_and_gradient(self, u):
        """``(J, dJ/du)`` from one forward and one backward pass."""
        u = self.check_u(u)
        self._verify_first(u, gradient=True)
        tr = self._forward(u, self._fns)
        return tr.cost, self._adjoint(tr)[0]

    def check_select(self, select, name: str = "select") -> np.ndarray:
        """``select`` as an int64 array of distinct indices into the parameter array ``p``
        (None: all of them, in order); a one-sentence error naming ``name`` otherwise."""
        n_p = self.problem.params.size
        if select is None:
            return np.arange(n_p, dtype=np.int64)
        if isinstance(select, (str, bytes, float, np.floating)) or isinstance(select, bool):
            raise TypeError(f"{name} must be a sequence of integer indices into params "
                            f"(0..{n_p - 1}), got {select!r}")
        if isinstance(select, (int, np.integer)):
            select = [select]
        try:
            arr = np.asarray(select)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name} must be a sequence of integer indices into params, got "
                            f"{type(select).__name__}") from exc
        if arr.ndim != 1 or (arr.size and (arr.dtype == np.bool_
                                           or not np.issubdtype(arr.dtype, np.integer))):
            raise TypeError(f"{name} must be a 1-D sequence of integer indices into params "
                            f"(0..{n_p - 1}), got {select!r}")
        arr = arr.astype(np.int64)
        bad = arr[(arr < 0) | (arr >= n_p)]
        if bad.size:
            raise ValueError(f"{name} holds index {int(bad[0])}, out of range: params has "
                             f"{n_p} entries (indices 0..{n_p - 1})")
        if np.unique(arr).size != arr.size:
            raise ValueError(f"{name} must not repeat an index, got {arr.tolist()}")
        return np.ascontiguousarray(arr)

    def param_gradient(self, u, select=None):
        """``(J, dJ/du, dJ/dp)``: the cost, its control gradient and its exact gradient with
        respect to the parameters ``p[select]`` (default: all), shape ``(len(select),)``.

        One forward and one backward pass as in :meth:`value_and_gradient` (the same
        adjoint ``lambda``); the sweep also keeps the adjoint of every slope, so that

            dJ/dp = sum_l mu(l)^T d f/dp (x(l), u(l), t_l) + sum of the RK4 stage terms
                    + dPhi/dp (x(N)),

        where ``f = [phi; F]`` is the augmented slope of eq. (13) (F the penalised
        running cost of eq. (8), Phi the penalised terminal cost of eq. (9)) and
        ``mu(l) = tau sum_i a_{i-l+1} lambda(i+1)`` carries the Adams weights of eq. (15)
        (``cost_rule="gregory"``: ``tau w(l)`` for the cost row); the first ``k - 1``
        steps add their three later RK4 stage points with their stage adjoints. The
        partial derivatives ``d f/dp`` come from ``Problem(dynamics_param_jacobian=,
        running_cost_param_gradient=, terminal_cost_param_gradient=)`` where given, by
        central differences per selected column otherwise (the penalties g, h, b of
        eqs. (8)-(9) always); the N grid points are evaluated in parallel on
        ``threads`` threads, bitwise independent of their number. Entries of ``p`` that
        are not smooth parameters (an integer size read with ``int(p[0])``) give
        meaningless differences: leave them out of ``select``. The forward and backward
        passes are verified as in :meth:`value_and_gradient` (``check``); the points at
        perturbed parameters and the parameter derivative callables are not replayed
        bounds-checked (the probe of :class:`bptt.Problem` ran them at ``problem.params``).
        """
        u = self.check_u(u)
        sel = self.check_select(select)
        self._verify_first(u, gradient=True)
        tr = self._forward(u, self._fns)
        N, n = self.N, self.n_x
        k1 = max(self.order - 1, 0)
        W, WS = np.empty((N, n + 1)), np.zeros((3 * k1, n + 1))
        G = self._adjoint(tr, weights=(W, WS))[0]
        pr = self.problem
        dphip, dF0p, dPhi0p = pr.param_derivatives()
        pexact = ((K.PEXACT_PHI if pr.dynamics_param_jacobian is not None else 0)
                  | (K.PEXACT_F0 if pr.running_cost_param_gradient is not None else 0)
                  | (K.PEXACT_PHI0 if pr.terminal_cost_param_gradient is not None else 0)
                  | (pr.param_derivative_columns.size << 3))
        cmap = np.full(pr.params.size, -1, dtype=np.int64)
        cmap[pr.param_derivative_columns] = np.arange(pr.param_derivative_columns.size)
        f = self._fns
        P = np.empty((N, sel.size))
        status = np.zeros(N, dtype=np.int64)
        with self._parallel() as workers:
            step = K.param_points(f.dynamics, f.running_cost, f.inequality, f.equality, dphip,
                                  dF0p, self._p, self._wg, self._wh, pexact, cmap, 0, tr.u,
                                  self.tau, tr.x, W, sel, P, status, workers)
        if step >= 0:
            raise self._param_failure(step)
        rest = np.empty(sel.size)
        st = K.param_rest(f.dynamics, f.running_cost, f.inequality, f.equality,
                          f.terminal_cost, f.final, dphip, dF0p, dPhi0p, self._p, self._wg,
                          self._wh, self._wb, pexact, cmap, 0, tr.u, self.tau,
                          self.coefficients, tr.x, tr.f, tr.fc, WS, sel, rest)
        if st != K.OK:
            raise self._param_failure(K.failure_step(st), stages=True)
        dp = P.sum(axis=0) + rest
        bad = np.flatnonzero(~np.isfinite(P).all(axis=1))
        if bad.size or not np.all(np.isfinite(rest)):
            i = int(bad[0]) if bad.size else N
            raise _checks.NonFiniteError(
                f"param_gradient: the derivative with respect to p[select] is NaN or inf "
                f"at step {i} (t = {min(i, N) * self.tau:.6g}); the parameters perturbed by "
                "central differences leave the callables' domain there")
        return tr.cost, G, dp

    def with_params(self, params) -> "Discretization":
        """This discretisation at other parameter values ``p`` (same length, finite), for
        the inner loop of a design optimisation: the grid, the options and the checked
        callables are shared, no new Problem is built (``problem`` still names the one
        whose probe and derivative checks ran, at ``problem.params``). The verification
        of the visited path (``check=True``: the first forward and backward pass) is
        shared with this discretisation: an optimisation over ``u`` and ``p`` is verified
        at its first point, as one over ``u`` alone."""
        p = vector_array(params, self.problem.params.size, "params")
        new = copy.copy(self)
        new._p = p
        return new

    @property
    def params(self) -> np.ndarray:
        """The parameter array ``p`` the kernels use (a copy)."""
        return self._p.copy()

    def _param_failure(self, step, stages=False):
        where = (f"the final state x(N) (step N = {self.N})" if step >= self.N else
                 f"step {step} (t = {step * self.tau:.6g}"
                 + (", an RK4 start-up stage point)" if stages else ")"))
        return RuntimeError(
            f"param_gradient: a callable raised at {where} while differentiating with "
            "respect to p (a parameter derivative callable, or a callable at p perturbed "
            "by central differences); the same point passed the forward and adjoint passes")

    def gradient(self, u, method: str = "adjoint") -> np.ndarray:
        """Gradient ``dJ/du(i)``, shape ``(N, n_u)``.

        ``method="adjoint"``: the backward vector recursion (fast,
        ``O(k n (n+m) N)``). ``method="paper"``: the matrix recursion
        (28)–(32) on the extended state (17), ``O((nk)^3 N)``, for teaching;
        both use bitwise the same basic Jacobians.
        """
        if method == "adjoint":
            return self.value_and_gradient(u)[1]
        if method == "paper":
            from .gradient import paper_gradient
            return paper_gradient(self, u)
        raise ValueError(f'method must be "adjoint" or "paper", got {method!r}')

    def costate(self, u) -> np.ndarray:
        """Adjoint ``lambda(i)``, shape ``(N+1, n_x)``: the discrete costate.

        ``lambda(i) = dJ/dx(i)`` with the earlier slopes ``f(i-1), ..., f(i-k+1)``
        (already in the Adams history) held fixed; for ``k = 1``, and at ``i = 0``,
        it is the plain total derivative.
        """
        u = self.check_u(u)
        self._verify_first(u, gradient=True)
        return self._adjoint(self._forward(u, self._fns))[1]

    # -- pieces of the gradient, for the teaching recursion and second-order methods --
    def _kernel_args(self):
        # callables, derivative callables, parameters, weights and options of the Jacobian
        # kernels (chk = 0)
        f = self._fns
        return (f.dynamics, f.running_cost, f.inequality, f.equality, f.dynamics_jacobian,
                *self._derivs, self._p, self._wg, self._wh,
                self._mode, *self._parts, 0)

    def _split(self, B):
        """Columns ``B`` (..., n+m, n+1) of eq. (36) as augmented ``X`` (..., n+1, n+1) and
        ``U`` (..., n+1, m); the last column of ``X`` (cost state) is zero."""
        n = self.n_x
        X = np.zeros(B.shape[:-2] + (n + 1, n + 1))
        X[..., :n] = np.swapaxes(B[..., :n, :], -1, -2)
        U = np.ascontiguousarray(np.swapaxes(B[..., n:, :], -1, -2))
        return X, U

    def point_jacobian(self, x, u, t, f, fc):
        """Augmented basic Jacobians at one point, eq. (36): ``X`` (n+1, n+1), ``U`` (n+1, m).

        ``f, fc`` is the slope at ``(x, u, t)`` (the base point of forward
        differences). The last column of ``X`` (cost state) is zero. Bitwise
        the Jacobians the adjoint sweep uses.
        """
        x = self._vector(x, self.n_x, "x")
        u = self._vector(u, self.n_u, "u")
        t = self._time(t)
        f = self._vector(f, self.n_x, "f")
        fc = self._time(fc, "fc")
        B = np.empty((self.n_x + self.n_u, self.n_x + 1))
        try:
            K.point_columns(*self._kernel_args(), x, u, t, f, fc, B)
        except Exception as exc:
            raise _checks.point_failure(self, "point_jacobian", x, u, t, exc) from exc
        if not np.all(np.isfinite(B)):
            raise _checks.point_nonfinite(self, "point_jacobian", x, u, t)
        return self._split(B)

    def jacobians(self, u):
        """Basic augmented Jacobians at every ``(x(i), u(i))``, eq. (36), evaluated in
        parallel as in the gradient (bitwise the same).

        ``u`` is a control array, or a :class:`Trajectory` of this discretisation
        whose forward pass is then reused. Returns ``X`` (N, n+1, n+1) and ``U``
        (N, n+1, m) of the augmented slope ``f = [phi; F]``; the last column of
        ``X`` (cost state) is zero.
        """
        if isinstance(u, Trajectory):
            tr = self._trajectory_arg(u, "u")
        else:
            tr = self.trajectory(u)
        B = np.empty((self.N, self.n_x + self.n_u, self.n_x + 1))
        status = np.zeros(self.N, dtype=np.int64)
        with self._parallel() as workers:
            step = K.step_columns(*self._kernel_args(), tr.u, self.tau, tr.x, tr.f, tr.fc, B,
                                  status, workers)
        if step >= 0:
            raise _checks.point_failure(self, "jacobians", tr.x[step], tr.u[step],
                                        float(self.t[step]), RuntimeError("jacobians"))
        bad = np.flatnonzero(~np.all(np.isfinite(B), axis=(1, 2)))
        if bad.size:
            i = int(bad[0])
            raise _checks.point_nonfinite(self, "jacobians", tr.x[i], tr.u[i],
                                          float(self.t[i]), step=i)
        return self._split(B)

    def rk4_stages(self, tr: Trajectory, i: int):
        """Stage points ``Z`` (4, n), slopes ``K`` (4, n) and cost slopes ``Kc`` (4,) of the
        RK4 start-up step ``i`` of trajectory ``tr`` (bitwise those of the forward pass)."""
        tr = self._trajectory_arg(tr)
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) \
                or not 0 <= i < self.N:
            raise ValueError(f"i must be a step index from 0 to N - 1 = {self.N - 1}, "
                             f"got {i!r}")
        i = int(i)
        n = self.n_x
        Z, Ks, Kc = np.empty((4, n)), np.empty((4, n)), np.empty(4)
        try:
            K.rk4_stages(*self._args(), 0, tr.x[i].copy(), tr.u[i].copy(),
                         float(self.t[i]), self.tau, tr.f[i].copy(), float(tr.fc[i]), Z, Ks, Kc)
        except Exception as exc:
            raise _checks.point_failure(self, "rk4_stages", tr.x[i], tr.u[i], float(self.t[i]),
                                        exc, differentiate=False, stages=True) from exc
        return Z, Ks, Kc

    def terminal_gradient(self, x) -> np.ndarray:
        """``dPhi/dx`` at ``x`` (eq. (35)), by the differences the adjoint uses."""
        x = self._vector(x, self.n_x, "x")
        out = np.empty(self.n_x)
        mode = K.FORWARD if self._mode == K.FORWARD else K.CENTRAL
        try:
            K.terminal_gradient(self._fns.terminal_cost, self._fns.final, self._p, self._wb,
                                mode, 0, x, out)
        except Exception as exc:
            raise _checks.point_failure(self, "terminal_gradient", x, None,
                                        self.problem.tf, exc) from exc
        if not np.all(np.isfinite(out)):
            raise _checks.point_nonfinite(self, "terminal_gradient", x, None, self.problem.tf)
        return out

    def __repr__(self):
        threads = "" if self.threads is None else f", threads={self.threads}"
        rule = "" if self.cost_rule == "adams" else f", cost_rule={self.cost_rule!r}"
        return (f"Discretization(N={self.N}, order={self.order}, tau={self.tau:.4g}, "
                f"jacobian={self.jacobian!r}{threads}{rule}, {self.problem!r})")


def vector_array(v, size: int, name: str) -> np.ndarray:
    """``v`` as a fresh writable C-contiguous float64 vector of length ``size``;
    ``TypeError``/``ValueError`` naming ``name`` on anything else or on NaN/inf."""
    if isinstance(v, (str, bytes)) or v is None:
        raise TypeError(f"{name} must be a float array of length {size}, got "
                        f"{type(v).__name__}")
    try:
        arr = np.array(v, dtype=np.float64, copy=True, order="C")
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a float array of length {size}, got "
                        f"{type(v).__name__}") from exc
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got NaN or inf entries")
    return arr


def control_array(u, rows: int, n_u: int, name: str = "u", what: str = "N") -> np.ndarray:
    """``u`` as a C-contiguous float64 ``(rows, n_u)`` array (a flat vector is reshaped;
    a read-only or non-contiguous one is copied); ``TypeError``/``ValueError`` naming
    ``name`` on anything else or on NaN/inf."""
    if isinstance(u, (str, bytes)) or u is None:
        raise TypeError(f"{name} must be a float array of shape ({rows}, {n_u}), got "
                        f"{type(u).__name__}")
    try:
        arr = np.ascontiguousarray(u, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a float array of shape ({rows}, {n_u})") from exc
    if not arr.flags.writeable:     # the kernels are compiled for writable arrays
        arr = arr.copy()
    if arr.shape == (rows * n_u,):
        arr = arr.reshape(rows, n_u)
    if arr.shape != (rows, n_u):
        raise ValueError(f"{name} must have shape ({what}, n_u) = ({rows}, {n_u}), "
                         f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got NaN or inf entries")
    return arr


def _check_threads(threads):
    """``threads`` of :func:`discretize`: None or an int in 1..NUMBA_NUM_THREADS."""
    if threads is None:
        return None
    most = numba.config.NUMBA_NUM_THREADS
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) \
            or not 1 <= threads <= most:
        raise ValueError(f"threads must be None or an integer from 1 to {most} "
                         f"(numba.config.NUMBA_NUM_THREADS), got {threads!r}")
    return int(threads)
