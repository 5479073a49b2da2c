"""scipy's L-BFGS-B fed the package's exact gradient: a modern reference beside Sec. IV's methods.

Not part of the paper: a quasi-Newton method with a line search, on the same
cost and BPTT gradient, returning the same :class:`~bptt.result.OptimizeResult`.
"""

from __future__ import annotations

import numpy as np

from .discrete import NonFiniteError
from .result import Objective, Record, make_result, progress_bar, stall_message

__all__ = ["lbfgsb"]


def lbfgsb(disc, u0, max_iter: int = 400, gtol: float = 0.0, ftol: float = 0.0,
           window: int = 50, callback=None, progress: bool = False, maxcor: int = 20):
    """Minimise ``disc.cost`` with ``scipy.optimize.minimize(method="L-BFGS-B")``.

    ``gtol`` is relative, as in :func:`bptt.minimize` (``|g| <= gtol |g0|``,
    mapped onto scipy's max-norm test), and ``ftol``/``window`` is the same
    stalled-best-cost test as there; scipy's own ``ftol`` is off, so the run
    ends at ``max_iter``, at one of these tests, or when the line search fails.
    """
    from scipy.optimize import minimize as sp_minimize

    obj = Objective(disc)
    w, J, g = obj.start(u0)
    g0 = float(np.linalg.norm(g))
    rec = Record(w, J, g0)
    last = {}

    def fun(wv):
        try:
            Jv, gv = obj.value_and_gradient(wv)
        except NonFiniteError:
            return np.inf, np.zeros_like(wv)
        last["w"], last["J"], last["g"] = wv.copy(), Jv, gv
        return Jv, gv

    bar = progress_bar(progress, max_iter, "l-bfgs-b")
    state = {"it": 0, "stopped": False, "stalled": False}

    def cb(wk):
        state["it"] += 1
        Jv, gv = last["J"], last["g"]
        if not np.array_equal(last["w"], wk):
            try:
                Jv, gv = obj.value_and_gradient(wk)
            except NonFiniteError:
                Jv, gv = np.inf, np.full_like(wk, np.nan)
        gn = float(np.linalg.norm(gv))
        rec.add(Jv, gn, np.nan, np.nan, True)
        bar.update(1)
        if ftol > 0 and rec.stalled(ftol, window):
            state["stalled"] = True
            raise StopIteration
        if callback is not None and callback(state["it"], wk.reshape(obj.shape), Jv, gn):
            state["stopped"] = True
            raise StopIteration

    opts = {"maxiter": max_iter, "maxfun": 20 * max_iter + 20, "ftol": 0.0,
            "gtol": max(gtol * g0 / np.sqrt(w.size), 0.0) if gtol > 0 else 0.0,
            "maxcor": maxcor}
    res = sp_minimize(fun, w, jac=True, method="L-BFGS-B", callback=cb, options=opts)
    bar.close()
    rec.best_w, rec.best_J = res.x.copy(), disc.cost(res.x.reshape(obj.shape))
    message = str(res.message)
    if state["stalled"]:
        status, message = "converged", stall_message(ftol, window, int(res.nit))
    elif state["stopped"]:
        status = "callback"
    elif res.success:
        status = "converged"
    elif res.nit >= max_iter:
        status = "max_iter"
    else:
        status = "no_progress"
    return make_result(disc, rec, status, message, int(res.nit), obj.n_eval, "l-bfgs-b")
