"""Benchmarks on the paper's vehicle problem (run through ``python -m bptt.bench``), and the
comparison of forward-difference and exact Jacobians shown in chapter 5."""

from __future__ import annotations

import time

import numba
import numpy as np

from ...discrete import discretize
from ...optimize import minimize
from ..case import TF, N, Setting, build
from .runner import load

__all__ = ["vehicle_problem_for_bench", "paper_case", "jacobian_comparison"]

#: before the parallel Jacobians: the M = 400 Fig. 2 run with forward
#: differences on one core of a quiet machine
PAPER_CASE_BEFORE_S = 18.9


def vehicle_problem_for_bench(results="results", setting: Setting | None = None):
    """The Fig. 2 problem (ARS + TVD tracking at mu = 0.6, 18 states, 2 controls, N = 2000).

    Steering and reference come from ``results`` when the paper run has been
    made, else from a smooth stand-in lane change. ``setting`` defaults to
    :class:`Setting` (exact Jacobians). Returns ``(disc, setting, source)``.
    """
    s = setting or Setting()
    try:
        _, R = load(results)
        df = R["fig1"]["delta_f"][:N]
        ref = {"t": R["fig1_reached"]["t"], "X": R["fig1_reached"]["X"],
               "Y": R["fig1_reached"]["Y"]}
        source = f"{results} (Fig. 1's steering and trajectory)"
    except (OSError, KeyError):
        t = s.t
        df = np.radians(2.0) * np.sin(2 * np.pi * t[:N] / TF)
        XR, YR = s.manoeuvre.reference(t)
        ref = {"t": t, "X": XR, "Y": YR}
        source = f"a stand-in steering signal (no {results}/ yet)"
    return build(s, "ARS+TVD", 0.6, "tracking", df, ref), s, source


def _optimise(disc, s, iterations):
    u0 = np.zeros((disc.N, disc.n_u))
    disc.value_and_gradient(u0)          # compiled and warm before the clock starts
    t0 = time.perf_counter()
    res = minimize(disc, u0, method="dai-yuan", max_iter=iterations, beta_max=s.beta_max)
    return res, time.perf_counter() - t0


def paper_case(iterations: int = 400, results="results"):
    """Wall time of one full Fig. 2 optimisation (M Dai–Yuan iterations): exact Jacobians
    on numba's thread count and on one thread, and the paper's forward differences."""
    disc, s, source = vehicle_problem_for_bench(results)
    threads = numba.get_num_threads()
    print(f"Fig. 2 case (ARS + TVD, mu = 0.6), N = {disc.N}, M = {iterations} Dai-Yuan "
          f"iterations; steering from {source}")
    walls = {}
    for jac, th in (("analytic", None), ("analytic", 1), ("forward", None)):
        d = discretize(disc.problem, disc.N, order=disc.order, jacobian=jac, threads=th)
        res, wall = _optimise(d, s, iterations)
        walls[jac, th or threads] = wall
        print(f"  {jac:>9} Jacobians, {th or threads} thread{'s' if (th or threads) > 1 else ''}: "
              f"wall time {wall:5.1f} s ({wall / iterations * 1e3:5.1f} ms per iteration), "
              f"J {res.history['cost'][0]:.6g} -> {res.cost:.6g}")
    print(f"target <= 8 s with exact Jacobians; before the parallel Jacobians: "
          f"{PAPER_CASE_BEFORE_S} s with forward differences on one core "
          "(the paper: about 13 min in C on a 2 GHz Core Duo)")
    return walls


def jacobian_comparison(iterations: int = 30, repeats: int = 5, results="results"):
    """Forward-difference against exact Jacobians on the Fig. 2 problem (chapter 5).

    Returns a dict: ``threads``; per mode (``"forward"``, ``"analytic"``) the
    median wall time of one value-and-gradient (``time_ms``, numba's thread
    count, and ``time_1_ms`` on one thread) over that of one cost
    (``cost_ms``), the gradient's relative error against central differences
    at ``u = 0`` (``error``: max |G - G_central| / max |G_central|) and the
    result of ``iterations`` Dai–Yuan iterations from ``u = 0`` (``cost``,
    ``history``, ``u``) and ``bitwise_threads``, whether the gradient on one
    thread is bitwise that on numba's thread count; ``cost_rel_diff`` and
    ``u_rel_diff``, the relative differences of the two optimisations' final
    costs and controls.
    """
    disc, s, source = vehicle_problem_for_bench(results)
    pr, n = disc.problem, disc.N
    u0 = np.zeros((n, pr.n_u))
    Gc = discretize(pr, n, jacobian="central").gradient(u0)
    out = {"threads": numba.get_num_threads(), "source": source, "iterations": iterations}
    runs = {}
    for jac in ("forward", "analytic"):
        d, d1 = (discretize(pr, n, jacobian=jac, threads=th) for th in (None, 1))
        G = d.gradient(u0)
        same = bool(np.array_equal(G, d1.gradient(u0)))
        times = {"cost": [], "vg": [], "vg1": []}
        for _ in range(repeats):     # interleaved, so a slow spell of the machine hits all
            for key, fn in (("cost", d.cost), ("vg", d.value_and_gradient),
                            ("vg1", d1.value_and_gradient)):
                t0 = time.perf_counter()
                fn(u0)
                times[key].append(time.perf_counter() - t0)
        res, _ = _optimise(d, s, iterations)
        runs[jac] = res
        out[jac] = {"cost_ms": 1e3 * float(np.median(times["cost"])),
                    "time_ms": 1e3 * float(np.median(times["vg"])),
                    "time_1_ms": 1e3 * float(np.median(times["vg1"])),
                    "error": float(np.abs(G - Gc).max() / np.abs(Gc).max()),
                    "bitwise_threads": same,
                    "cost": float(res.cost), "history": np.asarray(res.history["cost"]),
                    "u": res.u}
    a, f = runs["analytic"], runs["forward"]
    out["cost_rel_diff"] = float(abs(a.cost - f.cost) / abs(f.cost))
    out["u_rel_diff"] = float(np.abs(a.u - f.u).max() / np.abs(f.u).max())
    return out
