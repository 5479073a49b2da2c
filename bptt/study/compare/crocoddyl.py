"""bptt against Crocoddyl's DDP / FDDP (and IPOPT) on identical discrete problems (beyond the paper).

    python -m bptt.study.compare.crocoddyl                        # lq5, chain
    python -m bptt.study.compare.crocoddyl --problem all --repeats 7
    taskset -c 0 python -m bptt.study.compare.crocoddyl --ipopt   # one core, with IPOPT

What is compared
----------------
The *same* finite-dimensional problem for every solver: explicit Euler on ``N``
equal steps, ``x(i+1) = x(i) + tau phi(x(i), u(i), t_i)``, piecewise-constant
controls and ``J = sum_i tau F(x(i), u(i), t_i) + Phi(x(N))`` (eqs. (8)-(9), (12),
order ``k = 1``). The problems:

- ``lq5``: a linear-quadratic problem with 5 states and 2 controls (:data:`LQ5`),
  ``N = 2000``; one Newton step is the exact discrete optimum. Crocoddyl gets it
  as its built-in compiled ``ActionModelLQR`` (``A_d = I + tau A``,
  ``B_d = tau B``, ``Q_d = 2 tau Q``, ``R_d = 2 tau R``; Crocoddyl's cost is
  ``1/2 x^T Q_d x + 1/2 u^T R_d u``) with a terminal ``ActionModelLQR`` holding
  ``2 S``.
- ``chain``: :func:`bptt.examples.oscillator_chain` (18 states, 2 controls,
  ``N = 2000``).
- ``parallel_reactions``: :func:`bptt.examples.parallel_reactions` with the
  penalty ``K max(g, 0)^2`` of eq. (8), ``N = 1000``.

For the two nonlinear problems the model is a Python subclass of
``crocoddyl.ActionModelAbstract`` stating the *discrete* Euler map and stage
cost directly, with analytic first derivatives and the Gauss-Newton Hessian of
the stage cost (numba kernels for the arithmetic). Crocoddyl's
``DifferentialActionModel`` + ``IntegratedActionModelEuler`` is not the same
discrete problem: its Euler step treats the state as ``(q, v)`` of a
second-order system (``StateVector(n).nv = n // 2``, velocities integrated
first, then positions with the new velocity), which is not bptt's explicit
Euler on a first-order state. Every node calls back into Python, so these rows
time the Python call-back (about 2 x 2000 calls per iteration), not
Crocoddyl's compiled speed; the ``lq5`` rows time compiled Crocoddyl. bptt runs twice:
with its default finite-difference derivatives, and (``"... exact"`` rows) with the exact
Jacobian, gradient and Hessian of :mod:`bptt.study.compare.exact`, the information
Crocoddyl's models carry.

Before anything is timed the Crocoddyl cost of a random control is checked
against ``Discretization.cost`` (:func:`check_costs`; it agrees to about
``1e-14`` relative). Crocoddyl's ``SolverDDP`` is Gauss-Newton on the dynamics
(no second derivatives of ``phi``), like bptt's iLQR; ``SolverFDDP`` is its
feasibility-driven multiple-shooting variant (started here from the feasible
rollout of ``u0``, so the two differ only in the line search).

The figure of merit is the wall time from the solver call until the first
iterate whose cost is within ``rtol`` (default ``1e-6``) of the best cost any
method found, and that time per iteration. Every solver is warm (one untimed
run first); Crocoddyl's problem set-up is not timed. The methods are
interleaved over ``repeats`` rounds and medians reported. One thread: bptt with
``threads=1``, Crocoddyl's ``ShootingProblem.nthreads = 1``; pin the process to
one core with ``taskset -c 0`` and set ``OMP_NUM_THREADS=1`` in the shell.

Crocoddyl is an optional dependency (``pip install -e .[compare]``), imported
when needed; :func:`have_crocoddyl` says whether it is there.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from numba import njit

from .problems import LQ5   # shared with the CasADi comparison

__all__ = ["LQ5", "PROBLEMS", "DEFAULT", "have_crocoddyl", "bptt_problem", "shooting_problem",
           "check_costs", "solve_crocoddyl", "trace_crocoddyl", "compare", "profile_iteration",
           "markdown_table",
           "main"]

#: name -> (default N, bptt's Riccati solver for it, initial control value)
PROBLEMS = {"lq5": (2000, "ilqr", 0.0), "chain": (2000, "ilqr", 0.0),
            "parallel_reactions": (1000, "ddp", 1.0)}
#: what ``python -m bptt.study.compare.crocoddyl`` runs by default
DEFAULT = ("lq5", "chain")


def have_crocoddyl():
    """Crocoddyl importable? (every Crocoddyl row needs it)"""
    try:
        import crocoddyl  # noqa: F401
    except ImportError:
        return False
    return True


def _check_name(name):
    if name not in PROBLEMS:
        raise ValueError(f"problem must be one of {sorted(PROBLEMS)}, got {name!r}")


def bptt_problem(name):
    """The :class:`bptt.Problem` of ``name`` (from :mod:`bptt.examples`)."""
    from ... import examples
    _check_name(name)
    if name == "lq5":
        q = LQ5
        return examples.linear_quadratic(q["A"], q["B"], q["Q"], q["R"], q["S"],
                                         x0=np.array(q["x0"], float), tf=q["tf"])
    if name == "chain":
        return examples.oscillator_chain()
    return examples.parallel_reactions(u_max=5.0, weight=1e3)


# ---------------------------------------------------------------- stage kernels (discrete Euler map)
@njit(cache=True)
def _chain_stage(x, u, t, tau, xnext, Fx, Fu, Lx, Lu, Lxx, Luu, diff):
    # x(i+1) = x + tau phi(x, u, t), stage cost tau F; derivatives when diff
    n = x.size // 2
    cost = 0.01 * (u[0] * u[0] + u[1] * u[1])
    for i in range(n):
        cost += x[2 * i] * x[2 * i]
    e = np.exp(-0.1 * t)
    for i in range(n):
        q, v = x[2 * i], x[2 * i + 1]
        acc = -np.sin(q) - 0.1 * v * (1.0 + q * q)
        if i > 0:
            acc += 0.5 * np.tanh(x[2 * i - 2] - q)
        if i < n - 1:
            acc += 0.5 * np.tanh(x[2 * i + 2] - q)
        if i == 0:
            acc += u[0]
        if i == n - 1:
            acc += u[1] * e
        xnext[2 * i] = q + tau * v
        xnext[2 * i + 1] = v + tau * acc
    if diff:
        Fx[:, :] = 0.0
        Fu[:, :] = 0.0
        Lxx[:, :] = 0.0
        Luu[:, :] = 0.0
        for r in range(2 * n):
            Fx[r, r] = 1.0
        for i in range(n):
            q, v = x[2 * i], x[2 * i + 1]
            Fx[2 * i, 2 * i + 1] = tau
            dq = -np.cos(q) - 0.2 * v * q
            if i > 0:
                s = 0.5 * (1.0 - np.tanh(x[2 * i - 2] - q) ** 2)
                Fx[2 * i + 1, 2 * i - 2] = tau * s
                dq -= s
            if i < n - 1:
                s = 0.5 * (1.0 - np.tanh(x[2 * i + 2] - q) ** 2)
                Fx[2 * i + 1, 2 * i + 2] = tau * s
                dq -= s
            Fx[2 * i + 1, 2 * i] = tau * dq
            Fx[2 * i + 1, 2 * i + 1] = 1.0 - tau * 0.1 * (1.0 + q * q)
            Lx[2 * i] = tau * 2.0 * q
            Lx[2 * i + 1] = 0.0
            Lxx[2 * i, 2 * i] = tau * 2.0
        Fu[1, 0] = tau
        Fu[2 * n - 1, 1] = tau * e
        Lu[0] = tau * 0.02 * u[0]
        Lu[1] = tau * 0.02 * u[1]
        Luu[0, 0] = tau * 0.02
        Luu[1, 1] = tau * 0.02
    return tau * cost


@njit(cache=True)
def _pr_stage(x, u, t, tau, xnext, Fx, Fu, Lx, Lu, Lxx, Luu, diff):
    # parallel reactions; penalty K max(g, 0)^2 of 0 <= u <= 5 (eq. (8)), K = 1e3
    a = u[0] + 0.5 * u[0] * u[0]
    xnext[0] = x[0] - tau * a * x[0]
    xnext[1] = x[1] + tau * u[0] * x[0]
    g1, g2 = u[0] - 5.0, -u[0]
    cost = 0.0
    dc = 0.0
    d2 = 0.0
    if g1 > 0.0:
        cost += 1e3 * g1 * g1
        dc += 2e3 * g1
        d2 += 2e3
    if g2 > 0.0:
        cost += 1e3 * g2 * g2
        dc -= 2e3 * g2
        d2 += 2e3
    if diff:
        Fx[0, 0] = 1.0 - tau * a
        Fx[0, 1] = 0.0
        Fx[1, 0] = tau * u[0]
        Fx[1, 1] = 1.0
        Fu[0, 0] = -tau * (1.0 + u[0]) * x[0]
        Fu[1, 0] = tau * x[0]
        Lx[:] = 0.0
        Lxx[:, :] = 0.0
        Lu[0] = tau * dc
        Luu[0, 0] = tau * d2
    return tau * cost


def _terminal(name, x, diff, Lx=None, Lxx=None):
    if name == "chain":
        if diff:
            Lx[:] = 20.0 * x
            Lxx[:, :] = 20.0 * np.eye(x.size)
        return 10.0 * float(x @ x)
    if diff:                                    # parallel reactions: Phi = -x2
        Lx[:] = (0.0, -1.0)
        Lxx[:, :] = 0.0
    return -float(x[1])


def _put(dst, src):
    # Crocoddyl's data arrays are views of its own memory (1-D where a dimension is 1)
    dst[...] = src.reshape(dst.shape)


_STAGES = {"chain": _chain_stage, "parallel_reactions": _pr_stage}


def _python_models(name, N):
    """Running models (one per node, each with its t_i) and the terminal model."""
    import crocoddyl
    pr = bptt_problem(name)
    n, m, tau = pr.n_x, pr.n_u, pr.tf / N
    stage = _STAGES[name]

    class Stage(crocoddyl.ActionModelAbstract):
        """Node i: the Euler map and ``tau F`` with analytic derivatives."""

        def __init__(self, t):
            crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(n), m, 0)
            self.t = t
            self._Fx, self._Fu = np.zeros((n, n)), np.zeros((n, m))
            self._Lx, self._Lu = np.zeros(n), np.zeros(m)
            self._Lxx, self._Luu = np.zeros((n, n)), np.zeros((m, m))
            self._xn = np.zeros(n)

        def calc(self, data, x, u=None):
            if u is None:                       # not used as terminal
                data.xnext[:] = x
                data.cost = 0.0
                return
            data.cost = stage(x, u, self.t, tau, self._xn, self._Fx, self._Fu, self._Lx,
                              self._Lu, self._Lxx, self._Luu, False)
            data.xnext[:] = self._xn

        def calcDiff(self, data, x, u=None):
            if u is None:
                return
            stage(x, u, self.t, tau, self._xn, self._Fx, self._Fu, self._Lx, self._Lu,
                  self._Lxx, self._Luu, True)
            _put(data.Fx, self._Fx)
            _put(data.Fu, self._Fu)
            _put(data.Lx, self._Lx)
            _put(data.Lu, self._Lu)
            _put(data.Lxx, self._Lxx)
            _put(data.Luu, self._Luu)

    class Terminal(crocoddyl.ActionModelAbstract):
        """``Phi(x(N))`` with its gradient and Hessian."""

        def __init__(self):
            crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(n), m, 0)
            self._Lx, self._Lxx = np.zeros(n), np.zeros((n, n))

        def calc(self, data, x, u=None):
            data.xnext[:] = x
            data.cost = _terminal(name, x, False)

        def calcDiff(self, data, x, u=None):
            _terminal(name, x, True, self._Lx, self._Lxx)
            _put(data.Lx, self._Lx)
            _put(data.Lxx, self._Lxx)

    return [Stage(i * tau) for i in range(N)], Terminal()


def shooting_problem(name, N):
    """Crocoddyl's ``ShootingProblem`` of ``name`` on ``N`` Euler steps (one thread).

    ``lq5``: compiled ``ActionModelLQR``; the others: Python action models.
    """
    import crocoddyl
    pr = bptt_problem(name)
    x0 = np.array(pr.x0, float)
    if name == "lq5":
        q = LQ5
        A, B = np.array(q["A"], float), np.array(q["B"], float)
        n, m = B.shape
        tau = pr.tf / N
        z = np.zeros
        run = crocoddyl.ActionModelLQR(np.eye(n) + tau * A, tau * B, 2 * tau * q["Q"],
                                       2 * tau * q["R"], z((n, m)), z(n), z(n), z(m))
        term = crocoddyl.ActionModelLQR(np.eye(n), z((n, m)), 2 * q["S"], np.eye(m),
                                        z((n, m)), z(n), z(n), z(m))
        running = [run] * N
    else:
        running, term = _python_models(name, N)
    prob = crocoddyl.ShootingProblem(x0, running, term)
    prob._keep = (running, term)        # the Python models must outlive the problem
    return prob


def _discretization(name, N, exact=False):
    """bptt's discretisation; ``exact``: with the exact derivatives of
    :mod:`bptt.study.compare.exact` (``jacobian="analytic"``, the information Crocoddyl's
    models have), else bptt's default finite differences."""
    from ...discrete import discretize
    if exact:
        from .exact import with_exact_derivatives
        return discretize(with_exact_derivatives(name, bptt_problem(name)), N, order=1,
                          jacobian="analytic", threads=1)
    return discretize(bptt_problem(name), N, order=1, threads=1)


def check_costs(name, N, u=None, seed=0):
    """``(J_crocoddyl, J_bptt, relative difference)`` at a control ``u`` (default: random
    normal, ``seed``), each tool rolling out its own model."""
    d = _discretization(name, N)
    prob = shooting_problem(name, N)
    if u is None:
        u = np.random.default_rng(seed).standard_normal((N, d.problem.n_u))
    us = list(np.asarray(u, float))
    Jc = float(prob.calc(prob.rollout(us), us))
    Jb = float(d.cost(u))
    return Jc, Jb, abs(Jc - Jb) / abs(Jb)


# ---------------------------------------------------------------- Crocoddyl runs
def trace_crocoddyl(prob, u0, solver="fddp", max_iter=200):
    """One timed Crocoddyl solve from the rollout of ``u0``; a trace as
    :func:`bptt.study.compare.casadi.trace_bptt` returns (cost and time after
    every iteration, iteration 0 the start) plus ``u``, ``status`` ("converged",
    "max_iter", or "stopped": Crocoddyl gave up earlier) and ``gap``
    (the largest defect between shooting nodes at the end)."""
    import crocoddyl
    cls = {"ddp": crocoddyl.SolverDDP, "fddp": crocoddyl.SolverFDDP}
    if solver not in cls:
        raise ValueError(f'solver must be "ddp" or "fddp", got {solver!r}')
    s = cls[solver](prob)
    times, costs = [0.0], []
    ts = [0.0]

    class Record(crocoddyl.CallbackAbstract):
        def __init__(self):
            crocoddyl.CallbackAbstract.__init__(self)

        def __call__(self, sv):
            times.append(time.perf_counter() - ts[0])
            costs.append(sv.cost)

    s.setCallbacks([Record()])
    us = list(np.asarray(u0, float))
    xs = prob.rollout(us)
    J0 = float(prob.calc(xs, us))
    ts[0] = time.perf_counter()
    ok = s.solve(xs, us, max_iter, True)
    u = np.array(s.us)
    gap = max(float(np.max(np.abs(f))) for f in s.fs) if len(s.fs) else 0.0
    costs = [J0] + costs
    # Crocoddyl's solve returns False both at maxiter and when its line search gives up
    status = "converged" if ok else ("max_iter" if s.iter >= max_iter else "stopped")
    return {"cost": np.array(costs), "time": np.array(times[:len(costs)]),
            "iteration": np.arange(len(costs)), "final_cost": float(s.cost),
            "status": status, "u": u, "gap": gap}


def solve_crocoddyl(name, N=None, solver="fddp", max_iter=200):
    """Crocoddyl's solve of problem ``name`` from bptt's initial control; the trace of
    :func:`trace_crocoddyl`, with ``bptt_cost``: bptt's cost of the controls reached."""
    N = N or PROBLEMS[name][0]
    prob = shooting_problem(name, N)
    d = _discretization(name, N)
    u0 = np.full((N, d.problem.n_u), PROBLEMS[name][2])
    tr = trace_crocoddyl(prob, u0, solver, max_iter)
    tr["bptt_cost"] = float(d.cost(tr["u"]))
    return tr


# ---------------------------------------------------------------- side by side
def _hit(tr, target):
    for k, (J, t) in enumerate(zip(tr["cost"], tr["time"])):
        if J <= target:
            return int(tr["iteration"][k]), float(t)
    return None, None


def compare(names=DEFAULT, N=None, repeats=7, rtol=1e-6, ipopt=False, out=print):
    """Every solver on every problem, ``repeats`` interleaved rounds; returns the rows.

    Per row: ``problem``, ``N``, ``method``, ``iterations`` (to ``rtol`` of the best
    cost), ``seconds`` (median over the rounds), ``per_iteration`` (median of
    seconds / iterations), ``final_cost`` (bptt's cost of the solver's final
    controls) and ``J_best``. With ``ipopt=True`` IPOPT (CasADi, multiple shooting,
    exact Hessian) joins where :mod:`bptt.study.compare.casadi` states the problem.
    """
    from . import casadi as CC
    rows = []
    for name in names:
        _check_name(name)
        n_steps = N or PROBLEMS[name][0]
        d = _discretization(name, n_steps)
        u0 = np.full((n_steps, d.problem.n_u), PROBLEMS[name][2])
        Jc, Jb, rel = check_costs(name, n_steps)
        out(f"\n{name}, N = {n_steps}: cost of a random control, Crocoddyl {Jc:.17g} vs bptt "
            f"{Jb:.17g} (relative difference {rel:.1e})")
        prob = shooting_problem(name, n_steps)
        runners = {}
        ric = PROBLEMS[name][1]
        runners[f"bptt {ric}"] = lambda ric=ric: CC.trace_bptt(d, u0, ric, max_iter=200)
        if name in ("lq5", "chain"):
            d_ex = _discretization(name, n_steps, exact=True)
            runners[f"bptt {ric} exact"] = lambda ric=ric, d_ex=d_ex: CC.trace_bptt(
                d_ex, u0, ric, max_iter=200)
        for s in ("ddp", "fddp"):
            runners[f"Crocoddyl {s.upper()}"] = lambda s=s: trace_crocoddyl(prob, u0, s)
        if ipopt and name in CC.PROBLEMS:
            solve, setup = CC.ipopt_solver(name, n_steps, "multiple", "exact")
            out(f"  IPOPT: CasADi set-up {setup:.2f} s (not counted)")
            runners["IPOPT multiple:exact"] = lambda solve=solve: CC.trace_ipopt(d, solve, u0)
        traces = {lab: [] for lab in runners}
        for lab, run in runners.items():           # warm: numba, caches, first calls
            run()
        for _ in range(repeats):
            for lab, run in runners.items():
                traces[lab].append(run())
        finals = {}
        for lab, trs in traces.items():
            tr = trs[0]
            u = tr.get("u")
            finals[lab] = float(d.cost(u)) if u is not None else float(tr["final_cost"])
        J_best = min(min(float(np.min(t["cost"])) for t in trs) for trs in traces.values())
        if name == "lq5":
            from ...examples import lq_discrete_optimum
            J_best = min(J_best, lq_discrete_optimum(d.problem, n_steps))
        target = J_best + rtol * abs(J_best)
        for lab, trs in traces.items():
            hits = [_hit(t, target) for t in trs]
            ks = [k for k, _ in hits if k is not None]
            ts = [t for k, t in hits if k is not None]
            per = [t / k for k, t in hits if k]
            rows.append({"problem": name, "N": n_steps, "method": lab,
                         "iterations": ks[0] if ks else None,
                         "seconds": float(np.median(ts)) if ts else None,
                         "per_iteration": float(np.median(per)) if per else None,
                         "seconds_all": ts, "final_cost": finals[lab], "J_best": J_best,
                         "repeats": repeats})
        out(f"  best cost {J_best:.15g}; time to {rtol:g} of it, median of {repeats}")
        for r in rows[-len(traces):]:
            s = "not reached" if r["seconds"] is None else (
                f"{r['iterations']:>3} it {r['seconds']:.4f} s ({r['per_iteration']:.4f} s/it)")
            out(f"  {r['method']:<24}{s}   final J {r['final_cost']:.15g}")
    return rows


def profile_iteration(name, N=None, repeats=7, exact=False):
    """Where one bptt iLQR iteration spends its time, at the initial control of ``name``.

    Medians over ``repeats`` (s): ``rollout`` (one forward pass with its cost,
    :meth:`Discretization.trajectory`), ``jacobians`` (the basic Jacobians of
    eq. (36)), ``linearize`` (the Jacobians plus the stage and terminal cost
    Hessians and the adjoint gradient: step 1 of :mod:`bptt.ilqr`), ``sweep`` (the
    backward Riccati sweep, step 2) and ``closed_loop`` (one closed-loop rollout
    of the line search, step 3). The time to the first iterate of
    :func:`bptt.ilqr.ilqr` holds two linearisations (at ``u0`` and at the accepted
    point), one sweep, one closed-loop rollout and one rollout, plus the driver's
    overhead outside these parts. ``exact``: with the exact derivatives of
    :mod:`bptt.study.compare.exact` (``jacobian="analytic"``).
    """
    from ...ilqr import Model
    _check_name(name)
    N = N or PROBLEMS[name][0]
    d = _discretization(name, N)
    if exact:
        d = _discretization(name, N, exact=True)
    u0 = np.full((N, d.problem.n_u), PROBLEMS[name][2])
    model = Model(d, False)
    U, X = np.empty_like(u0), np.empty((N + 1, d.problem.n_x))
    parts = {"rollout": lambda: d.trajectory(u0), "jacobians": lambda: d.jacobians(tr),
             "linearize": lambda: model.linearize(tr), "sweep": lambda: model.sweep(0.0),
             "closed_loop": lambda: model.rollout(1.0, U, X)}
    if hasattr(model, "trial"):
        parts["trial"] = lambda: model.trial(1.0)
    tr = d.trajectory(u0)
    model.linearize(tr)
    times = {k: [] for k in parts}
    for _ in range(repeats + 1):                 # the first round warms up, not counted
        for k, f in parts.items():
            ts = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - ts)
    return {k: float(np.median(v[1:])) for k, v in times.items()}


def markdown_table(rows):
    """The rows of :func:`compare` as a Markdown table (one line per problem and solver)."""
    lines = ["| problem | method | iterations to 1e-6 | median s | s per iteration | final J |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        if r["seconds"] is None:
            cells = ["not reached", "-", "-"]
        else:
            cells = [str(r["iterations"]), f"{r['seconds']:.3g}", f"{r['per_iteration']:.3g}"]
        lines.append(f"| {r['problem']}, N = {r['N']} | {r['method']} | " + " | ".join(cells) +
                     f" | {r['final_cost']:.12g} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.compare.crocoddyl",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", choices=sorted(PROBLEMS) + ["default", "all"], default="default")
    ap.add_argument("--N", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--ipopt", action="store_true", help="add IPOPT (needs CasADi)")
    a = ap.parse_args(argv)
    if not have_crocoddyl():
        raise SystemExit("this comparison needs Crocoddyl: pip install -e .[compare]")
    import crocoddyl
    env = {v: os.environ.get(v, "unset") for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    aff = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(f"Crocoddyl {crocoddyl.__version__}; one thread, CPUs {aff}, {env}")
    names = {"all": sorted(PROBLEMS), "default": DEFAULT}.get(a.problem, [a.problem])
    compare(names, a.N, a.repeats, a.rtol, a.ipopt)


if __name__ == "__main__":
    main()
