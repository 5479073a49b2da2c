"""Benchmark problems with known optima (the book's stand-in for the paper's ref. [18]).

Each builder returns a :class:`bptt.Problem`; reference answers are computed
independently of the optimiser (closed forms, Riccati equations).

- :func:`parallel_reactions`: Bryson & Ho's A -> B, A -> C; ``J* = -0.573545``
  with ``0 <= u <= 5``.
- :func:`catalyst_mixing`: Gunn & Thomas; ``J* = -0.0480557`` (bang–singular–bang).
- :func:`linear_quadratic`: any ``A, B, Q, R, S``; :func:`lq_discrete_optimum`
  (Euler, exact discrete Riccati) and :func:`lq_continuous_optimum` (Riccati ODE).
- :func:`oscillator_chain`: an 18-state, 2-control nonlinear system for benchmarks.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .problem import Problem

__all__ = ["parallel_reactions", "PARALLEL_REACTIONS_J", "PARALLEL_REACTIONS_U0",
           "catalyst_mixing", "CATALYST_J", "linear_quadratic", "lq_discrete_optimum",
           "lq_continuous_optimum", "oscillator_chain"]

#: optimum of -x2(1) with 0 <= u <= 5 (published values 0.57353–0.57354, see chapter 1)
PARALLEL_REACTIONS_J = -0.573545
#: optimal u(0) with the bound
PARALLEL_REACTIONS_U0 = 0.743542
#: optimum of catalyst mixing, as a cost to minimise: -(1 - x1(1) - x2(1))
CATALYST_J = -0.0480557


@njit(cache=True)
def _pr_dynamics(x, u, t, p):
    out = np.empty(2)
    out[0] = -(u[0] + 0.5 * u[0] * u[0]) * x[0]
    out[1] = u[0] * x[0]
    return out


@njit(cache=True)
def _pr_terminal(x, p):
    return -x[1]


@njit(cache=True)
def _box_u0(x, u, t, p):
    # p = [u_min, u_max]: g = [u - u_max, u_min - u] <= 0
    out = np.empty(2)
    out[0] = u[0] - p[1]
    out[1] = p[0] - u[0]
    return out


def parallel_reactions(u_max: float = 5.0, weight: float = 1e3) -> Problem:
    """Parallel reactions A -> B, A -> C; maximise x2(1), i.e. minimise ``-x2(1)``.

    ``0 <= u <= u_max`` enters as the inequality penalty of eq. (8) with
    weight ``weight``; ``u_max = inf`` drops it.
    """
    if np.isinf(u_max):
        return Problem(_pr_dynamics, [1.0, 0.0], 1.0, 1, terminal_cost=_pr_terminal)
    return Problem(_pr_dynamics, [1.0, 0.0], 1.0, 1, terminal_cost=_pr_terminal,
                   inequality=_box_u0, inequality_weight=weight, params=[0.0, u_max])


@njit(cache=True)
def _cat_dynamics(x, u, t, p):
    out = np.empty(2)
    out[0] = u[0] * (10.0 * x[1] - x[0])
    out[1] = u[0] * (x[0] - 10.0 * x[1]) - (1.0 - u[0]) * x[1]
    return out


@njit(cache=True)
def _cat_terminal(x, p):
    return x[0] + x[1] - 1.0


def catalyst_mixing(weight: float = 1e3) -> Problem:
    """Catalyst mixing (COPS); minimise ``x1(1) + x2(1) - 1`` with ``0 <= u <= 1``."""
    return Problem(_cat_dynamics, [1.0, 0.0], 1.0, 1, terminal_cost=_cat_terminal,
                   inequality=_box_u0, inequality_weight=weight, params=[0.0, 1.0])


# LQ: p = [n, m, A (n*n), B (n*m), Q (n*n), R (m*m), S (n*n)] row-major
@njit(cache=True)
def _lq_unpack(p):
    n = int(p[0])
    m = int(p[1])
    o = 2
    A = p[o:o + n * n].reshape(n, n)
    o += n * n
    B = p[o:o + n * m].reshape(n, m)
    o += n * m
    Q = p[o:o + n * n].reshape(n, n)
    o += n * n
    R = p[o:o + m * m].reshape(m, m)
    o += m * m
    S = p[o:o + n * n].reshape(n, n)
    return A, B, Q, R, S


@njit(cache=True)
def _quadratic_form(p, o, v):
    # v^T M v, M row-major at p[o:]: read in place (no views per call) and by loops (a
    # BLAS call costs more than the arithmetic at these sizes)
    k = v.size
    acc = 0.0
    for r in range(k):
        s = 0.0
        for c in range(k):
            s += p[o + r * k + c] * v[c]
        acc += v[r] * s
    return acc


@njit(cache=True)
def _lq_dynamics(x, u, t, p):
    n, m = x.size, u.size
    oa, ob = 2, 2 + n * n
    out = np.empty(n)
    for r in range(n):
        acc = 0.0
        for c in range(n):
            acc += p[oa + r * n + c] * x[c]
        for c in range(m):
            acc += p[ob + r * m + c] * u[c]
        out[r] = acc
    return out


@njit(cache=True)
def _lq_running(x, u, t, p):
    n, m = x.size, u.size
    oq = 2 + n * n + n * m
    return _quadratic_form(p, oq, x) + _quadratic_form(p, oq + n * n, u)


@njit(cache=True)
def _lq_terminal(x, p):
    n, m = x.size, int(p[1])
    return _quadratic_form(p, 2 + 2 * n * n + n * m + m * m, x)


@njit(cache=True)
def _lq_jacobian(x, u, t, p):
    n, m = x.size, u.size
    out = np.empty((n, n + m))
    for r in range(n):
        for c in range(n):
            out[r, c] = p[2 + r * n + c]
        for c in range(m):
            out[r, n + c] = p[2 + n * n + r * m + c]
    return out


def _lq_matrices(A, B, Q, R, S):
    A = np.atleast_2d(np.asarray(A, float))
    n = A.shape[0]
    B = np.asarray(B, float).reshape(n, -1)
    m = B.shape[1]
    Q = np.asarray(Q, float).reshape(n, n)
    R = np.asarray(R, float).reshape(m, m)
    S = np.zeros((n, n)) if S is None else np.asarray(S, float).reshape(n, n)
    return A, B, Q, R, S


def linear_quadratic(A, B, Q, R, S=None, x0=None, tf=1.0) -> Problem:
    """``dx/dt = A x + B u``, ``J = x(tf)^T S x(tf) + int (x^T Q x + u^T R u) dt``.

    Comes with the analytic Jacobian, so ``jacobian="analytic"`` works.
    """
    A, B, Q, R, S = _lq_matrices(A, B, Q, R, S)
    n, m = B.shape
    x0 = np.ones(n) if x0 is None else x0
    p = np.concatenate([[n, m], A.ravel(), B.ravel(), Q.ravel(), R.ravel(), S.ravel()])
    return Problem(_lq_dynamics, x0, tf, m, running_cost=_lq_running,
                   terminal_cost=_lq_terminal, params=p, dynamics_jacobian=_lq_jacobian)


def lq_matrices(problem: Problem):
    """``(A, B, Q, R, S)`` of a problem made by :func:`linear_quadratic`."""
    A, B, Q, R, S = _lq_unpack(problem.params)
    return A.copy(), B.copy(), Q.copy(), R.copy(), S.copy()


def lq_discrete_optimum(problem: Problem, N: int) -> float:
    """Exact optimum of the Euler-discretised LQ problem by the discrete Riccati recursion."""
    A, B, Q, R, S = lq_matrices(problem)
    tau = problem.tf / N
    Ad, Bd = np.eye(A.shape[0]) + tau * A, tau * B
    P = S.copy()
    for _ in range(N):
        K = np.linalg.solve(tau * R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        P = tau * Q + Ad.T @ P @ Ad - Ad.T @ P @ Bd @ K
    x0 = problem.x0
    return float(x0 @ P @ x0)


def lq_continuous_optimum(problem: Problem) -> float:
    """``J* = x0^T P(0) x0`` from the Riccati ODE, integrated backwards to 1e-12."""
    from scipy.integrate import solve_ivp
    A, B, Q, R, S = lq_matrices(problem)
    n = A.shape[0]
    Ri = np.linalg.inv(R)

    def rhs(t, pv):
        P = pv.reshape(n, n)
        return -(A.T @ P + P @ A + Q - P @ B @ Ri @ B.T @ P).ravel()

    sol = solve_ivp(rhs, (problem.tf, 0.0), S.ravel(), method="DOP853", rtol=1e-12,
                    atol=1e-14)
    P0 = sol.y[:, -1].reshape(n, n)
    x0 = problem.x0
    return float(x0 @ P0 @ x0)


@njit(cache=True)
def _chain_dynamics(x, u, t, p):
    # 9 nonlinear pendulums on a line, coupled by springs; controls at both ends
    n = x.size // 2
    out = np.empty(x.size)
    for i in range(n):
        q, v = x[2 * i], x[2 * i + 1]
        acc = -np.sin(q) - 0.1 * v * (1.0 + q * q)
        if i > 0:
            acc += 0.5 * np.tanh(x[2 * i - 2] - q)
        if i < n - 1:
            acc += 0.5 * np.tanh(x[2 * i + 2] - q)
        out[2 * i] = v
        out[2 * i + 1] = acc
    out[1] += u[0]
    out[2 * n - 1] += u[1] * np.exp(-0.1 * t)
    return out


@njit(cache=True)
def _chain_running(x, u, t, p):
    s = 0.01 * (u[0] * u[0] + u[1] * u[1])
    for i in range(0, x.size, 2):
        s += x[i] * x[i]
    return s


@njit(cache=True)
def _chain_terminal(x, p):
    return 10.0 * (x @ x)


def oscillator_chain(n_pendulums: int = 9, tf: float = 6.0) -> Problem:
    """A chain of coupled nonlinear pendulums: ``2 n_pendulums`` states, 2 controls.

    With the default 9 pendulums it has the vehicle's size (18 states, 2
    controls) and serves the speed benchmarks.
    """
    x0 = np.zeros(2 * n_pendulums)
    x0[::2] = np.linspace(0.5, -0.5, n_pendulums)
    return Problem(_chain_dynamics, x0, tf, 2, running_cost=_chain_running,
                   terminal_cost=_chain_terminal)
