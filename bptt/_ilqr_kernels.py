"""Compiled kernels of the second-order sweep (:mod:`bptt.ilqr`).

Same conventions as :mod:`bptt._kernels`: explicit signatures in which the
user's callables are numba first-class function types, so everything is
compiled once and loaded from numba's disk cache afterwards. The basic
Jacobians come in as the augmented arrays of
:meth:`Discretization.jacobians`, eq. (36): ``XJ`` (N, n+1, n+1) and ``UJ``
(N, n+1, m), rows ``[phi; F]``; row ``n`` is the cost state's (the gradient of
the penalised running cost ``F``), column ``n`` of ``XJ`` is zero.

Derivative variables are ``z = [x; u]`` (``nv = n + m`` entries). Second
derivatives of scalar functions are forward second differences with steps
``h_j = eps^(1/4) max(1, |z_j|)``: exact up to round-off (~1e-8 relative) for
quadratic functions, O(h) otherwise. That only turns Newton-type
convergence from quadratic into fast linear; the gradient (and so the fixed
point) stays the adjoint's.
"""

import numpy as np
from numba import njit, prange, types

from . import _boxqp
from ._kernels import failed_at, slope_at
from ._signatures import (FINAL_FN, JACOBIAN_FN, MAT, SCALAR_FN, TERMINAL_FN, VEC, VECTOR_FN,
                          float64, int64)

_EPS = np.finfo(np.float64).eps
_H_JAC = np.sqrt(_EPS)          # first differences (penalty Jacobians)
_H_HESS = _EPS ** 0.25          # second differences
_T3 = float64[:, :, ::1]
#: parameters and weights: read-only accepted (a Problem's arrays are read-only)
RVEC = types.Array(float64, 1, "C", readonly=True)


@njit(inline="always")
def _call(fn, z, n, t, p, xc, uc):
    """``fn(x, u, t, p)`` with ``z = [x; u]`` copied into the scratch ``xc, uc``: a callable
    never receives (and cannot change, or alias in its result) the stencil point ``z``
    that is perturbed afterwards, nor a row of the caller's arrays (as in _kernels)."""
    for r in range(n):
        xc[r] = z[r]
    for r in range(uc.size):
        uc[r] = z[n + r]
    return fn(xc, uc, t, p)


@njit(inline="always")
def _call_x(fn, x, p, xc):
    """``fn(x, p)`` on a fresh copy ``xc`` of ``x``."""
    for r in range(x.size):
        xc[r] = x[r]
    return fn(xc, p)


@njit(inline="always")
def _forward_step(z, j):
    """Bump ``z[j]`` by the first-difference step ``sqrt(eps) max(1, |z_j|)``; returns the
    old value (to restore) and the representable step ``(z_j + h) - z_j``."""
    v = z[j]
    z[j] = v + _H_JAC * max(1.0, abs(v))
    return v, z[j] - v


@njit
def _stencil(z, scale_h, ia, ib, ha, hb):
    """Points of the forward second-difference stencil around ``z``.

    Point ``s`` is ``z + ha[s] e_ia[s] + hb[s] e_ib[s]``: ``s = 0`` is ``z``,
    ``1..nv`` the single steps, then the pairs ``j <= k``. A zero step leaves
    the entry bitwise unchanged, so the evaluators need no branches (which
    keeps their calls of the user functions cheap). Steps are representable,
    ``h = (z + h) - z``.
    """
    nv = z.size
    ia[0] = ib[0] = 0
    ha[0] = hb[0] = 0.0
    s = 1 + nv
    for j in range(nv):
        v = z[j]
        h = (v + scale_h * max(1.0, abs(v))) - v
        ia[1 + j], ha[1 + j], ib[1 + j], hb[1 + j] = j, h, 0, 0.0
    for j in range(nv):
        for k in range(j, nv):
            ia[s], ha[s], ib[s], hb[s] = j, ha[1 + j], k, ha[1 + k]
            s += 1


@njit(inline="always")
def _bump(z, ia, ib, ha, hb, s):
    a, b = ia[s], ib[s]
    va = z[a]
    z[a] = va + ha[s]
    vb = z[b]
    z[b] = vb + hb[s]
    return va, vb


@njit(inline="always")
def _unbump(z, ia, ib, s, va, vb):
    z[ib[s]] = vb
    z[ia[s]] = va


@njit
def _values_F0(F0, z, n, t, p, ia, ib, ha, hb, vals):
    xc, uc = np.empty(n), np.empty(z.size - n)
    for s in range(vals.size):
        va, vb = _bump(z, ia, ib, ha, hb, s)
        vals[s] = _call(F0, z, n, t, p, xc, uc)
        _unbump(z, ia, ib, s, va, vb)


@njit
def _values_w_phi(phi, w, z, n, t, p, ia, ib, ha, hb, vals):
    xc, uc = np.empty(n), np.empty(z.size - n)
    for s in range(vals.size):
        va, vb = _bump(z, ia, ib, ha, hb, s)
        d = _call(phi, z, n, t, p, xc, uc)
        _unbump(z, ia, ib, s, va, vb)
        if d.size != n:
            raise ValueError("dynamics returned an array of the wrong length")
        acc = 0.0
        for r in range(n):
            acc += w[r] * d[r]
        vals[s] = acc


@njit
def _values_Phi0(Phi0, x, p, ia, ib, ha, hb, vals):
    xc = np.empty(x.size)
    for s in range(vals.size):
        va, vb = _bump(x, ia, ib, ha, hb, s)
        vals[s] = _call_x(Phi0, x, p, xc)
        _unbump(x, ia, ib, s, va, vb)


@njit
def _add_hessian(vals, ha, nv, scale, H):
    """``H += scale * (forward second differences of the stencil values)``."""
    s = 1 + nv
    f0 = vals[0]
    for j in range(nv):
        for k in range(j, nv):
            val = scale * ((vals[s] - vals[1 + j]) - (vals[1 + k] - f0)) / (ha[1 + j] * ha[1 + k])
            H[j, k] += val
            if k != j:
                H[k, j] += val
            s += 1


@njit
def _add_jacobian_hessian(jac, w, z, n, t, p, scale, row0, H):
    """``H += scale sym(d/dz (w . phi_z))``: the Hessian of ``w . phi`` by forward
    differences of the exact dynamics Jacobian ``jac`` (n x nv), ``1 + nv`` Jacobian
    calls instead of the ``O(nv^2)`` dynamics calls of second differences, error
    ``O(sqrt(eps))`` relative."""
    nv = z.size
    xc, uc = np.empty(n), np.empty(nv - n)
    J = _call(jac, z, n, t, p, xc, uc)
    if J.shape[0] != n or J.shape[1] != nv:
        raise ValueError("dynamics_jacobian returned an array of the wrong shape")
    for c in range(nv):
        acc = 0.0
        for r in range(n):
            acc += w[r] * J[r, c]
        row0[c] = acc
    for j in range(nv):
        v, hh = _forward_step(z, j)
        Jj = _call(jac, z, n, t, p, xc, uc)
        z[j] = v
        if Jj.shape[0] != n or Jj.shape[1] != nv:
            raise ValueError("dynamics_jacobian returned an array of the wrong shape")
        s = 0.5 * scale / hh
        for c in range(nv):
            acc = 0.0
            for r in range(n):
                acc += w[r] * Jj[r, c]
            d = s * (acc - row0[c])
            H[j, c] += d
            H[c, j] += d


@njit
def _add_dynamics_hessian(phi, jac, has_jac, w, z, n, t, p, scale, row0, ia, ib, ha, hb, vals,
                          H):
    """``H += scale (w . phi)_zz``: from the exact Jacobian when there is one
    (:func:`_add_jacobian_hessian`), else by second differences of ``w . phi``."""
    if has_jac:
        _add_jacobian_hessian(jac, w, z, n, t, p, scale, row0, H)
    else:
        _stencil(z, _H_HESS, ia, ib, ha, hb)
        _values_w_phi(phi, w, z, n, t, p, ia, ib, ha, hb, vals)
        _add_hessian(vals, ha, z.size, scale, H)


#: how :func:`stage_hessians` gets the second derivatives of ``F0``
HESS_DIFF2, HESS_GRAD_DIFF, HESS_EXACT = 0, 1, 2
#: bits of ``cmode``: the exact Jacobian of the inequalities, of the equalities
CMODE_G, CMODE_H = 1, 2


@njit
def _add_gradient_hessian(dF0, z, n, t, p, g0, scale, H):
    """``H += scale sym(forward differences of the gradient dF0)``: ``1 + nv`` gradient
    calls instead of the ``O(nv^2)`` cost calls of second differences, error
    ``O(sqrt(eps))`` relative as the Jacobians of eq. (36)."""
    nv = z.size
    xc, uc = np.empty(n), np.empty(nv - n)
    g = _call(dF0, z, n, t, p, xc, uc)
    if g.size != nv:
        raise ValueError("running_cost_gradient returned an array of the wrong length")
    g0[:] = g
    for j in range(nv):
        v, hh = _forward_step(z, j)
        g = _call(dF0, z, n, t, p, xc, uc)
        z[j] = v
        if g.size != nv:
            raise ValueError("running_cost_gradient returned an array of the wrong length")
        w = 0.5 * scale / hh
        for r in range(nv):
            d = w * (g[r] - g0[r])
            H[r, j] += d
            H[j, r] += d


@njit
def _add_exact_hessian(d2F0, z, n, t, p, scale, H):
    """``H += scale sym(d2F0(x, u, t))``, the user's Hessian (shape-checked)."""
    nv = z.size
    Hu = _call(d2F0, z, n, t, p, np.empty(n), np.empty(nv - n))
    if Hu.shape[0] != nv or Hu.shape[1] != nv:
        raise ValueError("running_cost_hessian returned an array of the wrong shape")
    for r in range(nv):
        for c in range(nv):
            H[r, c] += 0.5 * scale * (Hu[r, c] + Hu[c, r])


@njit(inline="always")
def _owned(c, out):
    """Copy a constraint's values into the kernel's own ``out`` (length-checked)."""
    if c.size != out.size:
        raise ValueError("a constraint callable returned an array of the wrong length")
    for k in range(c.size):
        out[k] = c[k]


@njit(inline="always")
def _check_length(c0, cj, Jc):
    if c0.size != Jc.shape[0] or cj.size != Jc.shape[0]:
        raise ValueError("a constraint callable returned an array of the wrong length")


@njit
def _jacobian_vec(c, z, n, t, p, c0, Jc):
    """Forward-difference Jacobian (n_c x nv) of a penalty vector ``c(x, u, t)``."""
    xc, uc = np.empty(n), np.empty(z.size - n)
    for j in range(z.size):
        v, hh = _forward_step(z, j)
        cj = _call(c, z, n, t, p, xc, uc)
        z[j] = v
        _check_length(c0, cj, Jc)
        for k in range(c0.size):
            Jc[k, j] = (cj[k] - c0[k]) / hh


@njit
def _jacobian_final(b, x, p, c0, Jc):
    """Forward-difference Jacobian (n_b x n) of the final conditions ``b(x)``."""
    xc = np.empty(x.size)
    for j in range(x.size):
        v, hh = _forward_step(x, j)
        cj = _call_x(b, x, p, xc)
        x[j] = v
        _check_length(c0, cj, Jc)
        for k in range(c0.size):
            Jc[k, j] = (cj[k] - c0[k]) / hh


@njit
def _add_gauss_newton(c0, Jc, wc, active_only, scale, H):
    """``H += scale sum_k 2 w_k grad(c_k) grad(c_k)^T`` for penalty terms ``w_k c_k^2``
    (with ``active_only`` over ``c_k >= 0`` only, the H+ of eq. (10)): the
    Gauss–Newton part of their Hessian, ``2 w c c_zz`` dropped."""
    nv = Jc.shape[1]
    for k in range(c0.size):
        if active_only and c0[k] < 0.0:
            continue
        wk = 2.0 * scale * wc[k]
        for j in range(nv):
            a = wk * Jc[k, j]
            for l in range(nv):
                H[j, l] += a * Jc[k, l]


@njit(inline="always")
def _finite(M):
    for v in M.ravel():
        if not np.isfinite(v):
            return False
    return True


@njit
def _stencil_arrays(nv):
    S = 1 + nv + nv * (nv + 1) // 2
    return (np.empty(S, np.int64), np.empty(S, np.int64), np.empty(S), np.empty(S),
            np.empty(S))


@njit
def _penalty_jacobian(c, dc, exact, z, n, t, p, c0, Jc):
    """``Jc = [dc/dx, dc/du]`` (n_c x nv) of a penalty vector at ``z``: the user's exact
    Jacobian ``dc`` when ``exact`` (shape-checked), else forward differences of ``c``."""
    if not exact:
        _jacobian_vec(c, z, n, t, p, c0, Jc)
        return
    J = _call(dc, z, n, t, p, np.empty(n), np.empty(z.size - n))
    if J.shape[0] != Jc.shape[0] or J.shape[1] != Jc.shape[1]:
        raise ValueError("a constraint Jacobian returned an array of the wrong shape")
    Jc[:, :] = J


@njit
def _stage_point(F0, g, h, dF0, d2F0, dg, dh, hmode, cmode, wg, wh, p, has_F0, tau, i, Xs,
                 U, scratch, Hi, G0i, GZi):
    """The stage model at step ``i`` into ``Hi``, ``G0i``, ``GZi`` (see
    :func:`stage_hessians`); ``cmode``: bit 1 the inequalities' exact Jacobian ``dg``,
    bit 2 the equalities' ``dh``; ``scratch`` as made in :func:`_stage_range`."""
    z, xc, uc, ia, ib, ha, hb, vals, Jh, ch, cg, g0 = scratch
    n = Xs.shape[1]
    t = i * tau
    z[:n] = Xs[i]
    z[n:] = U[i]
    Hi[:, :] = 0.0
    if has_F0:
        if hmode == HESS_EXACT:
            _add_exact_hessian(d2F0, z, n, t, p, tau, Hi)
        elif hmode == HESS_GRAD_DIFF:
            _add_gradient_hessian(dF0, z, n, t, p, g0, tau, Hi)
        else:
            _stencil(z, _H_HESS, ia, ib, ha, hb)
            _values_F0(F0, z, n, t, p, ia, ib, ha, hb, vals)
            _add_hessian(vals, ha, z.size, tau, Hi)
    if wh.size:
        _owned(_call(h, z, n, t, p, xc, uc), ch)
        _penalty_jacobian(h, dh, cmode & 2, z, n, t, p, ch, Jh)
        _add_gauss_newton(ch, Jh, wh, False, tau, Hi)
    if wg.size:
        _owned(_call(g, z, n, t, p, xc, uc), cg)
        _penalty_jacobian(g, dg, cmode & 1, z, n, t, p, cg, GZi)
        _add_gauss_newton(cg, GZi, wg, True, tau, Hi)
        G0i[:] = cg


@njit
def _stage_range(F0, g, h, dF0, d2F0, dg, dh, hmode, cmode, wg, wh, p_in, has_F0, tau, Xs, U,
                 XJ, UJ, HZ, G0, GZ, lo, hi, status, catch):
    """Steps ``lo..hi-1`` of :func:`stage_hessians` with their own scratch and copy of
    ``p``. ``status[i]``: 1 where a callable raised (only with ``catch``; else the
    exception propagates), 2 where the model or ``XJ[i], UJ[i]`` is not finite."""
    if hi <= lo:
        return
    m = U.shape[1]
    n = Xs.shape[1]
    nv = n + m
    p = p_in.copy()              # the callables get a private copy, as in _kernels
    ia, ib, ha, hb, vals = _stencil_arrays(nv if hmode == HESS_DIFF2 else 0)
    # constraint values are owned (ch, cg): a result may alias the scratch
    scratch = (np.empty(nv), np.empty(n), np.empty(m), ia, ib, ha, hb, vals,
               np.empty((wh.size, nv)), np.empty(wh.size), np.empty(wg.size), np.empty(nv))
    for i in range(lo, hi):
        status[i] = 0
        if catch:
            try:
                _stage_point(F0, g, h, dF0, d2F0, dg, dh, hmode, cmode, wg, wh, p, has_F0,
                             tau, i, Xs, U, scratch, HZ[i], G0[i], GZ[i])
            except Exception:  # the caller replays the step serially for the message
                status[i] = 1
                continue
        else:
            _stage_point(F0, g, h, dF0, d2F0, dg, dh, hmode, cmode, wg, wh, p, has_F0, tau,
                         i, Xs, U, scratch, HZ[i], G0[i], GZ[i])
        if not (_finite(XJ[i]) and _finite(UJ[i]) and _finite(HZ[i])):
            status[i] = 2
            if not catch:
                return


_STAGE_SIG = (SCALAR_FN, VECTOR_FN, VECTOR_FN, VECTOR_FN, JACOBIAN_FN, JACOBIAN_FN,
              JACOBIAN_FN, int64, int64, RVEC, RVEC, RVEC, int64, float64, MAT, MAT, _T3, _T3,
              _T3, MAT, _T3)


@njit(int64(*_STAGE_SIG), cache=True)
def stage_hessians(F0, g, h, dF0, d2F0, dg, dh, hmode, cmode, wg, wh, p_in, has_F0, tau, Xs,
                   U, XJ, UJ, HZ, G0, GZ):
    """Hessians ``HZ[i]`` (nv x nv) of the stage costs ``tau F`` along a trajectory (``k = 1``).

    ``tau (F0_zz + 2 K_h h_z^T h_z + 2 K_g g_z^T g_z [g >= 0])``: the plain
    running cost by ``hmode``: the user's ``d2F0`` (:data:`HESS_EXACT`), forward
    differences of the user's gradient ``dF0`` (:data:`HESS_GRAD_DIFF`) or second
    differences of ``F0`` (:data:`HESS_DIFF2`); the penalties of eq. (8) by their
    Gauss–Newton terms, with the constraints' exact Jacobians where ``cmode`` says
    (bit 1: ``dg``, bit 2: ``dh``), else their forward differences. The
    inequalities and their Jacobians go to ``G0[i]`` (n_g) and ``GZ[i]``
    (n_g x nv) for the active-set prediction of :func:`riccati`. Returns -1, or
    the first step at which these or the basic Jacobians ``XJ[i], UJ[i]`` are not
    finite. Serial: a callable's exception propagates with its message
    (:func:`stage_hessians_parallel` is the fast path).
    """
    N = U.shape[0]
    status = np.zeros(N, np.int64)
    _stage_range(F0, g, h, dF0, d2F0, dg, dh, hmode, cmode, wg, wh, p_in, has_F0, tau, Xs, U,
                 XJ, UJ, HZ, G0, GZ, 0, N, status, False)
    for i in range(N):
        if status[i]:
            return i
    return -1


@njit(types.void(*_STAGE_SIG, types.Array(int64, 1, "C"), int64), parallel=True, cache=True)
def stage_hessians_parallel(F0, g, h, dF0, d2F0, dg, dh, hmode, cmode, wg, wh, p_in, has_F0,
                            tau, Xs, U, XJ, UJ, HZ, G0, GZ, status, workers):
    """:func:`stage_hessians` on ``workers`` contiguous blocks of steps in parallel;
    ``status[i]`` 1 where a callable raised (replay with :func:`stage_hessians` for the
    message), 2 where not finite, else 0."""
    N = U.shape[0]
    for w in prange(workers):
        _stage_range(F0, g, h, dF0, d2F0, dg, dh, hmode, cmode, wg, wh, p_in, has_F0, tau,
                     Xs, U, XJ, UJ, HZ, G0, GZ, (w * N) // workers, ((w + 1) * N) // workers,
                     status, True)


@njit(int64(TERMINAL_FN, FINAL_FN, RVEC, RVEC, int64, VEC, MAT), cache=True)
def terminal_hessian(Phi0, b, wb, p_in, has_Phi0, x, H):
    """Hessian (n x n) of the penalised terminal cost ``Phi`` of eq. (9): ``Phi0_xx``
    by differences plus the Gauss–Newton term ``2 K_b b_x^T b_x``. Returns -1 if finite."""
    n = x.size
    p = p_in.copy()
    H[:, :] = 0.0
    xw = x.copy()
    if has_Phi0:
        ia, ib, ha, hb, vals = _stencil_arrays(n)
        _stencil(xw, _H_HESS, ia, ib, ha, hb)
        _values_Phi0(Phi0, xw, p, ia, ib, ha, hb, vals)
        _add_hessian(vals, ha, n, 1.0, H)
    if wb.size:
        c0 = _call_x(b, xw, p, np.empty(n)).copy()     # owned (see stage_hessians)
        Jb = np.empty((c0.size, n))
        _jacobian_final(b, xw, p, c0, Jb)
        _add_gauss_newton(c0, Jb, wb, False, 1.0, H)
    return -1 if _finite(H) else 0


@njit(int64(VEC, float64, _T3, _T3, MAT, MAT), cache=True)
def adjoint_gradient(lamN, tau, XJ, UJ, G, LAM):
    """``G = dJ/du`` (N x m) from the stored Jacobians: the adjoint recursion of
    ``_kernels.adjoint`` for ``k = 1`` with its order of operations, so the
    result is bitwise that of :meth:`Discretization.value_and_gradient`
    (checked in tests/test_ilqr.py). ``LAM[l] = lam(l+1)``, the costate that
    multiplies step ``l``'s map (N x n; 0 rows: not kept)."""
    N, n1, m = UJ.shape
    n = n1 - 1
    lam = lamN.copy()
    mu = np.empty(n)
    gx = np.empty(n)
    keep = LAM.shape[0] > 0
    for l in range(N - 1, -1, -1):
        if keep:
            LAM[l] = lam
        for r in range(n):
            mu[r] = tau * lam[r]
        for j in range(n):
            acc = XJ[l, n, j] * tau
            for r in range(n):
                acc += XJ[l, r, j] * mu[r]
            gx[j] = acc
        for j in range(m):
            acc = UJ[l, n, j] * tau
            for r in range(n):
                acc += UJ[l, r, j] * mu[r]
            G[l, j] = acc
        for r in range(n):
            lam[r] = lam[r] + gx[r]
        if not (_finite(lam) and _finite(G[l])):
            return l
    return -1


@njit
def _newton_range(phi, jac, has_jac, p_in, tau, Xs, U, LAM, HZ, lo, hi, status):
    """One worker of :func:`newton_hessians`, steps ``lo..hi-1``, its own scratch and
    copy of ``p``: ``status[i]`` 1 where a callable raised, 2 where ``HZ[i]`` is not
    finite, else 0."""
    if hi <= lo:
        return
    m = U.shape[1]
    n = Xs.shape[1]
    nv = n + m
    p = p_in.copy()
    z = np.empty(nv)
    row0 = np.empty(nv)
    ia, ib, ha, hb, vals = _stencil_arrays(0 if has_jac else nv)
    for i in range(lo, hi):
        status[i] = 0
        z[:n] = Xs[i]
        z[n:] = U[i]
        try:
            _add_dynamics_hessian(phi, jac, has_jac, LAM[i], z, n, i * tau, p, tau, row0, ia,
                                  ib, ha, hb, vals, HZ[i])
        except Exception:  # the caller replays step i
            status[i] = 1
            continue
        if not _finite(HZ[i]):
            status[i] = 2


@njit(types.void(VECTOR_FN, JACOBIAN_FN, int64, RVEC, float64, MAT, MAT, MAT, _T3,
                 types.Array(int64, 1, "C"), int64), parallel=True, cache=True)
def newton_hessians(phi, jac, has_jac, p_in, tau, Xs, U, LAM, HZ, status, workers):
    """``HZ[i] += tau (lam(i+1) . phi)_zz`` at every step, on ``workers`` threads.

    The second-order term of the stagewise Newton method (Pantoja 1988): the
    Hessian of the discrete Lagrangian with the costates ``LAM[i] = lam(i+1)``
    of the adjoint sweep (eq. (30)), which are known before the Riccati sweep,
    so the terms are independent over the steps (DDP's ``V_x(i+1)`` is not:
    it comes out of the sweep itself). From the exact Jacobian ``jac`` when
    ``has_jac``, else by second differences of ``lam . phi``."""
    N = U.shape[0]
    for w in prange(workers):
        _newton_range(phi, jac, has_jac, p_in, tau, Xs, U, LAM, HZ, (w * N) // workers,
                      ((w + 1) * N) // workers, status)


@njit
def _cholesky(S, L):
    """``S = L L^T`` (lower); False unless ``S`` is numerically positive definite."""
    m = S.shape[0]
    for a in range(m):
        for c in range(a + 1):
            s = S[a, c]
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
def _cho_solve(L, y):
    """``y <- (L L^T)^{-1} y`` in place."""
    m = L.shape[0]
    for a in range(m):
        s = y[a]
        for k in range(a):
            s -= L[a, k] * y[k]
        y[a] = s / L[a, a]
    for a in range(m - 1, -1, -1):
        s = y[a]
        for k in range(a + 1, m):
            s -= L[k, a] * y[k]
        y[a] = s / L[a, a]


@njit
def _matmul(P, R, out):
    """``out = P R``: BLAS from an inner size of 8 on (3-4x faster than loops at 18),
    loops below it (no call overhead for the 1-3 state examples)."""
    if P.shape[1] >= 8:
        np.dot(P, R, out)
        return
    out[:, :] = 0.0
    for r in range(P.shape[0]):
        for s in range(P.shape[1]):
            v = P[r, s]
            for c in range(R.shape[1]):
                out[r, c] += v * R[s, c]


@njit(inline="always")
def _factor_regularised(Quu, reg, S, L):
    """``S = sym(Q_uu) + reg I`` and its Cholesky factor ``L``; False unless PD."""
    m = Quu.shape[0]
    for r in range(m):
        for c in range(m):
            S[r, c] = 0.5 * (Quu[r, c] + Quu[c, r])
        S[r, r] += reg
    return _cholesky(S, L)


@njit
def _solve_step(Qu, Qux, Quu, reg, S, L, k, Kg, col):
    """``k = -(Q_uu + reg I)^-1 Q_u``, ``K = -(Q_uu + reg I)^-1 Q_ux``; False if not PD."""
    m, n = Qux.shape
    if not _factor_regularised(Quu, reg, S, L):
        return False
    for r in range(m):
        k[r] = -Qu[r]
    _cho_solve(L, k)
    for c in range(n):
        for r in range(m):
            col[r] = -Qux[r, c]
        _cho_solve(L, col)
        for r in range(m):
            Kg[r, c] = col[r]
    return True


@njit
def _solve_box_step(Qu, Qux, Quu, reg, lo, hi, S, L, k, Kg, col, idx, free, Lf, grad, step,
                    trial):
    """Control-limited step (Tassa, Mansard & Todorov 2014): ``k`` from the box QP
    ``min 0.5 k^T Q~_uu k + Q_u^T k``, ``lo <= k <= hi`` (warm start: ``k`` on entry),
    ``K_f = -Q~_ff^-1 Q_ux,f`` on the free controls, zero rows on the clamped ones.
    False if ``Q~_uu`` is not positive definite (then raise ``mu``, as unbounded)."""
    m, n = Qux.shape
    if not _factor_regularised(Quu, reg, S, L):
        return False
    nf = _boxqp.solve(S, Qu, lo, hi, k, idx, free, Lf, grad, step, trial)
    if nf < 0:
        return False
    Kg[:, :] = 0.0
    for c in range(n):
        for a in range(nf):
            col[a] = -Qux[idx[a], c]
        _boxqp.solve_free(Lf, nf, col)
        for a in range(nf):
            Kg[idx[a], c] = col[a]
    return True


@njit
def _predicted_active(g0, gz, wg, tau, k, unbounded, n, Qx, Qu, Qxx, Qux, Quu):
    """Add ``tau K_g (g + g_z dz)^2`` to the Q model for every inequality with
    ``g < 0`` now but ``g + g_u k > 0`` after the step ``k`` (``unbounded``:
    ``g_u k > 0``, for a step of any length along ``k``); True if any was added.

    Without it the model of such a point ignores the penalty beyond the kink
    of ``H+`` (eq. (10)), its step overshoots far into the penalty and the
    line search has to cut the whole step.
    """
    added = False
    m = k.size
    for c in range(g0.size):
        if g0[c] >= 0.0:
            continue
        slope = 0.0
        for j in range(m):
            slope += gz[c, n + j] * k[j]
        if (slope <= 0.0) if unbounded else (g0[c] + slope <= 0.0):
            continue
        added = True
        w2 = 2.0 * tau * wg[c]
        a = w2 * g0[c]
        for j in range(n):
            Qx[j] += a * gz[c, j]
        for j in range(m):
            Qu[j] += a * gz[c, n + j]
        for r in range(n):
            for s in range(n):
                Qxx[r, s] += w2 * gz[c, r] * gz[c, s]
        for r in range(m):
            for s in range(n):
                Qux[r, s] += w2 * gz[c, n + r] * gz[c, s]
            for s in range(m):
                Quu[r, s] += w2 * gz[c, n + r] * gz[c, n + s]
    return added


@njit
def _gap_correction(Vx, Vxx, gap, dV):
    """``V_x += V_xx gap``; ``dV[2] += V_x . gap`` (corrected), ``dV[3] += gap^T V_xx gap``."""
    n = Vx.size
    for r in range(n):
        acc = 0.0
        for c in range(n):
            acc += Vxx[r, c] * gap[c]
        Vx[r] += acc
        dV[3] += gap[r] * acc
    for r in range(n):
        dV[2] += Vx[r] * gap[r]


@njit(int64(VECTOR_FN, JACOBIAN_FN, int64, int64, RVEC, float64, float64, MAT, MAT, _T3, _T3,
            _T3, RVEC, MAT, _T3, VEC, MAT, MAT, _T3, VEC, MAT, MAT, MAT, _T3), cache=True)
def riccati(phi, jac, has_jac, second_order, p_in, tau, mu, Xs, U, XJ, UJ, HZ, wg, G0, GZ, VxN,
            VxxN, KFF, KFB, dV, LO, HI, GAP, VXX):
    """Backward Riccati sweep of iLQR / DDP for the Euler map ``x+ = x + tau phi``.

    With ``A = I + tau X(i)``, ``B = tau U(i)`` (eq. (36)) and the stage cost
    ``l = tau F``:

        Q_x = l_x + A^T V_x',   Q_u = l_u + B^T V_x',
        Q_xx = l_xx + A^T V_xx' A,  Q_ux = l_ux + B^T V_xx' A,  Q_uu = l_uu + B^T V_xx' B,

    plus, when ``second_order`` (DDP), the Hessian of ``tau V_x'. phi`` by
    differences (of the exact Jacobian ``jac`` when ``has_jac``,
    :func:`_add_dynamics_hessian`). The Levenberg–Marquardt term ``mu tau I`` is added to
    ``Q_uu`` (``mu`` times the L2(0, tf) metric of the controls) and
    ``k = -Q~_uu^-1 Q_u``, ``K = -Q~_uu^-1 Q_ux`` written to ``KFF, KFB``;
    ``V`` is updated with the unregularised ``Q_uu`` (Tassa et al. 2012).
    Inequalities the step would newly violate join that step's model first
    (:func:`_predicted_active`, from ``G0, GZ`` of :func:`linearize`).
    ``dV = [sum k.Q_u, sum k^T Q_uu k / 2]``: the model change of a step
    ``alpha`` is ``alpha dV[0] + alpha^2 dV[1]``. Returns -1, or the step at
    which ``Q~_uu`` is not positive definite (then raise ``mu``).

    Control bounds ``LO <= u <= HI`` (N x m each; 0 rows: none) make the step a
    box QP per step (:func:`_solve_box_step`, warm-started from ``KFF[i]`` on
    entry, the previous sweep's feed-forward) with feedback on the free controls
    only; ``V`` is updated by the same formulas with that ``k, K``.

    Gaps ``GAP[i] = x(i-1) + tau phi(x(i-1), u(i-1)) - x(i)`` between shooting nodes
    (N+1 rows, row 0 zero; 0 rows: a rollout, no gaps) make it the backward pass of
    feasibility-driven DDP (Mastalli et al. 2020): the value function's gradient at a
    node is taken at the end of the incoming defect, ``V_x(i) += V_xx(i) GAP[i]``, and
    ``dV[2] = sum V_x(i) . GAP[i]``, ``dV[3] = sum GAP[i]^T V_xx(i) GAP[i]`` with
    ``V_xx(i)`` kept in ``VXX`` for the line search's model (else ``dV[2:] = 0``).
    """
    N, m = U.shape
    n = Xs.shape[1]
    nv = n + m
    Vx = VxN.copy()
    Vxx = VxxN.copy()
    A = np.empty((n, n))
    B = np.empty((n, m))
    VA = np.empty((n, n))
    VB = np.empty((n, m))
    Qx = np.empty(n)
    Qu = np.empty(m)
    Qxx = np.empty((n, n))
    Qux = np.empty((m, n))
    Quu = np.empty((m, m))
    S = np.empty((m, m))
    L = np.zeros((m, m))
    H = np.empty((nv, nv))
    k = np.empty(m)
    Kg = np.empty((m, n))
    col = np.empty(m)
    Quk = np.empty(m)       # Q_uu k
    QK = np.empty((m, n))   # Q_uu K
    z = np.empty(nv)
    p = p_in.copy()
    bounded = LO.shape[0] > 0
    idx, free, Lf, grad, step, trial = _boxqp.scratch(m if bounded else 0)
    dlo = np.empty(m)
    dhi = np.empty(m)
    ia, ib, ha, hb, vals = _stencil_arrays(nv if second_order and not has_jac else 0)
    row0 = np.empty(nv)
    dV[:] = 0.0
    gaps = GAP.shape[0] > 0
    if gaps:
        _gap_correction(Vx, Vxx, GAP[N], dV)
        VXX[N] = Vxx
    for i in range(N - 1, -1, -1):
        H[:, :] = HZ[i]
        if second_order:
            z[:n] = Xs[i]
            z[n:] = U[i]
            _add_dynamics_hessian(phi, jac, has_jac, Vx, z, n, i * tau, p, tau, row0, ia, ib,
                                  ha, hb, vals, H)
        for r in range(n):
            for c in range(n):
                A[r, c] = tau * XJ[i, r, c]
            A[r, r] += 1.0
            for c in range(m):
                B[r, c] = tau * UJ[i, r, c]
        for c in range(n):
            acc = tau * XJ[i, n, c]
            for r in range(n):
                acc += A[r, c] * Vx[r]
            Qx[c] = acc
        for c in range(m):
            acc = tau * UJ[i, n, c]
            for r in range(n):
                acc += B[r, c] * Vx[r]
            Qu[c] = acc
        _matmul(Vxx, A, VA)
        _matmul(Vxx, B, VB)
        _matmul(A.T, VA, Qxx)
        _matmul(B.T, VA, Qux)
        _matmul(B.T, VB, Quu)
        for r in range(n):
            for c in range(n):
                Qxx[r, c] += H[r, c]
        for r in range(m):
            for c in range(n):
                Qux[r, c] += H[n + r, c]
            for c in range(m):
                Quu[r, c] += H[n + r, n + c]
        if bounded:
            for r in range(m):
                dlo[r] = LO[i, r] - U[i, r]
                dhi[r] = HI[i, r] - U[i, r]
                k[r] = KFF[i, r]
        for attempt in range(2):
            if bounded:
                ok = _solve_box_step(Qu, Qux, Quu, mu * tau, dlo, dhi, S, L, k, Kg, col, idx,
                                     free, Lf, grad, step, trial)
            else:
                ok = _solve_step(Qu, Qux, Quu, mu * tau, S, L, k, Kg, col)
            # an inequality that is inactive now but that the step would violate enters
            # the model with its Gauss-Newton penalty term (predicted active set), once;
            # with no curvature yet (not PD) the step would go along -Q_u without bound
            if not ok:
                for r in range(m):
                    k[r] = -Qu[r]
            if attempt == 1 or not _predicted_active(G0[i], GZ[i], wg, tau, k, not ok, n,
                                                     Qx, Qu, Qxx, Qux, Quu):
                break
        if not ok:
            return i
        for r in range(m):
            acc = 0.0
            for c in range(m):
                acc += Quu[r, c] * k[c]
            Quk[r] = acc
            for c in range(n):
                acc = 0.0
                for s in range(m):
                    acc += Quu[r, s] * Kg[s, c]
                QK[r, c] = acc
        for r in range(m):
            dV[0] += k[r] * Qu[r]
            dV[1] += 0.5 * k[r] * Quk[r]
        # V_x = Q_x + K^T Q_uu k + K^T Q_u + Q_ux^T k
        for c in range(n):
            acc = Qx[c]
            for r in range(m):
                acc += Kg[r, c] * (Quk[r] + Qu[r]) + Qux[r, c] * k[r]
            Vx[c] = acc
        # V_xx = Q_xx + K^T Q_uu K + K^T Q_ux + Q_ux^T K, symmetrised
        for a in range(n):
            for c in range(n):
                acc = Qxx[a, c]
                for r in range(m):
                    acc += Kg[r, a] * (QK[r, c] + Qux[r, c]) + Qux[r, a] * Kg[r, c]
                Vxx[a, c] = acc
        for a in range(n):
            for c in range(a):
                v = 0.5 * (Vxx[a, c] + Vxx[c, a])
                Vxx[a, c] = v
                Vxx[c, a] = v
        KFF[i] = k
        KFB[i] = Kg
        if gaps:
            _gap_correction(Vx, Vxx, GAP[i], dV)
            VXX[i] = Vxx
        if not (_finite(Vx) and _finite(Vxx)):
            return i
    return -1



@njit(int64(VECTOR_FN, RVEC, VEC, float64, float64, MAT, MAT, MAT, _T3, MAT, MAT, MAT, MAT),
      cache=True)
def rollout(phi, p_in, x0, tau, alpha, Ubar, Xbar, KFF, KFB, Unew, Xw, LO, HI):
    """Closed-loop forward pass ``u(i) = ubar(i) + alpha k(i) + K(i) (x(i) - xbar(i))``,
    ``x(i+1) = x(i) + tau phi(x(i), u(i), t_i)``, with ``u(i)`` clamped into
    ``[LO(i), HI(i)]`` when bounded (``LO``, ``HI`` with N rows; 0 rows: none).
    Writes ``Unew`` (and the states ``Xw``); returns -1, or the first step with a
    non-finite state."""
    bounded = LO.shape[0] > 0
    N, m = Ubar.shape
    n = x0.size
    p = p_in.copy()
    xc, uc = np.empty(n), np.empty(m)
    Xw[0] = x0
    for i in range(N):
        for j in range(m):
            acc = Ubar[i, j] + alpha * KFF[i, j]
            for r in range(n):
                acc += KFB[i, j, r] * (Xw[i, r] - Xbar[i, r])
            if bounded:
                acc = min(max(acc, LO[i, j]), HI[i, j])
            Unew[i, j] = acc
        for r in range(n):
            xc[r] = Xw[i, r]
        for j in range(m):
            uc[j] = Unew[i, j]
        d = phi(xc, uc, i * tau, p)
        if d.size != n:
            raise ValueError("dynamics returned an array of the wrong length")
        for r in range(n):
            Xw[i + 1, r] = Xw[i, r] + tau * d[r]
        if not (_finite(Unew[i]) and _finite(Xw[i + 1])):
            return i
    return -1


@njit(int64(VECTOR_FN, SCALAR_FN, VECTOR_FN, VECTOR_FN, RVEC, RVEC, RVEC, VEC, float64, VEC,
            VEC, float64, MAT, MAT, MAT, _T3, MAT, MAT, MAT, MAT, MAT, VEC, MAT, VEC), cache=True)
def rollout_trajectory(phi, F0, g, h, p_in, wg, wh, x0, tau, a, q, alpha, Ubar, Xbar, KFF, KFB,
                       LO, HI, GAP, Unew, Xs, C, Fs, Fc):
    """The closed-loop pass of :func:`rollout` that is also the forward pass of the new
    controls: states ``Xs``, cost state ``C`` (eq. (11)) and slopes ``Fs, Fc`` (eq. (16))
    computed as ``_kernels.forward`` computes them for ``k = 1`` (the same slope routine
    and order of operations, so bitwise its trajectory of ``Unew``), with Adams
    coefficient ``a`` (length 1) and cost weights ``q`` (length N, or empty).

    The line search's accepted rollout is then the next linearisation's trajectory: no
    second forward pass. With gaps ``GAP`` (N+1 rows; 0 rows: none) between the shooting
    nodes ``Xbar``, the nodes of step ``alpha`` keep the part ``1 - alpha`` of each gap,
    ``x(i+1) = x(i) + tau phi - (1 - alpha) GAP[i+1]`` (the feasibility-driven forward
    pass of Mastalli et al. 2020; ``alpha = 1`` closes every gap). Returns -1, the first step with a non-finite slope or state, or
    ``failed_at(i)`` if a callable raised at step ``i`` (the caller replays that step
    for the message naming the callable).
    """
    bounded = LO.shape[0] > 0
    N, m = Ubar.shape
    n = x0.size
    p0 = np.empty(0)
    p = p_in.copy()
    xc, uc = np.empty(n), np.empty(m)
    quad = q.size > 0
    Xs[0] = x0
    C[0] = 0.0
    for i in range(N):
        for j in range(m):
            acc = Ubar[i, j] + alpha * KFF[i, j]
            for r in range(n):
                acc += KFB[i, j, r] * (Xs[i, r] - Xbar[i, r])
            if bounded:
                acc = min(max(acc, LO[i, j]), HI[i, j])
            Unew[i, j] = acc
        if not _finite(Unew[i]):
            return i
        try:
            Fc[i] = slope_at(phi, F0, g, h, p, wg, wh, 0, xc, uc, p0, Xs[i], Unew[i], i * tau,
                             Fs[i])
        except Exception:  # any exception: the caller replays step i
            return failed_at(i)
        if not (_finite(Fs[i]) and np.isfinite(Fc[i])):
            return i
        for r in range(n):
            acc = 0.0
            acc += a[0] * Fs[i, r]
            Xs[i + 1, r] = Xs[i, r] + tau * acc
        if GAP.shape[0] > 0 and alpha != 1.0:
            for r in range(n):
                Xs[i + 1, r] -= (1.0 - alpha) * GAP[i + 1, r]
        if quad:
            C[i + 1] = C[i] + tau * q[i] * Fc[i]
        else:
            acc = 0.0
            acc += a[0] * Fc[i]
            C[i + 1] = C[i] + tau * acc
        if not (_finite(Xs[i + 1]) and np.isfinite(C[i + 1])):
            return i
    return -1


@njit(int64(VECTOR_FN, SCALAR_FN, VECTOR_FN, VECTOR_FN, RVEC, RVEC, RVEC, float64, VEC, VEC,
            MAT, MAT, VEC, MAT, VEC, MAT), cache=True)
def shooting_nodes(phi, F0, g, h, p_in, wg, wh, tau, a, q, Xs, U, C, Fs, Fc, GAP):
    """Slopes ``Fs, Fc`` (eq. (16)) at given shooting nodes ``Xs`` (N+1 rows) with controls
    ``U``, the running cost ``C`` of eq. (11) summed over the nodes as the forward pass
    sums it, and the gaps ``GAP[i+1] = x(i) + tau phi(x(i), u(i)) - x(i+1)`` (``GAP[0] = 0``).
    Returns -1, the first non-finite step, or ``failed_at(i)`` if a callable raised."""
    N, m = U.shape
    n = Xs.shape[1]
    p0 = np.empty(0)
    p = p_in.copy()
    xc, uc = np.empty(n), np.empty(m)
    quad = q.size > 0
    C[0] = 0.0
    GAP[0] = 0.0
    for i in range(N):
        try:
            Fc[i] = slope_at(phi, F0, g, h, p, wg, wh, 0, xc, uc, p0, Xs[i], U[i], i * tau,
                             Fs[i])
        except Exception:  # any exception: the caller replays step i
            return failed_at(i)
        if not (_finite(Fs[i]) and np.isfinite(Fc[i])):
            return i
        for r in range(n):
            acc = 0.0
            acc += a[0] * Fs[i, r]
            GAP[i + 1, r] = (Xs[i, r] + tau * acc) - Xs[i + 1, r]
        if quad:
            C[i + 1] = C[i] + tau * q[i] * Fc[i]
        else:
            acc = 0.0
            acc += a[0] * Fc[i]
            C[i + 1] = C[i] + tau * acc
        if not (_finite(GAP[i + 1]) and np.isfinite(C[i + 1])):
            return i
    return -1


@njit(float64(float64, _T3, _T3, MAT, _T3, MAT, MAT, MAT, MAT), cache=True)
def slope(tau, XJ, UJ, KFF, KFB, G, Ubar, LO, HI):
    """``dJ/dalpha`` at ``alpha = 0`` of the closed-loop rollout: ``sum_i G(i) . du(i)``
    with ``du(i) = k(i) + K(i) dx(i)``, ``dx(i+1) = dx(i) + tau (X(i) dx(i) + U(i) du(i))``
    (the linearised map of eq. (36)), ``G`` the adjoint gradient. With bounds
    (``LO``, ``HI`` with N rows) the one-sided derivative of the clamp: a ``du``
    pushing a control ``Ubar`` on its bound outward is zero."""
    bounded = LO.shape[0] > 0
    N, n1, m = UJ.shape
    n = n1 - 1
    dx = np.zeros(n)
    dxn = np.empty(n)
    du = np.empty(m)
    D = 0.0
    for i in range(N):
        for j in range(m):
            acc = KFF[i, j]
            for r in range(n):
                acc += KFB[i, j, r] * dx[r]
            if bounded and ((acc < 0.0 and Ubar[i, j] <= LO[i, j]) or
                            (acc > 0.0 and Ubar[i, j] >= HI[i, j])):
                acc = 0.0
            du[j] = acc
            D += G[i, j] * acc
        for r in range(n):
            acc = 0.0
            for c in range(n):
                acc += XJ[i, r, c] * dx[c]
            for c in range(m):
                acc += UJ[i, r, c] * du[c]
            dxn[r] = dx[r] + tau * acc
        dx[:] = dxn
    return D
