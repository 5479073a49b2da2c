"""Compiled kernels: forward pass, finite-difference Jacobians and the adjoint sweep.

Every kernel has an explicit signature in which the user's callables are
numba first-class function types (:mod:`bptt._signatures`), so the compiled
code is independent of the particular problem and is loaded from numba's
on-disk cache in later processes.

Storage convention: the augmented state of eq. (13) is kept split, the
physical part ``Xs[i]`` (length ``n``) and the cost state ``C[i]`` of
eq. (11). Nothing depends on the cost state, so its Jacobian column is
identically zero and is never computed.

Reliability: every array a user callable returns is checked for length at
every call (one integer comparison; its dtype and layout are fixed when the
Problem is built, :mod:`bptt._checks`), and a wrong length raises
:class:`CallableOutputError`. ``forward`` and ``adjoint`` catch any
exception of a step and return :func:`failed_at` of that step, so the caller
can replay just that step in Python and say which callable failed, where
(:func:`bptt._checks.step_failure`). User callables get a private
copy of ``p``, so a callable that writes into ``p`` cannot change the
problem or later calls.
"""

import numpy as np
from numba import njit

from ._signatures import (FINAL_FN, JACOBIAN_FN, MAT, SCALAR_FN, TERMINAL_FN, VEC,
                          VECTOR_FN, float64, int64)

# Jacobian modes, the ``jacobian=`` argument of ``discretize``.
FORWARD, CENTRAL, ANALYTIC = 0, 1, 2
_EPS = np.finfo(np.float64).eps
H_FORWARD = np.sqrt(_EPS)
H_CENTRAL = _EPS ** (1.0 / 3.0)

_FNS = (VECTOR_FN, SCALAR_FN, VECTOR_FN, VECTOR_FN)  # phi, F0, g, h
_TERM = (TERMINAL_FN, FINAL_FN)                        # Phi0, b
_TENSOR3 = float64[:, :, ::1]

#: status of ``forward``/``adjoint``: -1 success, ``i >= 0`` a non-finite value at step i,
#: ``failed_at(i)`` an exception (or a wrong output length) at step i
OK = -1


class CallableOutputError(ValueError):
    """A user callable returned an array of the wrong length inside a kernel."""


@njit(int64(int64), cache=True)
def failed_at(step):
    """Status code of an exception at ``step`` (``step = N`` is the terminal cost)."""
    return -2 - step


def failure_step(status: int):
    """The step encoded by ``failed_at``, or None if ``status`` is not such a code."""
    return -2 - int(status) if status <= -2 else None


@njit(inline="always")
def _running(F0, g, h, wg, wh, x, u, t, p):
    """Penalised running cost F of eq. (8)."""
    val = F0(x, u, t, p)
    if wh.size:
        hv = h(x, u, t, p)
        if hv.size != wh.size:
            raise CallableOutputError("equality returned an array of the wrong length")
        for k in range(hv.size):
            val += wh[k] * hv[k] * hv[k]
    if wg.size:
        gv = g(x, u, t, p)
        if gv.size != wg.size:
            raise CallableOutputError("inequality returned an array of the wrong length")
        for k in range(gv.size):
            if gv[k] >= 0.0:  # H+(g), eq. (10)
                val += wg[k] * gv[k] * gv[k]
    return val


@njit(inline="always")
def _slope(phi, F0, g, h, wg, wh, x, u, t, p, out):
    """Augmented slope f = [phi; F] of eq. (13); writes phi into ``out``, returns F."""
    d = phi(x, u, t, p)
    if d.size != out.size:
        raise CallableOutputError("dynamics returned an array of the wrong length")
    for r in range(out.size):
        out[r] = d[r]
    return _running(F0, g, h, wg, wh, x, u, t, p)


@njit
def _slope_at(phi, F0, g, h, wg, wh, x, u, t, p, out):
    """``_slope`` as a real call: a ``try`` block in a kernel catches exceptions of
    called functions, not of code inlined into it (numba 0.68)."""
    return _slope(phi, F0, g, h, wg, wh, x, u, t, p, out)


@njit(inline="always")
def _terminal(Phi0, b, wb, x, p):
    """Penalised terminal cost Phi of eq. (9)."""
    val = Phi0(x, p)
    if wb.size:
        bv = b(x, p)
        if bv.size != wb.size:
            raise CallableOutputError("final returned an array of the wrong length")
        for k in range(bv.size):
            val += wb[k] * bv[k] * bv[k]
    return val


@njit(inline="always")
def _jacobian(jac_fn, mode, x, u, t, p, nojac):
    """The analytic ``[d phi/dx, d phi/du]`` at one point (``nojac`` unless ANALYTIC)."""
    if mode != ANALYTIC:
        return nojac
    jac = jac_fn(x, u, t, p)
    if jac.shape[0] != x.size or jac.shape[1] != x.size + u.size:
        raise CallableOutputError("dynamics_jacobian returned an array of the wrong shape")
    return jac


@njit(inline="always")
def _all_finite(v):
    for r in range(v.size):
        if not np.isfinite(v[r]):
            return False
    return True


@njit
def _rk4_stages(phi, F0, g, h, wg, wh, x, u, t, tau, p, f1, fc1, Z, K, Kc):
    """Stage points ``Z[s]`` and stage slopes ``K[s], Kc[s]`` of one classical RK4 step.

    Stage 1 is the already known slope ``f1, fc1`` at ``x``. Shared by the
    forward pass and both gradients so that all see bitwise the same points.
    """
    n = x.size
    half = 0.5 * tau
    for r in range(n):
        Z[0, r] = x[r]
        K[0, r] = f1[r]
    Kc[0] = fc1
    for s in range(1, 4):
        c = half if s < 3 else tau
        for r in range(n):
            Z[s, r] = x[r] + c * K[s - 1, r]
        Kc[s] = _slope(phi, F0, g, h, wg, wh, Z[s], u, t + c, p, K[s])


@njit
def _column(phi, F0, g, h, jac_fn, wg, wh, mode, x, u, t, p, fb, fcb, j, jac, col, tmp):
    """Column ``j`` of the augmented Jacobian ``[X U]`` (eq. (36)); returns the cost row entry.

    ``j < n`` differentiates with respect to ``x[j]``, otherwise ``u[j-n]``.
    ``x`` and ``u`` are perturbed in place and restored exactly. Forward
    differences reuse the stored slope ``fb, fcb`` as base point; the step is
    made representable, ``h = (x + h) - x``.
    """
    n = x.size
    v = x if j < n else u
    jj = j if j < n else j - n
    v0 = v[jj]
    scale = max(1.0, abs(v0))
    if mode == FORWARD:
        v[jj] = v0 + H_FORWARD * scale
        hh = v[jj] - v0
        fc = _slope(phi, F0, g, h, wg, wh, x, u, t, p, tmp)
        v[jj] = v0
        for r in range(n):
            col[r] = (tmp[r] - fb[r]) / hh
        return (fc - fcb) / hh
    hc = H_CENTRAL * scale
    v[jj] = v0 + hc
    hp = v[jj] - v0
    if mode == CENTRAL:
        fcp = _slope(phi, F0, g, h, wg, wh, x, u, t, p, tmp)
        v[jj] = v0 - hc
        hm = v0 - v[jj]
        fcm = _slope(phi, F0, g, h, wg, wh, x, u, t, p, col)
        v[jj] = v0
        for r in range(n):
            col[r] = (tmp[r] - col[r]) / (hp + hm)
        return (fcp - fcm) / (hp + hm)
    # analytic dynamics rows, central differences for the (cheap) cost row
    fcp = _running(F0, g, h, wg, wh, x, u, t, p)
    v[jj] = v0 - hc
    hm = v0 - v[jj]
    fcm = _running(F0, g, h, wg, wh, x, u, t, p)
    v[jj] = v0
    for r in range(n):
        col[r] = jac[r, j]
    return (fcp - fcm) / (hp + hm)


@njit
def _vjp(phi, F0, g, h, jac_fn, wg, wh, mode, x, u, t, p, fb, fcb, lam, lamc, gx, gu,
         col, tmp, nojac):
    """Vector–Jacobian product ``[X U]^T [lam; lamc]`` at one point, column by column.

    Adds into ``gx`` (length n) and ``gu`` (length m). No Jacobian is stored.
    """
    n = x.size
    m = u.size
    jac = _jacobian(jac_fn, mode, x, u, t, p, nojac)
    for j in range(n + m):
        fcj = _column(phi, F0, g, h, jac_fn, wg, wh, mode, x, u, t, p, fb, fcb, j, jac,
                      col, tmp)
        acc = fcj * lamc
        for r in range(n):
            acc += col[r] * lam[r]
        if j < n:
            gx[j] += acc
        else:
            gu[j - n] += acc


@njit(int64(*_FNS, VEC, VEC, VEC, VEC, MAT, float64, VEC, MAT, VEC, MAT, VEC), cache=True)
def forward(phi, F0, g, h, wg, wh, p, x0, U, tau, a, Xs, C, Fs, Fc):
    """Forward pass: RK4 for steps ``0..k-2``, Adams–Bashforth eq. (15) after.

    Fills states ``Xs``, cost state ``C`` (eq. (11)) and slopes ``Fs, Fc``
    (eq. (16)). Returns -1 on success, the first step whose slope or next
    state is not finite, or ``failed_at(i)`` if step ``i`` raised (the
    caller raises).
    """
    N = U.shape[0]
    n = x0.size
    k = a.size
    Z = np.empty((4, n))
    K = np.empty((4, n))
    Kc = np.empty(4)
    p = p.copy()
    uw = np.empty(U.shape[1])
    Xs[0] = x0
    C[0] = 0.0
    for i in range(N):
        t = i * tau
        uw[:] = U[i]      # callables never see the caller's control array
        try:
            Fc[i] = _slope_at(phi, F0, g, h, wg, wh, Xs[i], uw, t, p, Fs[i])
        except Exception:  # any exception: the caller replays step i
            return failed_at(i)
        if not (_all_finite(Fs[i]) and np.isfinite(Fc[i])):
            return i
        if i < k - 1:
            try:
                _rk4_stages(phi, F0, g, h, wg, wh, Xs[i], uw, t, tau, p, Fs[i], Fc[i], Z, K,
                            Kc)
            except Exception:
                return failed_at(i)
            w = tau / 6.0
            for r in range(n):
                Xs[i + 1, r] = Xs[i, r] + w * (K[0, r] + 2.0 * K[1, r] + 2.0 * K[2, r] + K[3, r])
            C[i + 1] = C[i] + w * (Kc[0] + 2.0 * Kc[1] + 2.0 * Kc[2] + Kc[3])
        else:
            for r in range(n):
                acc = 0.0
                for j in range(k):
                    acc += a[j] * Fs[i - j, r]
                Xs[i + 1, r] = Xs[i, r] + tau * acc
            acc = 0.0
            for j in range(k):
                acc += a[j] * Fc[i - j]
            C[i + 1] = C[i] + tau * acc
        if not (_all_finite(Xs[i + 1]) and np.isfinite(C[i + 1])):
            return i
    return -1


@njit(float64(*_TERM, VEC, VEC, VEC), cache=True)
def terminal(Phi0, b, wb, x, p):
    """Penalised terminal cost Phi(x(N)), eq. (9)."""
    return _terminal(Phi0, b, wb, x, p.copy())


@njit(float64(*_TERM, VEC, int64, VEC, VEC, VEC), cache=True)
def terminal_gradient(Phi0, b, wb, mode, x, p, out):
    """``dPhi/dx`` at ``x`` by finite differences (central unless mode is FORWARD).

    Writes ``out`` and returns Phi(x): the first block of eq. (35).
    """
    p = p.copy()
    base = _terminal(Phi0, b, wb, x, p)
    xw = x.copy()
    for j in range(x.size):
        v0 = xw[j]
        scale = max(1.0, abs(v0))
        if mode == FORWARD:
            xw[j] = v0 + H_FORWARD * scale
            hp = xw[j] - v0
            fp = _terminal(Phi0, b, wb, xw, p)
            out[j] = (fp - base) / hp
        else:
            xw[j] = v0 + H_CENTRAL * scale
            hp = xw[j] - v0
            fp = _terminal(Phi0, b, wb, xw, p)
            xw[j] = v0 - H_CENTRAL * scale
            hm = v0 - xw[j]
            fm = _terminal(Phi0, b, wb, xw, p)
            out[j] = (fp - fm) / (hp + hm)
        xw[j] = v0
    return base


@njit(int64(*_FNS, *_TERM, JACOBIAN_FN, VEC, VEC, VEC, VEC, int64, MAT, float64, VEC,
            MAT, MAT, VEC, MAT, MAT), cache=True)
def adjoint(phi, F0, g, h, Phi0, b, jac_fn, wg, wh, wb, p, mode, U, tau, a, Xs, Fs, Fc,
            Lam, G):
    """Exact gradient of the discrete cost by a backward (adjoint) sweep, Sec. III.

    The row vector ``lam^T(i) = J_x~^T(N) D(i)`` of the paper's recursion
    (28)–(32), carried per physical state instead of forming ``D(i)``: the
    slope ``f(l)`` enters the Adams steps ``i = l .. l+k-1`` with weight
    ``tau a_{i-l+1}`` (eq. (15)), so its adjoint is
    ``mu(l) = tau sum_i a_{i-l+1} lam(i+1)``; the cost state's adjoint is 1
    throughout. Start-up steps are differentiated through all four RK4
    stages. Writes ``G`` (N x m) and the state adjoints ``Lam`` (N+1 x n);
    returns -1, the step at which a non-finite adjoint appeared, or
    ``failed_at(l)`` if step ``l`` raised (``l = N``: the terminal cost).
    """
    N, m = U.shape
    n = Xs.shape[1]
    k = a.size
    p = p.copy()
    tmode = FORWARD if mode == FORWARD else CENTRAL
    try:
        terminal_gradient(Phi0, b, wb, tmode, Xs[N], p, Lam[N])
    except Exception:
        return failed_at(N)
    xw = np.empty(n)
    uw = np.empty(m)
    col = np.empty(n)
    tmp = np.empty(n)
    mu = np.empty(n)
    gx = np.empty(n)
    gu = np.empty(m)
    Z = np.empty((4, n))
    K = np.empty((4, n))
    Kc = np.empty(4)
    kb = np.empty((4, n))   # stage-slope adjoints (physical part)
    kbc = np.empty(4)       # stage-slope adjoints (cost part)
    zb = np.empty(n)
    nojac = np.empty((0, 0))  # placeholder Jacobian when not analytic: allocated once
    w6, w3 = tau / 6.0, tau / 3.0
    for l in range(N - 1, -1, -1):
        t = l * tau
        mu[:] = 0.0
        muc = 0.0
        for i in range(max(l, k - 1), min(l + k - 1, N - 1) + 1):
            c = tau * a[i - l]
            for r in range(n):
                mu[r] += c * Lam[i + 1, r]
            muc += c
        gx[:] = 0.0
        gu[:] = 0.0
        xw[:] = Xs[l]
        uw[:] = U[l]
        try:
            if l >= k - 1:
                _vjp(phi, F0, g, h, jac_fn, wg, wh, mode, xw, uw, t, p, Fs[l], Fc[l], mu, muc,
                     gx, gu, col, tmp, nojac)
                for r in range(n):
                    Lam[l, r] = Lam[l + 1, r] + gx[r]
            else:
                # RK4 step l (eq. (15) start-up): reverse through stages 4..1.
                _rk4_stages(phi, F0, g, h, wg, wh, xw, uw, t, tau, p, Fs[l], Fc[l], Z, K, Kc)
                lamn = Lam[l + 1]
                for r in range(n):
                    kb[3, r] = w6 * lamn[r]
                kbc[3] = w6
                for s in range(3, 0, -1):
                    ts = t + (0.5 * tau if s < 3 else tau)
                    zb[:] = 0.0
                    xw[:] = Z[s]
                    _vjp(phi, F0, g, h, jac_fn, wg, wh, mode, xw, uw, ts, p, K[s], Kc[s],
                         kb[s], kbc[s], zb, gu, col, tmp, nojac)
                    for r in range(n):
                        gx[r] += zb[r]
                    cs = tau if s == 3 else 0.5 * tau   # z_{s+1} = x + cs * k_s
                    wl = w3 if s > 1 else w6
                    for r in range(n):
                        kb[s - 1, r] = wl * lamn[r] + cs * zb[r]
                    kbc[s - 1] = wl
                # stage 1 sits at x(l): merge it with the Adams-history adjoint mu(l)
                for r in range(n):
                    kb[0, r] += mu[r]
                kbc[0] += muc
                xw[:] = Xs[l]
                _vjp(phi, F0, g, h, jac_fn, wg, wh, mode, xw, uw, t, p, Fs[l], Fc[l], kb[0],
                     kbc[0], gx, gu, col, tmp, nojac)
                for r in range(n):
                    Lam[l, r] = lamn[r] + gx[r]
        except Exception:  # the caller replays step l (only real calls in the block)
            return failed_at(l)
        for j in range(m):
            G[l, j] = gu[j]
        if not (_all_finite(Lam[l]) and _all_finite(gu)):
            return l
    return -1


@njit(int64(*_FNS, JACOBIAN_FN, VEC, VEC, VEC, int64, VEC, VEC, float64, VEC, float64,
            MAT, MAT, MAT, MAT), cache=True)
def point_jacobian(phi, F0, g, h, jac_fn, wg, wh, p, mode, x, u, t, fb, fcb, JX, JU,
                   JcX, JcU):
    """Basic Jacobians ``X = df/dx``, ``U = df/du`` at one point, eq. (36).

    Same columns as the adjoint sweep uses (bitwise), stored densely for the
    teaching recursion (28)–(32). ``JX`` (n x n), ``JU`` (n x m) hold the
    dynamics rows; ``JcX``/``JcU`` (1 x n, 1 x m) the cost-state row.
    """
    n = x.size
    m = u.size
    xw = x.copy()
    uw = u.copy()
    p = p.copy()
    col = np.empty(n)
    tmp = np.empty(n)
    jac = _jacobian(jac_fn, mode, xw, uw, t, p, np.empty((0, 0)))
    for j in range(n + m):
        fcj = _column(phi, F0, g, h, jac_fn, wg, wh, mode, xw, uw, t, p, fb, fcb, j, jac,
                      col, tmp)
        if j < n:
            JX[:, j] = col
            JcX[0, j] = fcj
        else:
            JU[:, j - n] = col
            JcU[0, j - n] = fcj
    return 0


@njit(int64(*_FNS, VEC, VEC, VEC, VEC, VEC, float64, float64, VEC, float64, MAT, MAT, VEC),
      cache=True)
def rk4_stages(phi, F0, g, h, wg, wh, p, x, u, t, tau, f1, fc1, Z, K, Kc):
    """Stage points and slopes of one start-up RK4 step (for the teaching recursion)."""
    _rk4_stages(phi, F0, g, h, wg, wh, x, u, t, tau, p.copy(), f1, fc1, Z, K, Kc)
    return 0
