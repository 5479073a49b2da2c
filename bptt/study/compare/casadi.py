"""bptt against CasADi + IPOPT on identical discrete problems (beyond the paper).

    python -m bptt.study.compare.casadi                       # chain, parallel reactions
    python -m bptt.study.compare.casadi --problem all         # + catalyst mixing, Euler LQ
    python -m bptt.study.compare.casadi --problem chain --repeats 5
    python -m bptt.study.compare.casadi --ipopt single:exact multiple:limited-memory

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

Chapter 8 of the book calls :func:`study` (one traced run of every method on
one problem), :func:`table_rows` / :func:`markdown_table`, :func:`plot_convergence`
and, for the vehicle problems of Figs. 1 and 2 (bptt's methods only),
:func:`vehicle_study` / :func:`vehicle_rows`.

CasADi is an optional dependency (``pip install -e .[compare]``), imported when
needed; without it :func:`study` runs bptt's methods and lists the IPOPT rows as
missing.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

__all__ = ["PROBLEMS", "DEFAULT", "BPTT_METHODS", "IPOPT_ALL", "casadi_model", "check_costs",
           "ipopt_solver", "trace_bptt", "trace_ipopt", "run_bptt", "run_ipopt", "compare",
           "have_casadi", "study", "reach", "table_rows", "markdown_table", "plot_convergence",
           "vehicle_study", "vehicle_rows", "VEHICLE_BUDGET", "main"]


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


def _lq_casadi(ca, data=None):
    A, B, Q, R, S = (ca.DM(np.asarray((data or _LQ)[k], float)) for k in "ABQRS")

    def phi(x, u, t):
        return ca.mtimes(A, x) + ca.mtimes(B, u)

    def F(x, u, t):
        return ca.dot(x, ca.mtimes(Q, x)) + ca.dot(u, ca.mtimes(R, u))

    def Phi(x):
        return ca.dot(x, ca.mtimes(S, x))
    return phi, F, Phi


def _lq5_casadi(ca):
    from .problems import LQ5           # 5 states, 2 controls (also Crocoddyl's)
    return _lq_casadi(ca, LQ5)


def _bptt_problem(name):
    from ... import examples
    if name == "lq5":
        from .problems import LQ5
        return examples.linear_quadratic(LQ5["A"], LQ5["B"], LQ5["Q"], LQ5["R"], LQ5["S"],
                                         x0=np.array(LQ5["x0"], float), tf=LQ5["tf"]), 0.0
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
    "lq5": (_lq5_casadi, 2000, "ilqr"),                # the same, 5 states, 2 controls
}
#: what ``python -m bptt.study.compare.casadi`` runs by default (the chain and parallel reactions)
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

    from ...discrete import discretize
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
    # "sb": no IPOPT banner (print_level 0 silences the iterations, not the banner)
    opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.tol": tol,
            "ipopt.max_iter": max_iter, "ipopt.hessian_approximation": hessian,
            "ipopt.linear_solver": "mumps", "iteration_callback": rec,
            "show_eval_warnings": False}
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


def trace_bptt(disc, u0, method, target=-np.inf, max_iter=3000):
    """One timed bptt run, stopped at the first iterate with cost <= ``target``.

    Returns a dict of arrays ``cost``, ``time`` (s from the call) and ``iteration``
    (the solver's count, rejected steps included) at the start and after every
    accepted step, plus ``final_cost``, ``status`` and the final ``u`` and ``states``.
    """
    from ...ilqr import ddp, ilqr
    from ...optimize import minimize
    times, costs, its = [0.0], [float(disc.cost(u0))], [0]
    ts = time.perf_counter()

    def cb(it, u, J, gn):
        times.append(time.perf_counter() - ts)
        costs.append(J)
        its.append(it)
        return J <= target

    if method in ("ilqr", "ddp"):
        res = (ilqr if method == "ilqr" else ddp)(disc, u0, max_iter=max_iter, callback=cb)
    else:
        res = minimize(disc, u0, method=method, max_iter=max_iter, callback=cb)
    return {"cost": np.array(costs), "time": np.array(times), "iteration": np.array(its),
            "final_cost": float(res.cost), "status": res.status, "u": res.u,
            "states": res.states}


def run_bptt(disc, u0, method, target=-np.inf, max_iter=3000):
    """One timed run; stops at the first iterate with cost <= ``target``.

    Returns ``(iterations, seconds)`` to the target (None if not reached) and
    the final cost.
    """
    tr = trace_bptt(disc, u0, method, target, max_iter)
    k, t = _first_hit(tr["cost"], tr["time"], target)
    return (None if k is None else int(tr["iteration"][k])), t, tr["final_cost"]


def trace_ipopt(disc, solve, u0):
    """One IPOPT run as a trace (see :func:`trace_bptt`); the cost of each iterate is
    that of its controls, simulated afterwards (not timed). Iteration 0 is IPOPT's
    starting point. Also ``total`` (s), ``ipopt_iter`` and ``status``."""
    Us, ts, total, n_it, status = solve(u0, disc.simulate(u0))
    costs = []
    for U in Us:
        try:
            costs.append(disc.cost(U))
        except FloatingPointError:
            costs.append(np.inf)
    return {"cost": np.array(costs), "time": np.asarray(ts, float),
            "iteration": np.arange(len(costs)), "final_cost": costs[-1] if costs else np.nan,
            "status": status, "total": total, "ipopt_iter": n_it}


def run_ipopt(disc, solve, u0, target=-np.inf):
    """One IPOPT run: ``(iterations, seconds)`` to the target, total time, final cost, status.

    The iteration callback also fires for IPOPT's starting point (iteration 0).
    """
    tr = trace_ipopt(disc, solve, u0)
    k, t = _first_hit(tr["cost"], tr["time"], target)
    return k, t, tr["total"], tr["ipopt_iter"], tr["final_cost"], tr["status"]


def compare(name, N=None, repeats=3, rtol=1e-6, ipopt=("multiple:exact",),
            bptt_methods=None, max_iter=3000, out=print):
    """Time every method on problem ``name`` to ``rtol`` of the best cost; returns the rows."""
    from ...discrete import discretize
    from ...ilqr import ddp, ilqr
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


# ---------------------------------------------------------------- chapter 8
#: bptt's methods in the chapter: the paper's, quasi-Newton, the two Riccati sweeps
BPTT_METHODS = ("dai-yuan", "l-bfgs-b", "ilqr", "ddp")
#: IPOPT configurations (shooting:hessian)
IPOPT_ALL = ("multiple:exact", "multiple:limited-memory", "single:exact",
             "single:limited-memory")
_LABEL = {"dai-yuan": "bptt DY + SuperSAB", "l-bfgs-b": "bptt L-BFGS-B", "ilqr": "bptt iLQR",
          "ddp": "bptt DDP"}


def have_casadi():
    """CasADi importable? (the chapter's IPOPT rows need it; bptt's do not)"""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


#: how IPOPT and bptt say a run ended well (for the best cost; a diverged run is excluded)
_SOUND = ("converged", "max_iter", "callback", "no_progress", "Solve_Succeeded",
          "Solved_To_Acceptable_Level")


def _best(runs):
    finals = [np.min(r["cost"]) for r in runs.values() if r["status"] in _SOUND]
    return float(min(finals)) if finals else -np.inf


def study(name, N=None, ipopt=IPOPT_ALL, bptt_methods=BPTT_METHODS, rtol=1e-6, max_iter=3000,
          ipopt_max_iter=3000):
    """Every method once on problem ``name``, traced (cost against iterations and seconds).

    The Riccati methods and IPOPT run to their own convergence first; their best
    final cost sets the stopping target ``J_best (1 + rtol)`` of the first-order
    methods (DY, L-BFGS-B), which stop there or at ``max_iter``. ``J_best`` is then
    the lowest final cost of the runs that ended well (a run that failed, e.g. IPOPT
    diverging to ``J -> -inf`` on a penalised problem unbounded below, is not counted;
    :func:`table_rows` marks it). Without CasADi the IPOPT runs are skipped
    and listed in ``missing``. Returns a dict: problem, N, J0 (bptt's cost at the
    initial guess), J0_casadi (None without CasADi), J_best, runs (label -> trace of
    :func:`trace_bptt`/:func:`trace_ipopt`), setup (label -> CasADi set-up s), missing.
    """
    from ...discrete import discretize
    pr, uc = _bptt_problem(name)
    N = N or PROBLEMS[name][1]
    d = discretize(pr, N, order=1, threads=1)
    u0 = np.full((N, pr.n_u), uc)
    out = {"problem": name, "N": N, "J0": float(d.cost(u0)), "J0_casadi": None, "runs": {},
           "setup": {}, "missing": []}
    if have_casadi():
        out["J0_casadi"] = check_costs(name, N, u0)[0]
    else:
        out["missing"] = [f"IPOPT {s}" for s in ipopt]
        ipopt = ()
    for meth in bptt_methods:                 # warm numba (cache loads, first calls)
        trace_bptt(d, u0, meth, max_iter=2)
    second = [m for m in bptt_methods if m in ("ilqr", "ddp")]
    for meth in second:
        out["runs"][_LABEL[meth]] = trace_bptt(d, u0, meth, max_iter=200)
    for spec in ipopt:
        solve, setup = ipopt_solver(name, N, *spec.split(":"), max_iter=ipopt_max_iter)
        out["setup"][f"IPOPT {spec}"] = setup
        out["runs"][f"IPOPT {spec}"] = trace_ipopt(d, solve, u0)
    J = _best(out["runs"])
    for meth in bptt_methods:
        if meth not in second:
            out["runs"][_LABEL[meth]] = trace_bptt(d, u0, meth, J + rtol * abs(J), max_iter)
    out["J_best"] = _best(out["runs"])
    return out


def reach(tr, J_best, rel):
    """``(iterations, seconds)`` of the first iterate of trace ``tr`` within ``rel`` of
    ``J_best`` (:func:`bptt.study.book.reach`), or ``(None, None)``."""
    from ..book import reach as first_within
    return first_within(tr["cost"], tr["time"], J_best, rel, tr["iteration"])


def table_rows(st, rels=(1e-3, 1e-6)):
    """Rows of the chapter's table for one :func:`study`: per method, iterations and
    seconds to each ``rel`` of the best cost, the final cost and how the run ended."""
    rows = []
    for lab, tr in st["runs"].items():
        row = {"problem": st["problem"], "N": st["N"], "method": lab,
               "final_cost": float(np.min(tr["cost"])), "status": tr["status"],
               "iterations_run": int(tr["iteration"][-1])}
        # failed below the best: passing the target on the way down is no hit
        J, Jb = row["final_cost"], st["J_best"]
        row["failed"] = tr["status"] not in _SOUND and not J >= Jb - 1e-3 * abs(Jb)
        for r in rels:
            row[r] = (None, None) if row["failed"] else reach(tr, st["J_best"], r)
        rows.append(row)
    for lab in st["missing"]:
        rows.append({"problem": st["problem"], "N": st["N"], "method": lab, "missing": True})
    return rows


def _cell(hit, failed=False):
    k, t = hit
    if failed:
        return "failed"
    return "not reached" if k is None else f"{k} it, {t:.3g} s"


def markdown_table(rows, rels=(1e-3, 1e-6)):
    """A Markdown table of :func:`table_rows` (``|`` in cells escaped)."""
    head = ["problem", "method"] + [f"to {r:g} of best" for r in rels] + ["final J", "ended"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        if row.get("missing"):
            cells = [f"{row['problem']}, N = {row['N']}", row["method"]] + \
                ["CasADi not installed"] + [""] * (len(head) - 3)
        else:
            cells = ([f"{row['problem']}, N = {row['N']}", row["method"]] +
                     [_cell(row[r], row["failed"]) for r in rels] +
                     [f"{row['final_cost']:.10g}",
                      f"{row['status']} after {row['iterations_run']} it"])
        lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


def plot_convergence(st, axes, floor=1e-12):
    """Relative cost gap ``(J - J_best)/|J_best|`` against iterations (``axes[0]``) and
    seconds (``axes[1]``) for every run of a :func:`study` that did not fail."""
    for lab, tr in st["runs"].items():
        if not np.min(tr["cost"]) >= st["J_best"] - 1e-3 * abs(st["J_best"]):
            continue
        gap = np.maximum((np.minimum.accumulate(tr["cost"]) - st["J_best"]) /
                         abs(st["J_best"]), floor)
        style = "-" if lab.startswith("bptt") else "--"
        axes[0].semilogy(tr["iteration"], gap, style, label=lab, drawstyle="steps-post")
        axes[1].loglog(np.maximum(tr["time"], 1e-4), gap, style, label=lab,
                       drawstyle="steps-post")
    for ax, xl in zip(axes, ("iteration", "wall time (s)")):
        ax.set_xlabel(xl)
        ax.set_ylabel("(J - J_best) / |J_best|  (-)")
        ax.axhline(1e-3, color="0.7", lw=0.8)
        ax.axhline(1e-6, color="0.7", lw=0.8)
        ax.set_title(f"{st['problem']}, N = {st['N']}")
    return axes


#: iterations of :func:`vehicle_study` (iLQR: a cap; it converges sooner)
VEHICLE_BUDGET = {"ilqr": 40, "l-bfgs-b": 600, "dai-yuan": 1500}


def vehicle_study(budget=None, rel=5e-3, best_known=None, fig2_base=None, threads=1):
    """bptt's methods side by side on the Fig. 1 and Fig. 2 problems (Sec. V.C).

    Fig. 1 (ideal driver, mu = 1) from ``u = 0``; Fig. 2 (ARS + TVD, mu = 0.6)
    replays a Fig. 1 front steering and tracks its reached path, as
    :mod:`bptt.study.paper.runner` does: ``fig2_base = (delta_f, {"t", "X", "Y"})``
    (e.g. the stored converged run, to which ``best_known`` refers), or by
    default those of the lowest-cost Fig. 1 run here. Every method starts from
    ``u = 0`` and runs its ``budget`` of iterations (iLQR stops sooner when it
    converges). The best cost known is the lowest any run found (or
    ``best_known[case]`` if lower). Returns
    ``{case: {"runs": traces, "J_best": float, "rel": rel}}``.
    """
    from ..case import N, Setting, build, record
    budget = {**VEHICLE_BUDGET, **(budget or {})}
    best_known = best_known or {}
    s = Setting()
    out = {}
    spec = {"fig1": ("driver", 1.0, None, None)}
    params = {}                                   # parameter arrays of the cases built
    for case in ("fig1", "fig2"):
        if case == "fig2" and fig2_base is not None:
            spec["fig2"] = ("ARS+TVD", 0.6, np.ascontiguousarray(fig2_base[0][:N], float),
                            {k: np.asarray(fig2_base[1][k], float) for k in ("t", "X", "Y")})
        elif case == "fig2":
            base = min(out["fig1"]["runs"].values(), key=lambda r: r["final_cost"])
            rec = record(base["states"], base["u"], s.t, params["fig1"], "driver")
            spec["fig2"] = ("ARS+TVD", 0.6, rec["delta_f"][:N].copy(),
                            {"t": s.t, "X": rec["X"], "Y": rec["Y"]})
        act, mu, df, ref = spec[case]
        d = build(s, act, mu, "tracking", df, ref)
        d.threads = threads
        params[case] = d.problem.params
        u0 = np.zeros((N, d.n_u))
        for meth in budget:                       # warm numba
            trace_bptt(d, u0, meth, max_iter=1)
        runs = {_LABEL[m]: trace_bptt(d, u0, m, max_iter=it) for m, it in budget.items()}
        J = min([_best(runs)] + ([best_known[case]] if case in best_known else []))
        out[case] = {"runs": runs, "J_best": J, "rel": rel, "problem": case, "N": N}
    return out


def vehicle_rows(vs):
    """Markdown table of :func:`vehicle_study`: iterations and seconds to ``rel`` of the
    best cost, the run's length, final cost and gap, and the speed-up against DY +
    SuperSAB (a lower bound "> x" when DY never got there: its whole run / this time)."""
    lines = ["| case | method | iterations to the target | seconds to the target | "
             "run (it, s, ended) | final J | final gap | DY time / this time |",
             "|" + "---|" * 8]
    for case, st in vs.items():
        trdy = st["runs"][_LABEL["dai-yuan"]]
        dy = reach(trdy, st["J_best"], st["rel"])[1]
        for lab, tr in st["runs"].items():
            k, t = reach(tr, st["J_best"], st["rel"])
            gap = (tr["final_cost"] - st["J_best"]) / abs(st["J_best"])
            ratio = "-"
            if t and lab != _LABEL["dai-yuan"]:
                ratio = f"{dy / t:.1f}" if dy is not None else f"> {trdy['time'][-1] / t:.1f}"
            lines.append(f"| {case} | {lab} | {'not reached' if k is None else k} | "
                         f"{'-' if t is None else f'{t:.2f}'} | {tr['iteration'][-1]}, "
                         f"{tr['time'][-1]:.1f}, {tr['status']} | {tr['final_cost']:.6g} | "
                         f"{gap:.2e} | {ratio} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.compare.casadi",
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
