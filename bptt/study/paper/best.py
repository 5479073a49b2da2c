"""The best cost the package finds for each converged case of :mod:`bptt.study.paper.runner`.

    python -m bptt.study.paper.best --out results/           # best known cost per case
    python -m bptt.study.paper.best --speed --out results/   # Figs. 1, 2 from u = 0, three ways
    python -m bptt.study.paper.best --coarse --out results/  # every case, coarse-to-fine
    python -m bptt.study.paper.best --formulation --out results/   # chapter 6's driver and sigma

Reads ``results.json`` and ``trajectories.npz`` of a converged run, rebuilds the
same discrete problems (Figs. 2–5 and 7 with the stored Fig. 1 steering and
path), and tries to beat each converged cost: L-BFGS-B run on far longer
(``gtol`` off, until its line search fails), iLQR from that point (Gauss–Newton
Riccati sweeps on the same Jacobians, :mod:`bptt.ilqr`), Dai–Yuan + SuperSAB
run on from the converged control, and L-BFGS-B restarted from ``u = 0``. Writes
``best_known.json`` (per case: the cost it started from, the best found and by
which run; tries added by :mod:`bptt.study.paper.second_order` are kept) and adds
``best_known_cost`` / ``gap`` to ``results.json``.
``--formulation`` (:func:`formulation_study`) needs no stored run.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ...controls import coarse_to_fine
from ...optimize import minimize
from .. import interrupt, store
from ..case import CASES, MANOEUVRE, N, OPTIMISED, TAU, Setting, build, record
from ..cli import count, names, output_dir
from .claims import metrics
from .runner import add_best_known, steer_rate

__all__ = ["study", "speed", "coarse_study", "formulation_study", "main"]


def _problems(results, recs, names=None):
    """``(case, Discretization)`` of the stored converged cases ``names`` (default: all of
    :data:`~bptt.study.case.CASES`), rebuilt as :func:`bptt.study.paper.runner.run`
    built them (steering and reference from the stored records of the cases named)."""
    st = results["setting"]
    s = Setting(iterations=st["iterations"], beta_max=st["beta_max"])
    for name in CASES if names is None else names:
        c = CASES[name]
        df = None if c.steering == OPTIMISED else recs[c.steering]["delta_f"][:N].copy()
        ref = (None if c.reference == MANOEUVRE else
               {k: recs[c.reference + "_reached"][k] for k in ("t", "X", "Y")})
        yield c, c.build(s, df, ref)


def study(out="results", lbfgs_iter=1500, ilqr_iter=10, dy_iter=300, cases=None, log=print):
    """Try to beat every converged case (or those named in ``cases``); entries of other
    cases already in ``best_known.json`` are kept."""
    st = store.open_store(out)
    results, recs = store.load(out)
    best = {"runs": {"lbfgs_iter": lbfgs_iter, "ilqr_iter": ilqr_iter, "dy_iter": dy_iter},
            "cases": {}}
    before = st.read_json("best_known.json")["cases"] if "best_known.json" in st else {}
    for c, disc in _problems(results, recs, cases):
        name = c.name
        u = np.ascontiguousarray(recs[name]["u"], float)
        start = float(disc.cost(u))
        stored = results["cases"][name]["final_cost"]
        if abs(start - stored) > 1e-9 * abs(stored):
            raise RuntimeError(f"{name}: rebuilt problem gives J = {start!r}, the stored run "
                               f"{stored!r}; rerun python -m bptt.paper first")
        tries = {}
        t0 = time.perf_counter()
        lb = minimize(disc, u, method="l-bfgs-b", max_iter=lbfgs_iter)
        tries["l-bfgs-b, run on"] = lb.cost
        il = minimize(disc, lb.u, method="ilqr", max_iter=ilqr_iter)
        tries["l-bfgs-b, run on, then ilqr"] = il.cost
        dy = minimize(disc, u, method="dai-yuan", max_iter=dy_iter,
                      beta_max=results["setting"]["beta_max"])
        tries["dai-yuan, run on"] = dy.cost
        # a restart: the problems are not convex (warm starts can sit in another basin)
        r0 = minimize(disc, np.zeros_like(u), method="l-bfgs-b", max_iter=lbfgs_iter)
        tries["l-bfgs-b from u = 0"] = r0.cost
        # tries that other studies added (bptt.study.paper.second_order) stay
        own = set(tries)
        tries.update({k: v for k, v in before.get(name, {}).get("tries", {}).items()
                      if k not in own})
        by = min(tries, key=tries.get)
        best["cases"][name] = {"start_cost": start, "best_cost": float(tries[by]), "by": by,
                               "tries": {k: float(v) for k, v in tries.items()},
                               "wall_time_s": round(time.perf_counter() - t0, 1)}
        log(f"{name}: converged J = {start:.7g}; best {tries[by]:.7g} by {by} "
            f"(gap {(start - tries[by]) / abs(tries[by]):.2e}); " +
            ", ".join(f"{k}: {v:.7g}" for k, v in tries.items()))
    if "best_known.json" in st:
        best["cases"] = {**st.read_json("best_known.json")["cases"], **best["cases"]}
    add_best_known(results, best)
    st.commit({"best_known.json": json.dumps(best, indent=1).encode(),
               "results.json": store.json_bytes(results)})
    return best


def speed(out="results", case="fig1", dy_iter=2400, lbfgs_iter=1500, holds=(16, 4, 1),
          log=print):
    """One case from ``u = 0`` by the paper's method and by three runs beyond it, run
    long: cost histories against iterations and time (``speed_<case>.json``).

    Runs: Dai–Yuan + SuperSAB for ``dy_iter`` iterations; L-BFGS-B for ``lbfgs_iter``;
    coarse-to-fine L-BFGS-B (:func:`bptt.controls.coarse_to_fine`: controls held over
    ``holds`` steps, each stage until the best cost falls by at most 1e-4 over 50
    iterations, then the full grid for ``lbfgs_iter``). Figs. 2–5 and 7 are rebuilt from
    the stored Fig. 1 (so ``results`` must exist); the stored chain's history is in
    ``trajectories.npz``.
    """
    st = store.open_store(out)
    results, recs = store.load(out)
    (_, disc), = _problems(results, recs, (case,))
    u0 = np.zeros((N, disc.n_u))
    runs = {}
    solvers = (
        ("dai-yuan + supersab", lambda: minimize(disc, u0, method="dai-yuan", max_iter=dy_iter,
                                                 beta_max=results["setting"]["beta_max"])),
        ("l-bfgs-b", lambda: minimize(disc, u0, method="l-bfgs-b", max_iter=lbfgs_iter)),
        (f"coarse-to-fine l-bfgs-b (hold {', '.join(map(str, holds))})",
         lambda: coarse_to_fine(disc, u0, holds, max_iter=lbfgs_iter, ftol=1e-4, window=50,
                                final_options={"ftol": 0.0})[0]))
    for key, solve in solvers:
        t0 = time.perf_counter()
        r = solve()
        wall = time.perf_counter() - t0
        h = r.history
        runs[key] = {"cost": [float(c) for c in h["cost"]],
                     "time": [float(c) for c in np.asarray(h["time"]) - h["time"][0]],
                     "n_eval": int(r.n_eval), "n_iter": int(r.n_iter), "wall_time_s": wall,
                     "final_cost": float(r.cost), "status": r.status}
        log(f"{case} from u = 0, {key}: J = {r.cost:.7g} after {r.n_iter} iterations, {wall:.0f} s")
    st.commit({f"speed_{case}.json": json.dumps(runs).encode()})
    return runs


def coarse_study(out="results", holds=(16, 4, 1), max_iter=3000, ftol=1e-4, window=50,
                 log=print):
    """Every converged case from ``u = 0`` by coarse-to-fine L-BFGS-B, each stage with the
    converged runs' own ``ftol``/``window`` test, against the stored chain
    (``coarse_to_fine.json``)."""
    st = store.open_store(out)
    results, recs = store.load(out)
    rows = {"holds": list(holds), "ftol": ftol, "window": window, "cases": {}}
    for c, disc in _problems(results, recs):
        name = c.name
        t0 = time.perf_counter()
        r, stages = coarse_to_fine(disc, np.zeros((N, disc.n_u)), holds, max_iter=max_iter,
                                   ftol=ftol, window=window)
        wall = time.perf_counter() - t0
        c = results["cases"][name]
        rows["cases"][name] = {"cost": float(r.cost), "stage_iterations": [s.n_iter for s in stages],
                               "wall_time_s": round(wall, 2), "status": r.status,
                               "chain_cost": c["final_cost"], "chain_iterations": c["iterations"],
                               "chain_wall_time_s": c["wall_time_s"],
                               "best_known_cost": c.get("best_known_cost")}
        log(f"{name}: coarse-to-fine J = {r.cost:.6g} ({[s.n_iter for s in stages]} iterations, "
            f"{wall:.1f} s); chain J = {c['final_cost']:.6g} ({c['iterations']}, "
            f"{c['wall_time_s']} s)")
    st.commit({"coarse_to_fine.json": json.dumps(rows, indent=1).encode()})
    return rows


#: the runs of :func:`formulation_study`: key -> (label, driver lag, changes to the manoeuvre)
FORMULATIONS = {
    "paper": ("the paper's: no lag, no rate cost", False, {"R_rate": 0.0}),
    "lag": ("lag, no rate cost", True, {"R_rate": 0.0}),
    "used": ("lag and rate cost (used)", True, {}),
    "sigma26": ("lag and rate cost, sigma = 26 m", True, {"sigma": 26.0}),
}


def formulation_study(out="results", iterations=800, log=print, ay_limit_g=0.75):
    """Chapter 6's choices measured on the Fig. 1 problem (ideal driver, mu = 1, tracking
    (40) against eqs. (41)–(42)): L-BFGS-B from ``u = 0`` for ``iterations`` iterations
    on each formulation of :data:`FORMULATIONS` (the paper's driver without the lag or the
    rate cost, the lag alone, lag and rate cost as used, and the used one with sigma = 26 m
    in (42)). Writes ``formulation.json``: per run J, peak |a_y|, RMS lateral error, peak
    front road-wheel steering rate and angle, the time with |a_y| > ``ay_limit_g``,
    iterations, status, wall time, and the peak steering rate every 100 iterations. The used run at sigma = 20 m is also the sigma = 20 m row of the
    width comparison (the runs are deterministic)."""
    if not (isinstance(iterations, int) and iterations > 0):
        raise ValueError(f"iterations must be an int > 0, got {iterations!r}")
    st = store.Store(out, create=True)
    base = Setting().manoeuvre
    rows = {"setting": {"case": "fig1", "actuators": "driver", "mu": 1.0, "task": "tracking",
                        "method": "l-bfgs-b", "start": "u = 0", "iterations": iterations,
                        "ftol": 0.0, "gtol": 0.0, "ay_limit_g": ay_limit_g,
                        "tf": float(N * TAU), "tau": TAU, "N": N,
                        "manoeuvre": {k: getattr(base, k) for k in base.__dataclass_fields__}},
            "runs": {}}
    for key, (label, lag, changes) in FORMULATIONS.items():
        s = Setting(manoeuvre=base.replace(**changes), driver_lag=lag)
        disc = build(s, "driver", 1.0, "tracking", None, None)
        rate_at = {}

        def watch(it, u, J, g):
            # the peak steering rate along the run: does the formulation drift into chatter?
            if it % 100 == 0:
                tr = disc.trajectory(np.ascontiguousarray(u))
                rate_at[str(it)] = steer_rate(record(tr.x, u, disc.t, disc.problem.params,
                                                     "driver"))
            return False

        t0 = time.perf_counter()
        r = minimize(disc, np.zeros((N, disc.n_u)), method="l-bfgs-b", max_iter=iterations,
                     callback=watch)
        wall = time.perf_counter() - t0
        rec = record(r.states, r.u, disc.t, disc.problem.params, "driver")
        man = s.manoeuvre
        XR, YR = man.reference(s.t)
        m = metrics(rec, {"t": s.t, "X": XR, "Y": YR}, man.X0 / man.U0)
        over = float(np.count_nonzero(np.abs(rec["ay"]) > ay_limit_g * 9.81) * TAU)
        rows["runs"][key] = {
            "label": label, "driver_lag": lag, "T_steer": man.T_steer if lag else 0.0,
            "R_rate": man.R_rate, "sigma": man.sigma, "cost": float(r.cost),
            "peak_ay_g": m["peak_ay_g"], "rms_ey_m": m["rms_ey_m"],
            "peak_steer_rate_deg_s": steer_rate(rec), "time_over_ay_limit_s": over,
            "peak_delta_f_deg": float(np.degrees(np.max(np.abs(rec["delta_f"])))),
            "peak_steer_rate_by_iteration_deg_s": rate_at,
            "iterations": int(r.n_iter), "status": r.status, "message": r.message,
            "wall_time_s": round(wall, 1)}
        log(f"{label}: J = {r.cost:.5g}, peak a_y {m['peak_ay_g']:.3f} g, RMS e_y "
            f"{m['rms_ey_m']:.4f} m, peak steering rate {steer_rate(rec):.0f} deg/s, "
            f"|a_y| > {ay_limit_g} g for {over:.2f} s; {r.n_iter} iterations ({r.status}), "
            f"{wall:.0f} s")
    st.commit({"formulation.json": json.dumps(rows, indent=1).encode()})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.paper.best",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="results")
    ap.add_argument("--lbfgs-iter", type=count(0), default=1500)
    ap.add_argument("--ilqr-iter", type=count(0), default=10)
    ap.add_argument("--dy-iter", type=count(0), default=300)
    ap.add_argument("--cases", default=None, type=names(CASES, "case name"),
                    help=f"comma-separated case names of {', '.join(CASES)} (default: all)")
    ap.add_argument("--speed", action="store_true",
                    help="instead: Figs. 1 and 2 from u = 0 by Dai-Yuan, L-BFGS-B and "
                         "coarse-to-fine L-BFGS-B, run long")
    ap.add_argument("--coarse", action="store_true",
                    help="instead: every case from u = 0 by coarse-to-fine L-BFGS-B")
    ap.add_argument("--formulation", action="store_true",
                    help="instead: the Fig. 1 problem from u = 0 by L-BFGS-B without the "
                         "driver's lag, without its rate cost, as used, and with sigma = 26 m")
    a = ap.parse_args(argv)
    output_dir(ap, a.out)
    if not a.formulation:       # the other studies read a finished paper run
        try:
            store.load(a.out)
        except (store.StoreError, OSError) as exc:
            ap.error(f"argument --out: {exc}")
    with interrupt.sticky():    # a Ctrl-C that numba swallows still stops the run
        if a.formulation:
            formulation_study(a.out)
        elif a.coarse:
            coarse_study(a.out)
        elif a.speed:
            for case in ("fig1", "fig2"):
                speed(a.out, case)
        else:
            study(a.out, a.lbfgs_iter, a.ilqr_iter, a.dy_iter, a.cases)


if __name__ == "__main__":
    main()
