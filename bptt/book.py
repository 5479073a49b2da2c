"""Helpers that serve the book's chapters and the tests, defined once.

Nothing here is part of the method: these are the independent references the
chapters and tests compare the package against (central differences of a
cost or of a model), and the baseline of the convergence study.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fd_gradient", "fd_jacobian", "best_constant_eta", "max_rel", "quadratic_hessian"]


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


def best_constant_eta(disc, u0, trial_iter: int = 15, max_trials: int = 8):
    """A good constant rate for plain gradient descent, eq. (21), the baseline of claim 6.

    Starting from the automatic ``eta0`` of :func:`bptt.minimize` (the parabola
    fit of :func:`bptt.steps.initial_rate`): the largest rate on a 2x ladder for
    which a short run decreases J monotonically. Returns ``(eta, found)``;
    ``found`` is False if no tried rate was monotone.
    """
    from .optimize import minimize

    eta = minimize(disc, u0, method="gd", max_iter=0).eta0

    def monotone(e):
        r = minimize(disc, u0, method="gd", step="constant", eta0=e, max_iter=trial_iter)
        return r.success and bool(np.all(np.diff(r.history["cost"]) <= 0.0))

    if monotone(eta):
        for _ in range(max_trials):
            if not monotone(2.0 * eta):
                break
            eta *= 2.0
        return eta, True
    for _ in range(max_trials):
        eta *= 0.5
        if monotone(eta):
            return eta, True
    return eta, False


def quadratic_hessian(disc):
    """Hessian ``H`` (symmetrised) and gradient ``g0`` at ``u = 0`` of a discrete cost
    that is quadratic in ``u`` (an LQ problem), column by column from BPTT gradients:
    ``H e_j = g(e_j) - g(0)`` exactly, so its stationary point solves ``H u = -g0``.
    Single-control problems only (``n_u = 1``)."""
    if disc.n_u != 1:
        raise ValueError(f"disc must have one control, got n_u = {disc.n_u}")
    N = disc.N
    g0 = disc.gradient(np.zeros((N, 1)))[:, 0]
    H = np.column_stack([disc.gradient(np.eye(N)[j][:, None])[:, 0] - g0 for j in range(N)])
    return 0.5 * (H + H.T), g0
