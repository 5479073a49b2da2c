"""Control bounds ``lo <= u(t) <= hi`` as bounds (beyond the paper, which penalises them).

``Problem(..., u_bounds=(lo, hi))``: each side a scalar, an ``(n_u,)`` array, an
``(N, n_u)`` array (one row per grid step ``t_i = i tau``, ``i = 0..N-1``: the
controls of eq. (15) are held over a step) or a callable ``t -> scalar or
(n_u,)`` evaluated on that grid. ``-inf``/``+inf`` leave a side open. The
Problem checks what it can without a grid; :func:`on_grid` checks the rest when
a grid is known. Solvers that honour them: iLQR/DDP (a box QP per step,
:mod:`bptt._boxqp`) and L-BFGS-B.
"""

from __future__ import annotations

import numpy as np


def _side(value, n_u, name):
    """One side as a float array of shape (n_u,) or (rows, n_u), or a callable."""
    if callable(value):
        return value
    if isinstance(value, bool):
        raise TypeError(f"{name} must be a float, an array or a callable of t, got a bool")
    try:
        arr = np.array(value, dtype=np.float64, copy=True, order="C")
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a float, an array of shape (n_u,) = ({n_u},) or "
                        f"(N, n_u), or a callable of t; got {type(value).__name__}") from exc
    if arr.ndim == 0:
        arr = np.full(n_u, float(arr))
    if not (arr.shape == (n_u,) or (arr.ndim == 2 and arr.shape[1] == n_u and arr.shape[0] > 0)):
        raise ValueError(f"{name} must be a scalar or have shape (n_u,) = ({n_u},) or "
                         f"(N, {n_u}), got shape {arr.shape}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} must not contain NaN (use -inf/+inf for an open side)")
    arr.flags.writeable = False
    return arr


def check(u_bounds, n_u):
    """``u_bounds`` of :class:`bptt.Problem` normalised: None or ``(lo, hi)`` with each side
    an array or a callable; raises naming the argument on anything else."""
    if u_bounds is None:
        return None
    if not isinstance(u_bounds, (tuple, list)) or len(u_bounds) != 2:
        raise TypeError(f"u_bounds must be None or a pair (lo, hi), got "
                        f"{type(u_bounds).__name__}")
    lo = _side(u_bounds[0], n_u, "u_bounds lower side (lo)")
    hi = _side(u_bounds[1], n_u, "u_bounds upper side (hi)")
    if isinstance(lo, np.ndarray) and isinstance(hi, np.ndarray):
        if lo.ndim == 2 and hi.ndim == 2 and lo.shape != hi.shape:
            raise ValueError(f"u_bounds: lo has shape {lo.shape} but hi has {hi.shape}")
        _ordered(np.broadcast_to(lo, np.broadcast_shapes(lo.shape, hi.shape)),
                 np.broadcast_to(hi, np.broadcast_shapes(lo.shape, hi.shape)))
    return (lo, hi)


def _ordered(lo, hi):
    if np.any(lo == np.inf):
        raise ValueError("u_bounds: a lower bound is +inf (no control satisfies it)")
    if np.any(hi == -np.inf):
        raise ValueError("u_bounds: an upper bound is -inf (no control satisfies it)")
    bad = np.argwhere(lo > hi)
    if bad.size:
        where = tuple(int(v) for v in bad[0])
        raise ValueError(f"u_bounds: need lo <= hi, got lo = {lo[where]:g} > hi = "
                         f"{hi[where]:g} at index {where}")


def _resolve(side, t, n_u, name):
    N = t.size
    if isinstance(side, np.ndarray):
        if side.ndim == 1:
            return np.broadcast_to(side, (N, n_u))
        if side.shape[0] != N:
            raise ValueError(f"{name} has {side.shape[0]} rows but the grid has N = {N} steps "
                             f"(one row per step t_i = i tau, i = 0..N-1)")
        return side
    out = np.empty((N, n_u))
    for i, ti in enumerate(t):
        try:
            v = np.asarray(side(float(ti)), dtype=np.float64)
        except Exception as exc:
            raise ValueError(f"{name}: the callable failed at t = {ti:.6g}: {exc}") from exc
        if v.shape not in ((), (n_u,)):
            raise ValueError(f"{name}: the callable must return a float or shape ({n_u},), "
                             f"got shape {v.shape} at t = {ti:.6g}")
        if np.any(np.isnan(v)):
            raise ValueError(f"{name}: the callable returned NaN at t = {ti:.6g}")
        out[i] = v
    return out


def on_grid(u_bounds, t, n_u):
    """``(lo, hi)``, read-only float arrays (N, n_u) on the grid ``t`` (N,), or
    ``(None, None)`` without bounds (or with every side open)."""
    if u_bounds is None:
        return None, None
    lo = np.array(_resolve(u_bounds[0], t, n_u, "u_bounds lower side (lo)"), order="C")
    hi = np.array(_resolve(u_bounds[1], t, n_u, "u_bounds upper side (hi)"), order="C")
    _ordered(lo, hi)
    if np.all(np.isneginf(lo)) and np.all(np.isposinf(hi)):
        return None, None
    lo.flags.writeable = False
    hi.flags.writeable = False
    return lo, hi


def project(u, lo, hi):
    """``u`` clipped into the box (a new array); ``u`` itself without bounds."""
    return u if lo is None else np.minimum(np.maximum(u, lo), hi)


def projected_gradient(G, u, lo, hi):
    """The gradient with the entries zeroed that would push a control on a bound outward:
    zero exactly at a KKT point of ``min J, lo <= u <= hi``."""
    if lo is None:
        return G
    P = G.copy()
    P[(u <= lo) & (G > 0)] = 0.0
    P[(u >= hi) & (G < 0)] = 0.0
    return P
