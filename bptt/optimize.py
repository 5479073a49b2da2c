"""Gradient optimisers of Sec. IV: gradient descent, SuperSAB, nonlinear CG (eqs. (21), (37)–(39)).

The decision vector is ``w = [u(0); ...; u(N-1)]`` of eq. (37). Every
iteration costs one forward and one backward pass
(:meth:`Discretization.value_and_gradient`); no line search is done, the
scalar learning rate ``eta`` is adapted by the modified SuperSAB rule (38).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .discrete import Discretization, NonFiniteError

__all__ = ["minimize", "OptimizeResult", "BETA_RULES"]


def _beta_fletcher_reeves(g_new, g, d):
    den = g @ g
    return g_new @ g_new / den if den > 0.0 else 0.0


def _beta_polak_ribiere(g_new, g, d):
    den = g @ g
    return max(0.0, g_new @ (g_new - g) / den) if den > 0.0 else 0.0  # PR+: never negative


def _beta_hestenes_stiefel(g_new, g, d):
    den = d @ (g_new - g)
    return g_new @ (g_new - g) / den if den != 0.0 else 0.0


def _beta_dai_yuan(g_new, g, d):
    den = d @ (g_new - g)                           # eq. (39)
    return g_new @ g_new / den if den > 0.0 else 0.0


#: conjugate-gradient rules for beta in eq. (37); "gd" is beta = 0
BETA_RULES = {
    "gd": lambda g_new, g, d: 0.0,
    "fletcher-reeves": _beta_fletcher_reeves,
    "polak-ribiere": _beta_polak_ribiere,
    "hestenes-stiefel": _beta_hestenes_stiefel,
    "dai-yuan": _beta_dai_yuan,
}
_METHODS = tuple(BETA_RULES) + ("momentum", "l-bfgs-b")


@dataclass
class OptimizeResult:
    """Outcome of :func:`minimize`. ``u`` is the best iterate found, ``x`` its trajectory."""
    u: np.ndarray
    x: np.ndarray
    cost: float
    success: bool
    message: str
    n_iter: int
    n_eval: int
    method: str
    history: dict = field(repr=False)
    eta0: float = float("nan")

    def __repr__(self):
        return (f"OptimizeResult(method={self.method!r}, cost={self.cost:.10g}, "
                f"n_iter={self.n_iter}, success={self.success}, message={self.message!r})")


class _History:
    keys = ("cost", "grad_norm", "eta", "beta", "time", "accepted")

    def __init__(self):
        self.rows = []

    def add(self, *row):
        self.rows.append(row)

    def as_dict(self):
        cols = list(zip(*self.rows)) if self.rows else [()] * len(self.keys)
        return {k: np.array(c, dtype=bool if k == "accepted" else float)
                for k, c in zip(self.keys, cols)}


def _auto_eta(vg, w, J, g):
    """Initial rate: minimiser of the parabola through J(w), its slope along -g and one trial."""
    s = float(g @ g)
    gmax = float(np.max(np.abs(g)))
    if gmax == 0.0:
        return 1.0
    eta_t = 1e-2 * max(1.0, float(np.max(np.abs(w)))) / gmax
    for _ in range(30):
        try:
            J_t = vg(w - eta_t * g, grad=False)
        except NonFiniteError:
            J_t = np.inf
        if np.isfinite(J_t) and J_t < J + 1e6 * max(abs(J), 1.0):
            break
        eta_t *= 0.1
    c = 2.0 * (J_t - J + eta_t * s) / eta_t ** 2
    if not np.isfinite(c) or c <= 0.0:
        return 10.0 * eta_t
    return float(np.clip(s / c, 1e-3 * eta_t, 1e3 * eta_t))


def minimize(disc: Discretization, u0, method: str = "dai-yuan", step: str = "supersab",
             max_iter: int = 400, eta0: float | None = None, beta_max: float = 1.0,
             beta: float = 0.5, d_plus: float = 1.2, d_minus: float = 0.5,
             d_minus2: float = 0.25, on_increase: str = "reject", gtol: float = 0.0,
             callback=None, progress: bool = False) -> OptimizeResult:
    """Minimise the discrete cost ``disc.cost(u)`` from ``u0``.

    Parameters
    ----------
    disc : Discretization
    u0 : array (N, n_u)
        Initial control; any earlier solution can be used as a warm start.
    method : str
        ``"dai-yuan"`` (eq. (39), the paper's choice), ``"fletcher-reeves"``,
        ``"polak-ribiere"`` (PR+), ``"hestenes-stiefel"``, ``"momentum"``
        (constant ``beta``), ``"gd"`` (eq. (21), beta = 0), or ``"l-bfgs-b"``
        (scipy's, fed the same gradient; a modern reference).
    step : {"supersab", "constant"}
        Learning-rate rule: scalar SuperSAB, eq. (38), or a constant ``eta0``.
    eta0 : float, optional
        Initial learning rate; default: the minimiser of a parabola fitted
        along ``-g`` at ``u0`` (one extra cost evaluation, more if the trial
        step gives a non-finite cost and has to be shortened).
    beta_max : float
        Cap of eq. (39), applied to every CG rule; 1 is safe, ~1.2 faster.
    d_plus, d_minus, d_minus2 : float
        SuperSAB factors ``d+ > 1 > d- > d--> 0`` of eq. (38).
    on_increase : {"reject", "paper"}
        What to do when J rises. ``"paper"``: keep the step and shrink eta by
        ``d--`` (eq. (38) as written; can diverge for a large ``eta0``).
        ``"reject"`` (default): discard the step, shrink eta by ``d--`` and
        restart from ``-g``.
    gtol : float
        Stop when ``|g| <= gtol |g0|``.
    callback : callable(iteration, u, cost, grad_norm) -> bool, optional
        Called after every accepted step; return True to stop.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    OptimizeResult
        ``success`` is False when the run diverged or found no decrease;
        reaching ``max_iter`` is a success (the paper runs a fixed M
        iterations), the ``message`` says which stop applied. With the best
        iterate ``u``, its states ``x``, ``cost``, and
        ``history`` (per iteration: cost, grad_norm, eta, beta, time,
        accepted).
    """
    if not isinstance(disc, Discretization):
        raise TypeError(f"disc must be a bptt.Discretization, got {type(disc).__name__}")
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    if step not in ("supersab", "constant"):
        raise ValueError(f'step must be "supersab" or "constant", got {step!r}')
    if on_increase not in ("reject", "paper"):
        raise ValueError(f'on_increase must be "reject" or "paper", got {on_increase!r}')
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise ValueError(f"max_iter must be a non-negative integer, got {max_iter!r}")
    if not 0.0 < d_minus2 < d_minus < 1.0 < d_plus:
        raise ValueError("SuperSAB factors must satisfy 0 < d_minus2 < d_minus < 1 < d_plus, "
                         f"got d_minus2={d_minus2}, d_minus={d_minus}, d_plus={d_plus}")
    if eta0 is not None and not (np.isfinite(eta0) and eta0 > 0):
        raise ValueError(f"eta0 must be a finite float > 0 or None, got {eta0!r}")
    if not beta_max >= 0:
        raise ValueError(f"beta_max must be >= 0, got {beta_max!r}")
    shape = (disc.N, disc.n_u)
    w = disc.check_u(u0).ravel().copy()
    n_eval = 0

    def vg(wv, grad=True):
        nonlocal n_eval
        n_eval += 1
        if grad:
            J_, G_ = disc.value_and_gradient(wv.reshape(shape))
            if not np.all(np.isfinite(G_)):
                raise NonFiniteError("the gradient is not finite")
            return J_, G_.ravel()
        return disc.cost(wv.reshape(shape))

    try:
        J, g = vg(w)
    except NonFiniteError as exc:
        raise NonFiniteError(f"u0 gives a non-finite cost or gradient: {exc}") from exc
    t0 = time.perf_counter()
    hist = _History()
    g0 = float(np.linalg.norm(g))
    hist.add(J, g0, np.nan, np.nan, 0.0, True)

    if method == "l-bfgs-b":
        return _lbfgsb(disc, vg, w, J, g, max_iter, gtol, callback, progress, hist, t0, shape,
                       lambda: n_eval)

    if eta0 is None:
        eta0 = _auto_eta(vg, w, J, g)
    eta = float(eta0)
    best_w, best_J = w.copy(), J
    d = -g
    message, success = f"reached max_iter = {max_iter}", True
    rule = BETA_RULES.get(method)
    bar = _progress_bar(progress, max_iter, method)
    it = 0
    for it in range(1, max_iter + 1):
        w_new = w + eta * d
        try:
            J_new, g_new = vg(w_new)
        except NonFiniteError:
            J_new, g_new = np.inf, None
        b_used = np.nan
        accepted = True
        if not np.isfinite(J_new):
            if step == "constant" or on_increase == "paper":
                message, success = (f"diverged at iteration {it}: the cost became non-finite "
                                    f"(eta = {eta:.3g}); returning the best iterate"), False
                hist.add(best_J, np.nan, eta, np.nan, time.perf_counter() - t0, False)
                break
            accepted = False
        elif J_new > J and step == "supersab" and on_increase == "reject":
            accepted = False
        elif step == "constant" and J_new > 1e8 * max(abs(hist.rows[0][0]), 1e-300):
            message, success = (f"diverged at iteration {it}: J = {J_new:.3g} with constant "
                                f"eta = {eta:.3g}; returning the best iterate"), False
            hist.add(best_J, np.nan, eta, np.nan, time.perf_counter() - t0, False)
            break
        if not accepted:
            eta *= d_minus2
            d = -g
            hist.add(J, float(np.linalg.norm(g)), eta, 0.0, time.perf_counter() - t0, False)
            if eta < 1e-14 * eta0:
                message, success = (f"stopped at iteration {it}: no decrease found "
                                    f"(eta = {eta:.3g})"), False
                break
            bar.update(1)
            continue
        if step == "supersab":
            if J_new > J:                       # only with on_increase="paper"
                eta *= d_minus2
            elif g_new @ g >= 0.0:
                eta *= d_plus
            else:
                eta *= d_minus
        if method == "momentum":
            b_used = beta
        else:
            b_used = rule(g_new, g, d)
        b_used = min(b_used, beta_max) if np.isfinite(b_used) else 0.0
        d = -g_new + b_used * d
        if d @ g_new >= 0.0:                    # not a descent direction: restart
            d = -g_new
            b_used = 0.0
        w, J, g = w_new, J_new, g_new
        if J < best_J:
            best_w, best_J = w.copy(), J
        gn = float(np.linalg.norm(g))
        hist.add(J, gn, eta, b_used, time.perf_counter() - t0, True)
        bar.update(1)
        bar.set_postfix(J=f"{J:.6g}", refresh=False)
        if gn == 0.0:
            message = f"converged: the gradient is exactly zero after {it} iterations"
            break
        if gtol > 0 and gn <= gtol * g0:
            message = f"converged: |g| <= {gtol:g} |g0| after {it} iterations"
            break
        if callback is not None and callback(it, w.reshape(shape), J, gn):
            message = f"stopped by callback at iteration {it}"
            break
    bar.close()
    u_best = best_w.reshape(shape).copy()
    return OptimizeResult(u=u_best, x=disc.simulate(u_best), cost=best_J, success=success,
                          message=message, n_iter=it, n_eval=n_eval, method=method,
                          history=hist.as_dict(), eta0=float(eta0))


class _NoBar:
    def update(self, n=1):
        pass

    def set_postfix(self, **kw):
        pass

    def close(self):
        pass


def _progress_bar(progress, total, desc):
    if not progress:
        return _NoBar()
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, leave=True)


def _lbfgsb(disc, vg, w, J, g, max_iter, gtol, callback, progress, hist, t0, shape, n_eval):
    from scipy.optimize import minimize as sp_minimize

    cache = {}

    def fun(wv):
        try:
            Jv, gv = vg(wv)
        except NonFiniteError:
            return np.inf, np.zeros_like(wv)
        cache["last"] = (wv.copy(), Jv, gv)
        return Jv, gv

    bar = _progress_bar(progress, max_iter, "l-bfgs-b")
    state = {"it": 0, "stop": False}

    def cb(wk):
        state["it"] += 1
        wl, Jv, gv = cache["last"]
        if not np.array_equal(wl, wk):
            try:
                Jv, gv = vg(wk)
            except NonFiniteError:
                Jv, gv = np.inf, np.full_like(wk, np.nan)
        gn = float(np.linalg.norm(gv))
        hist.add(Jv, gn, np.nan, np.nan, time.perf_counter() - t0, True)
        bar.update(1)
        if callback is not None and callback(state["it"], wk.reshape(shape), Jv, gn):
            raise StopIteration

    g0 = float(np.linalg.norm(g))
    opts = {"maxiter": max_iter, "maxfun": 20 * max_iter + 20, "ftol": 0.0,
            "gtol": max(gtol * g0 / np.sqrt(w.size), 0.0) if gtol > 0 else 0.0, "maxcor": 20}
    res = sp_minimize(fun, w, jac=True, method="L-BFGS-B", callback=cb, options=opts)
    bar.close()
    u_best = res.x.reshape(shape).copy()
    Jb = disc.cost(u_best)
    return OptimizeResult(u=u_best, x=disc.simulate(u_best), cost=Jb, success=bool(res.success),
                          message=str(res.message), n_iter=int(res.nit), n_eval=n_eval(),
                          method="l-bfgs-b", history=hist.as_dict())
