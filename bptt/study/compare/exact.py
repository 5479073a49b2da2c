"""Exact derivatives of the comparison problems (lq5, chain), for the rows in which bptt gets
the same information as its peers: Crocoddyl's LQR action model and trajax's automatic
differentiation have exact Jacobians and Hessians; bptt's defaults are finite differences.

:func:`with_exact_derivatives` returns the problem with ``dynamics_jacobian``,
``running_cost_gradient`` and ``running_cost_hessian`` added (each checked against central
differences when the Problem is built); discretise it with ``jacobian="analytic"``.
"""

import numpy as np
from numba import njit

__all__ = ["with_exact_derivatives", "lq_gradient", "lq_hessian"]


@njit(cache=True)
def lq_gradient(x, u, t, p):
    # params of bptt.examples.linear_quadratic: [n, m, A, B, Q, R, S] (row-major), read in place
    n, m = x.size, u.size
    oq = 2 + n * n + n * m
    orr = oq + n * n
    out = np.empty(n + m)
    for r in range(n):
        acc = 0.0
        for c in range(n):
            acc += (p[oq + r * n + c] + p[oq + c * n + r]) * x[c]
        out[r] = acc
    for r in range(m):
        acc = 0.0
        for c in range(m):
            acc += (p[orr + r * m + c] + p[orr + c * m + r]) * u[c]
        out[n + r] = acc
    return out


@njit(cache=True)
def lq_hessian(x, u, t, p):
    n, m = x.size, u.size
    oq = 2 + n * n + n * m
    orr = oq + n * n
    H = np.zeros((n + m, n + m))
    for r in range(n):
        for c in range(n):
            H[r, c] = p[oq + r * n + c] + p[oq + c * n + r]
    for r in range(m):
        for c in range(m):
            H[n + r, n + c] = p[orr + r * m + c] + p[orr + c * m + r]
    return H


@njit(cache=True)
def _chain_jacobian(x, u, t, p):
    # d phi / d[x, u] of bptt.examples.oscillator_chain's dynamics
    nx = x.size
    n = nx // 2
    J = np.zeros((nx, nx + 2))
    for i in range(n):
        q, v = x[2 * i], x[2 * i + 1]
        J[2 * i, 2 * i + 1] = 1.0
        dq = -np.cos(q) - 0.2 * v * q
        if i > 0:
            s = 0.5 * (1.0 - np.tanh(x[2 * i - 2] - q) ** 2)
            J[2 * i + 1, 2 * i - 2] = s
            dq -= s
        if i < n - 1:
            s = 0.5 * (1.0 - np.tanh(x[2 * i + 2] - q) ** 2)
            J[2 * i + 1, 2 * i + 2] = s
            dq -= s
        J[2 * i + 1, 2 * i] = dq
        J[2 * i + 1, 2 * i + 1] = -0.1 * (1.0 + q * q)
    J[1, nx] = 1.0
    J[nx - 1, nx + 1] = np.exp(-0.1 * t)
    return J


@njit(cache=True)
def _chain_gradient(x, u, t, p):
    nx = x.size
    out = np.zeros(nx + 2)
    for i in range(0, nx, 2):
        out[i] = 2.0 * x[i]
    out[nx] = 0.02 * u[0]
    out[nx + 1] = 0.02 * u[1]
    return out


@njit(cache=True)
def _chain_hessian(x, u, t, p):
    nx = x.size
    H = np.zeros((nx + 2, nx + 2))
    for i in range(0, nx, 2):
        H[i, i] = 2.0
    H[nx, nx] = 0.02
    H[nx + 1, nx + 1] = 0.02
    return H


def with_exact_derivatives(name, problem):
    """``problem`` (lq5 or chain of the comparisons) with its exact derivatives added."""
    if name == "lq5":
        return problem.replace(running_cost_gradient=lq_gradient,
                               running_cost_hessian=lq_hessian)
    if name == "chain":
        return problem.replace(dynamics_jacobian=_chain_jacobian,
                               running_cost_gradient=_chain_gradient,
                               running_cost_hessian=_chain_hessian)
    raise ValueError(f"exact derivatives are written for lq5 and chain, got {name!r}")
