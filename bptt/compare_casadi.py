"""bptt against CasADi + IPOPT on identical discrete problems (beyond the paper).

    python -m bptt.compare_casadi                       # chain, parallel reactions
    python -m bptt.compare_casadi --problem all         # + catalyst mixing, Euler LQ
    python -m bptt.compare_casadi --problem chain --repeats 5
    python -m bptt.compare_casadi --ipopt single:exact multiple:limited-memory

What is compared
----------------
The *same* finite-dimensional problem for every solver: explicit Euler on
``N`` equal steps (``discretize(..., order=1)``), piecewise-constant controls,
the cost ``J = sum_i tau F(x(i), u(i), t_i) + Phi(x(N))`` with the penalties of
eqs. (8)–(9) (``K g^2 H+(g)`` is ``K max(g, 0)^2`` in CasADi). The CasADi
models below are typed in by hand from :mod:`bptt.examples`; before anything
is timed, the CasADi cost of the initial guess is checked against
``Discretization.cost`` (it agrees to round-off, the figure is printed).

- bptt: :func:`bptt.ilqr.ilqr` / :func:`bptt.ilqr.ddp` (Riccati sweeps),
  ``minimize(method="dai-yuan")`` (the paper's DY + SuperSAB) and
  ``minimize(method="l-bfgs-b")``, all on the adjoint gradient of Sec. III.
- IPOPT through CasADi (SX expressions, MUMPS), ``multiple`` shooting (states
  are variables, the Euler steps equality constraints) or ``single`` shooting
  (controls only), with the ``exact`` Hessian of the Lagrangian or
  ``limited-memory`` BFGS.

The figure of merit is the wall time from the solver call until the first
iterate whose *controls* give a cost within ``rtol`` (default 1e-6) of the
best cost any method found: for IPOPT's multiple-shooting iterates (which are
not feasible until the end) the controls are simulated afterwards, outside the
timing. bptt's numba kernels are warm (one untimed run first); CasADi's set-up
(building the expressions and IPOPT's derivative functions) is timed
separately and not included. Runs are interleaved over the methods; the
median and the best of the repeats are reported (the ratio uses medians).
One thread: bptt's Jacobians run with ``threads=1``; for BLAS and MUMPS set
``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1`` in the shell (they are read when
the libraries load, before this module runs).

CasADi is an optional dependency of this script only (``pip install casadi``);
it is imported when needed.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

__all__ = ["PROBLEMS", "DEFAULT", "casadi_model", "check_costs", "ipopt_solver", "run_bptt",
           "run_ipopt", "compare", "main"]


# ---------------------------------------------------------------- the problems, twice
def _pr_casadi(ca):
    def phi(x, u, t):
        return ca.vertcat(-(u[0] + 0.5 * u[0] * u[0]) * x[0], u[0] * x[0])

    def F(x, u, t):                     # penalised running cost, eq. (8): bound 0 <= u <= 5
        g1, g2 = u[0] - 5.0, 0.0 - u[0]
        return 1e3 * ca.fmax(g1, 0) * ca.fmax(g1, 0) + 1e3 * ca.fmax(g2, 0) * ca.fmax(g2, 0)

    def Phi(x):
        return -x[1]
    return phi, F, Phi


def _chain_casadi(ca):
    def phi(x, u, t):
        n = x.shape[0] // 2
        out = []
        for i in range(n):
            q, v = x[2 * i], x[2 * i + 1]
            acc = -ca.sin(q) - 0.1 * v * (1.0 + q * q)
            if i > 0:
                acc += 0.5 * ca.tanh(x[2 * i - 2] - q)
            if i < n - 1:
                acc += 0.5 * ca.tanh(x[2 * i + 2] - q)
            if i == 0:
                acc += u[0]
            if i == n - 1:
                acc += u[1] * ca.exp(-0.1 * t)
            out += [v, acc]
        return ca.vertcat(*out)

    def F(x, u, t):
        s = 0.01 * (u[0] * u[0] + u[1] * u[1])
        for i in range(0, x.shape[0], 2):
            s += x[i] * x[i]
        return s

    def Phi(x):
        return 10.0 * ca.dot(x, x)
    return phi, F, Phi


def _catalyst_casadi(ca):
    def phi(x, u, t):
        return ca.vertcat(u[0] * (10.0 * x[1] - x[0]),
                          u[0] * (x[0] - 10.0 * x[1]) - (1.0 - u[0]) * x[1])

    def F(x, u, t):                     # bound 0 <= u <= 1
        g1, g2 = u[0] - 1.0, 0.0 - u[0]
        return 1e3 * ca.fmax(g1, 0) * ca.fmax(g1, 0) + 1e3 * ca.fmax(g2, 0) * ca.fmax(g2, 0)

    def Phi(x):
        return x[0] + x[1] - 1.0
    return phi, F, Phi


#: the Euler-LQ problem of the tests (tests/conftest.py)
_LQ = {"A": [[0.0, 1.0], [-2.0, -0.3]], "B": [[0.0], [1.0]], "Q": np.diag([1.0, 0.1]),
       "R": [[0.05]], "S": np.diag([2.0, 0.5]), "x0": [1.0, -0.5], "tf": 2.0}


def _lq_casadi(ca):
    A, B, Q, R, S = (ca.DM(np.asarray(_LQ[k], float)) for k in "ABQRS")

    def phi(x, u, t):
        return ca.mtimes(A, x) + ca.mtimes(B, u)

    def F(x, u, t):
        return ca.dot(x, ca.mtimes(Q, x)) + ca.dot(u, ca.mtimes(R, u))

    def Phi(x):
        return ca.dot(x, ca.mtimes(S, x))
    return phi, F, Phi


def _bptt_problem(name):
    from . import examples
    if name == "parallel_reactions":
        return examples.parallel_reactions(u_max=5.0, weight=1e3), 1.0
    if name == "chain":
        return examples.oscillator_chain(), 0.0
    if name == "catalyst":
        return examples.catalyst_mixing(weight=1e3), 0.5
    if name == "lq":
        q = _LQ
        return examples.linear_quadratic(q["A"], q["B"], q["Q"], q["R"], q["S"],
                                         x0=np.array(q["x0"]), tf=q["tf"]), 0.0
    raise ValueError(f"unknown problem {name!r}; choose from {sorted(PROBLEMS)}")


#: name -> (CasADi model builder, default N, bptt solver of the Riccati family for it)
PROBLEMS = {
    "parallel_reactions": (_pr_casadi, 1000, "ddp"),   # curvature only in the dynamics
    "chain": (_chain_casadi, 2000, "ilqr"),            # tracking-like: Gauss-Newton suffices
    "catalyst": (_catalyst_casadi, 1000, "ddp"),       # bang-singular-bang
    "lq": (_lq_casadi, 2000, "ilqr"),                  # one Newton step is exact
}
#: what ``python -m bptt.compare_casadi`` runs by default (issue 11's two problems)
DEFAULT = ("chain", "parallel_reactions")


def casadi_model(name, ca):
    """``(phi, F, Phi)`` of problem ``name`` as CasADi expressions (mirrors bptt.examples)."""
    try:
        return PROBLEMS[name][0](ca)
    except KeyError:
        raise ValueError(f"unknown problem {name!r}; choose from {sorted(PROBLEMS)}") from None


def _euler_cost(ca, phi, F, Phi, x0, U, tau):
    """Single shooting: ``J(U)`` of the Euler map, summed in the order bptt's kernel uses."""
    x, c = x0, 0.0
    for i in range(U.shape[1]):
        t = i * tau
        u = U[:, i]
        c = c + tau * F(x, u, t)
        x = x + tau * phi(x, u, t)
    return c + Phi(x)


def check_costs(name, N, u0=None):
    """Relative difference of the CasADi and bptt costs at a control (the initial guess)."""
    import casadi as ca

    from .discrete import discretize
    pr, uc = _bptt_problem(name)
    d = discretize(pr, N, order=1)
    u0 = np.full((N, pr.n_u), uc) if u0 is None else u0
    phi, F, Phi = casadi_model(name, ca)
    J = float(_euler_cost(ca, phi, F, Phi, ca.DM(pr.x0), ca.DM(u0.T), d.tau))
    Jb = d.cost(u0)
    return J, Jb, abs(J - Jb) / abs(Jb)


# ---------------------------------------------------------------- IPOPT
def ipopt_solver(name, N, shooting="multiple", hessian="exact", tol=1e-10, max_iter=3000):
    """Build the CasADi/IPOPT solver; returns ``(solve(u0) -> (U_list, times, stats), setup_s)``.

    ``solve`` records the controls and the wall time of every IPOPT iteration
    (an iteration callback that only copies the iterate).
    """
    import casadi as ca

    pr, _ = _bptt_problem(name)
    n, m = pr.n_x, pr.n_u
    tau = pr.tf / N
    phi, F, Phi = casadi_model(name, ca)
    t0 = time.perf_counter()
    U = ca.SX.sym("U", m, N)
    if shooting == "single":
        w = ca.vec(U)
        J = _euler_cost(ca, phi, F, Phi, ca.DM(pr.x0), U, tau)
        gcon = ca.SX(0, 1)
        lbw, ubw = -np.inf * np.ones(N * m), np.inf * np.ones(N * m)
    elif shooting == "multiple":
        X = ca.SX.sym("X", n, N + 1)
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        c, cons = 0.0, []
        for i in range(N):
            t = i * tau
            c = c + tau * F(X[:, i], U[:, i], t)
            cons.append(X[:, i + 1] - (X[:, i] + tau * phi(X[:, i], U[:, i], t)))
        J = c + Phi(X[:, N])
        gcon = ca.vertcat(*cons)
        lbw = np.r_[pr.x0, -np.inf * np.ones(n * N + m * N)]
        ubw = np.r_[pr.x0, np.inf * np.ones(n * N + m * N)]
    else:
        raise ValueError(f'shooting must be "single" or "multiple", got {shooting!r}')
    if hessian not in ("exact", "limited-memory"):
        raise ValueError(f'hessian must be "exact" or "limited-memory", got {hessian!r}')
    nw, ng = w.shape[0], gcon.shape[0]

    class _Record(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.w, self.t = [], []
            self.construct("record", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            k = ca.nlpsol_out(i)
            if k == "f":
                return ca.Sparsity.scalar()
            if k in ("x", "lam_x"):
                return ca.Sparsity.dense(nw)
            if k in ("g", "lam_g"):
                return ca.Sparsity.dense(ng)
            return ca.Sparsity(0, 0)

        def eval(self, arg):
            self.t.append(time.perf_counter())
            self.w.append(np.array(arg[0]).ravel())
            return [0]

    rec = _Record()
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": tol,
            "ipopt.max_iter": max_iter, "ipopt.hessian_approximation": hessian,
            "ipopt.linear_solver": "mumps", "iteration_callback": rec}
    solver = ca.nlpsol("solver", "ipopt", {"x": w, "f": J, "g": gcon}, opts)
    setup = time.perf_counter() - t0

    def controls(wv):
        return (wv[-N * m:].reshape(N, m) if shooting == "multiple"
                else wv.reshape(N, m))

    def solve(u0, x_guess):
        w0 = (np.r_[x_guess.ravel(), u0.ravel()] if shooting == "multiple" else u0.ravel())
        rec.w.clear()
        rec.t.clear()
        ts = time.perf_counter()
        solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
        total = time.perf_counter() - ts
        st = solver.stats()
        return ([controls(v) for v in rec.w], np.array(rec.t) - ts, total,
                int(st["iter_count"]), str(st["return_status"]))
    return solve, setup


# ---------------------------------------------------------------- timed runs
def _first_hit(costs, times, target):
    for k, (J, t) in enumerate(zip(costs, times)):
        if J <= target:
            return k, t
    return None, None


def run_bptt(disc, u0, method, target=-np.inf, max_iter=3000):
    """One timed run; stops at the first iterate with cost <= ``target``.

    Returns ``(iterations, seconds)`` to the target (None if not reached) and
    the final cost.
    """
    from .ilqr import ddp, ilqr
    from .optimize import minimize
    times, costs, its = [], [], []
    ts = time.perf_counter()

    def cb(it, u, J, gn):
        times.append(time.perf_counter() - ts)
        costs.append(J)
        its.append(it)                  # iterations so far, rejected steps included
        return J <= target

    if method in ("ilqr", "ddp"):
        res = (ilqr if method == "ilqr" else ddp)(disc, u0, max_iter=max_iter, callback=cb)
    else:
        res = minimize(disc, u0, method=method, max_iter=max_iter, callback=cb)
    k, t = _first_hit(costs, times, target)
    return (None if k is None else its[k]), t, res.cost


def run_ipopt(disc, solve, u0, target=-np.inf):
    """One IPOPT run: ``(iterations, seconds)`` to the target, total time, final cost, status.

    The iteration callback also fires for IPOPT's starting point (iteration 0).
    """
    Us, ts, total, n_it, status = solve(u0, disc.simulate(u0))
    costs = []
    for U in Us:                          # simulated afterwards, not timed
        try:
            costs.append(disc.cost(U))
        except FloatingPointError:
            costs.append(np.inf)
    k, t = _first_hit(costs, ts, target)
    return k, t, total, n_it, (costs[-1] if costs else np.nan), status


def compare(name, N=None, repeats=3, rtol=1e-6, ipopt=("multiple:exact",),
            bptt_methods=None, max_iter=3000, out=print):
    """Time every method on problem ``name`` to ``rtol`` of the best cost; returns the rows."""
    from .discrete import discretize
    from .ilqr import ddp, ilqr
    pr, uc = _bptt_problem(name)
    N = N or PROBLEMS[name][1]
    d = discretize(pr, N, order=1, threads=1)
    u0 = np.full((N, pr.n_u), uc)
    bptt_methods = bptt_methods or (PROBLEMS[name][2], "dai-yuan", "l-bfgs-b")

    J_ca, J_b, rel = check_costs(name, N, u0)
    out(f"\n{name}, N = {N}: cost at the initial guess, CasADi {J_ca:.17g} vs bptt {J_b:.17g}"
        f" (relative difference {rel:.1e})")

    solvers = {}
    for spec in ipopt:
        shooting, hess = spec.split(":")
        solve, setup = ipopt_solver(name, N, shooting, hess)
        solvers[spec] = solve
        out(f"  IPOPT {spec}: CasADi set-up {setup:.2f} s (not counted below)")

    # best known cost: each Riccati method to convergence, and IPOPT's final iterate
    best = [ilqr(d, u0, max_iter=200).cost, ddp(d, u0, max_iter=200).cost]
    for spec, solve in solvers.items():
        best.append(run_ipopt(d, solve, u0)[4])
    J_best = min(best)
    target = J_best + rtol * abs(J_best)
    out(f"  best cost {J_best:.12g} (target {rtol:g} relative: J <= {target:.12g})")

    for meth in bptt_methods:                 # warm numba (cache loads, first calls)
        run_bptt(d, u0, meth, max_iter=2)
    labels = list(bptt_methods) + [f"IPOPT {s}" for s in solvers]
    hits = {lab: [] for lab in labels}
    extra = {lab: [] for lab in labels}
    for _ in range(repeats):
        for meth in bptt_methods:
            k, t, Jf = run_bptt(d, u0, meth, target, max_iter)
            hits[meth].append((k, t))
            extra[meth].append((Jf,))
        for spec, solve in solvers.items():
            k, t, total, n_it, Jf, status = run_ipopt(d, solve, u0, target)
            hits[f"IPOPT {spec}"].append((k, t))
            extra[f"IPOPT {spec}"].append((Jf, total, n_it, status))
    rows = []
    ref = None
    for lab in labels:
        ks = [k for k, _ in hits[lab]]
        ts = [t for _, t in hits[lab] if t is not None]
        row = {"problem": name, "N": N, "method": lab,
               "iterations": ks[0], "seconds": float(np.median(ts)) if ts else None,
               "best": float(np.min(ts)) if ts else None, "seconds_all": ts}
        row["final_cost"] = extra[lab][0][0]     # at the target or at the end of the run
        if lab.startswith("IPOPT"):
            row["ipopt_total"] = float(np.median([e[1] for e in extra[lab]]))
            row["ipopt_iter"], row["ipopt_status"] = extra[lab][0][2], extra[lab][0][3]
        rows.append(row)
        if ref is None and row["seconds"] is not None:
            ref = row["seconds"]
    out(f"  {'method':<26}{'iterations':>11}{'median s':>10}{'best s':>9}{'x first':>9}   note")
    for row in rows:
        it = "-" if row["iterations"] is None else str(row["iterations"])
        if row["seconds"] is None:
            sec, best, ratio = "not", "reached", ""
        else:
            sec, best = f"{row['seconds']:.3f}", f"{row['best']:.3f}"
            ratio = f"{row['seconds'] / ref:.2f}"
        note = "" if row["seconds"] is not None else f"final J = {row['final_cost']:.10g}"
        if "ipopt_total" in row:
            note = (f"IPOPT to its tol: {row['ipopt_iter']} iterations, "
                    f"{row['ipopt_total']:.3f} s, {row['ipopt_status']}, "
                    f"J = {row['final_cost']:.10g}")
        out(f"  {row['method']:<26}{it:>11}{sec:>10}{best:>9}{ratio:>9}   {note}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.compare_casadi",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", choices=sorted(PROBLEMS) + ["default", "all"],
                    default="default")
    ap.add_argument("--N", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument("--ipopt", nargs="*", default=["multiple:exact"],
                    help="shooting:hessian pairs, e.g. multiple:exact single:limited-memory")
    ap.add_argument("--methods", nargs="*", default=None,
                    help="bptt methods (default: the Riccati one for the problem, dai-yuan, "
                         "l-bfgs-b)")
    a = ap.parse_args(argv)
    try:
        import casadi
    except ImportError:
        raise SystemExit("this comparison needs CasADi: pip install casadi") from None
    env = {v: os.environ.get(v, "unset") for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    print(f"CasADi {casadi.__version__}; bptt threads=1, {env}; median of {a.repeats} "
          f"interleaved repeats; time to {a.rtol:g} of the best cost")
    names = {"all": sorted(PROBLEMS), "default": DEFAULT}.get(a.problem, [a.problem])
    for name in names:
        compare(name, a.N, a.repeats, a.rtol, tuple(a.ipopt), a.methods, a.max_iter)


if __name__ == "__main__":
    main()
