"""The per-step box QP of control-limited DDP (Tassa, Mansard & Todorov, ICRA 2014).

In the backward sweep of :mod:`bptt.ilqr` with control bounds ``lo <= u <= hi``
the feed-forward step at each grid point solves

    min_d  0.5 d^T H d + q^T d   subject to   lo - u(i) <= d <= hi - u(i),

``H = Q~_uu`` (positive definite, regularised), ``q = Q_u``. A projected-Newton
method (Bertsekas 1982) does it: at the current point the *clamped* set holds
the entries on a bound whose gradient pushes outward; a Newton step on the free
entries only, projected onto the box with a backtracking (Armijo) search, and
repeat until a full, unprojected Newton step leaves the clamped set unchanged
(then the point is the exact minimiser on its face and satisfies the KKT
conditions). Warm-started from the previous sweep's feed-forward it usually
takes one or two Newton steps.

The feedback gains live on the free subspace only: ``K_f = -H_ff^-1 Q_ux,f``
and the clamped rows of ``K`` are zero (a clamped control stays on its bound
for small state deviations). :func:`solve` leaves the Cholesky factor of
``H_ff`` for that.

Everything is compiled, with no allocation per call: the caller passes the
scratch of :func:`scratch` once per sweep.
"""

import numpy as np
from numba import njit

#: Newton steps of one QP before giving up (each at most halves the distance to the face)
MAX_NEWTON = 100
_MAX_HALVINGS = 40
_ARMIJO = 0.1


@njit(cache=True)
def scratch(m):
    """Work arrays of :func:`solve` for ``m`` controls: ``(idx, free, L, grad, step, trial)``."""
    return (np.empty(m, np.int64), np.empty(m, np.bool_), np.zeros((m, m)), np.empty(m),
            np.empty(m), np.empty(m))


@njit(inline="always")
def _value(H, q, d):
    m = d.size
    v = 0.0
    for r in range(m):
        acc = 0.5 * H[r, r] * d[r]
        for c in range(r):
            acc += H[r, c] * d[c]
        v += d[r] * (acc + q[r])
    return v


@njit
def _gradient(H, q, d, grad):
    m = d.size
    for r in range(m):
        acc = q[r]
        for c in range(m):
            acc += H[r, c] * d[c]
        grad[r] = acc


@njit
def _free_set(d, lo, hi, grad, free, idx):
    """Mark the free entries (not on a bound with the gradient pushing outward); their
    count, their indices in ``idx[:nf]``."""
    nf = 0
    for j in range(d.size):
        clamped = (d[j] <= lo[j] and grad[j] > 0.0) or (d[j] >= hi[j] and grad[j] < 0.0)
        free[j] = not clamped
        if not clamped:
            idx[nf] = j
            nf += 1
    return nf


@njit
def factor_free(H, idx, nf, L):
    """Cholesky ``H_ff = L L^T`` of the free block (rows/columns ``idx[:nf]``) into
    ``L[:nf, :nf]``; False unless numerically positive definite."""
    for a in range(nf):
        for c in range(a + 1):
            s = H[idx[a], idx[c]]
            for k in range(c):
                s -= L[a, k] * L[c, k]
            if a == c:
                if not (s > 0.0 and np.isfinite(s)):
                    return False
                L[a, a] = np.sqrt(s)
            else:
                L[a, c] = s / L[c, c]
    return True


@njit
def solve_free(L, nf, y):
    """``y[:nf] <- H_ff^-1 y[:nf]`` with the factor of :func:`factor_free`."""
    for a in range(nf):
        s = y[a]
        for k in range(a):
            s -= L[a, k] * y[k]
        y[a] = s / L[a, a]
    for a in range(nf - 1, -1, -1):
        s = y[a]
        for k in range(a + 1, nf):
            s -= L[k, a] * y[k]
        y[a] = s / L[a, a]


@njit(cache=True)
def solve(H, q, lo, hi, d, idx, free, L, grad, step, trial):
    """Box QP ``min 0.5 d^T H d + q^T d``, ``lo <= d <= hi``, by projected Newton.

    ``d`` holds the warm start on entry (projected onto the box first) and the
    solution on exit. ``H`` must be symmetric; its free blocks positive
    definite. On return ``free`` marks the free entries, ``idx[:nf]`` lists them
    and ``L[:nf, :nf]`` is the Cholesky factor of ``H_ff`` at the solution.
    Returns ``nf`` (0: every entry clamped), or -1 if a free block is not
    positive definite, -2 if ``MAX_NEWTON`` steps did not settle the clamped set.
    """
    m = d.size
    for j in range(m):
        d[j] = min(max(d[j], lo[j]), hi[j])
    value = _value(H, q, d)
    settled = False
    for it in range(MAX_NEWTON + 1):
        _gradient(H, q, d, grad)
        nf = _free_set(d, lo, hi, grad, free, idx)
        if nf == 0:
            return 0
        if not factor_free(H, idx, nf, L):
            return -1
        if settled:
            return nf
        if it == MAX_NEWTON:
            return -2
        # Newton step on the free entries, zero on the clamped ones
        for a in range(nf):
            step[a] = -grad[idx[a]]
        solve_free(L, nf, step)
        gs = 0.0
        for a in range(nf):
            gs += grad[idx[a]] * step[a]
        if not gs < 0.0:
            # no descent left on this face (zero free gradient): the point is optimal
            return nf
        alpha = 1.0
        accepted = False
        for _ in range(_MAX_HALVINGS):
            projected = False
            for j in range(m):
                trial[j] = d[j]
            for a in range(nf):
                j = idx[a]
                v = d[j] + alpha * step[a]
                if v < lo[j]:
                    v, projected = lo[j], True
                elif v > hi[j]:
                    v, projected = hi[j], True
                trial[j] = v
            dec = 0.0
            for a in range(nf):
                j = idx[a]
                dec += grad[j] * (trial[j] - d[j])
            vt = _value(H, q, trial)
            if vt <= value + _ARMIJO * dec:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            # the decrease is below round-off: the point is optimal to working precision
            return nf
        for j in range(m):
            d[j] = trial[j]
        value = vt
        # a full step that stayed inside the box lands on the face's minimiser: one more
        # gradient decides whether the clamped set is final
        settled = alpha == 1.0 and not projected
        if settled:
            _gradient(H, q, d, grad)
            for j in range(m):
                was_free = free[j]
                clamped = (d[j] <= lo[j] and grad[j] > 0.0) or (d[j] >= hi[j] and grad[j] < 0.0)
                if was_free == clamped:
                    settled = False
                    break
    return -2
