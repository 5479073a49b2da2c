"""Benchmarks on the paper's vehicle problem (run through ``python -m bptt.bench``)."""

from __future__ import annotations

import time

import numpy as np

from ..optimize import minimize
from .cases import TF, N, Setting, build
from .runner import load

__all__ = ["vehicle_problem_for_bench", "paper_case"]


def vehicle_problem_for_bench():
    """The Fig. 2 problem (ARS + TVD tracking at mu = 0.6, 18 states, 2 controls, N = 2000).

    Steering and reference come from ``results/`` when the paper run has been
    made, else from a smooth stand-in lane change.
    """
    s = Setting()
    try:
        _, R = load("results")
        df = R["fig1"]["delta_f"][:N]
        ref = {"t": R["fig1_reached"]["t"], "X": R["fig1_reached"]["X"],
               "Y": R["fig1_reached"]["Y"]}
        source = "results/ (Fig. 1's steering and trajectory)"
    except (OSError, KeyError):
        t = s.t
        df = np.radians(2.0) * np.sin(2 * np.pi * t[:N] / TF)
        XR, YR = s.manoeuvre.reference(t)
        ref = {"t": t, "X": XR, "Y": YR}
        source = "a stand-in steering signal (no results/ yet)"
    return build(s, "ARS+TVD", 0.6, "tracking", df, ref), s, source


def paper_case(iterations: int = 400):
    """Wall time of one full Fig. 2 optimisation (M Dai–Yuan iterations), one core."""
    disc, s, source = vehicle_problem_for_bench()
    print(f"Fig. 2 case (ARS + TVD, mu = 0.6), N = {disc.N}, M = {iterations}, "
          f"forward-difference Jacobians; steering from {source}")
    u0 = np.zeros((disc.N, 2))
    disc.value_and_gradient(u0)
    t0 = time.perf_counter()
    res = minimize(disc, u0, max_iter=iterations)
    wall = time.perf_counter() - t0
    print(f"wall time {wall:.1f} s ({wall / iterations * 1e3:.1f} ms per iteration), "
          f"J {res.history['cost'][0]:.5g} -> {res.cost:.5g}; target <= 30 s "
          "(the paper: about 13 min in C on a 2 GHz Core Duo)")
    return wall
