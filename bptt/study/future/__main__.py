"""``python -m bptt.study.future --out results [--studies minimum_time codesign]``: the
studies of chapter 9, stored; each study writes its own files through one
``Store.commit``, so running one keeps the others' stored results."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .. import interrupt, store
from ..cli import count, output_dir
from . import codesign as cd
from . import minimum_time as mt
from . import tuning

JSON, NPZ = "future.json", "future_trajectories.npz"
CODESIGN_JSON, CODESIGN_NPZ = "future_codesign.json", "future_codesign.npz"
#: the studies of ``--studies``, in the order they run
STUDIES = ("minimum_time", "codesign", "tuning")


def minimum_time_study(N, max_iter, steps, configurations, log=print):
    """Every configuration's minimum time, then the bisection check of each."""
    course = mt.Course()
    out, arrays, driver = {"course": course.as_dict(), "N": N, "configurations": {}}, {}, None
    for name in configurations:
        t0 = time.perf_counter()
        kw = {}
        if name != "driver":
            if driver is None:
                raise ValueError("the driver's run must come first: the actuators replay its "
                                 "front steering")
            # from the driver's time: zero commands reproduce the driver's run there
            kw = {"delta_f": driver["delta_f"], "dt_f": driver["T"] / N, "T0": driver["T"]}
        r = mt.solve_minimum_time(course, name, N, max_iter=max_iter, **kw)
        wall = time.perf_counter() - t0
        if name == "driver":
            # the front road-wheel angle the driver's car saw: scale_delta_f rad per unit
            sdf = course.vp.scale_delta_f
            driver = {"T": r["T"], "delta_f": sdf * np.append(r["u"][:, 0], r["u"][-1, 0])}
        t0 = time.perf_counter()
        b = mt.bisect_fixed_T(r["problem"], r["T"], N, r["u"], steps=steps, max_iter=max_iter)
        out["configurations"][name] = {
            "T": r["T"], "cost": r["cost"], "status": r["status"],
            "iterations": r["iterations"], "dJdT": r["dJdT"], "limits": r["limits"],
            "wall_s": wall, "bisection": b, "bisection_wall_s": time.perf_counter() - t0}
        key = name.replace("+", "_")
        arrays[f"{key}_t"], arrays[f"{key}_x"], arrays[f"{key}_u"] = r["t"], r["x"], r["u"]
        log(f"{name}: T* = {r['T']:.4f} s ({r['status']}, {r['iterations']} it, {wall:.0f} s); "
            f"bisection T = {b['T_sweep']:.4f} s (bracketed: {b['bracketed']})")
    if driver is not None:
        arrays["driver_delta_f"] = driver["delta_f"]
    return out, arrays


def run_minimum_time(a, ap):
    """The minimum-time study, stored as future.json and future_trajectories.npz."""
    confs = [c for c in mt.CONFIGURATIONS if c in a.configurations]
    if confs and confs[0] != "driver":
        ap.error("argument --configurations: the driver must be included (the actuators "
                 "replay its front steering)")
    t0 = time.perf_counter()
    res, arrays = minimum_time_study(a.N, a.max_iter, a.bisection_steps, confs)
    doc = {"minimum_time": res, "wall_s": time.perf_counter() - t0,
           "settings": {"N": a.N, "max_iter": a.max_iter,
                        "bisection_steps": a.bisection_steps}}
    st = store.Store(a.out, create=True)
    st.commit({JSON: store.json_bytes(doc), NPZ: store.npz_bytes(arrays)})
    print(f"wrote {JSON} and {NPZ} to {st.path} ({doc['wall_s']:.0f} s)")


def run_codesign(a, ap):
    """The co-design study, stored as future_codesign.json and future_codesign.npz; its
    task (Fig. 2) replays the stored Fig. 1 run of the same store."""
    st = store.Store(a.out, create=True)
    try:
        task = cd.task_from_store(st, N=a.codesign_N, hold=a.codesign_hold)
    except (store.StoreError, KeyError) as exc:
        ap.error(f"--studies codesign needs the stored Sec. V runs (trajectories.npz with "
                 f"Fig. 1) in {a.out}: run python -m bptt.paper --out {a.out} first ({exc})")
    t0 = time.perf_counter()
    res, arrays = cd.study(task, max_iter=a.codesign_max_iter, outer_eval=a.codesign_outer)
    doc = {"codesign": res, "wall_s": time.perf_counter() - t0,
           "settings": {"N": a.codesign_N, "hold": a.codesign_hold,
                        "max_iter": a.codesign_max_iter, "outer_eval": a.codesign_outer,
                        "ftol": cd.FTOL, "window": cd.WINDOW}}
    st.commit({CODESIGN_JSON: store.json_bytes(doc), CODESIGN_NPZ: store.npz_bytes(arrays)})
    print(f"wrote {CODESIGN_JSON} and {CODESIGN_NPZ} to {st.path} ({doc['wall_s']:.0f} s)")


def run_tuning(a, ap):
    """The feedback-tuning study, stored as future_tuning.json and future_tuning.npz."""
    t0 = time.perf_counter()
    doc, arrays = tuning.tuning_study()
    doc["wall_s"] = time.perf_counter() - t0
    st = store.Store(a.out, create=True)
    st.commit({"future_tuning.json": store.json_bytes(doc),
               "future_tuning.npz": store.npz_bytes(arrays)})
    print(f"wrote future_tuning.json and future_tuning.npz to {st.path} "
          f"({doc['wall_s']:.0f} s)")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.future", description=__doc__)
    ap.add_argument("--out", default="results", help="the store directory (default: results)")
    ap.add_argument("--studies", nargs="+", default=list(STUDIES), choices=STUDIES,
                    help="the studies to run (default: all); the others' stored files are "
                         "kept")
    ap.add_argument("--N", type=count(10), default=900,
                    help="steps of s in [0, 1] (900: tau <= 6 ms for T <= 5.4 s, which the "
                         "vehicle's step check finds stable at 28 m/s on mu = 0.6)")
    ap.add_argument("--max-iter", type=count(1), default=150,
                    help="L-BFGS-B iterations per run (and per restart)")
    ap.add_argument("--bisection-steps", type=count(0), default=1)
    ap.add_argument("--configurations", nargs="+", default=list(mt.CONFIGURATIONS),
                    choices=mt.CONFIGURATIONS)
    ap.add_argument("--codesign-N", type=count(10), default=1250,
                    help="co-design: steps over the 6 s (1250: tau = 4.8 ms, which the "
                         "vehicle's step check finds stable for every design in the box)")
    ap.add_argument("--codesign-hold", type=count(1), default=25,
                    help="co-design: steps each control is held (25: 0.12 s)")
    ap.add_argument("--codesign-max-iter", type=count(1), default=1000,
                    help="co-design: L-BFGS-B iterations per solve (and per restart; half "
                         "of it per warm-started solve of the outer check)")
    ap.add_argument("--codesign-outer", type=count(1), default=8,
                    help="co-design: evaluations of the outer check")
    a = ap.parse_args(argv)
    output_dir(ap, a.out)
    runners = {"minimum_time": run_minimum_time, "codesign": run_codesign,
               "tuning": run_tuning}
    with interrupt.sticky():    # a Ctrl-C that numba swallows still stops the run
        for name in STUDIES:
            if name in a.studies:
                runners[name](a, ap)
    return 0


if __name__ == "__main__":
    sys.exit(main())
