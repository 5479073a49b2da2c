"""Central differences: the independent references for derivatives.

Used by the vehicle's step-stability check (:func:`bptt.vehicle.step_stability`) and,
through :mod:`bptt.study.book`, by the chapters and tests, which compare the exact
BPTT gradient, eqs. (22)-(36), and the exact Jacobians against them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fd_gradient", "fd_jacobian", "max_rel"]


def fd_gradient(fun, u, h: float = 1e-6) -> np.ndarray:
    """Central differences of a scalar function of an array: an independent reference
    for the BPTT gradient (one pair of full cost evaluations per entry)."""
    u = np.array(u, dtype=float)
    G = np.empty_like(u)
    for idx in np.ndindex(u.shape):
        up, um = u.copy(), u.copy()
        up[idx] += h
        um[idx] -= h
        G[idx] = (fun(up) - fun(um)) / (up[idx] - um[idx])
    return G


def fd_jacobian(fn, x, u, t, p, h: float = 1e-6) -> np.ndarray:
    """``[d fn/dx, d fn/du]`` of ``fn(x, u, t, p)`` by central differences, shape
    ``(n_out, n_x + n_u)``; steps ``h max(1, |v|)`` (the basic Jacobians of eq. (36))."""
    x = np.array(x, dtype=float)
    u = np.array(u, dtype=float)
    cols = []
    for v in (x, u):
        for j in range(v.size):
            v0 = v[j]
            hj = h * max(1.0, abs(v0))
            v[j] = v0 + hj
            fp = np.array(fn(x, u, t, p))
            v[j] = v0 - hj
            fm = np.array(fn(x, u, t, p))
            v[j] = v0
            cols.append((fp - fm) / (2.0 * hj))
    return np.column_stack(cols)


def max_rel(a, b) -> float:
    """``max|a - b| / max|b|``."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
