"""Compiled kernels: forward pass, basic Jacobians and the adjoint sweep.

Every kernel has an explicit signature in which the user's callables are
numba first-class function types (:mod:`bptt._signatures`), so the compiled
code is independent of the particular problem and is loaded from numba's
on-disk cache in later processes.

Storage convention: the augmented state of eq. (13) is kept split, the
physical part ``Xs[i]`` (length ``n``) and the cost state ``C[i]`` of
eq. (11). Nothing depends on the cost state, so its Jacobian column is
identically zero and is never computed. The basic Jacobians ``[X U]`` of
eq. (36) at one point are stored by columns, ``B[j, :n] = d phi/d z_j`` and
``B[j, n] = d F/d z_j`` for ``z = [x; u]`` (shape ``(n + m, n + 1)``).

Parallel Jacobians: after the forward pass the N basic Jacobians are
independent, so ``adjoint`` evaluates them first, on ``workers`` threads
(:func:`_columns_parallel`: numba ``prange`` over contiguous blocks of steps,
each block with its own scratch arrays and copy of ``p``), into a buffer of
at most :data:`BUFFER_FLOATS` floats, and then runs the backward sweep
serially over it. Every step's columns are computed by the same code and the
sweep adds them up in a fixed order, so the results are bitwise independent
of the number of threads, and bitwise those of the serial column-by-column
sweep. (The thread count is not read inside the kernels: numba's
``get_num_threads`` in compiled code defeats the on-disk cache.)

Argument order, every kernel: the user's callables (``phi, F0, g, h, Phi0, b,
dphi, dF0, dg, dh``, those it needs, in that order), then the parameters
``p``, the weights (``wg, wh, wb``), the options (``mode, exact, fd, chk``),
the data (``x0``/``U``, ``tau``, coefficients, trajectory), the outputs, and
last the scheduling integers (``workers, chunk``). (numba can pass a named
tuple of first-class functions, but an explicit kernel signature over one
is not expressible with the cached function types used here, so the order is
fixed by convention instead.)

Reliability: every array a user callable returns is checked for length at
every call (one integer comparison; its dtype and layout are fixed when the
Problem is built, :mod:`bptt._checks`), and a wrong length raises
:class:`CallableOutputError`. ``forward`` and ``adjoint`` catch any
exception of a step and return :func:`failed_at` of that step, so the caller
can replay just that step in Python and say which callable failed, where
(:func:`bptt._checks.step_failure`).

Memory: no callable ever receives memory the kernels read afterwards. Every
call gets ``x`` and ``u`` freshly copied into per-kernel (per-worker) scratch
vectors ``xc, uc`` (:func:`_call4`, :func:`_call2`: n + m float copies, no
allocation), never a row of the state, slope or control arrays, and a private
copy of ``p`` made once per kernel call. So a write into an argument cannot
change the trajectory, the gradient or other threads' results, and a returned
alias of an argument (``return x``, ``return u[:1]``) is read before the
scratch is refilled. With ``chk = 1`` (the bounds-checked verification pass
of :meth:`bptt.Discretization.verify`) each call is followed by a comparison
of the scratch with its source and of ``p`` with the caller's array, and a
difference raises :class:`ArgumentWriteError`, so the replay names the
callable, the argument, the index, the step and the time.
"""

import os

import numpy as np
from numba import njit, prange, types

from ._signatures import (FINAL_FN, JACOBIAN_FN, MAT, SCALAR_FN, TERMINAL_FN, VEC,
                          VECTOR_FN, float64, int64)
from . import _dispatch

# Every kernel call resolves its callable arguments' addresses anew (tens of us each):
# memoise those look-ups once for the whole package, whichever kernel runs first.
_dispatch.install()

# One parallel region per gradient, followed by serial work (the next forward pass):
# idle OpenMP threads must sleep, not spin. A spinning worker doubled the wall time of
# the serial forward pass after a gradient on a busy 2-core machine (numba's OpenMP
# layer; read when the layer starts, so set before any parallel kernel runs).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# Jacobian modes, the ``jacobian=`` argument of ``discretize``.
FORWARD, CENTRAL, ANALYTIC = 0, 1, 2
_EPS = np.finfo(np.float64).eps
H_FORWARD = np.sqrt(_EPS)
H_CENTRAL = _EPS ** (1.0 / 3.0)
#: pieces of the penalised running cost F of eq. (8), as bit flags: F0, the equality
#: penalty sum K_h h^2 and the inequality penalty sum K_g g^2 H+(g)
PART_F0, PART_H, PART_G = 1, 2, 4
ALL_PARTS = PART_F0 | PART_H | PART_G
#: most floats the Jacobian buffer of one ``adjoint`` call may hold (32 MB); longer
#: horizons are swept in chunks of steps
BUFFER_FLOATS = 1 << 22

_FNS = (VECTOR_FN, SCALAR_FN, VECTOR_FN, VECTOR_FN)  # phi, F0, g, h
_TERM = (TERMINAL_FN, FINAL_FN)                        # Phi0, b
_DERIVS = (JACOBIAN_FN, VECTOR_FN, JACOBIAN_FN, JACOBIAN_FN)  # dphi, dF0, dg, dh
_T3 = float64[:, :, ::1]
_I64V = int64[::1]

#: status of ``forward``/``adjoint``: -1 success, ``i >= 0`` a non-finite value at step i,
#: ``failed_at(i)`` an exception (or a wrong output length) at step i
OK = -1


class CallableOutputError(ValueError):
    """A user callable returned an array of the wrong length inside a kernel."""


class ArgumentWriteError(ValueError):
    """A user callable wrote into one of its arguments (found with ``chk = 1``)."""


@njit(int64(int64), cache=True)
def failed_at(step):
    """Status code of an exception at ``step`` (``step = N`` is the terminal cost)."""
    return -2 - step


def failure_step(status: int):
    """The step encoded by ``failed_at``, or None if ``status`` is not such a code."""
    return -2 - int(status) if status <= -2 else None


# ------------------------------------------------------------------ calls of user functions
@njit(inline="always")
def _load(dst, src):
    for r in range(src.size):
        dst[r] = src[r]


@njit
def _differs(a, b):
    for r in range(a.size):
        if a[r] != b[r] and not (a[r] != a[r] and b[r] != b[r]):
            return True
    return False


@njit
def _guard(xc, x, uc, u, p, p0):
    """Raise if a call changed its copies of ``x``, ``u`` or the private ``p`` (``chk``)."""
    if _differs(xc, x) or _differs(uc, u) or _differs(p, p0):
        raise ArgumentWriteError("a callable wrote into its arguments")


@njit(inline="always")
def _call4(fn, x, u, t, p, xc, uc, p0, chk):
    """``fn(x, u, t, p)`` on fresh copies of ``x``, ``u`` in the scratch ``xc, uc``."""
    _load(xc, x)
    _load(uc, u)
    out = fn(xc, uc, t, p)
    if chk:
        _guard(xc, x, uc, u, p, p0)
    return out


@njit(inline="always")
def _call2(fn, x, p, xc, uc, p0, chk):
    """``fn(x, p)`` on a fresh copy of ``x``."""
    _load(xc, x)
    out = fn(xc, p)
    if chk:
        _guard(xc, x, uc, uc, p, p0)
    return out


@njit(inline="always")
def _scratch(n, m, p0):
    """Call scratch ``xc, uc``, the caller's ``p0`` and the private copy of ``p`` for one
    kernel or worker."""
    return np.empty(n), np.empty(m), p0, p0.copy()


# ------------------------------------------------------------------ the running cost
@njit(inline="always")
def _running_part(F0, g, h, p, wg, wh, parts, chk, xc, uc, p0, x, u, t):
    """The pieces ``parts`` (``PART_*`` flags) of the penalised running cost F of eq. (8)."""
    val = _call4(F0, x, u, t, p, xc, uc, p0, chk) if parts & PART_F0 else 0.0
    if wh.size and parts & PART_H:
        hv = _call4(h, x, u, t, p, xc, uc, p0, chk)
        if hv.size != wh.size:
            raise CallableOutputError("equality returned an array of the wrong length")
        for k in range(hv.size):
            val += wh[k] * hv[k] * hv[k]
    if wg.size and parts & PART_G:
        gv = _call4(g, x, u, t, p, xc, uc, p0, chk)
        if gv.size != wg.size:
            raise CallableOutputError("inequality returned an array of the wrong length")
        for k in range(gv.size):
            # H+(g), eq. (10); a NaN constraint is not "satisfied": it makes F NaN
            if not gv[k] < 0.0:
                val += wg[k] * gv[k] * gv[k]
    return val


@njit(inline="always")
def _running(F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t):
    """Penalised running cost F of eq. (8)."""
    return _running_part(F0, g, h, p, wg, wh, ALL_PARTS, chk, xc, uc, p0, x, u, t)


@njit(inline="always")
def _slope(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t, out):
    """Augmented slope f = [phi; F] of eq. (13); writes phi into ``out``, returns F."""
    d = _call4(phi, x, u, t, p, xc, uc, p0, chk)
    if d.size != out.size:
        raise CallableOutputError("dynamics returned an array of the wrong length")
    for r in range(out.size):
        out[r] = d[r]
    return _running(F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t)


@njit
def _slope_at(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t, out):
    """``_slope`` as a real call: a ``try`` block in a kernel catches exceptions of
    called functions, not of code inlined into it (numba 0.68)."""
    return _slope(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t, out)


#: the slope of eq. (13) at one point, for kernels of other modules (the second-order
#: sweep's line search computes its forward pass with it)
slope_at = _slope_at


@njit(inline="always")
def _terminal(Phi0, b, p, wb, chk, xc, uc, p0, x):
    """Penalised terminal cost Phi of eq. (9)."""
    val = _call2(Phi0, x, p, xc, uc, p0, chk)
    if wb.size:
        bv = _call2(b, x, p, xc, uc, p0, chk)
        if bv.size != wb.size:
            raise CallableOutputError("final returned an array of the wrong length")
        for k in range(bv.size):
            val += wb[k] * bv[k] * bv[k]
    return val


@njit(inline="always")
def _all_finite(v):
    for r in range(v.size):
        if not np.isfinite(v[r]):
            return False
    return True


@njit
def _rk4_stages(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t, tau, f1, fc1, Z, K, Kc):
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
        Kc[s] = _slope(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, Z[s], u, t + c, K[s])


@njit(int64(*_FNS, VEC, VEC, VEC, int64, VEC, MAT, float64, VEC, VEC, MAT, VEC, MAT, VEC),
      cache=True)
def forward(phi, F0, g, h, p, wg, wh, chk, x0, U, tau, a, q, Xs, C, Fs, Fc):
    """Forward pass: RK4 for steps ``0..k-2``, Adams–Bashforth eq. (15) after.

    Fills states ``Xs``, cost state ``C`` (eq. (11)) and slopes ``Fs, Fc``
    (eq. (16)). With cost weights ``q`` (length N; empty: eq. (15) for the cost
    state too) ``C`` is instead the running sum ``tau sum_{l<i} q(l) Fc(l)``.
    ``chk = 1``: look for writes into the callables' arguments (see the module
    docstring). Returns -1 on success, the first step whose slope or next
    state is not finite, or ``failed_at(i)`` if step ``i`` raised (the
    caller raises).
    """
    N = U.shape[0]
    n = x0.size
    k = a.size
    Z = np.empty((4, n))
    K = np.empty((4, n))
    Kc = np.empty(4)
    xc, uc, p0, p = _scratch(n, U.shape[1], p)
    quad = q.size > 0
    Xs[0] = x0
    C[0] = 0.0
    for i in range(N):
        t = i * tau
        try:
            Fc[i] = _slope_at(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, Xs[i], U[i], t, Fs[i])
        except Exception:  # any exception: the caller replays step i
            return failed_at(i)
        if not (_all_finite(Fs[i]) and np.isfinite(Fc[i])):
            return i
        if i < k - 1:
            try:
                _rk4_stages(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, Xs[i], U[i], t, tau, Fs[i],
                            Fc[i], Z, K, Kc)
            except Exception:
                return failed_at(i)
            w = tau / 6.0
            for r in range(n):
                Xs[i + 1, r] = Xs[i, r] + w * (K[0, r] + 2.0 * K[1, r] + 2.0 * K[2, r] + K[3, r])
            if not quad:
                C[i + 1] = C[i] + w * (Kc[0] + 2.0 * Kc[1] + 2.0 * Kc[2] + Kc[3])
        else:
            for r in range(n):
                acc = 0.0
                for j in range(k):
                    acc += a[j] * Fs[i - j, r]
                Xs[i + 1, r] = Xs[i, r] + tau * acc
            if not quad:
                acc = 0.0
                for j in range(k):
                    acc += a[j] * Fc[i - j]
                C[i + 1] = C[i] + tau * acc
        if quad:    # the cost by the given weights, start-up and Adams steps alike
            C[i + 1] = C[i] + tau * q[i] * Fc[i]
        if not (_all_finite(Xs[i + 1]) and np.isfinite(C[i + 1])):
            return i
    return -1


@njit(float64(*_TERM, VEC, VEC, int64, VEC), cache=True)
def terminal(Phi0, b, p, wb, chk, x):
    """Penalised terminal cost Phi(x(N)), eq. (9)."""
    xc, uc, p0, pw = _scratch(x.size, 0, p)
    return _terminal(Phi0, b, pw, wb, chk, xc, uc, p0, x)


@njit
def _terminal_gradient(Phi0, b, p, wb, mode, chk, xc, uc, p0, x, out):
    """``dPhi/dx`` at ``x`` by finite differences (central unless mode is FORWARD);
    writes ``out`` and returns Phi(x): the first block of eq. (35)."""
    base = _terminal(Phi0, b, p, wb, chk, xc, uc, p0, x)
    xw = x.copy()
    for j in range(x.size):
        v0 = xw[j]
        scale = max(1.0, abs(v0))
        if mode == FORWARD:
            xw[j] = v0 + H_FORWARD * scale
            hp = xw[j] - v0
            fp = _terminal(Phi0, b, p, wb, chk, xc, uc, p0, xw)
            out[j] = (fp - base) / hp
        else:
            xw[j] = v0 + H_CENTRAL * scale
            hp = xw[j] - v0
            fp = _terminal(Phi0, b, p, wb, chk, xc, uc, p0, xw)
            xw[j] = v0 - H_CENTRAL * scale
            hm = v0 - xw[j]
            fm = _terminal(Phi0, b, p, wb, chk, xc, uc, p0, xw)
            out[j] = (fp - fm) / (hp + hm)
        xw[j] = v0
    return base


@njit(float64(*_TERM, VEC, VEC, int64, int64, VEC, VEC), cache=True)
def terminal_gradient(Phi0, b, p, wb, mode, chk, x, out):
    """``dPhi/dx`` at ``x`` (eq. (35)), see :func:`_terminal_gradient`."""
    xc, uc, p0, pw = _scratch(x.size, 0, p)
    return _terminal_gradient(Phi0, b, pw, wb, mode, chk, xc, uc, p0, x, out)


@njit(inline="always")
def _fd_column(phi, F0, g, h, p, wg, wh, mode, chk, xc, uc, p0, x, u, t, fb, fcb, j, col, tmp):
    """Column ``j`` of the augmented Jacobian ``[X U]`` (eq. (36)) by forward or central
    differences of the augmented slope (13); writes ``col``, returns the cost-row entry.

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
        fc = _slope(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t, tmp)
        v[jj] = v0
        for r in range(n):
            col[r] = (tmp[r] - fb[r]) / hh
        return (fc - fcb) / hh
    hc = H_CENTRAL * scale
    v[jj] = v0 + hc
    hp = v[jj] - v0
    fcp = _slope(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t, tmp)
    v[jj] = v0 - hc
    hm = v0 - v[jj]
    fcm = _slope(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, x, u, t, col)
    v[jj] = v0
    for r in range(n):
        col[r] = (tmp[r] - col[r]) / (hp + hm)
    return (fcp - fcm) / (hp + hm)


@njit(inline="always")
def _fd_cost_entry(F0, g, h, p, wg, wh, parts, chk, xc, uc, p0, x, u, t, j):
    """Central difference of the pieces ``parts`` of F (eq. (8)) with respect to
    ``z_j``, ``z = [x; u]``; ``x``, ``u`` are perturbed in place and restored exactly."""
    n = x.size
    v = x if j < n else u
    jj = j if j < n else j - n
    v0 = v[jj]
    hc = H_CENTRAL * max(1.0, abs(v0))
    v[jj] = v0 + hc
    hp = v[jj] - v0
    fcp = _running_part(F0, g, h, p, wg, wh, parts, chk, xc, uc, p0, x, u, t)
    v[jj] = v0 - hc
    hm = v0 - v[jj]
    fcm = _running_part(F0, g, h, p, wg, wh, parts, chk, xc, uc, p0, x, u, t)
    v[jj] = v0
    return (fcp - fcm) / (hp + hm)


@njit(inline="always")
def _penalty_row(c, dc, p, w, one_sided, chk, xc, uc, p0, x, u, t, B, n):
    """Adds the exact gradient of ``sum_k w_k c_k^2`` (``one_sided``: times H+(c_k),
    eq. (10)), ``2 w_k c_k dc_k/dz``, into the cost row ``B[:, n]``."""
    cv = _call4(c, x, u, t, p, xc, uc, p0, chk)
    if cv.size != w.size:
        if one_sided:
            raise CallableOutputError("inequality returned an array of the wrong length")
        raise CallableOutputError("equality returned an array of the wrong length")
    J = _call4(dc, x, u, t, p, xc, uc, p0, chk)
    if J.shape[0] != w.size or J.shape[1] != B.shape[0]:
        if one_sided:
            raise CallableOutputError("inequality_jacobian returned an array of the wrong shape")
        raise CallableOutputError("equality_jacobian returned an array of the wrong shape")
    for k in range(w.size):
        if one_sided and cv[k] < 0.0:     # H+(g) = 0: no contribution
            continue
        ck = 2.0 * w[k] * cv[k]
        for j in range(B.shape[0]):
            B[j, n] += ck * J[k, j]


# explicit signatures on the shared pieces below: one compilation each (callers passing
# integer constants would otherwise get their own literal-typed copies)


@njit(types.void(*_FNS, *_DERIVS, VEC, VEC, VEC, int64, int64, int64, int64, VEC, VEC, VEC, VEC, VEC,
                 float64, VEC, float64, MAT, VEC, VEC), cache=True)
def _point_columns(phi, F0, g, h, dphi, dF0, dg, dh, p, wg, wh, mode, exact, fd, chk, xc, uc, p0,
                   x, u, t, fb, fcb, B, col, tmp):
    """The augmented basic Jacobian ``[X U]`` of eq. (36) at one point, by columns into ``B``.

    FORWARD/CENTRAL: finite differences of the augmented slope (13) (the base
    point of forward differences is the stored slope ``fb, fcb``). ANALYTIC:
    the dynamics rows from ``dphi``; the cost row (the gradient of F, eq. (8))
    exactly for the pieces in ``exact`` (``PART_*`` flags: ``dF0`` for F0, and
    ``2 K_h h dh/dz``, ``2 K_g g H+(g) dg/dz`` for the penalties), plus central
    differences of the pieces in ``fd``. ``x``, ``u`` are perturbed in place and
    restored exactly; ``col``, ``tmp`` are scratch of length n.
    """
    n = x.size
    nv = n + u.size
    if mode != ANALYTIC:
        for j in range(nv):
            B[j, n] = _fd_column(phi, F0, g, h, p, wg, wh, mode, chk, xc, uc, p0, x, u, t, fb, fcb, j,
                                 col, tmp)
            for r in range(n):
                B[j, r] = col[r]
        return
    jac = _call4(dphi, x, u, t, p, xc, uc, p0, chk)
    if jac.shape[0] != n or jac.shape[1] != nv:
        raise CallableOutputError("dynamics_jacobian returned an array of the wrong shape")
    for j in range(nv):
        for r in range(n):
            B[j, r] = jac[r, j]
    if exact & PART_F0:
        d = _call4(dF0, x, u, t, p, xc, uc, p0, chk)
        if d.size != nv:
            raise CallableOutputError("running_cost_gradient returned an array of the wrong "
                                      "length")
        for j in range(nv):
            B[j, n] = d[j]
    else:
        for j in range(nv):
            B[j, n] = 0.0
    if wh.size and exact & PART_H:
        _penalty_row(h, dh, p, wh, False, chk, xc, uc, p0, x, u, t, B, n)
    if wg.size and exact & PART_G:
        _penalty_row(g, dg, p, wg, True, chk, xc, uc, p0, x, u, t, B, n)
    if fd:
        for j in range(nv):
            e = _fd_cost_entry(F0, g, h, p, wg, wh, fd, chk, xc, uc, p0, x, u, t, j)
            # nothing exact: the difference itself (bitwise, not 0.0 + e)
            B[j, n] = e if exact == 0 else B[j, n] + e


@njit(inline="always")
def _accumulate(B, lam, lamc, gx, gu):
    """Vector–Jacobian product ``[X U]^T [lam; lamc]`` from the columns ``B``, added into
    ``gx`` (length n) and ``gu`` (length m), column by column in a fixed order."""
    n = lam.size
    for j in range(B.shape[0]):
        acc = B[j, n] * lamc
        for r in range(n):
            acc += B[j, r] * lam[r]
        if j < n:
            gx[j] += acc
        else:
            gu[j - n] += acc


@njit
def _columns_range(phi, F0, g, h, dphi, dF0, dg, dh, p, wg, wh, mode, exact, fd, chk, U, tau,
                   Xs, Fs, Fc, lo, hi, l0, B, status):
    """One worker: the columns at steps ``lo..hi-1`` into ``B[l - l0]``, with its own
    scratch and copy of ``p``; ``status[l - l0]`` is 1 where a callable raised, else 0."""
    if hi <= lo:
        return
    n = Xs.shape[1]
    m = U.shape[1]
    xc, uc, p0, pw = _scratch(n, m, p)
    xw = np.empty(n)
    uw = np.empty(m)
    col = np.empty(n)
    tmp = np.empty(n)
    for l in range(lo, hi):
        xw[:] = Xs[l]
        uw[:] = U[l]
        status[l - l0] = 0
        try:
            _point_columns(phi, F0, g, h, dphi, dF0, dg, dh, pw, wg, wh, mode, exact, fd, chk,
                           xc, uc, p0, xw, uw, l * tau, Fs[l], Fc[l], B[l - l0], col, tmp)
        except Exception:  # the caller replays step l
            status[l - l0] = 1


@njit(types.void(*_FNS, *_DERIVS, VEC, VEC, VEC, int64, int64, int64, int64, MAT, float64,
                 MAT, MAT, VEC, int64, int64, _T3, _I64V, int64), parallel=True, cache=True)
def _columns_parallel(phi, F0, g, h, dphi, dF0, dg, dh, p, wg, wh, mode, exact, fd, chk, U,
                      tau, Xs, Fs, Fc, l0, l1, B, status, workers):
    """The columns at steps ``l0..l1-1`` on ``workers`` contiguous blocks, in parallel."""
    L = l1 - l0
    for w in prange(workers):
        _columns_range(phi, F0, g, h, dphi, dF0, dg, dh, p, wg, wh, mode, exact, fd, chk, U,
                       tau, Xs, Fs, Fc, l0 + (w * L) // workers,
                       l0 + ((w + 1) * L) // workers, l0, B, status)


@njit(int64(*_FNS, *_TERM, *_DERIVS, VEC, VEC, VEC, VEC, int64, int64, int64, int64, MAT,
            float64, VEC, VEC, MAT, MAT, VEC, MAT, MAT, MAT, MAT, int64, int64), cache=True)
def adjoint(phi, F0, g, h, Phi0, b, dphi, dF0, dg, dh, p, wg, wh, wb, mode, exact, fd, chk,
            U, tau, a, q, Xs, Fs, Fc, Lam, G, W, WS, workers, chunk):
    """Exact gradient of the discrete cost by a backward (adjoint) sweep, Sec. III.

    The row vector ``lam^T(i) = J_x~^T(N) D(i)`` of the paper's recursion
    (28)–(32), carried per physical state instead of forming ``D(i)``: the
    slope ``f(l)`` enters the Adams steps ``i = l .. l+k-1`` with weight
    ``tau a_{i-l+1}`` (eq. (15)), so its adjoint is
    ``mu(l) = tau sum_i a_{i-l+1} lam(i+1)``; the cost state's adjoint is 1
    throughout. Start-up steps are differentiated through all four RK4
    stages. With cost weights ``q`` (see :func:`forward`) the cost adjoint of
    ``Fc(l)`` is ``tau q(l)`` and the RK4 stages carry no cost. The basic Jacobians at ``x(l)`` are evaluated first, on
    ``workers`` threads, for chunks of at most ``chunk`` steps; the stage
    points of the start-up steps are differentiated in the sweep. Writes ``G``
    (N x m) and the state adjoints ``Lam`` (N+1 x n); returns -1, the step at
    which a non-finite adjoint appeared, or ``failed_at(l)`` if step ``l``
    raised (``l = N``: the terminal cost) -- the same status as a sweep that
    evaluates each Jacobian when it reaches it.

    Slope adjoints (unless ``W`` has no rows): ``W[l] = [mu(l); muc(l)]``, the adjoint of
    the augmented slope ``f(l) = [phi; F](x(l), u(l), t_l)`` (for a start-up step the
    adjoint of its first RK4 stage, which is ``f(l)``), and ``WS[3 l + s - 1]`` that of
    stage ``s = 1..3`` of start-up step ``l``: with them the gradient with respect to
    anything the slopes depend on besides ``x`` and ``u`` (the parameters ``p``) is a
    sum over these points, :func:`param_points`.
    """
    N, m = U.shape
    n = Xs.shape[1]
    k = a.size
    p0 = p
    xc, uc, p0, p = _scratch(n, m, p0)
    tmode = FORWARD if mode == FORWARD else CENTRAL
    try:
        terminal_gradient(Phi0, b, p0, wb, tmode, chk, Xs[N], Lam[N])
    except Exception:
        return failed_at(N)
    chunk = max(1, min(chunk, N))
    B = np.empty((chunk, n + m, n + 1))
    status = np.zeros(chunk, np.int64)
    Bs = np.empty((n + m, n + 1))   # columns at an RK4 stage point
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
    quad = q.size > 0
    keep = W.shape[0] > 0
    wc = 0.0 if quad else 1.0   # weight of the RK4 stage costs
    w6, w3 = tau / 6.0, tau / 3.0
    l1 = N
    while l1 > 0:
        l0 = max(0, l1 - chunk)
        _columns_parallel(phi, F0, g, h, dphi, dF0, dg, dh, p0, wg, wh, mode, exact, fd, chk,
                          U, tau, Xs, Fs, Fc, l0, l1, B, status, workers)
        stop = l0 - 1           # the sweep of this chunk ends above the last step that raised
        for l in range(l1 - 1, l0 - 1, -1):
            if status[l - l0]:
                stop = l
                break
        for l in range(l1 - 1, stop, -1):
            t = l * tau
            mu[:] = 0.0
            muc = 0.0
            for i in range(max(l, k - 1), min(l + k - 1, N - 1) + 1):
                c = tau * a[i - l]
                for r in range(n):
                    mu[r] += c * Lam[i + 1, r]
                muc += c
            if quad:
                muc = tau * q[l]
            gx[:] = 0.0
            gu[:] = 0.0
            Bl = B[l - l0]
            if l >= k - 1:
                if keep:
                    for r in range(n):
                        W[l, r] = mu[r]
                    W[l, n] = muc
                _accumulate(Bl, mu, muc, gx, gu)
                for r in range(n):
                    Lam[l, r] = Lam[l + 1, r] + gx[r]
            else:
                # RK4 step l (eq. (15) start-up): reverse through stages 4..1.
                uw[:] = U[l]
                lamn = Lam[l + 1]
                try:
                    _rk4_stages(phi, F0, g, h, p, wg, wh, chk, xc, uc, p0, Xs[l], uw, t, tau, Fs[l],
                                Fc[l], Z, K, Kc)
                    for r in range(n):
                        kb[3, r] = w6 * lamn[r]
                    kbc[3] = wc * w6
                    for s in range(3, 0, -1):
                        ts = t + (0.5 * tau if s < 3 else tau)
                        zb[:] = 0.0
                        xw[:] = Z[s]
                        _point_columns(phi, F0, g, h, dphi, dF0, dg, dh, p, wg, wh, mode,
                                       exact, fd, chk, xc, uc, p0, xw, uw, ts, K[s], Kc[s], Bs, col,
                                       tmp)
                        _accumulate(Bs, kb[s], kbc[s], zb, gu)
                        for r in range(n):
                            gx[r] += zb[r]
                        cs = tau if s == 3 else 0.5 * tau   # z_{s+1} = x + cs * k_s
                        wl = w3 if s > 1 else w6
                        for r in range(n):
                            kb[s - 1, r] = wl * lamn[r] + cs * zb[r]
                        kbc[s - 1] = wc * wl
                except Exception:  # the caller replays step l (only real calls in the block)
                    return failed_at(l)
                # stage 1 sits at x(l): merge it with the Adams-history adjoint mu(l)
                for r in range(n):
                    kb[0, r] += mu[r]
                kbc[0] += muc
                if keep:
                    for s in range(4):
                        row = W[l] if s == 0 else WS[3 * l + s - 1]
                        for r in range(n):
                            row[r] = kb[s, r]
                        row[n] = kbc[s]
                _accumulate(Bl, kb[0], kbc[0], gx, gu)
                for r in range(n):
                    Lam[l, r] = lamn[r] + gx[r]
            for j in range(m):
                G[l, j] = gu[j]
            if not (_all_finite(Lam[l]) and _all_finite(gu)):
                return l
        if stop >= l0:
            return failed_at(stop)
        l1 = l0
    return OK


@njit(int64(*_FNS, *_DERIVS, VEC, VEC, VEC, int64, int64, int64, int64, MAT, float64, MAT,
            MAT, VEC, _T3, _I64V, int64), cache=True)
def step_columns(phi, F0, g, h, dphi, dF0, dg, dh, p, wg, wh, mode, exact, fd, chk, U, tau, Xs,
                 Fs, Fc, B, status, workers):
    """The basic Jacobians of eq. (36) at every step, ``B[l]`` as in :func:`adjoint`
    (bitwise), on ``workers`` threads. Returns the last step that raised, or -1."""
    N = U.shape[0]
    _columns_parallel(phi, F0, g, h, dphi, dF0, dg, dh, p, wg, wh, mode, exact, fd, chk, U,
                      tau, Xs, Fs, Fc, 0, N, B, status, workers)
    for l in range(N - 1, -1, -1):
        if status[l]:
            return l
    return -1


@njit(int64(*_FNS, *_DERIVS, VEC, VEC, VEC, int64, int64, int64, int64, VEC, VEC, float64,
            VEC, float64, MAT), cache=True)
def point_columns(phi, F0, g, h, dphi, dF0, dg, dh, p, wg, wh, mode, exact, fd, chk, x, u, t,
                  fb, fcb, B):
    """Basic Jacobians at one point by columns, ``B`` (n + m, n + 1) as in :func:`adjoint`
    (bitwise the columns the sweep uses), for the teaching recursion (28)–(32)."""
    n = x.size
    xc, uc, p0, pw = _scratch(n, u.size, p)
    _point_columns(phi, F0, g, h, dphi, dF0, dg, dh, pw, wg, wh, mode, exact, fd, chk, xc, uc, p0,
                   x.copy(), u.copy(), t, fb, fcb, B, np.empty(n), np.empty(n))
    return 0


@njit(int64(*_FNS, VEC, VEC, VEC, int64, VEC, VEC, float64, float64, VEC, float64, MAT, MAT,
            VEC), cache=True)
def rk4_stages(phi, F0, g, h, p, wg, wh, chk, x, u, t, tau, f1, fc1, Z, K, Kc):
    """Stage points and slopes of one start-up RK4 step (for the teaching recursion)."""
    xc, uc, p0, pw = _scratch(x.size, u.size, p)
    _rk4_stages(phi, F0, g, h, pw, wg, wh, chk, xc, uc, p0, x, u, t, tau, f1, fc1, Z, K, Kc)
    return 0


# ------------------------------------------------------------------ gradient with respect to p
#: user-supplied derivatives with respect to ``p``, as bit flags: d phi/dp, dF0/dp, dPhi0/dp;
#: ``pexact >> 3`` is the number of columns they return (``cmap``: column of each p entry)
PEXACT_PHI, PEXACT_F0, PEXACT_PHI0 = 1, 2, 4
_PDERIVS = (JACOBIAN_FN, VECTOR_FN, FINAL_FN)   # d phi/dp, dF0/dp, dPhi0/dp


@njit(inline="always")
def _point_param(phi, F0, g, h, dphip, dF0p, p, wg, wh, pexact, cmap, chk, xc, uc, p0, x, u, t,
                 w, sel, tp, tm, out):
    """``out[jj] = w^T d[phi; F]/dp_j`` at one point for ``j = sel[jj]`` (``w`` of length
    n + 1, the slope adjoint): the user derivatives (column ``cmap[j]`` of their output,
    ``-1``: not given) where ``pexact`` says so, central differences of the rest (``p``
    perturbed in place and restored exactly)."""
    n = x.size
    ncol = 0
    for jj in range(sel.size):
        out[jj] = 0.0
        if cmap[sel[jj]] >= 0:
            ncol += 1
    if pexact & PEXACT_PHI and ncol:
        Jp = _call4(dphip, x, u, t, p, xc, uc, p0, chk)
        if Jp.shape[0] != n or Jp.shape[1] != pexact >> 3:
            raise CallableOutputError("dynamics_param_jacobian returned an array of the "
                                      "wrong shape")
        for jj in range(sel.size):
            c = cmap[sel[jj]]
            if c >= 0:
                acc = 0.0
                for r in range(n):
                    acc += w[r] * Jp[r, c]
                out[jj] = acc
    if pexact & PEXACT_F0 and ncol:
        d = _call4(dF0p, x, u, t, p, xc, uc, p0, chk)
        if d.size != pexact >> 3:
            raise CallableOutputError("running_cost_param_gradient returned an array of the "
                                      "wrong length")
        for jj in range(sel.size):
            c = cmap[sel[jj]]
            if c >= 0:
                out[jj] += w[n] * d[c]
    for jj in range(sel.size):
        j = sel[jj]
        covered = cmap[j] >= 0
        fd_phi = not (pexact & PEXACT_PHI and covered)
        fd_parts = (PART_H | PART_G) if pexact & PEXACT_F0 and covered else ALL_PARTS
        v0 = p[j]
        hc = H_CENTRAL * max(1.0, abs(v0))
        p[j] = v0 + hc
        hp = p[j] - v0
        if fd_phi:
            dv = _call4(phi, x, u, t, p, xc, uc, p0, chk)
            if dv.size != n:
                raise CallableOutputError("dynamics returned an array of the wrong length")
            for r in range(n):
                tp[r] = dv[r]
        fp = _running_part(F0, g, h, p, wg, wh, fd_parts, chk, xc, uc, p0, x, u, t)
        p[j] = v0 - hc
        hm = v0 - p[j]
        if fd_phi:
            dv = _call4(phi, x, u, t, p, xc, uc, p0, chk)
            if dv.size != n:
                raise CallableOutputError("dynamics returned an array of the wrong length")
            for r in range(n):
                tm[r] = dv[r]
        fm = _running_part(F0, g, h, p, wg, wh, fd_parts, chk, xc, uc, p0, x, u, t)
        p[j] = v0
        d = hp + hm
        acc = w[n] * (fp - fm) / d
        if fd_phi:
            for r in range(n):
                acc += w[r] * (tp[r] - tm[r]) / d
        out[jj] += acc


@njit
def _param_range(phi, F0, g, h, dphip, dF0p, p, wg, wh, pexact, cmap, chk, U, tau, Xs, W, sel,
                 lo, hi, P, status):
    """One worker: ``P[l] = W[l]^T d[phi; F]/dp`` at steps ``lo..hi-1`` with its own
    scratch and copy of ``p``; ``status[l]`` is 1 where a callable raised."""
    if hi <= lo:
        return
    n = Xs.shape[1]
    m = U.shape[1]
    xc, uc, p0, pw = _scratch(n, m, p)
    tp = np.empty(n)
    tm = np.empty(n)
    for l in range(lo, hi):
        status[l] = 0
        try:
            _point_param_at(phi, F0, g, h, dphip, dF0p, pw, wg, wh, pexact, cmap, chk, xc, uc,
                            p0, Xs[l], U[l], l * tau, W[l], sel, tp, tm, P[l])
        except Exception:  # the caller reports step l
            status[l] = 1


@njit
def _point_param_at(phi, F0, g, h, dphip, dF0p, p, wg, wh, pexact, cmap, chk, xc, uc, p0, x, u,
                    t, w, sel, tp, tm, out):
    """``_point_param`` as a real call, so that a ``try`` around it catches its exceptions."""
    _point_param(phi, F0, g, h, dphip, dF0p, p, wg, wh, pexact, cmap, chk, xc, uc, p0, x, u, t,
                 w, sel, tp, tm, out)


@njit(int64(*_FNS, JACOBIAN_FN, VECTOR_FN, VEC, VEC, VEC, int64, _I64V, int64, MAT, float64, MAT,
            MAT, _I64V, MAT, _I64V, int64), parallel=True, cache=True)
def param_points(phi, F0, g, h, dphip, dF0p, p, wg, wh, pexact, cmap, chk, U, tau, Xs, W, sel, P,
                 status, workers):
    """Parameter part of the gradient at the N grid points, eq. (15) weighted:
    ``P[l, jj] = W[l]^T d[phi; F]/dp_{sel[jj]}`` at ``(x(l), u(l), t_l)``, with the slope
    adjoints ``W`` of :func:`adjoint`, on ``workers`` contiguous blocks in parallel (each
    row by the same code: bitwise independent of ``workers``). Returns the last step that
    raised, or -1."""
    N = U.shape[0]
    for wk in prange(workers):
        _param_range(phi, F0, g, h, dphip, dF0p, p, wg, wh, pexact, cmap, chk, U, tau, Xs, W,
                     sel, (wk * N) // workers, ((wk + 1) * N) // workers, P, status)
    for l in range(N - 1, -1, -1):
        if status[l]:
            return l
    return -1


@njit
def _terminal_part(Phi0, b, p, wb, with_phi0, chk, xc, uc, p0, x):
    """Phi of eq. (9), or only its final-condition penalty ``sum K_b b^2``."""
    val = _call2(Phi0, x, p, xc, uc, p0, chk) if with_phi0 else 0.0
    if wb.size:
        bv = _call2(b, x, p, xc, uc, p0, chk)
        if bv.size != wb.size:
            raise CallableOutputError("final returned an array of the wrong length")
        for k in range(bv.size):
            val += wb[k] * bv[k] * bv[k]
    return val


@njit(int64(*_FNS, *_TERM, *_PDERIVS, VEC, VEC, VEC, VEC, int64, _I64V, int64, MAT, float64,
            VEC, MAT, MAT, VEC, MAT, _I64V, VEC), cache=True)
def param_rest(phi, F0, g, h, Phi0, b, dphip, dF0p, dPhi0p, p, wg, wh, wb, pexact, cmap, chk, U,
               tau, a, Xs, Fs, Fc, WS, sel, out):
    """The rest of dJ/dp after :func:`param_points`: the RK4 stage points 1..3 of the
    start-up steps (stage adjoints ``WS`` of :func:`adjoint`) and ``dPhi/dp`` at x(N)
    (eq. (9); user ``dPhi0p`` if ``pexact`` says so, central differences of the rest).
    Writes ``out`` (length ``sel.size``); returns -1, or ``failed_at`` of the step that
    raised (N: the terminal cost)."""
    N, m = U.shape
    n = Xs.shape[1]
    k = a.size
    xc, uc, p0, pw = _scratch(n, m, p)
    Z = np.empty((4, n))
    K = np.empty((4, n))
    Kc = np.empty(4)
    tp = np.empty(n)
    tm = np.empty(n)
    tmp = np.empty(sel.size)
    uw = np.empty(m)
    for jj in range(sel.size):
        out[jj] = 0.0
    for l in range(min(k - 1, N)):
        t = l * tau
        uw[:] = U[l]
        try:
            _rk4_stages(phi, F0, g, h, pw, wg, wh, chk, xc, uc, p0, Xs[l], uw, t, tau, Fs[l],
                        Fc[l], Z, K, Kc)
            for s in range(1, 4):
                ts = t + (0.5 * tau if s < 3 else tau)
                _point_param_at(phi, F0, g, h, dphip, dF0p, pw, wg, wh, pexact, cmap, chk, xc,
                                uc, p0, Z[s], uw, ts, WS[3 * l + s - 1], sel, tp, tm, tmp)
                for jj in range(sel.size):
                    out[jj] += tmp[jj]
        except Exception:
            return failed_at(l)
    x = Xs[N]
    try:
        ncol = 0
        for jj in range(sel.size):
            if cmap[sel[jj]] >= 0:
                ncol += 1
        if pexact & PEXACT_PHI0 and ncol:
            d = _call2(dPhi0p, x, pw, xc, uc, p0, chk)
            if d.size != pexact >> 3:
                raise CallableOutputError("terminal_cost_param_gradient returned an array of "
                                          "the wrong length")
            for jj in range(sel.size):
                c = cmap[sel[jj]]
                if c >= 0:
                    out[jj] += d[c]
        for jj in range(sel.size):
            j = sel[jj]
            with_phi0 = not (pexact & PEXACT_PHI0 and cmap[j] >= 0)
            v0 = pw[j]
            hc = H_CENTRAL * max(1.0, abs(v0))
            pw[j] = v0 + hc
            hp = pw[j] - v0
            fp = _terminal_part(Phi0, b, pw, wb, with_phi0, chk, xc, uc, p0, x)
            pw[j] = v0 - hc
            hm = v0 - pw[j]
            fm = _terminal_part(Phi0, b, pw, wb, with_phi0, chk, xc, uc, p0, x)
            pw[j] = v0
            out[jj] += (fp - fm) / (hp + hm)
    except Exception:
        return failed_at(N)
    return -1
