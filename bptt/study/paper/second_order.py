"""Every case of Sec. V by the Riccati sweeps of :mod:`bptt.ilqr` on a time budget (beyond
the paper).

    python -m bptt.study.paper.second_order --out results/ [--budget 3] [--run-for 20]

Reads the stored paper run (Figs. 2–5 and 7 replay its Fig. 1 steering and track its
path, as there) and ``best_known.json``, and runs each case of
:data:`bptt.study.case.CASES` by each entry of :data:`RUNS` on one thread for at most
``run_for`` seconds of wall time (compilation excluded: every kernel is compiled and
run once before the clock starts), and reads off where it was after ``budget`` seconds. A run either starts from ``u = 0`` or from the
states of a neighbouring case (multiple shooting, :func:`bptt.ilqr.fddp`): those of
Fig. 1 as solved in this study by the first run, whose time is then added. The actuator
limits are the paper's penalties (eq. (8)) or bounds on the controls
(``Setting(limits="box")``; the cost of a point inside the limits is the same). Writes
``second_order.json``: per case and run the cost over time (the true cost of the
controls, a rollout, also while multiple-shooting gaps remain), the time to within
0.5 % of the best known cost, and the cost and gap after ``budget`` s and at the end. A
run that ends below the best known cost is a new best: it is added to
``best_known.json`` as a try (and the gaps of ``results.json`` follow), so the gaps of
this study are to the best known *before* it (``best_known``) and those of the book to the
best known after it.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np

from ...optimize import minimize
from .. import interrupt, store
from ..case import CASES, MANOEUVRE, N, OPTIMISED, Setting
from ..cli import names, nonnegative, output_dir
from .runner import add_best_known

__all__ = ["Run", "RUNS", "study", "main", "WITHIN", "TRY_PREFIX", "gaps", "table", "plot"]

#: "at its optimum": within this fraction of the best known cost
WITHIN = 0.005


@dataclass(frozen=True)
class Run:
    """One way of solving a case: ``method`` of :func:`bptt.minimize`, ``limits`` of
    :class:`~bptt.study.case.Setting`, ``start`` ``"zero"`` (u = 0) or ``"fig1"``
    (multiple shooting from the states of Fig. 1's solution), ``second_order`` for
    ``"fddp"`` (False: Gauss–Newton sweep; True: DDP's)."""
    label: str
    method: str
    limits: str
    start: str = "zero"
    second_order: bool = False

    def options(self):
        return {"second_order": self.second_order} if self.method == "fddp" else {}


#: key -> :class:`Run`; the first solves Fig. 1 for the others' warm starts
RUNS = {
    "ilqr_box": Run("iLQR, limits as bounds, from u = 0", "ilqr", "box"),
    "ilqr_penalty": Run("iLQR, limits as penalties (eq. (8)), from u = 0", "ilqr",
                        "penalty"),
    "ddp_box": Run("DDP, limits as bounds, from u = 0", "ddp", "box"),
    "fddp_fig1": Run("FDDP (Gauss–Newton sweep), bounds, from Fig. 1's states", "fddp", "box",
                     "fig1"),
    "fddp_ddp_fig1": Run("FDDP (DDP sweep), bounds, from Fig. 1's states", "fddp", "box",
                         "fig1", True),
}


def _disc(case, setting, recs):
    df = None if case.steering == OPTIMISED else recs[case.steering]["delta_f"][:N].copy()
    ref = (None if case.reference == MANOEUVRE else
           {k: recs[case.reference + "_reached"][k] for k in ("t", "X", "Y")})
    return case.build(setting, df, ref)


def _timed(disc, u0, run, budget, x_guess=None):
    """One run on the clock: ``(result, [(t, u)])`` with the controls after every accepted
    iteration; stops (status "callback") once ``budget`` seconds have passed."""
    kw = run.options()
    if x_guess is not None:
        kw["x_guess"] = x_guess
    minimize(disc, u0, method=run.method, max_iter=1, **kw)      # compiled before the clock
    trace = []
    t0 = time.perf_counter()

    def watch(it, u, J, g):
        t = time.perf_counter() - t0
        trace.append((t, u))
        return t >= budget

    res = minimize(disc, u0, method=run.method, max_iter=100000, callback=watch, **kw)
    return res, trace, time.perf_counter() - t0


def _at(ts, Js, J0, t):
    """The cost of the last iterate accepted by time ``t`` (``J0`` before the first)."""
    k = np.searchsorted(ts, t, side="right")
    return float(Js[k - 1]) if k else float(J0)


def study(out="results", budget=3.0, run_for=20.0, cases=None, runs=None, threads=1,
          log=print):
    """Run the cases (default all) by ``runs`` (keys of :data:`RUNS`, default all) on
    ``threads`` threads for ``run_for`` s each; writes ``second_order.json`` and adds any
    new lowest cost to ``best_known.json``."""
    if not (np.isfinite(budget) and np.isfinite(run_for) and 0 < budget <= run_for):
        raise ValueError(f"need 0 < budget <= run_for, got budget={budget!r}, "
                         f"run_for={run_for!r}")
    st = store.open_store(out)
    results, recs = store.load(out)
    best_file = st.read_json("best_known.json")
    best = best_file["cases"]
    runs = list(RUNS) if runs is None else list(runs)
    cases = list(CASES) if cases is None else list(cases)
    rows = {"setting": {"budget_s": budget, "run_for_s": run_for, "threads": threads,
                        "within": WITHIN, "N": N,
                        "runs": {k: RUNS[k].label for k in runs},
                        "fig1_run": runs[0]},
            "cases": {}}
    first = RUNS[runs[0]]
    if first.start != "zero":
        raise ValueError(f"the first run solves Fig. 1 for the warm starts; it must start "
                         f"from u = 0, got {runs[0]!r}")
    # Fig. 1 by the first run: the neighbouring states of the warm starts, and their time
    s1 = Setting(limits=first.limits, threads=threads)
    d1 = _disc(CASES["fig1"], s1, recs)
    r1, _, t1 = _timed(d1, np.zeros((N, d1.n_u)), first, run_for)
    x1 = d1.trajectory(r1.u).x
    for name in cases:
        case = CASES[name]
        # the reference: the best of the other tries (not this study's, which it replaces)
        b = min(v for k, v in best[name]["tries"].items() if not k.startswith(TRY_PREFIX))
        row = {"best_known": b, "runs": {}}
        # the paper's problem (limits as penalties): inside the limits, the same cost
        paper = _disc(case, Setting(threads=threads), recs)
        for key in runs:
            run = RUNS[key]
            if run.start == "fig1" and name == "fig1":
                continue        # its own solution is no warm start
            disc = _disc(case, Setting(limits=run.limits, threads=threads), recs)
            guess = None
            if run.start == "fig1":
                guess = np.ascontiguousarray(x1[:, :disc.n_x])
                if disc.n_x > x1.shape[1]:
                    guess = np.hstack([guess, np.zeros((N + 1, disc.n_x - x1.shape[1]))])
            u0 = np.zeros((N, disc.n_u))
            res, trace, wall = _timed(disc, u0, run, run_for, guess)
            # the warm start's time: Fig. 1 solved first (its whole run)
            extra = t1 if run.start == "fig1" else 0.0
            ts = np.array([t for t, _ in trace]) + extra
            Js = np.array([disc.cost(u) for _, u in trace])
            J0 = float(disc.cost(u0))
            J = float(disc.cost(res.u))
            J_paper = float(paper.cost(res.u))
            hit = np.flatnonzero(Js <= (1.0 + WITHIN) * b)
            J_b = _at(ts, Js, J0, budget)
            row["runs"][key] = {
                "cost": J, "cost_paper_problem": J_paper, "gap": (J - b) / abs(b),
                "cost_at_budget": J_b, "gap_at_budget": (J_b - b) / abs(b),
                "n_iter": int(res.n_iter), "status": res.status, "message": res.message,
                "wall_time_s": wall + extra, "warm_start_s": extra,
                "time_to_within_s": float(ts[hit[0]]) if hit.size else None,
                "trace_t": ts.tolist(), "trace_cost": Js.tolist()}
            r = row["runs"][key]
            log(f"{name} {key}: after {budget:g} s gap {100 * r['gap_at_budget']:+.3f} %; "
                f"after {r['wall_time_s']:.1f} s ({r['n_iter']} iterations) J = {J:.7g}, gap "
                f"{100 * r['gap']:+.3f} %; within {100 * WITHIN:g} % after "
                + (f"{r['time_to_within_s']:.2f} s" if hit.size else "never"))
        rows["cases"][name] = row
    files = {"second_order.json": json.dumps(rows, indent=1).encode()}
    if _new_bests(best_file, rows):
        add_best_known(results, best_file)
        files["best_known.json"] = json.dumps(best_file, indent=1).encode()
        files["results.json"] = store.json_bytes(results)
    st.commit(files)
    return rows


#: prefix of the tries this study adds to ``best_known.json`` (then the key of :data:`RUNS`)
TRY_PREFIX = "second order: "


def _new_bests(best_file, rows):
    """Add each case's lowest cost of this study to ``best_file`` (``best_known.json``) as a
    try (replacing this study's earlier tries), and make it the best where it is lower;
    True if anything changed. The cost is the paper's problem's (penalties): inside the
    limits that of the bounded problem too."""
    changed = False
    for name, row in rows["cases"].items():
        c = best_file["cases"][name]
        key, r = min(row["runs"].items(), key=lambda kv: kv[1]["cost_paper_problem"])
        tries = {k: v for k, v in c["tries"].items() if not k.startswith(TRY_PREFIX)}
        tries[TRY_PREFIX + key] = r["cost_paper_problem"]       # the run's key: short in tables
        by = min(tries, key=tries.get)
        new = {**c, "tries": tries, "best_cost": float(tries[by]), "by": by}
        changed |= new != c
        best_file["cases"][name] = new
    return changed


# ---------------------------------------------------------------- for the book
def gaps(rows, best):
    """Per case and run the gap to ``best[case]`` (the best known cost after the study)
    ``(J - best) / |best|`` of the cost after the budget and at the end, the time to within
    :data:`WITHIN` of ``best`` (None: never) and the iterations:
    ``{case: {run: dict(at_budget, end, t_within, n_iter, status)}}``."""
    out = {}
    for name, row in rows["cases"].items():
        b = best[name]
        out[name] = {}
        for key, r in row["runs"].items():
            Js, ts = np.asarray(r["trace_cost"]), np.asarray(r["trace_t"])
            hit = np.flatnonzero(Js <= b + WITHIN * abs(b))
            out[name][key] = {"at_budget": (r["cost_at_budget"] - b) / abs(b),
                              "end": (r["cost"] - b) / abs(b),
                              "t_within": float(ts[hit[0]]) if hit.size else None,
                              "n_iter": r["n_iter"], "status": r["status"]}
    return out


def table(rows, best):
    """Markdown table of :func:`gaps`: a row per case, a column per run, each cell the gap
    after the budget, the time to within 0.5 % and the gap at the end."""
    g = gaps(rows, best)
    runs = list(rows["setting"]["runs"])
    b, T = rows["setting"]["budget_s"], rows["setting"]["run_for_s"]
    head = ["case", "best known J"] + [f"{k}" for k in runs]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, by_run in g.items():
        cells = [name, f"{best[name]:.6g}"]
        for k in runs:
            r = by_run.get(k)
            if r is None:
                cells.append("–")
                continue
            t = "never" if r["t_within"] is None else f"{r['t_within']:.1f} s"
            cells.append(f"{_pct(r['at_budget'])} · {t} · {_pct(r['end'])}")
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + (f"\n\nEach cell: gap after {b:g} s · time to within "
                             f"{100 * WITHIN:g} % · gap after {T:g} s (or at convergence).")


def _pct(gap):
    """A gap as a percentage, with the digits its size warrants."""
    g = 100.0 * gap
    return f"{g:.0f} %" if abs(g) >= 10 else f"{g:.2f} %" if abs(g) >= 0.1 else f"{g:.3f} %"


def plot(rows, best, axes, floor=1e-5):
    """Gap to the best known cost against wall time, one panel per case (``axes``), one
    line per run; dashed: 0.5 %, dotted: the budget."""
    for (name, row), ax in zip(rows["cases"].items(), axes):
        b = best[name]
        for key, r in row["runs"].items():
            ts = np.asarray(r["trace_t"])
            gap = np.maximum((np.minimum.accumulate(r["trace_cost"]) - b) / abs(b), floor)
            ax.semilogy(ts, gap, drawstyle="steps-post", label=key,
                        color=f"C{list(RUNS).index(key)}")
        ax.axhline(WITHIN, color="0.5", ls="--", lw=0.8)
        ax.axvline(rows["setting"]["budget_s"], color="0.5", ls=":", lw=0.8)
        ax.set_xlim(0, rows["setting"]["run_for_s"])
        ax.set_ylim(floor, 1e3)
        ax.set_title(f"{CASES[name].figure}: {CASES[name].description}", fontsize=9)
        ax.set_xlabel("wall time, one thread (s)")
        ax.set_ylabel("(J - J_best) / J_best  (-)")
    return axes


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.paper.second_order",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="results")
    ap.add_argument("--budget", type=nonnegative, default=3.0,
                    help="seconds after which each run's cost is read off (default 3)")
    ap.add_argument("--run-for", type=nonnegative, default=20.0,
                    help="seconds of wall time per run (default 20)")
    ap.add_argument("--cases", default=None, type=names(CASES, "case name"))
    ap.add_argument("--runs", default=None, type=names(RUNS, "run"))
    a = ap.parse_args(argv)
    if not 0 < a.budget <= a.run_for:
        ap.error(f"argument --budget: need 0 < budget <= run-for, got {a.budget:g} and "
                 f"{a.run_for:g}")
    output_dir(ap, a.out)
    try:
        store.load(a.out)
    except (store.StoreError, OSError) as exc:
        ap.error(f"argument --out: {exc}")
    with interrupt.sticky():
        study(a.out, a.budget, a.run_for, a.cases, a.runs)


if __name__ == "__main__":
    main()
