"""Reproduce Sec. V.B–C: every optimisation behind Figs. 1–8 and the convergence claim.

    python -m bptt.paper --out results/            # full runs (M = 400, as the paper)
    python -m bptt.paper --out /tmp/r --iterations 60 --gd-iterations 300   # quick look

Writes ``results.json`` (per figure: RMS and peak tracking error, peak beta,
peak |a_y|, peak roll, integral of dT^2 and delta_r^2, iterations, final cost,
wall time), ``trajectories.npz`` (the records the figures are drawn from) and
``fig1.png`` ... ``fig8.png``, ``convergence.png``.

Setting as in the paper: t_f = 6 s, tau = 3 ms (N = 2000), first-order Adams,
forward-difference Jacobians, Dai–Yuan CG with SuperSAB. Manoeuvre choices
are documented in :class:`bptt.reproduce.manoeuvres.DoubleLaneChange`.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from ..book import best_constant_eta
from ..discrete import discretize
from ..optimize import minimize
from .cases import CASES, N, TAU, TF, Setting, build, passive, record
from .claims import convergence_summary, corridor_metrics, metrics

__all__ = ["run_case", "run", "load", "adams_order_accuracy", "lq_benchmark", "main"]


def _finite_check(rec, name):
    for k in ("X", "Y", "U", "phi", "ay"):
        if not np.all(np.isfinite(rec[k])):
            raise FloatingPointError(f"{name}: non-finite {k} in the optimised trajectory")


def run_case(setting: Setting, actuators, mu, task, delta_f=None, ref=None, u0=None,
             progress=True, label="", exit=True, **opt):
    """Optimise one case; returns ``(record, result, wall time, disc)``."""
    disc = build(setting, actuators, mu, task, delta_f, ref, exit)
    u0 = np.zeros((N, 2)) if u0 is None else u0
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


def run(out="results", iterations=400, gd_iterations=4000, beta_max=1.0, progress=True,
        figures=True, log=print):
    """Run every case; write results.json, trajectories.npz and the figures to ``out``.

    All cases use Dai–Yuan with ``beta_max`` (default 1, the paper's safe value); the
    convergence study repeats Fig. 1 with the other cap (1.2, the paper's faster one)
    and with plain gradient descent at a constant rate. (Measured with 1.2 for every
    case: Fig. 1 tracks better, rms 0.19 m at a peak a_y of 0.80 g, but that path is
    beyond the wet road's grip and every controlled car of Figs. 2-5 spun.)
    """
    os.makedirs(out, exist_ok=True)
    s = Setting(iterations=iterations, beta_max=beta_max)
    man = s.manoeuvre
    results = {"setting": {"tf": TF, "tau": TAU, "N": N, "order": s.order,
                           "jacobian": s.jacobian, "method": "dai-yuan + supersab",
                           "iterations": iterations, "beta_max": s.beta_max,
                           "manoeuvre": {k: getattr(man, k) for k in man.__dataclass_fields__}},
               "cases": {}}
    recs = {}
    t = s.t
    XR, YR = man.reference(t)
    ref0 = {"t": t, "X": XR, "Y": YR}
    recs["reference"] = ref0
    t_start = time.perf_counter()

    t_mid = man.X0 / man.U0

    def done(name, rec, res, wall, ref, extra=None):
        m = metrics(rec, ref, t_mid)
        m.update(iterations=int(res.n_iter), final_cost=float(res.cost),
                 initial_cost=float(res.history["cost"][0]), wall_time_s=round(wall, 2),
                 message=res.message, success=bool(res.success))
        if extra:
            m.update(extra)
        results["cases"][name] = m
        recs[name] = _strip(rec)
        recs[name + "_history"] = {"cost": res.history["cost"]}
        log(f"{name}: J {m['initial_cost']:.5g} -> {m['final_cost']:.5g} in {m['iterations']} "
            f"iterations, {wall:.1f} s; " + ", ".join(
                f"{k}={v:.3g}" for k, v in m.items() if isinstance(v, float) and k.startswith(
                    ("rms", "peak"))))

    # Fig. 1: ideal driver, front steering optimised
    log("Fig. 1: ideal driver at mu = 1 (tracking)")
    rec1, res1, wall, disc1 = run_case(s, "driver", 1.0, "tracking", progress=progress,
                                       label="fig1")
    done("fig1", rec1, res1, wall, ref0)
    df1 = rec1["delta_f"][:N].copy()
    ref1 = {"t": t, "X": rec1["X"], "Y": rec1["Y"]}
    recs["fig1_reached"] = ref1

    # Figs. 2-5: mu = 0.6, steering replayed, reference = Fig. 1's trajectory
    p06 = passive(s, 0.6, df1)
    results["cases"]["passive_mu06"] = metrics(p06, ref1, t_mid)
    recs["passive_mu06"] = _strip(p06)
    for name in ("fig2", "fig3", "fig4", "fig5"):
        fig, act, mu, task, _, desc = CASES[name]
        log(f"{fig}: {desc}")
        rec, res, wall, _ = run_case(s, act, mu, task, df1, ref1, progress=progress, label=name)
        done(name, rec, res, wall, ref1)

    # Figs. 6-7: roll minimisation with corridor (44) and exit conditions (45)
    log("Fig. 6: roll minimisation, driver, mu = 1")
    # from straight driving: warm-started from Fig. 1 the run stalled in a local minimum
    # (measured: roll unchanged after 400 iterations)
    rec6, res6, wall, _ = run_case(s, "driver", 1.0, "roll", progress=progress, label="fig6")
    done("fig6", rec6, res6, wall, ref0, corridor_metrics(rec6, man))
    log("Fig. 7: roll minimisation, TVD, mu = 1, steering from Fig. 1")
    # corridor, no exit conditions: with the steering fixed, the TVD has too little
    # authority to enforce (45), whose penalty then dominated (measured: roll unchanged)
    rec7, res7, wall, _ = run_case(s, "TVD", 1.0, "roll", df1, progress=progress, label="fig7",
                                   exit=False)
    done("fig7", rec7, res7, wall, ref0, corridor_metrics(rec7, man))
    p10 = passive(s, 1.0, df1)
    results["cases"]["passive_mu1"] = {**metrics(p10, ref0, t_mid), **corridor_metrics(p10, man)}
    recs["passive_mu1"] = _strip(p10)

    # Convergence claim: plain gradient (constant eta) vs Dai-Yuan, and beta_max
    log(f"Convergence: gradient descent, constant eta, {gd_iterations} iterations")
    conv = {}
    u0 = np.zeros((N, 2))
    eta_gd, eta_ok = best_constant_eta(disc1, u0)
    if not eta_ok:
        log(f"warning: no constant rate tried gave a monotone start; using eta = {eta_gd:.3g}")
    t0 = time.perf_counter()
    gd = minimize(disc1, u0, method="gd", step="constant", eta0=eta_gd, max_iter=gd_iterations,
                  progress=progress)
    conv["gd_constant"] = {"eta": eta_gd, "eta_monotone": eta_ok, "cost": gd.history["cost"],
                           "wall": time.perf_counter() - t0}
    t0 = time.perf_counter()
    other = 1.0 if s.beta_max != 1.0 else 1.2
    alt = minimize(disc1, u0, method="dai-yuan", max_iter=iterations, beta_max=other,
                   progress=progress)
    conv["dy_beta_other"] = {"beta_max": other, "cost": alt.history["cost"],
                             "wall": time.perf_counter() - t0}
    conv["dy_fig1"] = {"beta_max": s.beta_max, "cost": res1.history["cost"]}
    results["convergence"] = convergence_summary(conv, iterations)
    recs["convergence"] = {k: np.asarray(v["cost"]) for k, v in conv.items()}
    log("Claim 7: accuracy of the discrete optimum against the Adams order")
    results["adams_order"] = adams_order_accuracy()
    results["total_wall_time_s"] = round(time.perf_counter() - t_start, 1)

    with open(os.path.join(out, "results.json"), "w") as fh:
        json.dump(results, fh, indent=1, default=float)
    flat = {f"{name}/{k}": np.asarray(v) for name, rec in recs.items() for k, v in rec.items()}
    np.savez_compressed(os.path.join(out, "trajectories.npz"), **flat)
    if figures:
        from .figures import save_figures
        save_figures(out)
    log(f"wrote {out}/results.json, trajectories.npz and figures; "
        f"total {results['total_wall_time_s']} s")
    return results


def lq_benchmark():
    """The 2-state LQ problem of the Adams-order check (claim 7) and of chapter 7."""
    from .. import examples as ex
    return ex.linear_quadratic([[0.0, 1.0], [-1.0, 0.5]], [[0.0], [1.0]], np.diag([1.0, 0.5]),
                               [[0.2]], np.diag([2.0, 1.0]), x0=[1.0, -0.5], tf=1.0)


def adams_order_accuracy(orders=(1, 2, 3, 4), N_lq=50, N_pr=100):
    """Claim 7 on problems with known optima: |J*_N - J*| at a fixed step, per Adams order.

    LQ (smooth optimum; continuous J* from the Riccati ODE) at ``tau = 1/N_lq``
    and parallel reactions (J* = -0.573545, bound as a penalty of weight 1e3)
    at ``tau = 1/N_pr``; each discrete problem is solved to convergence by
    L-BFGS-B with the exact gradient.
    """
    from .. import examples as ex
    lq = lq_benchmark()
    J_lq = ex.lq_continuous_optimum(lq)
    pr = ex.parallel_reactions(weight=1e3)
    out = {"lq": {"tau": 1.0 / N_lq, "J_exact": J_lq, "error": {}, "unbounded": []},
           "parallel_reactions": {"tau": 1.0 / N_pr, "J_exact": ex.PARALLEL_REACTIONS_J,
                                  "error": {}, "unbounded": []}}
    for k in orders:
        # k >= 4: negative tail weights (bptt.adams.tail_weights) can make the discrete
        # problem unbounded below; a physically impossible optimum flags it.
        d = discretize(lq, N_lq, order=k, jacobian="analytic")
        r = minimize(d, np.zeros((N_lq, 1)), method="l-bfgs-b", max_iter=500)
        out["lq"].setdefault("messages", {})[str(k)] = r.message
        if np.isfinite(r.cost) and r.cost >= 0.0:
            out["lq"]["error"][str(k)] = abs(r.cost - J_lq)
        else:
            out["lq"]["unbounded"].append(k)
        d = discretize(pr, N_pr, order=k, jacobian="central")
        r = minimize(d, np.ones((N_pr, 1)), method="l-bfgs-b", max_iter=500)
        x2 = float(r.states[-1, 1])
        out["parallel_reactions"].setdefault("messages", {})[str(k)] = r.message
        out["parallel_reactions"].setdefault("penalty", {})[str(k)] = float(r.cost + x2)
        if np.isfinite(x2) and 0.0 <= x2 <= 1.0:
            out["parallel_reactions"]["error"][str(k)] = abs(-x2 - ex.PARALLEL_REACTIONS_J)
        else:
            out["parallel_reactions"]["unbounded"].append(k)
    return out


def load(out="results"):
    """``(results, records)`` written by :func:`run`; records keyed by case name."""
    with open(os.path.join(out, "results.json")) as fh:
        results = json.load(fh)
    recs = {}
    with np.load(os.path.join(out, "trajectories.npz")) as z:
        for key in z.files:
            case, name = key.split("/", 1)
            recs.setdefault(case, {})[name] = z[key]
    return results, recs


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.paper", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="results", help="output directory (default: results)")
    ap.add_argument("--iterations", type=int, default=400, help="Dai-Yuan iterations M")
    ap.add_argument("--gd-iterations", type=int, default=4000,
                    help="plain-gradient iterations for the convergence claim")
    ap.add_argument("--beta-max", type=float, default=1.0,
                    help="cap of eq. (39) for every case (default 1)")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    run(a.out, a.iterations, a.gd_iterations, a.beta_max, progress=not a.no_progress)


if __name__ == "__main__":
    main()
