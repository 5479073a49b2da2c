"""Speed benchmarks; they print figures and assert nothing.

    python -m bptt.bench core      # cost vs gradient, 18 states, 2 controls, N = 2000
    python -m bptt.bench compile   # time to first result in a fresh process, cold and warm cache
    python -m bptt.bench vehicle   # the vehicle model (bptt.vehicle.bench)
    python -m bptt.bench paper     # one full optimisation of the Fig. 2 case (ARS + TVD)
    python -m bptt.bench param     # param_gradient (dJ/dp, 1-3 parameters) vs value_and_gradient
    python -m bptt.bench all

Times are medians over interleaved repeats (cost, gradient, cost, ...), so a
slow spell of the machine hits both; the ratio gradient / cost is the stable
figure. Gradients are timed on 1 thread and on numba's thread count (the
basic Jacobians run in parallel, the forward pass and the sweep serially), so
the ratio on many threads is the wall-time figure.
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


def thread_counts():
    """1 and numba's thread count (the default of ``discretize(threads=None)``)."""
    import numba
    return sorted({1, numba.get_num_threads()})


#: the figures before the Jacobians ran in parallel (serial sweep, one core, quiet
#: machine): value-and-gradient / cost
BEFORE = {"oscillator chain": "forward differences about 15",
          "vehicle (Fig. 2 problem)": "forward differences 16 (46.7 ms / 2.9 ms), "
                                      "exact dynamics rows + central-difference cost row 8.5"}


def core(N: int = 2000, repeats: int = 15, problem=None, label="oscillator chain",
         jacobians=("forward",)):
    """Time one ``cost`` and one ``value_and_gradient`` at orders 1 and 3, for each
    Jacobian mode in ``jacobians`` on 1 thread and on numba's thread count."""
    import bptt
    from bptt import examples

    problem = problem or examples.oscillator_chain()
    n, m = problem.n_x, problem.n_u
    threads = thread_counts()
    print(f"core benchmark: {label}, {n} states, {m} controls, N = {N}, "
          f"{repeats} interleaved repeats, wall-time medians (min in brackets)")
    print(f"{'order':>5} {'jacobian':>9} {'threads':>7} {'cost':>16} {'value+gradient':>18} "
          f"{'ratio':>6} {'paper':>8}")
    rng = np.random.default_rng(1)
    rows = []
    for k in (1, 3):
        u = 0.1 * rng.standard_normal((N, m))
        variants = [(jac, th, bptt.discretize(problem, N, order=k, jacobian=jac, threads=th))
                    for jac in jacobians for th in threads]
        d0 = variants[0][2]
        try:
            for _, _, d in variants:
                d.value_and_gradient(u)
        except bptt.NonFiniteError as exc:
            print(f"{k:>5} not run: {exc}")
            continue
        fns = [lambda d0=d0, u=u: d0.cost(u)] + [lambda d=d, u=u: d.value_and_gradient(u)
                                                 for _, _, d in variants]
        tc, *tgs = _interleaved(fns, repeats)
        t0 = time.perf_counter()
        d0.gradient(u, method="paper")
        tp = time.perf_counter() - t0
        for (jac, th, _), tg in zip(variants, tgs):
            ratio = np.median(tg) / np.median(tc)
            rows.append((k, jac, th, ratio))
            paper = f"{tp * 1e3:>6.0f}ms" if (jac, th) == variants[0][:2] else ""
            print(f"{k:>5} {jac:>9} {th:>7} {np.median(tc)*1e3:>7.2f} ({tc.min()*1e3:5.2f})ms "
                  f"{np.median(tg)*1e3:>8.2f} ({tg.min()*1e3:6.2f})ms {ratio:>6.1f} {paper:>8}")
    print(f"finite differences need n + m + 1 = {n + m + 1} model evaluations per step; "
          "target gradient/cost <= 22")
    print("'paper' = one gradient by the dense matrix recursion (28)-(32), for comparison")
    if label in BEFORE:
        print(f"before the parallel Jacobians (serial sweep): {BEFORE[label]}")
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
    print("time to first result in a fresh process (parallel reactions, N = 200, k = 2, "
          f"threads {thread_counts()[-1]})")
    print(f"{'cache':>8} {'wall':>8} {'import':>8} {'solve':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("cold", "warm", "warm"):
            wall, imp, solve = _fresh_process(tmp)
            print(f"{label:>8} {wall:>7.2f}s {imp:>7.2f}s {solve:>7.2f}s")
    print("target: <= 3 s warm; before the parallel Jacobians: cold 10.1 s, "
          "warm about 1 s")


def param(N: int = 2000, repeats: int = 9, selects=(1, 2, 3)):
    """Time ``param_gradient(u, select)`` against ``value_and_gradient(u)`` (the same forward
    and backward pass plus the parameter terms) with 1-3 parameters selected: the oscillator
    chain (18 states; its callables do not read ``p``, so the parameter terms cost what they
    cost on any problem of that size: two slope evaluations per selected parameter and
    point) and the vehicle of the Fig. 2 problem (its physical parameters)."""
    import bptt
    from bptt import examples
    from bptt.study.paper.bench import vehicle_problem_for_bench

    chain = examples.oscillator_chain()
    chain = chain.replace(params=np.linspace(0.5, 1.5, 4))
    vdisc = vehicle_problem_for_bench()[0]
    cases = [("oscillator chain", chain, "forward", N), ("oscillator chain", chain, "central", N),
             ("vehicle (Fig. 2 problem)", vdisc.problem, "forward", vdisc.N),
             ("vehicle (Fig. 2 problem)", vdisc.problem, "analytic", vdisc.N)]
    print("param_gradient / value_and_gradient, medians of interleaved repeats "
          f"({repeats}), numba threads = {thread_counts()[-1]}; target <= 1.3")
    for label, pr, jac, n_steps in cases:
        for order in (1, 3):
            disc = bptt.discretize(pr, n_steps, order=order, jacobian=jac)
            u = np.zeros((n_steps, pr.n_u)) if label.startswith("vehicle") else \
                0.1 * np.sin(np.linspace(0.0, 6.0, n_steps))[:, None] * np.ones(pr.n_u)
            sel = [list(range(k)) for k in selects]
            disc.param_gradient(u, sel[-1])          # compile and verify outside the timing
            fns = [lambda: disc.value_and_gradient(u)] + \
                  [lambda s=s: disc.param_gradient(u, s) for s in sel]
            t = [np.median(x) for x in _interleaved(fns, repeats)]
            ratios = ", ".join(f"{k} param{'s' if k > 1 else ''}: {tk / t[0]:.3f}"
                               for k, tk in zip(selects, t[1:]))
            print(f"  {label}, N = {n_steps}, order {order}, jacobian={jac!r}: "
                  f"value_and_gradient {1e3 * t[0]:.2f} ms; {ratios}")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    what = argv[0] if argv else "core"
    if what not in ("core", "compile", "vehicle", "paper", "param", "all"):
        raise SystemExit("usage: python -m bptt.bench [core|compile|vehicle|paper|param|all], "
                         f"got {what!r}")
    if what in ("core", "all"):
        core()
        print()
        from bptt.study.paper.bench import vehicle_problem_for_bench
        core(problem=vehicle_problem_for_bench()[0].problem, label="vehicle (Fig. 2 problem)",
             jacobians=("forward", "analytic"))
    if what in ("compile", "all"):
        print()
        compile_times()
    if what in ("vehicle", "all"):
        print()
        from bptt.vehicle import bench as vbench
        vbench.main()
    if what in ("param", "all"):
        print()
        param()
    if what in ("paper", "all"):
        from bptt.study.paper.bench import paper_case
        print()
        paper_case()


if __name__ == "__main__":
    main()
