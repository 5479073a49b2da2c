"""scipy's L-BFGS-B fed the package's exact gradient: a modern reference beside Sec. IV's methods.

Not part of the paper: a quasi-Newton method with a line search, on the same
cost and BPTT gradient, returning the same :class:`~bptt.result.OptimizeResult`.
"""

from __future__ import annotations

import numpy as np

from . import _bounds
from .discrete import NonFiniteError
from .result import Objective, Record, make_result, progress_bar, stall_message
from .status import Status, zero_gradient_message, zero_gradient_refuted
from .steps import DIVERGENCE_FACTOR

__all__ = ["lbfgsb"]


def _check(max_iter, gtol, ftol, window, maxcor):
    def is_int(v):
        return not isinstance(v, bool) and isinstance(v, (int, np.integer))
    if not is_int(max_iter) or max_iter < 0:
        raise ValueError(f"max_iter must be a non-negative integer, got {max_iter!r}")
    for name, v in (("gtol", gtol), ("ftol", ftol)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite float >= 0, got {v!r}")
    if not is_int(window) or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")
    if not is_int(maxcor) or maxcor < 1:
        raise ValueError(f"maxcor must be a positive integer for method 'l-bfgs-b', "
                         f"got {maxcor!r}")


def lbfgsb(disc, u0, max_iter: int = 400, gtol: float = 0.0, ftol: float = 0.0,
           window: int = 50, callback=None, progress: bool = False, maxcor: int = 20):
    """Minimise ``disc.cost`` with ``scipy.optimize.minimize(method="L-BFGS-B")``.

    ``gtol`` is relative, as in :func:`bptt.minimize` (``|g| <= gtol |g0|``,
    mapped onto scipy's max-norm test), and ``ftol``/``window`` is the same
    stalled-best-cost test as there; scipy's own ``ftol`` is off. The status
    is decided by these tests on the final iterate, not by scipy's message:
    ``"converged"`` only if one of them holds (or the gradient is exactly zero
    and central differences of the cost confirm it); a line search that ends
    with no decrease (scipy's ``ABNORMAL`` or ``RELATIVE REDUCTION OF F <=
    FACTR*EPSMCH``, which with its ``ftol`` off means the last step did not
    decrease J) is ``"converged"`` only if the quasi-Newton model predicts a
    further decrease ``g' H^-1 g / 2 <= 1e-12 |J|`` (nothing left at working
    precision), else ``"no_progress"``, or ``"non_finite"`` if it met NaN/inf;
    a cost below ``-1e8 max(|J0|, 1)`` is ``"diverged"`` (unbounded below).
    ``max_iter = 0`` returns ``u0`` without a step.

    Control bounds of the problem (``Problem(u_bounds=...)``, on the grid
    ``disc.u_lower``, ``disc.u_upper``) go to scipy's ``bounds=``: ``u0`` is
    clipped into the box, every iterate stays in it, and ``grad_norm`` and the
    tests above use the *projected* gradient (entries pushing a control on its
    bound outward set to zero; zero exactly at a KKT point).
    """
    from scipy.optimize import minimize as sp_minimize

    _check(max_iter, gtol, ftol, window, maxcor)
    obj = Objective(disc)
    lo, hi = getattr(disc, "u_lower", None), getattr(disc, "u_upper", None)
    if lo is None and getattr(getattr(disc, "disc", None), "u_lower", None) is not None:
        raise ValueError(f"disc: {type(disc).__name__} does not carry the problem's u_bounds; "
                         f"use the Discretization itself, or a Problem without u_bounds")
    if lo is not None:
        u0 = _bounds.project(disc.check_u(u0), lo, hi)
        lo, hi = lo.ravel(), hi.ravel()

    def pg(wv, gv):
        return _bounds.projected_gradient(gv, wv, lo, hi)

    w, J, g = obj.start(u0)
    g0 = float(np.linalg.norm(pg(w, g)))
    rec = Record(w, J, g0)
    if max_iter == 0:
        return make_result(disc, rec, Status.MAX_ITER, "reached max_iter = 0", 0, obj.n_eval,
                           "l-bfgs-b")
    last = {"w": w.copy(), "J": J, "g": g}
    state = {"it": 0, "stop": None, "why": None, "J": J}
    floor = -DIVERGENCE_FACTOR * max(abs(J), 1.0)

    def fun(wv):
        try:
            Jv, gv = obj.value_and_gradient(wv)
        except NonFiniteError as exc:
            state["why"] = exc
            return np.inf, np.zeros_like(wv)
        last["w"], last["J"], last["g"] = wv.copy(), Jv, gv
        return Jv, gv

    bar = progress_bar(progress, max_iter, "l-bfgs-b")

    def cb(wk):
        state["it"] += 1
        it = state["it"]
        Jv, gv = last["J"], last["g"]
        if not np.array_equal(last["w"], wk):
            try:
                Jv, gv = obj.value_and_gradient(wk)
            except NonFiniteError:
                Jv, gv = np.inf, np.full_like(wk, np.nan)
        if Jv < state["J"]:             # non-finite trials before a decrease do not matter
            state["why"] = None
        state["J"] = min(state["J"], Jv)
        gn = float(np.linalg.norm(pg(wk, gv)))
        rec.add(Jv, gn, np.nan, np.nan, True)
        bar.update(1)
        if Jv < floor:
            state["stop"] = (Status.DIVERGED, (
                f"diverged at iteration {it}: J = {Jv:.3g} < -{DIVERGENCE_FACTOR:g} "
                f"max(|J0|, 1): the cost is unbounded below"))
            raise StopIteration
        if ftol > 0 and rec.stalled(ftol, window):
            state["stop"] = (Status.CONVERGED, stall_message(ftol, window, it))
            raise StopIteration
        if callback is not None and callback(it, wk.reshape(obj.shape), Jv, gn):
            state["stop"] = (Status.CALLBACK, f"stopped by callback at iteration {it}")
            raise StopIteration

    opts = {"maxiter": max_iter, "maxfun": 20 * max_iter + 20, "ftol": 0.0,
            "gtol": max(gtol * g0 / np.sqrt(w.size), 0.0) if gtol > 0 else 0.0,
            "maxcor": int(maxcor)}
    bounds = None if lo is None else np.column_stack([lo, hi])
    res = sp_minimize(fun, w, jac=True, method="L-BFGS-B", callback=cb, options=opts,
                      bounds=bounds)
    bar.close()
    rec.best_w, rec.best_J = res.x.copy(), disc.cost(res.x.reshape(obj.shape))
    nit = int(res.nit)
    if state["stop"] is not None:
        status, message = state["stop"]
    else:
        status, message = _final_status(obj, rec, res, last, state["why"], nit, max_iter, gtol,
                                        pg)
    return make_result(disc, rec, status, message, nit, obj.n_eval, "l-bfgs-b")


def _final_status(obj, rec, res, last, why, nit, max_iter, gtol, pg):
    """The stated tests on scipy's final iterate (scipy's own claim is only reported);
    ``pg(w, g)`` projects a gradient on the box (identity without bounds)."""
    scipy_says = f"scipy: {res.message}"
    w = res.x
    if np.array_equal(last["w"], w):
        gv = last["g"]
    else:
        try:
            gv = obj.value_and_gradient(w)[1]
        except NonFiniteError as exc:
            return Status.NON_FINITE, (f"stopped at iteration {nit}: the final iterate has a "
                                       f"non-finite gradient ({exc}); {scipy_says}")
    full = gv
    gv = pg(w, gv)
    gn, g0 = float(np.linalg.norm(gv)), rec.g0
    if gn == 0.0 and np.any(full != 0.0):
        return Status.CONVERGED, (
            f"converged: the projected gradient is exactly zero after {nit} iterations "
            f"(every nonzero gradient entry pushes a control on its bound outward: a KKT "
            f"point)")
    if gn == 0.0:
        slope = zero_gradient_refuted(obj.cost, w, rec.best_J)
        if slope is not None:
            return Status.NO_PROGRESS, zero_gradient_message(slope, nit)
        return Status.CONVERGED, (f"converged: the gradient is exactly zero after {nit} "
                                  f"iterations (confirmed by central differences of the cost)")
    if gtol > 0 and gn <= gtol * g0:
        return Status.CONVERGED, f"converged: |g| <= {gtol:g} |g0| after {nit} iterations"
    if nit >= max_iter:
        return Status.MAX_ITER, f"reached max_iter = {max_iter}"
    rel = f"|g| = {gn:.3g} = {gn / g0:.3g} |g0|" if g0 > 0 else f"|g| = {gn:.3g}"
    if why is not None:
        return Status.NON_FINITE, (
            f"stopped at iteration {nit}: the line search met a non-finite cost or gradient "
            f"({why}) and found no decrease; {rel}, not converged ({scipy_says})")
    J = rec.best_J
    pred = 0.5 * float(gv @ res.hess_inv.matvec(gv)) if hasattr(res, "hess_inv") else np.inf
    if 0.0 <= pred <= 1e-12 * abs(J):
        return Status.CONVERGED, (
            f"converged: the quasi-Newton model predicts a further decrease "
            f"g' H^-1 g / 2 = {pred:.3g} <= 1e-12 |J| after {nit} iterations (nothing left at "
            f"working precision; {scipy_says})")
    return Status.NO_PROGRESS, (
        f"stopped at iteration {nit}: the line search found no decrease and no stopping test "
        f"holds ({rel}, model-predicted decrease {pred:.3g} > 1e-12 |J|); not converged "
        f"({scipy_says})")
