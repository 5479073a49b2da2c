"""The discretised problem: Adams–Bashforth forward map and its exact gradient (Secs. II.C, III)."""

from __future__ import annotations

import numpy as np

from . import _kernels as K
from .adams import _check_order, adams_bashforth_coefficients
from .problem import Problem

__all__ = ["Discretization", "discretize", "NonFiniteError"]

_JACOBIANS = {"forward": K.FORWARD, "central": K.CENTRAL, "analytic": K.ANALYTIC}


class NonFiniteError(FloatingPointError):
    """A state, cost or gradient became NaN or infinite."""


def discretize(problem: Problem, N: int, order: int = 1, jacobian: str = "forward"):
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
        rows (the cost row then by central differences).
    """
    return Discretization(problem, N, order, jacobian)


class Discretization:
    """A problem on a time grid: ``simulate``, ``cost`` and ``gradient`` of the discrete map.

    The gradient is exact for the map the code computes (RK4 start-up and
    penalty terms included), up to the finite-difference error of the basic
    Jacobians.
    """

    def __init__(self, problem: Problem, N: int, order: int = 1, jacobian: str = "forward"):
        if not isinstance(problem, Problem):
            raise TypeError(f"problem must be a bptt.Problem, got {type(problem).__name__}")
        self.order = _check_order(order)
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)):
            raise TypeError(f"N must be an integer, got {N!r}")
        if N < self.order:
            raise ValueError(f"N must be >= order = {self.order}, got N = {N}")
        if jacobian not in _JACOBIANS:
            raise ValueError(f"jacobian must be one of {sorted(_JACOBIANS)}, got {jacobian!r}")
        if jacobian == "analytic" and problem.dynamics_jacobian is None:
            raise ValueError('jacobian="analytic" needs Problem(dynamics_jacobian=...)')
        self.problem = problem
        self.N = int(N)
        self.jacobian = jacobian
        self._mode = _JACOBIANS[jacobian]
        self.tau = problem.tf / self.N
        self.t = np.arange(self.N + 1) * self.tau
        self.coefficients = adams_bashforth_coefficients(self.order)
        n = problem.n_x
        self.n_x, self.n_u = n, problem.n_u
        self._fns = problem.functions()
        self._Xs = np.empty((self.N + 1, n))
        self._C = np.empty(self.N + 1)
        self._Fs = np.zeros((self.N + 1, n))
        self._Fc = np.zeros(self.N + 1)
        self._Lam = np.empty((self.N + 1, n))

    # -- helpers -----------------------------------------------------------
    def _check_u(self, u) -> np.ndarray:
        try:
            arr = np.ascontiguousarray(u, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"u must be a float array of shape ({self.N}, {self.n_u})") from exc
        if arr.shape == (self.N * self.n_u,):
            arr = arr.reshape(self.N, self.n_u)
        if arr.shape != (self.N, self.n_u):
            raise ValueError(f"u must have shape (N, n_u) = ({self.N}, {self.n_u}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("u must be finite, got NaN or inf entries")
        return arr

    @property
    def _dyn(self):
        phi, F0, g, h = self._fns[:4]
        pr = self.problem
        return phi, F0, g, h, pr.inequality_weight, pr.equality_weight

    def _forward(self, u):
        u = self._check_u(u)
        phi, F0, g, h, wg, wh = self._dyn
        status = K.forward(phi, F0, g, h, wg, wh, self.problem.params, self.problem.x0, u,
                           self.tau, self.coefficients, self._Xs, self._C, self._Fs, self._Fc)
        if status >= 0:
            raise NonFiniteError(
                f"the state or its derivative became non-finite at step {status} "
                f"(t = {status * self.tau:.6g}): dynamics or running cost returned NaN/inf")
        return u

    def _terminal(self):
        pr = self.problem
        return K.terminal(self._fns[4], self._fns[5], pr.final_weight, self._Xs[self.N], pr.params)

    # -- public ------------------------------------------------------------
    def simulate(self, u, include_cost: bool = False) -> np.ndarray:
        """States ``x(0..N)``, shape ``(N+1, n_x)`` (eqs. (15)–(16)).

        With ``include_cost=True`` the cost state ``x_{n+1}`` of eq. (11) is
        appended as a last column.
        """
        self._forward(u)
        if include_cost:
            return np.column_stack([self._Xs, self._C])
        return self._Xs.copy()

    def slopes(self, u) -> np.ndarray:
        """Slopes ``f(i) = phi(x(i), u(i), t_i)``, ``i = 0..N-1``, shape ``(N, n_x)``."""
        self._forward(u)
        return self._Fs[:self.N].copy()

    def cost(self, u) -> float:
        """Discrete cost ``J = Phi(x(N)) + x_{n+1}(N)``, eqs. (12), (19)."""
        self._forward(u)
        J = self._C[self.N] + self._terminal()
        if not np.isfinite(J):
            raise NonFiniteError(f"the cost is not finite: J = {J}")
        return float(J)

    def value_and_gradient(self, u):
        """``(J, dJ/du)`` from one forward and one backward pass."""
        u = self._forward(u)
        J = self._C[self.N] + self._terminal()
        if not np.isfinite(J):
            raise NonFiniteError(f"the cost is not finite: J = {J}")
        G = np.empty((self.N, self.n_u))
        pr = self.problem
        phi, F0, g, h, Phi0, b, jac = self._fns
        status = K.adjoint(phi, F0, g, h, Phi0, b, jac, pr.inequality_weight,
                           pr.equality_weight, pr.final_weight, pr.params, self._mode, u,
                           self.tau, self.coefficients, self._Xs, self._Fs, self._Fc,
                           self._Lam, G)
        if status >= 0:
            raise NonFiniteError(f"the adjoint became non-finite at step {status} "
                                 f"(t = {status * self.tau:.6g})")
        return float(J), G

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
        self.value_and_gradient(u)
        return self._Lam.copy()

    def jacobians(self, u):
        """Basic augmented Jacobians at ``(x(i), u(i))``, eq. (36).

        Returns ``X`` (N, n+1, n+1) and ``U`` (N, n+1, m) of the augmented
        slope ``f = [phi; F]``; the last column of ``X`` (cost state) is zero.
        """
        u = self._forward(u)
        n, m = self.n_x, self.n_u
        X = np.zeros((self.N, n + 1, n + 1))
        Uj = np.zeros((self.N, n + 1, m))
        for i in range(self.N):
            self._point_jacobian(self._Xs[i], u[i], self.t[i], self._Fs[i], self._Fc[i],
                                 X[i], Uj[i])
        return X, Uj

    def _point_jacobian(self, x, u, t, fb, fcb, X, U):
        n, m = self.n_x, self.n_u
        JX, JU = np.empty((n, n)), np.empty((n, m))
        JcX, JcU = np.empty((1, n)), np.empty((1, m))
        phi, F0, g, h, wg, wh = self._dyn
        K.point_jacobian(phi, F0, g, h, self._fns[6], wg, wh, self.problem.params, self._mode,
                         np.ascontiguousarray(x), np.ascontiguousarray(u), float(t),
                         np.ascontiguousarray(fb), float(fcb), JX, JU, JcX, JcU)
        X[:n, :n] = JX
        X[n, :n] = JcX[0]
        U[:n] = JU
        U[n] = JcU[0]

    def __repr__(self):
        return (f"Discretization(N={self.N}, order={self.order}, tau={self.tau:.4g}, "
                f"jacobian={self.jacobian!r}, {self.problem!r})")
