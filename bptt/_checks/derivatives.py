"""Checks of the user's derivative callables against central differences
(:func:`check_derivatives`), at the probe points of :mod:`bptt._checks.probe`."""

from __future__ import annotations

import numpy as np

from .. import _kernels as K
from .probe import PROBE_U

#: derivative callable -> the callable it differentiates
_DERIVATIVE_OF = {"dynamics_jacobian": "dynamics", "running_cost_gradient": "running_cost",
                  "inequality_jacobian": "inequality", "equality_jacobian": "equality",
                  "running_cost_hessian": "running_cost_gradient"}
#: relative tolerance of the comparison with central differences (their error at the
#: probe points is ~1e-10 relative for smooth functions)
DERIVATIVE_RTOL = 1e-4


def _central(fn, x, u, t, p, j, h):
    n = x.size
    out = []
    for s in (1.0, -1.0):
        z = np.concatenate([x, u])
        z[j] = z[j] + s * h
        out.append(np.asarray(fn(z[:n].copy(), z[n:].copy(), t, p.copy()), dtype=np.float64))
        if s > 0:
            hp = z[j] - (x[j] if j < n else u[j - n])
        else:
            hm = (x[j] if j < n else u[j - n]) - z[j]
    return (out[0] - out[1]) / (hp + hm)


def check_derivatives(problem):
    """Compare each user derivative with central differences of the function it
    differentiates at the probe points; ValueError naming the callable, the entry and
    both values on a mismatch beyond :data:`DERIVATIVE_RTOL` (at two step sizes, so a
    kink next to a probe point is not taken for a wrong derivative)."""
    pr = problem
    n, m = pr.n_x, pr.n_u
    p = pr.params
    for deriv, base in _DERIVATIVE_OF.items():
        dfn, fn = getattr(pr, deriv), getattr(pr, base)
        if dfn is None or fn is None:
            continue
        for t in (0.0, 0.5 * pr.tf, pr.tf):
            x, u = pr.x0.copy(), np.full(m, PROBE_U[t > 0])
            try:
                D = np.asarray(dfn(x.copy(), u.copy(), t, p.copy()), dtype=np.float64)
                f0 = np.asarray(fn(x.copy(), u.copy(), t, p.copy()), dtype=np.float64)
            except Exception:   # noqa: BLE001 - the probe reports raising callables
                continue
            if not (np.all(np.isfinite(D)) and np.all(np.isfinite(f0))):
                continue
            D = D.reshape(-1, n + m)
            z = np.concatenate([x, u])
            for j in range(n + m):
                scale = max(1.0, abs(z[j]))
                cols = [_central(fn, x, u, t, p, j, h * scale).ravel()
                        for h in (K.H_CENTRAL, 1e-3 * K.H_CENTRAL ** 0.5)]
                ref = np.maximum(1.0, np.maximum(np.abs(D[:, j]), np.abs(cols[0])))
                ref = np.maximum(ref, np.abs(f0.ravel()) / scale)
                bad = np.all([np.abs(D[:, j] - c) > DERIVATIVE_RTOL * ref for c in cols],
                             axis=0)
                if np.any(bad):
                    r = int(np.flatnonzero(bad)[0])
                    var = f"x[{j}]" if j < n else f"u[{j - n}]"
                    entry = f"[{j}]" if deriv == "running_cost_gradient" else f"[{r}, {j}]"
                    of = base if deriv == "running_cost_gradient" else f"{base}[{r}]"
                    raise ValueError(
                        f"{deriv}{entry} = {D[r, j]:.9g} at the probe point x = x0, "
                        f"u = {PROBE_U[t > 0]:g}, t = {t:g}, but central differences of "
                        f"{base} give d {of} / d {var} = {cols[0][r]:.9g}: the derivative "
                        "is wrong (or pass check_derivatives=False to skip this check)")

    _check_param_derivatives(pr)


#: derivative with respect to p -> the callable it differentiates
_PARAM_DERIVATIVE_OF = {"dynamics_param_jacobian": "dynamics",
                        "running_cost_param_gradient": "running_cost",
                        "terminal_cost_param_gradient": "terminal_cost"}


def _central_p(fn, args, j, h):
    """Central difference of ``fn(*args[:-1], p)`` with respect to ``p[j]``."""
    *head, p = args
    out, steps = [], []
    for s in (1.0, -1.0):
        q = p.copy()
        q[j] = p[j] + s * h
        steps.append(abs(q[j] - p[j]))
        out.append(np.asarray(fn(*[a.copy() if isinstance(a, np.ndarray) else a
                                   for a in head], q), dtype=np.float64).ravel())
    return (out[0] - out[1]) / (steps[0] + steps[1])


def _check_param_derivatives(pr):
    """The derivatives with respect to ``p`` against central differences in ``p``, at
    the probe points (the terminal ones at ``x0``), as :func:`check_derivatives`."""
    p = pr.params
    for deriv, base in _PARAM_DERIVATIVE_OF.items():
        dfn, fn = getattr(pr, deriv), getattr(pr, base)
        if dfn is None or fn is None:
            continue
        two = base == "terminal_cost"
        for t in ((0.0,) if two else (0.0, 0.5 * pr.tf, pr.tf)):
            u = np.full(pr.n_u, PROBE_U[t > 0])
            args = (pr.x0.copy(), p.copy()) if two else (pr.x0.copy(), u, t, p.copy())
            try:
                D = np.asarray(dfn(*[a.copy() if isinstance(a, np.ndarray) else a
                                     for a in args]), dtype=np.float64)
                f0 = np.asarray(fn(*[a.copy() if isinstance(a, np.ndarray) else a
                                     for a in args]), dtype=np.float64).ravel()
            except Exception:   # noqa: BLE001 - the probe reports raising callables
                continue
            if not (np.all(np.isfinite(D)) and np.all(np.isfinite(f0))):
                continue
            cols_of = pr.param_derivative_columns
            D = D.reshape(-1, cols_of.size)
            for c, j in enumerate(cols_of):
                scale = max(1.0, abs(p[j]))
                cols = [_central_p(fn, args, j, h * scale)
                        for h in (K.H_CENTRAL, 1e-3 * K.H_CENTRAL ** 0.5)]
                ref = np.maximum(1.0, np.maximum(np.abs(D[:, c]), np.abs(cols[0])))
                ref = np.maximum(ref, np.abs(f0) / scale)
                bad = np.all([np.abs(D[:, c] - col) > DERIVATIVE_RTOL * ref for col in cols],
                             axis=0)
                if np.any(bad):
                    r = int(np.flatnonzero(bad)[0])
                    entry = f"[{c}]" if D.shape[0] == 1 and deriv != "dynamics_param_jacobian" \
                        else f"[{r}, {c}]"
                    where = "x = x0" if two else f"x = x0, u = {PROBE_U[t > 0]:g}, t = {t:g}"
                    raise ValueError(
                        f"{deriv}{entry} = {D[r, c]:.9g} at the probe point {where}, but "
                        f"central differences of {base} give d {base} / d p[{j}] = "
                        f"{cols[0][r]:.9g}: the derivative is wrong (or pass "
                        "check_derivatives=False to skip this check)")
