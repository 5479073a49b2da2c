"""Cost of one second-order iteration, side by side with Crocoddyl and IPOPT (beyond the paper).

    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 python -m bptt.study.compare.iteration --rounds 5

One process, one thread (bptt ``threads=1``, Crocoddyl ``nthreads = 1``), every solver
warm, the solvers interleaved over ``rounds`` and medians reported (seconds):

- ``lq5_iteration``: one iLQR iteration on the 5-state LQ problem (N = 2000) from
  ``u = 0`` (its first iterate is the exact discrete optimum), the time from the call to
  the first iterate (the callback) for every solver: bptt with its default
  finite-difference derivatives (``fd``) and with exact ones (``exact``:
  :mod:`bptt.study.compare.exact`, ``jacobian="analytic"``); Crocoddyl's FDDP on its
  compiled ``ActionModelLQR`` to its first iterate (:mod:`bptt.study.compare.crocoddyl`).
- ``chain_to_1e-6``: the oscillator chain, N = 2000, from ``u = 0`` to within ``1e-6``
  (relative) of the best cost any run found: bptt iLQR (fd, exact), IPOPT (CasADi,
  multiple shooting, exact Hessian) with ``--ipopt``.
- ``pr_to_1e-6``: parallel reactions, N = 1000, from ``u = 1``: bptt DDP, and IPOPT.
- ``profile``: the parts of one iteration (:meth:`bptt.ilqr.Model`), lq5 and chain.
- ``overhead_us``: the time of a kernel call per callable argument (numba resolving
  each first-class function argument), from kernels on a one-step grid taking 0, 1, 4
  and 5 callables: the slope of a least-squares line, and its intercept.

Runs against any bptt of this layout, so the same script measures a tree before and
after a change (rows it cannot build are left out). ``--json`` writes the medians.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

ROWS = ("lq5_iteration", "chain_to_1e-6", "pr_to_1e-6")


def _problem(name, exact):
    from . import crocoddyl as CR
    from ...discrete import discretize
    pr = CR.bptt_problem(name)
    jac = "forward"
    if exact:
        from .exact import with_exact_derivatives
        pr = with_exact_derivatives(name, pr)
        jac = "analytic"
    return discretize(pr, CR.PROBLEMS[name][0], order=1, jacobian=jac, threads=1)


def _time_to(solver, d, u0, target, max_iter=200, **kw):
    """Seconds from the call to the first iterate with cost <= target (None: not reached)."""
    hit = []
    ts = time.perf_counter()

    def cb(it, u, J, gn):
        if J <= target:
            hit.append(time.perf_counter() - ts)
            return True
        return False
    solver(d, u0, max_iter=max_iter, callback=cb, **kw)
    return hit[0] if hit else None


def call_overhead(repeats=200):
    """Microseconds of one kernel call per first-class function argument (the slope of a
    least-squares line over kernels taking 0, 1 and 4 callables on a one-step grid) and the
    intercept, with the medians by count."""
    from ... import _ilqr_kernels as IK
    from ... import _kernels as K
    from ...discrete import discretize
    from ...ilqr import Model
    from . import crocoddyl as CR
    d = discretize(CR.bptt_problem("chain"), 1, order=1, threads=1)
    m = Model(d, False)
    tr = d.trajectory(np.zeros((1, 2)))
    m.linearize(tr)
    m.sweep(0.0)
    U, X = np.empty((1, 2)), np.empty((2, d.n_x))
    phi, F0, g, h = m.fns[:4]
    wg, wh = m.w[0], m.w[1]

    def c0():
        IK.adjoint_gradient(m.Vx, m.tau, m.XJ, m.UJ, m.G, m.LAM)

    def c1():
        IK.rollout(phi, m.p, tr.x[0].copy(), m.tau, 1.0, tr.u, tr.x, m.KFF, m.KFB, U, X, m.LO, m.HI)

    p, wgw, whw = d.problem.params.copy(), np.array(wg), np.array(wh)
    x0 = d.problem.x0.copy()

    def c4():
        C, Fs, Fc = np.empty(2), np.zeros((2, d.n_x)), np.zeros(2)
        K.forward(phi, F0, g, h, p, wgw, whw, 0, x0, tr.u, d.tau, d.coefficients,
                  d.cost_weights, X, C, Fs, Fc)
    calls = {0: c0, 1: c1, 4: c4}
    out = {}
    for k, f in calls.items():
        f()
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t)
        out[k] = float(np.median(ts)) * 1e6
    ks = np.array(sorted(out))
    slope, icpt = np.polyfit(ks, [out[k] for k in ks], 1)
    return {"per_callable_us": float(slope), "intercept_us": float(icpt),
            "by_count_us": {int(k): out[k] for k in ks}}


def measure(rounds=5, ipopt=False, out=print):
    from . import crocoddyl as CR
    from ...ilqr import ddp, ilqr
    runs = {}
    # lq5: one iteration
    d_fd = _problem("lq5", False)
    u_lq = np.zeros((d_fd.N, 2))
    runs[("lq5_iteration", "bptt iLQR fd")] = lambda: _timed(ilqr, d_fd, u_lq)
    try:
        d_ex = _problem("lq5", True)
        runs[("lq5_iteration", "bptt iLQR exact")] = lambda: _timed(ilqr, d_ex, u_lq)
    except (TypeError, ImportError):        # a tree without exact second derivatives
        pass
    if CR.have_crocoddyl():
        prob = CR.shooting_problem("lq5", d_fd.N)
        runs[("lq5_iteration", "Crocoddyl FDDP")] = lambda: float(
            CR.trace_crocoddyl(prob, u_lq, "fddp")["time"][1])
    # chain and parallel reactions: to 1e-6 of the best cost found
    targets = {}
    for key, name, solver, u_val in (("chain_to_1e-6", "chain", ilqr, 0.0),
                                     ("pr_to_1e-6", "parallel_reactions", ddp, 1.0)):
        variants = {"fd": _problem(name, False)}
        if name == "chain":
            try:
                variants["exact"] = _problem(name, True)
            except (TypeError, ImportError):
                pass
        d0 = variants["fd"]
        u0 = np.full((d0.N, d0.n_u), u_val)
        best = min(float(solver(d, u0, tol=1e-14, max_iter=300).cost) for d in variants.values())
        if ipopt:
            from . import casadi as CC
            solve, _ = CC.ipopt_solver(name, d0.N, "multiple", "exact")
            tr = CC.trace_ipopt(d0, solve, u0)
            best = min(best, float(np.min(tr["cost"])))
        target = best + 1e-6 * abs(best)
        targets[key] = (best, target)
        lab = "iLQR" if solver is ilqr else "DDP"
        for v, d in variants.items():
            runs[(key, f"bptt {lab} {v}")] = (
                lambda d=d, u0=u0, target=target: _time_to(solver, d, u0, target))
        if ipopt:
            def run_ipopt(solve=solve, d0=d0, u0=u0, target=target):
                tr = CC.trace_ipopt(d0, solve, u0)
                hit = np.nonzero(tr["cost"] <= target)[0]
                return float(tr["time"][hit[0]]) if hit.size else None
            runs[(key, "IPOPT multiple:exact")] = run_ipopt
    for f in runs.values():          # warm
        f()
    times = {k: [] for k in runs}
    for _ in range(rounds):
        for k, f in runs.items():
            times[k].append(f())
    res = {}
    for (row, lab), ts in times.items():
        ok = [t for t in ts if t is not None]
        res.setdefault(row, {})[lab] = float(np.median(ok)) if ok else None
    res["profile"] = {n: CR.profile_iteration(n, repeats=rounds) for n in ("lq5", "chain")}
    try:
        res["profile"].update({n + " exact": CR.profile_iteration(n, repeats=rounds, exact=True)
                               for n in ("lq5", "chain")})
    except TypeError:
        pass
    res["overhead_us"] = call_overhead()
    res["targets"] = targets
    for row in ROWS:
        out(f"{row}: " + ", ".join(f"{lab} {t * 1e3:.2f} ms" if t else f"{lab} -"
                                   for lab, t in res.get(row, {}).items()))
    out("profile (ms): " + json.dumps({n: {k: round(v * 1e3, 2) for k, v in p.items()}
                                       for n, p in res["profile"].items()}))
    out(f"overhead: {res['overhead_us']}")
    return res


def _timed(solver, d, u0):
    """Seconds from the call to the first iterate (the callback), as Crocoddyl's rows."""
    return _time_to(solver, d, u0, np.inf, max_iter=1)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.compare.iteration",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--ipopt", action="store_true")
    ap.add_argument("--json", default=None, help="write the medians to this file")
    a = ap.parse_args(argv)
    env = {v: os.environ.get(v, "unset") for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
    print(f"one thread: {env}")
    res = measure(a.rounds, a.ipopt)
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(res, fh, indent=1, default=str)
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
