"""Reproduce Sec. V.B–C: every optimisation behind Figs. 1–8 and the convergence claim.

    python -m bptt.paper --out results/            # budgeted (M = 400) and converged runs
    python -m bptt.paper --out /tmp/r --iterations 60 --gd-iterations 300   # quick look

Writes ``results.json`` (per figure: RMS and peak tracking error, peak beta,
peak |a_y|, peak roll, integral of dT^2 and delta_r^2, iterations, final cost,
wall time), ``trajectories.npz`` (the records the figures are drawn from) and
``fig1.png`` ... ``fig8.png``, ``convergence.png``.

Setting as in the paper: t_f = 6 s, tau = 3 ms (N = 2000), first-order Adams,
Dai–Yuan CG with SuperSAB for the budgeted runs; exact Jacobians (the paper:
forward differences). Every case also runs to convergence (:func:`run`); the
best cost known per case comes from :mod:`bptt.study.paper.best`. Manoeuvre
choices are documented in :class:`bptt.study.manoeuvres.DoubleLaneChange`.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from numba import njit

from ...discrete import NonFiniteError, discretize
from ...problem import Problem
from ...optimize import minimize
from .. import interrupt, store
from ..cli import count, nonnegative, output_dir
from ..book import best_constant_eta
from ..case import (CASES, MANOEUVRE, N, OPTIMISED, TAU, TF, Setting, build, passive,
                    passive_name, record)
from .claims import convergence_summary, corridor_metrics, metrics

__all__ = ["run_case", "run", "load", "last_drop", "add_best_known", "steer_rate",
           "adams_order_accuracy", "adams_order_sweep", "lq_benchmark", "pr_benchmark", "update_adams_order",
           "update_adams_order_sweep", "SWEEP_FILE", "main"]


def _finite_check(rec, name):
    for k in ("X", "Y", "U", "phi", "ay"):
        if not np.all(np.isfinite(rec[k])):
            raise FloatingPointError(f"{name}: non-finite {k} in the optimised trajectory")


def run_case(setting: Setting, actuators, mu, task, delta_f=None, ref=None, u0=None,
             progress=True, label="", exit=True, **opt):
    """Optimise one case; returns ``(record, result, wall time, disc)``."""
    disc = build(setting, actuators, mu, task, delta_f, ref, exit)
    u0 = np.zeros((N, disc.n_u)) if u0 is None else u0
    t0 = time.perf_counter()
    kw = dict(method="dai-yuan", max_iter=setting.iterations, beta_max=setting.beta_max,
              progress=progress)
    kw.update(opt)
    res = minimize(disc, u0, **kw)
    wall = time.perf_counter() - t0
    rec = record(res.states, res.u, disc.t, disc.problem.params, actuators)
    _finite_check(rec, label or actuators)
    return rec, res, wall, disc


def _strip(rec):
    return {k: v for k, v in rec.items() if k != "actuators"}


def last_drop(cost, frac=0.1):
    """Relative fall of the best cost over the last ``frac`` of a run's iterations."""
    J = np.minimum.accumulate(np.asarray(cost, float))
    k = max(int(round((1 - frac) * (J.size - 1))), 0)
    return float((J[k] - J[-1]) / abs(J[-1]))


def steer_rate(rec):
    """Peak front road-wheel steering rate of a record, deg/s (first differences over tau)."""
    return float(np.max(np.abs(np.diff(np.degrees(rec["delta_f"])))) / TAU)


def _chain(s, solve, tag, log, parts=None, chain="budget"):
    """The cases of :data:`~bptt.study.case.CASES` in the order they depend on each other.

    ``solve(case, disc) -> (OptimizeResult, wall, history)``. A case replays the front
    steering of the case its ``steering`` names and tracks the path reached by the one its
    ``reference`` names, both from this chain; a case with ``passive`` is compared with
    the uncontrolled car on its road and steering. ``parts``
    (:class:`~bptt.study.store.Checkpoints`): finished cases are read from there instead
    of solved, and each newly solved case is written there. Returns
    ``(metrics by case, records, discretisations by case, (u, cost history) by case)``.
    """
    t = s.t

    def reference(man):
        XR, YR = man.reference(t)
        return {"t": t, "X": XR, "Y": YR}

    cases, recs, discs, runs = {}, {"reference": reference(s.manoeuvre)}, {}, {}
    steering, reached, passive_of = {}, {}, {}
    for c in CASES.values():
        man = c.manoeuvre or s.manoeuvre
        ref0, t_mid = reference(man), man.t_split
        df = None if c.steering == OPTIMISED else steering[c.steering]
        ref = None if c.reference == MANOEUVRE else reached[c.reference]
        if c.passive:
            key = passive_name(c.mu)
            if passive_of.setdefault(key, c.steering) != c.steering:
                raise ValueError(f"case {c.name!r}: {key} is already the passive car steered by "
                                 f"{passive_of[key]!r}")
            if key not in cases:
                p = passive(s, c.mu, df)
                cases[key] = metrics(p, ref if ref is not None else ref0, t_mid)
                if c.corridor:
                    cases[key].update(corridor_metrics(p, man))
                recs[key] = _strip(p)
        disc = c.build(s, df, ref)
        part = f"{chain}_{c.name}"
        done = parts.get(part) if parts is not None else None
        if done is not None:
            arrays, m = done
            rec = {k[4:]: v for k, v in arrays.items() if k.startswith("rec/")}
            hist, u = arrays["history"], rec["u"]
            log(f"{tag} {c.title}: finished before, read back")
        else:
            log(f"{tag} {c.title}")
            res, wall, hist = solve(c, disc)
            rec = _strip(record(res.states, res.u, disc.t, disc.problem.params, c.actuators))
            _finite_check(rec, c.name)
            u = res.u
            m = metrics(rec, ref if ref is not None else ref0, t_mid)
            m.update(iterations=int(hist.size - 1), final_cost=float(res.cost),
                     initial_cost=float(hist[0]), wall_time_s=round(wall, 2),
                     status=res.status, message=res.message, success=bool(res.success),
                     last10_drop=last_drop(hist), peak_steer_rate_deg_s=steer_rate(rec))
            if c.corridor:
                m.update(corridor_metrics(rec, man))
            if parts is not None:
                parts.put(part, {"history": hist, **{"rec/" + k: v for k, v in rec.items()}}, m)
            log(f"{tag} {c.name}: J {m['initial_cost']:.5g} -> {m['final_cost']:.5g} in "
                f"{m['iterations']} iterations, {m['wall_time_s']:.1f} s ({m['status']}); "
                f"rms_ey {m['rms_ey_m']:.3f} m, peak a_y {m['peak_ay_g']:.3f} g, roll "
                f"{m['peak_roll_deg']:.2f} deg")
        cases[c.name] = m
        recs[c.name] = rec
        recs[c.name + "_history"] = {"cost": hist}
        discs[c.name], runs[c.name] = disc, (u, hist)
        steering[c.name] = np.asarray(rec["delta_f"][:N]).copy()
        reached[c.name] = {"t": t, "X": rec["X"], "Y": rec["Y"]}
    for c in CASES.values():
        if c.reference != MANOEUVRE:
            recs[c.reference + "_reached"] = reached[c.reference]
    return cases, recs, discs, runs


def run(out="results", iterations=400, gd_iterations=4000, beta_max=1.0, ftol=1e-4, window=50,
        max_converge=3000, progress=True, figures=True, log=print):
    """Run every case twice; commit results.json, trajectories.npz and the figures to the
    store ``out`` (:mod:`bptt.study.store`).

    1. **Budget** (the paper): Dai–Yuan + SuperSAB, ``M = iterations`` from
       ``u = 0``, ``beta_max`` (default 1, the paper's safe value). Stored under
       ``results["budget"]``, records ``budget_<case>``; claim 6 is judged here.
    2. **Converged** (beyond the paper): ``M`` Dai–Yuan iterations from ``u = 0``,
       then L-BFGS-B with the same gradient until the best cost falls by at most
       ``ftol`` (relative) over ``window`` iterations (``minimize``'s ``ftol``/``window``).
       A case built from no other case's result (Figs. 1 and 6) continues its budgeted
       run (same problem); the others take the converged chain's steering and path, so
       they are other problems than the budget's and get their own Dai–Yuan start.
       Stored under ``results["cases"]``; claims 1–5 are judged here.

    The convergence study repeats the budgeted Fig. 1 with the other cap (1.2,
    the paper's faster one) and with plain gradient descent at a constant rate.
    If the store holds ``best_known.json`` (:mod:`bptt.study.paper.best`) with the best
    costs found for the same problems, each case gets ``best_known_cost`` and ``gap``.

    ``out`` is checked before any work; every finished case is kept in ``out/.partial/``
    so that a rerun with the same arguments resumes; the output is committed at the end
    in one step (an interrupted run leaves the previous output as it was).
    """
    for name, v, lo in (("iterations", iterations, 0), ("gd_iterations", gd_iterations, 0),
                        ("max_converge", max_converge, 0), ("window", window, 1)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < lo:
            raise ValueError(f"{name} must be an int >= {lo}, got {v!r}")
    for name, v in (("beta_max", beta_max), ("ftol", ftol)):
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    st = store.Store(out, create=True)
    s = Setting(iterations=iterations, beta_max=beta_max)
    man = s.manoeuvre
    results = {"setting": {"tf": TF, "tau": TAU, "N": N, "order": s.order,
                           "jacobian": s.jacobian, "method": "dai-yuan + supersab",
                           "iterations": iterations, "beta_max": s.beta_max,
                           "converged": {"method": "M Dai-Yuan iterations from u = 0, then "
                                                   "l-bfgs-b (beyond the paper)",
                                         "ftol": ftol, "window": window,
                                         "max_iter": max_converge},
                           "manoeuvre": {k: getattr(man, k) for k in man.__dataclass_fields__}}}
    parts = store.Checkpoints(st, {"setting": results["setting"], "gd_iterations": gd_iterations,
                                   "cases": [repr(c) for c in CASES.values()]})
    t_start, cpu_start = time.perf_counter(), time.process_time()
    budget_walls = {}

    def solve_budget(case, disc):
        t0 = time.perf_counter()
        res = minimize(disc, np.zeros((N, disc.n_u)), method="dai-yuan", max_iter=iterations,
                       beta_max=s.beta_max, progress=progress)
        return res, time.perf_counter() - t0, np.asarray(res.history["cost"])

    def solve_converged(case, disc):
        # a case built from no other case's result solves the budget's own problem: continue
        # the budgeted run. The others replay another steering (and track another path): a
        # budget-like Dai-Yuan run from u = 0 on the new problem first (measured: warm
        # starts from the budgeted controls spun the wet-road car and stalled at 15-25x the
        # cost; L-BFGS-B from u = 0 stalled after 3 iterations on Fig. 7)
        same = not case.depends_on
        t0 = time.perf_counter()
        if same:
            u_b, hist_b = budget_runs[case.name]
        else:
            b = minimize(disc, np.zeros((N, disc.n_u)), method="dai-yuan", max_iter=iterations,
                         beta_max=s.beta_max, progress=progress)
            u_b, hist_b = b.u, np.asarray(b.history["cost"])
        t_dy = results["budget"][case.name]["wall_time_s"] if same else time.perf_counter() - t0
        t0 = time.perf_counter()
        res = minimize(disc, u_b, method="l-bfgs-b", max_iter=max_converge, ftol=ftol,
                       window=window, progress=progress)
        wall = time.perf_counter() - t0 + t_dy
        hist = np.concatenate([hist_b, res.history["cost"][1:]])
        return res, wall, hist

    results["budget"], rb, discs, budget_runs = _chain(
        s, solve_budget, "[budget M = %d]" % iterations, log, parts)
    results["cases"], rc, _, _ = _chain(s, solve_converged, "[converged]", log, parts,
                                     "converged")
    recs = {**rc, **{"budget_" + k: v for k, v in rb.items()}}
    disc1 = discs["fig1"]

    # Convergence claim (budgeted Fig. 1): plain gradient (constant eta) vs Dai-Yuan, beta_max
    done = parts.get("convergence")
    if done is None:
        log(f"Convergence: gradient descent, constant eta, {gd_iterations} iterations")
        conv = {}
        u0 = np.zeros((N, disc1.n_u))
        eta_gd, eta_ok = best_constant_eta(disc1, u0)
        if not eta_ok:
            log(f"warning: no constant rate tried gave a monotone start; using eta = {eta_gd:.3g}")
        t0 = time.perf_counter()
        gd = minimize(disc1, u0, method="gd", step="constant", eta0=eta_gd,
                      max_iter=gd_iterations, progress=progress)
        conv["gd_constant"] = {"eta": eta_gd, "eta_monotone": eta_ok,
                               "cost": np.asarray(gd.history["cost"]),
                               "wall": time.perf_counter() - t0}
        t0 = time.perf_counter()
        other = 1.0 if s.beta_max != 1.0 else 1.2
        alt = minimize(disc1, u0, method="dai-yuan", max_iter=iterations, beta_max=other,
                       progress=progress)
        conv["dy_beta_other"] = {"beta_max": other, "cost": np.asarray(alt.history["cost"]),
                                 "wall": time.perf_counter() - t0}
        parts.put("convergence", {k: v["cost"] for k, v in conv.items()},
                  {k: {a: b for a, b in v.items() if a != "cost"} for k, v in conv.items()})
    else:
        costs, meta = done
        conv = {k: {**meta[k], "cost": costs[k]} for k in meta}
        log("Convergence: finished before, read back")
    conv["dy_fig1"] = {"beta_max": s.beta_max, "cost": budget_runs["fig1"][1]}
    results["convergence"] = convergence_summary(conv, iterations)
    recs["convergence"] = {k: np.asarray(v["cost"]) for k, v in conv.items()}
    recs["convergence"]["converged_fig1"] = rc["fig1_history"]["cost"]
    done = parts.get("adams_order")
    if done is None:
        log("Claim 7: accuracy of the discrete optimum against the Adams order")
        results["adams_order"] = adams_order_accuracy()
        parts.put("adams_order", {}, results["adams_order"])
    else:
        results["adams_order"] = done[1]
    results["total_wall_time_s"] = round(time.perf_counter() - t_start, 1)
    # the machine may be shared: the process's CPU time says what the run itself cost
    results["total_cpu_time_s"] = round(time.process_time() - cpu_start, 1)
    if parts.resumed:
        results["resumed_parts"] = list(parts.resumed)
        log(f"resumed {len(parts.resumed)} finished parts: {', '.join(parts.resumed)}")
    if "best_known.json" in st:
        add_best_known(results, st.read_json("best_known.json"))

    flat = {f"{name}/{k}": np.asarray(v) for name, rec in recs.items() for k, v in rec.items()}
    files = {"results.json": store.json_bytes(results), "trajectories.npz": store.npz_bytes(flat)}
    stale = []
    if figures:
        from .figures import draw_figures
        files.update(draw_figures(results, {n: dict(r) for n, r in recs.items()}))
    else:               # figures of an earlier run would no longer show these records
        stale = [n for n in st.files if n.endswith(".png")]
    st.commit(files, remove=stale)
    parts.clear()
    log(f"wrote {st.path}: {', '.join(sorted(files))}; total {results['total_wall_time_s']} s")
    return results


def add_best_known(results, best):
    """Gap of every budgeted and converged case to the best cost found for the same
    discrete problem (``best``: the contents of ``best_known.json``, written by
    :mod:`bptt.study.paper.best`); an entry recorded from other converged runs (different
    start costs) is ignored. A budgeted case built from another case's result solves
    another problem than its converged twin and gets no gap."""
    for name, b in best["cases"].items():
        conv = results["cases"].get(name)
        if conv is None or abs(b["start_cost"] - conv["final_cost"]) > 1e-9 * abs(b["start_cost"]):
            continue
        J = min(b["best_cost"], conv["final_cost"])
        for part in ("cases", "budget"):
            m = results[part][name]
            if part == "budget" and CASES[name].depends_on:
                continue
            m["best_known_cost"] = J
            m["best_known_by"] = b["by"]
            m["gap"] = float((m["final_cost"] - J) / abs(J))


def lq_benchmark():
    """The 2-state LQ problem of the Adams-order check (claim 7) and of chapter 7."""
    from ... import examples as ex
    return ex.linear_quadratic([[0.0, 1.0], [-1.0, 0.5]], [[0.0], [1.0]], np.diag([1.0, 0.5]),
                               [[0.2]], np.diag([2.0, 1.0]), x0=[1.0, -0.5], tf=1.0)


#: the stated convergence test of every optimum of the order study (L-BFGS-B): the relative
#: gradient norm |g| <= ORDER_GTOL |g0|, or a best cost that fell by at most ORDER_FTOL |J|
#: over the last ORDER_WINDOW iterations
ORDER_GTOL, ORDER_FTOL, ORDER_WINDOW, ORDER_MAX_ITER = 1e-9, 1e-13, 40, 3000
#: restarts of a run whose line search failed before the test held
ORDER_RESTARTS = 3
#: an error is reported only if it exceeds this many times the run's optimisation error
ORDER_MARGIN = 10.0


def _opt_error(r):
    """Optimisation error of a run: the fall of its best cost over its last ``m`` iterations,
    ``m = min(ORDER_WINDOW, max(1, n // 4))`` of ``n`` (the window of the stated test, or the
    last quarter of a short run that met the gradient test), at least 1e-15 |J| (rounding)."""
    best = np.minimum.accumulate(np.asarray(r.history["cost"], float))
    m = min(ORDER_WINDOW, max(1, (best.size - 1) // 4))
    fall = float(best[-m - 1] - best[-1]) if best.size > 1 else 0.0
    return max(fall, 1e-15 * abs(float(r.cost)))


@njit(cache=True)
def _pr_jacobian(x, u, t, p):
    # d/d(x1, x2, u) of the parallel reactions' dynamics (bptt.examples.parallel_reactions)
    out = np.zeros((2, 3))
    out[0, 0] = -(u[0] + 0.5 * u[0] * u[0])
    out[0, 2] = -(1.0 + u[0]) * x[0]
    out[1, 0] = u[0]
    out[1, 2] = x[0]
    return out


@njit(cache=True)
def _box_jacobian(x, u, t, p):
    out = np.zeros((2, 3))
    out[0, 2] = 1.0
    out[1, 2] = -1.0
    return out


def pr_benchmark(weight=1e3):
    """The parallel reactions of :func:`bptt.examples.parallel_reactions` (bound 0 <= u <= 5
    as the penalty of eq. (8)) with their exact Jacobians, so that the BPTT gradient of
    eqs. (28)-(36) carries no finite-difference error."""
    from ... import examples as ex
    base = ex.parallel_reactions(weight=weight)
    return Problem(base.dynamics, base.x0, base.tf, 1, terminal_cost=base.terminal_cost,
                   inequality=base.inequality, inequality_weight=weight, params=base.params,
                   dynamics_jacobian=_pr_jacobian, inequality_jacobian=_box_jacobian)


def _order_run(problem, N, k, rule, u0, jacobian):
    """L-BFGS-B on one discrete problem, stopped by the stated test (``ORDER_GTOL``, or
    ``ORDER_FTOL`` over ``ORDER_WINDOW``); ``None`` if it ran away (non-finite)."""
    d = discretize(problem, N, order=k, jacobian=jacobian, cost_rule=rule)
    try:
        with np.errstate(over="ignore", invalid="ignore"):   # runaways are expected (k >= 4)
            r = minimize(d, u0, method="l-bfgs-b", max_iter=ORDER_MAX_ITER, gtol=ORDER_GTOL,
                         ftol=ORDER_FTOL, window=ORDER_WINDOW)
            # a failed line search far from the test: restart from the best iterate with a
            # fresh quasi-Newton memory, while that still lowers the cost
            for _ in range(ORDER_RESTARTS):
                if r.status != "no_progress":
                    break
                r2 = minimize(d, r.u, method="l-bfgs-b", max_iter=ORDER_MAX_ITER,
                              gtol=ORDER_GTOL, ftol=ORDER_FTOL, window=ORDER_WINDOW)
                if not r2.cost < r.cost and r2.status == "no_progress":
                    break
                r = r2
            return r
    except NonFiniteError:
        return None


def _prolong(u, N):
    """A coarse optimum as the start on the finer grid: each sample repeated (held control)."""
    if u is None or N % u.shape[0]:
        return None
    return np.repeat(u, N // u.shape[0], axis=0)


def _order_entry(a, k, r, bounded, value, extra=None):
    """Record run ``r`` of order ``k`` in ``a``: its status, and its error ``value`` only if
    the optimum is ``bounded``, converged and its error exceeds ``ORDER_MARGIN`` times the
    optimisation error (else listed under ``not_converged`` with that status)."""
    key = str(k)
    a["messages"][key] = r.message if r is not None else "non-finite cost"
    a["status"][key] = str(r.status) if r is not None else "non_finite"
    a["iterations"][key] = int(r.n_iter) if r is not None else 0
    if not bounded:
        a["unbounded"].append(k)
        return
    oe = _opt_error(r)
    a["opt_error"][key] = oe
    if extra is not None:
        extra[0][key] = extra[1]
    if r.status == "converged" and value > ORDER_MARGIN * oe:
        a["error"][key] = value
    else:
        a["not_converged"].append(k)


def _accuracy(orders, N_lq, N_pr, rules, starts=None):
    """One level of the order study; ``(results, optimal controls)``, the controls keyed
    ``(rule, problem, k)`` for bounded optima, as warm starts for a finer level."""
    from ... import examples as ex
    lq = lq_benchmark()
    J_lq = ex.lq_continuous_optimum(lq)
    pr = pr_benchmark()
    starts = starts or {}
    out, controls = {}, {}
    for rule in rules:
        res = {"lq": {"tau": 1.0 / N_lq, "J_exact": J_lq, "error": {}, "unbounded": [],
                      "not_converged": [], "opt_error": {}, "status": {}, "iterations": {},
                      "messages": {}},
               "parallel_reactions": {"tau": 1.0 / N_pr, "J_exact": ex.PARALLEL_REACTIONS_J,
                                      "error": {}, "unbounded": [], "not_converged": [],
                                      "opt_error": {}, "status": {}, "iterations": {},
                                      "messages": {},
                                      "penalty": {}}}
        for k in orders:
            u0 = _prolong(starts.get((rule, "lq", k)), N_lq)
            r = _order_run(lq, N_lq, k, rule, np.zeros((N_lq, 1)) if u0 is None else u0,
                           "analytic")
            ok = r is not None and r.status != "diverged" and r.cost >= 0.0
            _order_entry(res["lq"], k, r, ok, abs(r.cost - J_lq) if ok else np.nan)
            if ok:
                controls[rule, "lq", k] = r.u
            u0 = _prolong(starts.get((rule, "parallel_reactions", k)), N_pr)
            r = _order_run(pr, N_pr, k, rule, np.ones((N_pr, 1)) if u0 is None else u0,
                           "analytic")
            x2 = float(r.states[-1, 1]) if r is not None else np.nan
            pen = float(r.cost + x2) if r is not None else np.nan
            # a negative penalty integral is a reward from negative weights: no optimum
            ok = (r is not None and r.status != "diverged" and 0.0 <= x2 <= 1.0
                  and pen >= -1e-9)
            a = res["parallel_reactions"]
            _order_entry(a, k, r, ok, abs(-x2 - ex.PARALLEL_REACTIONS_J) if ok else np.nan,
                         (a["penalty"], pen))
            if ok:
                controls[rule, "parallel_reactions", k] = r.u
        out[rule] = res
    return out, controls


def adams_order_accuracy(orders=(1, 2, 3, 4, 5, 6), N_lq=50, N_pr=100, rules=("adams", "gregory")):
    """Claim 7 on problems with known optima: |J*_N - J*| at a fixed step, per Adams order.

    LQ (smooth optimum; continuous J* from the Riccati ODE) at ``tau = 1/N_lq``
    and parallel reactions (J* = -0.573545, bound as a penalty of weight 1e3)
    at ``tau = 1/N_pr``; each discrete problem is solved by L-BFGS-B with the
    exact gradient of eq. (15)'s discrete map, for each cost rule of
    :func:`bptt.discretize` (``"adams"``: the paper's cost state, eq. (15);
    ``"gregory"``: non-negative weights), until the stated test holds
    (``ORDER_GTOL``, or ``ORDER_FTOL`` over ``ORDER_WINDOW``). Each run starts
    cold (u = 0, resp. 1); :func:`adams_order_sweep` warm-starts instead.
    Returns ``{rule: {"lq": ..., "parallel_reactions": ...}}`` with, per order
    ``k``, ``status``, ``opt_error`` (fall of the best cost over the last window)
    and ``error`` only where the run converged and its error exceeds
    ``ORDER_MARGIN`` times ``opt_error`` (else ``k`` is in ``not_converged``);
    an order whose optimum is physically impossible (negative LQ cost, a yield
    outside [0, 1], a negative penalty integral, a run that overflowed or
    diverged) is listed as ``unbounded`` instead.
    """
    return _accuracy(tuple(orders), N_lq, N_pr, tuple(rules))[0]


def adams_order_sweep(N_lq=(25, 50, 100, 200), pr_factor=2, orders=(1, 2, 3, 4, 5, 6),
                      rules=("adams", "gregory")):
    """:func:`adams_order_accuracy` at ``N_lq`` (each a multiple of the one before) and
    ``N_pr = pr_factor N_lq``; ``{N_lq: result}``. Every order starts from the previous
    grid's optimum of the same order, rule and problem, held over the finer steps (cold
    where there is none, e.g. after an unbounded order, so a runaway is found as from a
    cold start)."""
    Ns = [int(n) for n in N_lq]
    if not Ns or any(b % a for a, b in zip(Ns, Ns[1:])) or any(n < 6 for n in Ns):
        raise ValueError(f"N_lq must be increasing integers >= 6, each a multiple of the one "
                         f"before, got {N_lq!r}")
    if isinstance(pr_factor, bool) or not isinstance(pr_factor, (int, np.integer)) \
            or pr_factor < 1:
        raise ValueError(f"pr_factor must be a positive integer, got {pr_factor!r}")
    out, starts = {}, None
    for N in Ns:
        out[N], starts = _accuracy(tuple(orders), N, pr_factor * N, tuple(rules), starts)
    return out


def update_adams_order(out="results"):
    """Recompute only the ``"adams_order"`` entry (claim 7, :func:`adams_order_accuracy`
    with its defaults) of ``results.json`` in the store ``out``, committed atomically."""
    st = store.open_store(out)
    results = st.read_json("results.json")
    results["adams_order"] = adams_order_accuracy()
    st.commit({"results.json": store.json_bytes(results)})
    return results["adams_order"]


SWEEP_FILE = "adams_order_sweep.json"


def update_adams_order_sweep(out="results", N_lq=(25, 50, 100, 200), pr_factor=2,
                             orders=(1, 2, 3, 4, 5, 6), rules=("adams", "gregory")):
    """Run :func:`adams_order_sweep` and commit it to the store ``out`` as
    :data:`SWEEP_FILE`: ``{"N_lq": [...], "pr_factor": ..., "orders": [...], "rules": [...],
    "sweep": {str(N_lq): result}}``, written atomically with its checksum."""
    sweep = adams_order_sweep(N_lq, pr_factor, orders, rules)
    st = store.open_store(out)
    doc = {"N_lq": [int(n) for n in N_lq], "pr_factor": int(pr_factor),
           "orders": [int(k) for k in orders], "rules": list(rules),
           "command": "python -m bptt.paper --adams-order-sweep --out " + os.fspath(out),
           "sweep": {str(N): r for N, r in sweep.items()}}
    st.commit({SWEEP_FILE: store.json_bytes(doc)})
    return doc


def load(out="results"):
    """``(results, records)`` written by :func:`run`; records keyed by case name
    (:func:`bptt.study.store.load`)."""
    return store.load(out)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.paper", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="results", help="output directory (default: results)")
    ap.add_argument("--iterations", type=count(0), default=400, help="Dai-Yuan iterations M")
    ap.add_argument("--gd-iterations", type=count(0), default=4000,
                    help="plain-gradient iterations for the convergence claim")
    ap.add_argument("--beta-max", type=nonnegative, default=1.0,
                    help="cap of eq. (39) for every case (default 1)")
    ap.add_argument("--ftol", type=nonnegative, default=1e-4,
                    help="converged runs: relative fall of the best cost over --window")
    ap.add_argument("--window", type=count(1), default=50, help="window of the --ftol test")
    ap.add_argument("--max-converge", type=count(0), default=3000,
                    help="converged runs: at most this many L-BFGS-B iterations")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    ap.add_argument("--adams-order-only", action="store_true",
                    help="recompute only the Adams-order study (claim 7) of an existing --out")
    ap.add_argument("--adams-order-sweep", action="store_true",
                    help="run only the Adams-order sweep (N_lq = 25..200, both cost rules, "
                         "k = 1..6) into SWEEP_FILE of an existing --out")
    a = ap.parse_args(argv)
    if a.adams_order_only or a.adams_order_sweep:
        with interrupt.sticky():
            if a.adams_order_only:
                update_adams_order(a.out)
            if a.adams_order_sweep:
                update_adams_order_sweep(a.out)
        return
    output_dir(ap, a.out)
    with interrupt.sticky():    # a Ctrl-C that numba swallows still stops the run
        run(a.out, a.iterations, a.gd_iterations, a.beta_max, a.ftol, a.window, a.max_converge,
            progress=not a.no_progress, figures=not a.no_figures)


if __name__ == "__main__":
    main()
