"""Speed benchmarks; they print figures and assert nothing.

    python -m bptt.bench core      # cost vs gradient, 18 states, 2 controls, N = 2000
    python -m bptt.bench compile   # time to first result in a fresh process, cold and warm cache
    python -m bptt.bench vehicle   # the vehicle model (bptt.vehicle.bench)
    python -m bptt.bench paper     # one full optimisation of the Fig. 2 case (ARS + TVD)
    python -m bptt.bench all

Times are medians over interleaved repeats (cost, gradient, cost, ...), so a
slow spell of the machine hits both; the ratio gradient / cost is the stable
figure.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _interleaved(fns, repeats):
    times = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return [np.array(t) for t in times]


def core(N: int = 2000, repeats: int = 15, problem=None, label="oscillator chain"):
    """Time one ``cost`` and one ``gradient`` at orders 1 and 3 with forward differences."""
    import bptt
    from bptt import examples

    problem = problem or examples.oscillator_chain()
    n, m = problem.n_x, problem.n_u
    print(f"core benchmark: {label}, {n} states, {m} controls, N = {N}, "
          f"forward-difference Jacobians, {repeats} interleaved repeats")
    print(f"{'order':>5} {'cost min':>10} {'cost med':>10} {'grad min':>10} {'grad med':>10} "
          f"{'ratio':>7} {'paper':>10}")
    rng = np.random.default_rng(1)
    rows = []
    for k in (1, 3):
        d = bptt.discretize(problem, N, order=k, jacobian="forward")
        u = 0.1 * rng.standard_normal((N, m))
        try:
            d.cost(u)
            d.gradient(u)
        except bptt.NonFiniteError as exc:
            print(f"{k:>5} not run: {exc}")
            continue
        tc, tg = _interleaved([lambda: d.cost(u), lambda: d.gradient(u)], repeats)
        t0 = time.perf_counter()
        d.gradient(u, method="paper")
        tp = time.perf_counter() - t0
        ratio = np.median(tg) / np.median(tc)
        rows.append((k, ratio))
        print(f"{k:>5} {tc.min()*1e3:>8.2f}ms {np.median(tc)*1e3:>8.2f}ms "
              f"{tg.min()*1e3:>8.2f}ms {np.median(tg)*1e3:>8.2f}ms {ratio:>7.1f} "
              f"{tp*1e3:>8.0f}ms")
    print(f"finite differences need n + m + 1 = {n + m + 1} model evaluations per step; "
          "target gradient/cost <= 22")
    print("'paper' = one gradient by the dense matrix recursion (28)-(32), for comparison")
    return rows


_FIRST_RESULT = r"""
import time
t0 = time.perf_counter()
import numpy as np
import bptt
from bptt import examples
t1 = time.perf_counter()
d = bptt.discretize(examples.parallel_reactions(), 200, order=2)
J, G = d.value_and_gradient(np.ones((200, 1)))
r = bptt.minimize(d, np.ones((200, 1)), max_iter=5)
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f}")
"""


def _fresh_process(cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _FIRST_RESULT], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    wall = time.perf_counter() - t0
    return wall, float(out[0]), float(out[1])


def compile_times():
    """Time to first result (import, small problem, gradient, 5 iterations) in fresh processes."""
    print("time to first result in a fresh process (parallel reactions, N = 200, k = 2)")
    print(f"{'cache':>8} {'wall':>8} {'import':>8} {'solve':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("cold", "warm", "warm"):
            wall, imp, solve = _fresh_process(tmp)
            print(f"{label:>8} {wall:>7.2f}s {imp:>7.2f}s {solve:>7.2f}s")
    print("target: <= 3 s warm")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    what = argv[0] if argv else "core"
    if what not in ("core", "compile", "vehicle", "paper", "all"):
        raise SystemExit("usage: python -m bptt.bench [core|compile|vehicle|paper|all], "
                         f"got {what!r}")
    if what in ("core", "all"):
        core()
        print()
        from bptt.reproduce.bench import vehicle_problem_for_bench
        core(problem=vehicle_problem_for_bench()[0].problem, label="vehicle (Fig. 2 problem)")
    if what in ("compile", "all"):
        print()
        compile_times()
    if what in ("vehicle", "all"):
        print()
        from bptt.vehicle import bench as vbench
        vbench.main()
    if what in ("paper", "all"):
        from bptt.reproduce.bench import paper_case
        print()
        paper_case()


if __name__ == "__main__":
    main()
