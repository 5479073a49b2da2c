"""Gradient optimisers of Sec. IV: gradient descent, SuperSAB and nonlinear CG (eqs. (21), (37)–(39)).

The decision vector is ``w = [u(0); ...; u(N-1)]`` of eq. (37). Every
iteration costs one forward and one backward pass
(:meth:`Discretization.value_and_gradient`); no line search is done, the
scalar learning rate ``eta`` is adapted by the modified SuperSAB rule (38).
:func:`minimize` is a short loop over two parts: a direction rule
(:mod:`bptt.directions`) and a step rule (:mod:`bptt.steps`).
"""

from __future__ import annotations

import copy

import numpy as np

from .design import JointDesign
from .directions import DIRECTIONS, Direction, direction_rule
from .discrete import Discretization, NonFiniteError
from .result import Objective, OptimizeResult, Record, make_result, progress_bar, stall_message
from .status import Status, zero_gradient_message, zero_gradient_refuted
from .steps import StepRule, initial_rate, step_rule

__all__ = ["minimize", "METHODS", "OPTIONS"]

#: the Riccati-sweep methods of :mod:`bptt.ilqr`
SWEEP_METHODS = ("ilqr", "ddp", "newton", "fddp")
METHODS = tuple(DIRECTIONS) + ("l-bfgs-b",) + SWEEP_METHODS

#: options of the CG/GD loop (Sec. IV) and their defaults; ``beta`` only for "momentum",
#: the SuperSAB factors and ``on_increase`` only with ``step="supersab"``
LOOP_DEFAULTS = {"step": "supersab", "eta0": None, "beta_max": 1.0, "beta": 0.5, "d_plus": 1.2,
                 "d_minus": 0.5, "d_minus2": 0.25, "on_increase": "reject"}
_SUPERSAB = ("d_plus", "d_minus", "d_minus2", "on_increase")
_ILQR = ("tol", "mu0", "mu_min", "mu_max", "mu_factor", "armijo", "max_halvings")

#: method -> the method-specific options it reads (beyond the common ones of :func:`minimize`)
OPTIONS = {**{m: tuple(k for k in LOOP_DEFAULTS if k != "beta" or m == "momentum")
              for m in DIRECTIONS},
           "l-bfgs-b": ("maxcor",), "ilqr": _ILQR, "ddp": _ILQR, "newton": _ILQR,
           "fddp": _ILQR + ("x_guess", "accept", "accept_increase", "second_order")}

#: what :func:`minimize` needs of ``disc`` (a Discretization, or e.g. HeldControls)
_PROTOCOL = ("N", "n_u", "check_u", "cost", "value_and_gradient", "simulate")


def _converged(rec, obj, w, J, it, gn, gtol, ftol, window):
    """The stopping tests after an accepted step: ``(status, message)`` or None."""
    if gn == 0.0:
        slope = zero_gradient_refuted(obj.cost, w, J)
        if slope is not None:
            return Status.NO_PROGRESS, zero_gradient_message(slope, it)
        return Status.CONVERGED, (f"converged: the gradient is exactly zero after {it} "
                                  f"iterations (confirmed by central differences of the cost)")
    if gtol > 0 and gn <= gtol * rec.g0:
        return Status.CONVERGED, f"converged: |g| <= {gtol:g} |g0| after {it} iterations"
    if ftol > 0 and rec.stalled(ftol, window):
        return Status.CONVERGED, stall_message(ftol, window, it)
    return None


def _is_int(v):
    return not isinstance(v, bool) and isinstance(v, (int, np.integer))


def _is_real(v):
    return not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))


def _method_name(method):
    if isinstance(method, Direction):
        return method.label
    if isinstance(method, str) and method in METHODS:
        return method
    raise ValueError(f"method must be one of {METHODS} or a bptt.directions.Direction "
                     f"instance, got {method!r}")


def _check(disc, method, max_iter, gtol, ftol, window, callback, options):
    """Common checks, then the per-method table :data:`OPTIONS`; the method's name."""
    if not isinstance(disc, Discretization) and not all(hasattr(disc, a) for a in _PROTOCOL):
        raise TypeError("disc must be a bptt.Discretization (or an object with "
                        f"{', '.join(_PROTOCOL)}, e.g. bptt.controls.HeldControls), "
                        f"got {type(disc).__name__}")
    name = _method_name(method)
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable or None, got {type(callback).__name__}")
    if not _is_int(max_iter) or max_iter < 0:
        raise ValueError(f"max_iter must be a non-negative integer, got {max_iter!r}")
    if not (_is_real(gtol) and np.isfinite(gtol) and gtol >= 0):
        raise ValueError(f"gtol must be a finite float >= 0, got {gtol!r}")
    if ftol is not None and not (_is_real(ftol) and np.isfinite(ftol) and ftol >= 0):
        raise ValueError(f"ftol must be a finite float >= 0, got {ftol!r}")
    if window is not None and (not _is_int(window) or window < 1):
        raise ValueError(f"window must be a positive integer, got {window!r}")
    if name in SWEEP_METHODS:
        for k, v in (("ftol", ftol), ("window", window)):
            if v is not None:
                raise TypeError(f"option {k!r} is not used by method {name!r} (its stopping "
                                f"tests are gtol and tol)")
    allowed = list(OPTIONS.get(name, OPTIONS["dai-yuan"]))
    if isinstance(method, Direction):           # the instance carries beta_max (and beta)
        allowed = [k for k in allowed if k not in ("beta_max", "beta")]
    if name in DIRECTIONS or isinstance(method, Direction):
        step = options.get("step", "supersab")
        if isinstance(step, StepRule) or step == "constant":
            allowed = [k for k in allowed if k not in _SUPERSAB]
            bad = sorted(set(options) & set(_SUPERSAB))
            if bad:
                raise TypeError(f"option {bad[0]!r} is not used by step {_step_name(step)!r} "
                                f"(only by step 'supersab')")
    for k in options:
        if k not in allowed:
            raise TypeError(f"option {k!r} is not used by method {name!r} (its options: "
                            f"{', '.join(allowed) or 'none'})")
    return name


#: methods that honour Problem(u_bounds=...) as bounds
BOUNDED_METHODS = ("l-bfgs-b",) + SWEEP_METHODS


def _check_bounds(disc, name):
    """A bounded problem only for the methods that honour the bounds: the paper's CG/GD
    loop (and controls held over blocks) would ignore them, so they are refused."""
    inner = disc if isinstance(disc, Discretization) else getattr(disc, "disc", None)
    if getattr(inner, "u_lower", None) is None:
        return
    if not isinstance(disc, Discretization):
        raise ValueError(f"disc: {type(disc).__name__} does not carry the problem's u_bounds; "
                         f"use the Discretization itself, or a Problem without u_bounds")
    if name not in BOUNDED_METHODS:
        raise ValueError(
            f"method {name!r} does not honour the problem's u_bounds (only "
            f"{', '.join(BOUNDED_METHODS)} do); for the paper's methods write the limits as "
            f"inequality penalties of eq. (8) on a Problem without u_bounds "
            f"(problem.replace(u_bounds=None, inequality=...))")


def _step_name(step):
    return type(step).__name__ if isinstance(step, StepRule) else step


def minimize(disc: Discretization, u0, method="dai-yuan", *, max_iter: int = 400,
             gtol: float = 0.0, ftol: float | None = None, window: int | None = None,
             callback=None, progress: bool = False, design=None, design_bounds=None,
             design_scale=None, **options) -> OptimizeResult:
    """Minimise the discrete cost ``disc.cost(u)`` from ``u0``.

    Parameters
    ----------
    disc : Discretization
        Or an object with its interface (``N``, ``n_u``, ``check_u``, ``cost``,
        ``value_and_gradient``, ``simulate``), e.g. a
        :class:`bptt.controls.HeldControls` (controls held over blocks; not for
        ``"ilqr"``/``"ddp"``), whose block values are then the unknowns.
    u0 : array (N, n_u)
        Initial control; any earlier solution can be used as a warm start.
    method : str or bptt.directions.Direction
        ``"dai-yuan"`` (eq. (39), the paper's choice), ``"fletcher-reeves"``,
        ``"polak-ribiere"`` (PR+), ``"hestenes-stiefel"``, ``"momentum"``
        (constant ``beta``), ``"gd"`` (eq. (21), beta = 0), or a direction
        rule instance of :mod:`bptt.directions`; beyond the paper,
        ``"l-bfgs-b"`` (scipy's, fed the same gradient), ``"ilqr"`` (Gauss–Newton
        Riccati sweep on the same Jacobians), ``"ddp"`` (with the dynamics'
        second derivatives) and ``"newton"`` (stagewise Newton: those weighted by the
        adjoint's costates), all of :mod:`bptt.ilqr`, order 1 only, and ``"fddp"``
        (feasibility-driven multiple shooting from a state guess ``x_guess``,
        :func:`bptt.ilqr.fddp`).
    max_iter : int
        Iteration budget (0: no step, ``u0`` is returned).
    gtol : float
        Stop when ``|g| <= gtol |g0|`` (0: off).
    ftol, window : float, int
        Stop when the best cost fell by at most ``ftol |J_best|`` over the last
        ``window`` accepted iterations (default 0: off, the paper runs a fixed M;
        window 50). Not for ``"ilqr"``/``"ddp"``.
    callback : callable(iteration, u, cost, grad_norm) -> bool, optional
        Called after every accepted step; return True to stop.
    progress : bool
        Show a progress bar.
    design : sequence of int, optional
        Indices of entries of the parameter array ``p`` optimised together with the
        controls (beyond the paper: its "combined parameter and control
        optimisation"), started from ``disc.params[design]``; the gradient with
        respect to them is :meth:`bptt.Discretization.param_gradient` (the same
        adjoint, eq. (15) weights). The decision vector is ``[u.ravel(), theta]``
        (:class:`bptt.design.JointDesign`; ``callback`` receives it as a row). Only
        for a :class:`Discretization`; ``"l-bfgs-b"`` and the CG/GD methods
        (these without any bounds); ``"ilqr"``/``"ddp"``/``"fddp"`` refuse it.
    design_bounds : pair ``(lo, hi)``, optional
        Bounds of the design, floats or one per entry (``-inf``/``inf`` open), kept
        by ``"l-bfgs-b"`` (the start is clipped into them).
    design_scale : float or one per design entry, optional
        Units in which the optimiser sees the design (default 1): it works on
        ``theta / design_scale``, e.g. the nominal values of physical parameters, so
        that they and the controls are of one order (the gradient is scaled alike;
        ``design``, ``params`` and the bounds stay in the parameters' own units).
    **options
        Method-specific (table :data:`OPTIONS`; any other is rejected naming it
        and the method). CG/GD methods:

        - ``step``: ``"supersab"`` (scalar SuperSAB, eq. (38)), ``"constant"``
          (``eta0`` throughout) or a step rule instance of :mod:`bptt.steps`;
        - ``eta0``: initial learning rate; default :func:`bptt.steps.initial_rate`;
        - ``beta_max`` (1): cap of eq. (39), applied to every CG rule; ``beta``
          (0.5, ``"momentum"`` only); both are set on a rule instance instead;
        - ``d_plus, d_minus, d_minus2`` (1.2, 0.5, 0.25): SuperSAB factors
          ``d+ > 1 > d- > d-- > 0`` of eq. (38), ``step="supersab"`` only;
        - ``on_increase`` (``step="supersab"`` only): ``"paper"`` keeps a step
          that raises J and shrinks eta by ``d--`` (eq. (38) as written);
          ``"reject"`` (default) discards it, shrinks eta by ``d--`` and
          restarts from ``-g``.

        A problem with ``u_bounds`` (:class:`bptt.Problem`) is accepted only by
        ``"l-bfgs-b"`` and the sweep methods, which keep every iterate in the
        box; the paper's methods refuse it (they would ignore the bounds: write the
        limits as the penalties of eq. (8) for them).

        ``"l-bfgs-b"``: ``maxcor`` (20). ``"ilqr"``/``"ddp"``/``"newton"``: ``tol``, ``mu0``,
        ``mu_min``, ``mu_max``, ``mu_factor``, ``armijo``, ``max_halvings``
        (see :func:`bptt.ilqr.ilqr`); ``"fddp"`` also ``x_guess``, ``accept``,
        ``accept_increase``, ``second_order`` (see :func:`bptt.ilqr.fddp`).

    Returns
    -------
    OptimizeResult
        The best iterate, its states and cost (with ``design``: also ``design``, the
        optimal ``p[design]``, and ``params``, the full parameter array), ``status`` (a
        :class:`bptt.status.Status`) / ``success`` / ``message`` saying why the
        run ended (the message names the test that passed or failed), and the
        per-iteration ``history``.
    """
    name = _check(disc, method, max_iter, gtol, ftol, window, callback, options)
    if design is not None:
        return _joint(disc, u0, name, method, design, design_bounds, design_scale,
                      dict(max_iter=max_iter, gtol=gtol, ftol=ftol, window=window,
                           callback=callback, progress=progress, **options))
    for nm, v in (("design_bounds", design_bounds), ("design_scale", design_scale)):
        if v is not None:
            raise TypeError(f"{nm} is given without design: pass design=[indices of "
                            f"params] too, or drop {nm}")
    _check_bounds(disc, name)
    if name == "l-bfgs-b" or name in SWEEP_METHODS:
        return _beyond_the_paper(name, disc, u0, max_iter, gtol, ftol, window, callback,
                                 progress, options)
    o = {**LOOP_DEFAULTS, **options}
    eta0 = o["eta0"]
    if eta0 is not None and not (_is_real(eta0) and np.isfinite(eta0) and eta0 > 0):
        raise ValueError(f"eta0 must be a finite float > 0 or None, got {eta0!r}")
    direction = method if isinstance(method, Direction) else \
        direction_rule(method, o["beta_max"], o["beta"])
    if isinstance(o["step"], StepRule):
        rule = copy.copy(o["step"])
    else:
        rule = step_rule(o["step"], o["d_plus"], o["d_minus"], o["d_minus2"], o["on_increase"])
    ftol = 0.0 if ftol is None else ftol
    window = 50 if window is None else window
    obj = Objective(disc)
    w, J, g = obj.start(u0)
    rec = Record(w, J, float(np.linalg.norm(g)))
    rule.start(initial_rate(obj.cost, w, J, g) if eta0 is None else eta0, J)
    d, status, message = -g, Status.MAX_ITER, f"reached max_iter = {max_iter}"
    bar, it = progress_bar(progress, max_iter, name), 0
    why = None          # the error of the last non-finite trial step
    for it in range(1, max_iter + 1):
        bar.update(1)
        w_new = w + rule.eta * d
        try:
            J_new, g_new = obj.value_and_gradient(w_new)
        except NonFiniteError as exc:
            J_new, g_new, why = np.inf, None, exc
        verdict = rule.judge(J_new, J, rec.best_J)
        if verdict in ("diverge", "non_finite"):
            if verdict == "diverge":
                status, what = Status.DIVERGED, f"diverged at iteration {it}: " + \
                    rule.describe(J_new, rec.best_J)
            else:
                status, what = Status.NON_FINITE, (f"stopped at iteration {it}: the cost or "
                                                   f"gradient became non-finite ({why or 'J = inf'})")
            message = f"{what} (eta = {rule.eta:.3g}); returning the best iterate"
            rec.add(rec.best_J, np.nan, rule.eta, np.nan, False)
            break
        if verdict == "reject":
            rule.rejected()
            d = -g
            rec.add(J, float(np.linalg.norm(g)), rule.eta, 0.0, False)
            if rule.exhausted():
                status, message = _no_decrease(
                    rule, it, J, g, (why or "J = inf") if not np.isfinite(J_new) else None)
                break
            continue
        why = None
        rule.accepted(J_new, J, g_new, g)
        d, b_used = direction.next(g_new, g, d)
        w, J, g = w_new, J_new, g_new
        gn = float(np.linalg.norm(g))
        rec.take(w, J)
        rec.add(J, gn, rule.eta, b_used, True)
        bar.set_postfix(J=f"{J:.6g}", refresh=False)
        stop = _converged(rec, obj, w, J, it, gn, gtol, ftol, window)
        if stop:
            status, message = stop
            break
        if callback is not None and callback(it, w.reshape(obj.shape), J, gn):
            status, message = Status.CALLBACK, f"stopped by callback at iteration {it}"
            break
    bar.close()
    return make_result(disc, rec, status, message, it, obj.n_eval, name, rule.eta0)


def _joint(disc, u0, name, method, design, design_bounds, design_scale, kw):
    """Controls and ``p[design]`` together (:class:`bptt.design.JointDesign`)."""
    if name in SWEEP_METHODS:
        raise ValueError(
            f"method {name!r} cannot optimise design parameters: its Riccati sweep solves "
            f"one quadratic subproblem per step in that step's control, and a parameter "
            f"constant over the whole horizon couples every step (it would need the "
            f"parameter as an extra state with zero dynamics); use method='l-bfgs-b'")
    jd = JointDesign(disc, design, design_bounds, design_scale)
    if jd.u_lower is not None and name not in ("l-bfgs-b",):
        raise ValueError(
            f"method {name!r} does not keep bounds, and this design optimisation has "
            f"{'design_bounds' if jd.bounded else 'the problem u_bounds'}: use "
            f"method='l-bfgs-b', or (for the paper's methods) no design_bounds and "
            f"constraints as the penalties of eq. (8)")
    res = minimize(jd, jd.join(u0), method, **kw)
    u, p = jd.split(res.u)
    res.u, res.design, res.params = u, p[jd.design].copy(), p
    return res


def _beyond_the_paper(method, disc, u0, max_iter, gtol, ftol, window, callback, progress,
                      options):
    if method == "l-bfgs-b":
        from .lbfgsb import lbfgsb
        return lbfgsb(disc, u0, max_iter=max_iter, gtol=gtol,
                      ftol=0.0 if ftol is None else ftol, window=50 if window is None else window,
                      callback=callback, progress=progress, **options)
    from . import ilqr
    solver = {"ilqr": ilqr.ilqr, "ddp": ilqr.ddp, "newton": ilqr.newton,
              "fddp": ilqr.fddp}[method]
    return solver(disc, u0, max_iter=max_iter, callback=callback, progress=progress, gtol=gtol,
                  **options)


def _no_decrease(rule, it, J, g, why=None):
    """Status when every trial step raised the cost until ``eta`` collapsed.

    Non-finite if the last trial step gave a NaN/inf cost or gradient (``why``,
    its error). Converged if even the first rate's predicted first-order decrease
    ``eta0 |g|^2`` is below ``1e-12 |J|`` (a stationary point to working
    precision, e.g. a start at the optimum); otherwise no progress.
    """
    gn = float(np.sqrt(g @ g))
    if why is not None:
        return Status.NON_FINITE, (
            f"stopped at iteration {it}: the trial steps down to eta = {rule.eta:.3g} gave a "
            f"non-finite cost or gradient ({why}); |g| = {gn:.3g}, not converged")
    pred = rule.eta0 * float(g @ g)
    if pred <= 1e-12 * max(abs(J), 1e-300):
        return Status.CONVERGED, (
            f"converged: no decrease possible at working precision after {it} iterations "
            f"(eta0 |g|^2 = {pred:.3g} <= 1e-12 |J|, J = {J:.6g})")
    return Status.NO_PROGRESS, (f"stopped at iteration {it}: no decrease found (eta = "
                                f"{rule.eta:.3g}, |g| = {gn:.3g}); not converged")


