"""Gradient optimisers of Sec. IV: gradient descent, SuperSAB and nonlinear CG (eqs. (21), (37)–(39)).

The decision vector is ``w = [u(0); ...; u(N-1)]`` of eq. (37). Every
iteration costs one forward and one backward pass
(:meth:`Discretization.value_and_gradient`); no line search is done, the
scalar learning rate ``eta`` is adapted by the modified SuperSAB rule (38).
:func:`minimize` is a short loop over two parts: a direction rule
(:mod:`bptt.directions`) and a step rule (:mod:`bptt.steps`).
"""

from __future__ import annotations

import numpy as np

from .controls import HeldControls
from .directions import DIRECTIONS, direction_rule
from .discrete import Discretization, NonFiniteError
from .result import Objective, OptimizeResult, Record, make_result, progress_bar, stall_message
from .steps import initial_rate, step_rule

__all__ = ["minimize", "METHODS"]

METHODS = tuple(DIRECTIONS) + ("l-bfgs-b", "ilqr", "ddp")


def _converged(rec, it, gn, gtol, ftol, window):
    """The stopping tests after an accepted step; a message or None."""
    if gn == 0.0:
        return f"converged: the gradient is exactly zero after {it} iterations"
    if gtol > 0 and gn <= gtol * rec.g0:
        return f"converged: |g| <= {gtol:g} |g0| after {it} iterations"
    if ftol > 0 and rec.stalled(ftol, window):
        return stall_message(ftol, window, it)
    return None


def _check(disc, method, max_iter, eta0, ftol, window):
    if not isinstance(disc, (Discretization, HeldControls)):
        raise TypeError("disc must be a bptt.Discretization (or bptt.controls.HeldControls), "
                        f"got {type(disc).__name__}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise ValueError(f"max_iter must be a non-negative integer, got {max_iter!r}")
    if eta0 is not None and not (np.isfinite(eta0) and eta0 > 0):
        raise ValueError(f"eta0 must be a finite float > 0 or None, got {eta0!r}")
    if not (np.isfinite(ftol) and ftol >= 0):
        raise ValueError(f"ftol must be a finite float >= 0, got {ftol!r}")
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")


def minimize(disc: Discretization, u0, method: str = "dai-yuan", step: str = "supersab",
             max_iter: int = 400, eta0: float | None = None, beta_max: float = 1.0,
             beta: float = 0.5, d_plus: float = 1.2, d_minus: float = 0.5,
             d_minus2: float = 0.25, on_increase: str = "reject", gtol: float = 0.0,
             ftol: float = 0.0, window: int = 50, callback=None, progress: bool = False,
             **options) -> OptimizeResult:
    """Minimise the discrete cost ``disc.cost(u)`` from ``u0``.

    Parameters
    ----------
    disc : Discretization
        Or a :class:`bptt.controls.HeldControls` (controls held over blocks; not for
        ``"ilqr"``/``"ddp"``), whose block values are then the unknowns.
    u0 : array (N, n_u)
        Initial control; any earlier solution can be used as a warm start.
    method : str
        ``"dai-yuan"`` (eq. (39), the paper's choice), ``"fletcher-reeves"``,
        ``"polak-ribiere"`` (PR+), ``"hestenes-stiefel"``, ``"momentum"``
        (constant ``beta``), ``"gd"`` (eq. (21), beta = 0); beyond the paper,
        ``"l-bfgs-b"`` (scipy's, fed the same gradient), ``"ilqr"`` (Gauss–Newton
        Riccati sweep on the same Jacobians) and ``"ddp"`` (with the dynamics'
        second derivatives), both of :mod:`bptt.ilqr`, order 1 only; extra
        keyword ``options`` go to them.
    step : {"supersab", "constant"}
        Learning-rate rule: scalar SuperSAB, eq. (38), or a constant ``eta0``.
    eta0 : float, optional
        Initial learning rate; default: :func:`bptt.steps.initial_rate`.
    beta_max : float
        Cap of eq. (39), applied to every CG rule; 1 is safe, ~1.2 faster.
    d_plus, d_minus, d_minus2 : float
        SuperSAB factors ``d+ > 1 > d- > d-- > 0`` of eq. (38).
    on_increase : {"reject", "paper"}
        ``"paper"``: keep a step that raises J and shrink eta by ``d--``
        (eq. (38) as written). ``"reject"`` (default): discard it, shrink eta
        by ``d--`` and restart from ``-g``.
    gtol : float
        Stop when ``|g| <= gtol |g0|``.
    ftol, window : float, int
        Stop when the best cost fell by at most ``ftol |J_best|`` over the last
        ``window`` accepted iterations (0: off, the paper runs a fixed M); also
        for ``"l-bfgs-b"``.
    callback : callable(iteration, u, cost, grad_norm) -> bool, optional
        Called after every accepted step; return True to stop.
    progress : bool
        Show a progress bar.

    Returns
    -------
    OptimizeResult
        The best iterate, its states and cost, ``status`` / ``success`` /
        ``message`` saying why the run ended, and the per-iteration ``history``.
    """
    _check(disc, method, max_iter, eta0, ftol, window)
    if method in ("l-bfgs-b", "ilqr", "ddp"):
        return _beyond_the_paper(method, disc, u0, max_iter, gtol, ftol, window, callback,
                                 progress, options)
    if options:
        raise TypeError(f"unexpected keyword arguments for method {method!r}: {sorted(options)}")
    direction = direction_rule(method, beta_max, beta)
    rule = step_rule(step, d_plus, d_minus, d_minus2, on_increase)
    obj = Objective(disc)
    w, J, g = obj.start(u0)
    rec = Record(w, J, float(np.linalg.norm(g)))
    rule.start(initial_rate(obj.cost, w, J, g) if eta0 is None else eta0, J)
    d, status, message = -g, "max_iter", f"reached max_iter = {max_iter}"
    bar, it = progress_bar(progress, max_iter, method), 0
    for it in range(1, max_iter + 1):
        bar.update(1)
        w_new = w + rule.eta * d
        try:
            J_new, g_new = obj.value_and_gradient(w_new)
        except NonFiniteError:
            J_new, g_new = np.inf, None
        verdict = rule.judge(J_new, J)
        if verdict == "diverge":
            what = f"J = {J_new:.3g}" if np.isfinite(J_new) else "the cost became non-finite"
            status, message = "diverged", (f"diverged at iteration {it}: {what} (eta = "
                                           f"{rule.eta:.3g}); returning the best iterate")
            rec.add(rec.best_J, np.nan, rule.eta, np.nan, False)
            break
        if verdict == "reject":
            rule.rejected()
            d = -g
            rec.add(J, float(np.linalg.norm(g)), rule.eta, 0.0, False)
            if rule.exhausted():
                status, message = _no_decrease(rule, it, J, g)
                break
            continue
        rule.accepted(J_new, J, g_new, g)
        d, b_used = direction.next(g_new, g, d)
        w, J, g = w_new, J_new, g_new
        gn = float(np.linalg.norm(g))
        rec.take(w, J)
        rec.add(J, gn, rule.eta, b_used, True)
        bar.set_postfix(J=f"{J:.6g}", refresh=False)
        stop = _converged(rec, it, gn, gtol, ftol, window)
        if stop:
            status, message = "converged", stop
            break
        if callback is not None and callback(it, w.reshape(obj.shape), J, gn):
            status, message = "callback", f"stopped by callback at iteration {it}"
            break
    bar.close()
    return make_result(disc, rec, status, message, it, obj.n_eval, method, rule.eta0)


def _beyond_the_paper(method, disc, u0, max_iter, gtol, ftol, window, callback, progress,
                      options):
    if method == "l-bfgs-b":
        from .lbfgsb import lbfgsb
        return lbfgsb(disc, u0, max_iter=max_iter, gtol=gtol, ftol=ftol, window=window,
                      callback=callback, progress=progress, **options)
    from . import ilqr
    solver = ilqr.ilqr if method == "ilqr" else ilqr.ddp
    return solver(disc, u0, max_iter=max_iter, callback=callback, progress=progress, gtol=gtol,
                  **options)


def _no_decrease(rule, it, J, g):
    """Status when every trial step raised the cost until ``eta`` collapsed.

    Converged if even the first rate's predicted first-order decrease
    ``eta0 |g|^2`` is below ``1e-12 |J|`` (a stationary point to working
    precision, e.g. a start at the optimum); otherwise no progress.
    """
    pred = rule.eta0 * float(g @ g)
    if pred <= 1e-12 * max(abs(J), 1e-300):
        return "converged", (f"converged: no decrease possible at working precision after {it} "
                             f"iterations (eta0 |g|^2 = {pred:.3g}, J = {J:.6g})")
    return "no_progress", (f"stopped at iteration {it}: no decrease found (eta = {rule.eta:.3g}, "
                           f"|g| = {np.sqrt(g @ g):.3g})")


