"""Helpers that serve the book's chapters and the tests, defined once.

Nothing here is part of the method: these are the independent references the
chapters and tests compare the package against (central differences of a
cost or of a model), and the baseline of the convergence study.
"""

from __future__ import annotations

import numpy as np

from ..differences import fd_gradient, fd_jacobian, max_rel

__all__ = ["fd_gradient", "fd_jacobian", "best_constant_eta", "max_rel", "quadratic_hessian",
           "reach"]


def best_constant_eta(disc, u0, trial_iter: int = 15, max_trials: int = 8):
    """A good constant rate for plain gradient descent, eq. (21), the baseline of claim 6.

    Starting from the automatic ``eta0`` of :func:`bptt.minimize` (the parabola
    fit of :func:`bptt.steps.initial_rate`): the largest rate on a 2x ladder for
    which a short run decreases J monotonically. Returns ``(eta, found)``;
    ``found`` is False if no tried rate was monotone.
    """
    from ..optimize import minimize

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


def reach(cost, times, J_best, rel, iterations=None):
    """``(iteration, time)`` of the first iterate whose cost is within ``rel`` of ``J_best``,
    ``J <= J_best + rel |J_best|`` (relative to ``|J_best|``, so negative costs too), or
    ``(None, None)``. ``iterations``: the solver's count per entry (default: the index)."""
    J = np.asarray(cost, float)
    hit = np.flatnonzero(J <= J_best + rel * abs(J_best))
    if not hit.size:
        return None, None
    k = hit[0]
    return int(k if iterations is None else np.asarray(iterations)[k]), float(np.asarray(times)[k])
