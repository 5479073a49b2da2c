"""The runs behind claims 8–11 of Sec. V.C (the claims the paper's own runs do not test).

    python -m bptt.study.paper.claim_runs --out results/        # every part (claims.json)
    python -m bptt.study.paper.claim_runs --out results/ --parts cg,model

Reads the stored converged Fig. 1 (``results.json``, ``trajectories.npz`` of
:mod:`bptt.study.paper.runner`): its front steering and reached path are the inputs of
the Fig. 2–5 cases, as in the stored chain. Writes ``claims.json`` (figures of merit)
and ``claims.npz`` (the optimised controls, so that tests can re-evaluate them) through
:mod:`bptt.study.store`. Parts:

- ``adams`` (claim 8): the Fig. 1 problem with Adams–Bashforth order k = 1 at the
  paper's step and k = 1, 2, 3 at a step stable for k = 3 (eq. (15)); each optimum
  re-simulated on a reference grid four times finer with k = 3;
- ``mu`` (claim 9): Figs. 2–5 at a lower friction coefficient, by the stored runs'
  chain (M Dai–Yuan iterations from u = 0, then L-BFGS-B with the ``ftol``/``window``
  stopping test), with the passive car at the same mu;
- ``model`` (claim 10): :func:`model_benchmark`, a timed Dai–Yuan run on the Fig. 2
  case with the 10-DOF model against the 7-DOF model (``bptt.vehicle.rhs7``);
- ``cg`` (claim 11): the CG formulas of :mod:`bptt.directions` with the same step rule
  (SuperSAB, eq. (38)) on the Fig. 1 and Fig. 2 cases, cost against iteration and time;
- ``exit``: Fig. 7 with the exit conditions (45) that the stored run leaves out
  (:func:`exit_study`).

Judged in :func:`bptt.study.paper.claims.claims`; every part keeps its finished
result in ``out/.partial/`` so that an interrupted run resumes.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from numba import njit

from ... import vehicle
from ...discrete import discretize
from ...optimize import minimize
from ...problem import Problem
from ...vehicle import IX, IY, N_STATES
from ...vehicle.layout import J_X, J_Y
from ...vehicle.params import check_mu
from .. import interrupt, store
from ..case import CASES, N, TAU, TF, Setting, build, passive, record
from ..cli import names, output_dir
from ..manoeuvres import (control_bounds, control_bounds_jacobian, driver_rhs,
                          tracking_cost, tracking_cost_gradient)
from .claims import corridor_metrics, metrics

__all__ = ["PARTS", "fig1_problem", "adams_study", "mu_study", "model_benchmark", "cg_study", "exit_study", "exit_record", "run",
           "tracking_cost7", "tracking_cost7_gradient", "fine_evaluation", "main"]

PARTS = ("adams", "mu", "model", "cg", "exit")
FILE, ARRAYS = "claims.json", "claims.npz"
#: CG formulas of claim 11 (names of :func:`bptt.minimize`)
CG_METHODS = ("dai-yuan", "fletcher-reeves", "polak-ribiere", "hestenes-stiefel")


def _finite(a, what):
    if not np.all(np.isfinite(a)):
        raise FloatingPointError(f"{what}: non-finite values")
    return a


def _converged_fig1(recs):
    """The stored converged Fig. 1: front steering (N samples) and reached path."""
    df = np.ascontiguousarray(recs["fig1"]["delta_f"][:N], float)
    ref = {k: np.asarray(recs["fig1_reached"][k], float) for k in ("t", "X", "Y")}
    return df, ref


# -- claim 8: Adams order on the vehicle -------------------------------------------------
def fig1_problem(s: Setting, tau):
    """The Fig. 1 problem (ideal driver with its lag, mu = 1, cost (40)), for step ``tau``."""
    man = s.manoeuvre_for("driver")
    p = vehicle.make_params(None, TF, tau, 1.0, "driver", s.vp)
    return man.problem(driver_rhs, vehicle.initial_state(man.U0, s.vp), TF, p, "tracking")


def _resample(u, N_to, hold=False):
    """Controls sampled at ``t_i = i tf / N`` moved to ``N_to`` steps: by linear
    interpolation (held at the last sample), the smooth control that the Adams–Bashforth
    formulas of k >= 2 treat the samples as; ``hold``: each sample held over its step, the
    piecewise-constant control of :func:`bptt.discretize`."""
    N_from = u.shape[0]
    t_to = np.arange(N_to) * (TF / N_to)
    if hold:
        idx = np.minimum((t_to * (N_from / TF) + 1e-9).astype(int), N_from - 1)
        return np.ascontiguousarray(u[idx])
    t_from = np.arange(N_from) * (TF / N_from)
    return np.ascontiguousarray(np.column_stack([np.interp(t_to, t_from, u[:, j])
                                                 for j in range(u.shape[1])]))


def fine_evaluation(disc_fine, u, t_grid, hold=False):
    """``(J, Y at t_grid, phi at t_grid)`` of the controls ``u`` re-simulated on
    ``disc_fine`` (controls resampled by :func:`_resample`)."""
    tr = disc_fine.trajectory(_resample(u, disc_fine.N, hold))
    t_f = np.arange(disc_fine.N + 1) * (TF / disc_fine.N)
    x = _finite(tr.x, "fine re-simulation")
    return (float(tr.cost), np.interp(t_grid, t_f, x[:, IY]), np.interp(t_grid, t_f, x[:, vehicle.IPHI]))


def adams_study(s: Setting, orders=(1, 2, 3), fine_factor=4, max_iter=1500, ftol=1e-4,
                window=50, log=print):
    """Claim 8. The small step is the largest ``tf / N`` (N a multiple of 1000) below 0.8 x
    the stable step of the highest order (:func:`bptt.vehicle.check_step_size` at the paper's
    step); every run is L-BFGS-B from ``u = 0`` with the stopping test of the stored
    converged runs; the reference grid is ``fine_factor`` times finer with k = max(orders)."""
    k_hi = max(orders)
    checks = {}
    for k in orders:
        w = vehicle.check_step_size(TAU, k, mu=1.0, actuators="driver", warn=False)
        checks[str(k)] = {"stable_at_paper_step": bool(w.stable), "dt_max_s": float(w.dt_max),
                          "eigenvalue": [float(np.real(w.lam)), float(np.imag(w.lam))]}
    dt_max = min(c["dt_max_s"] for c in checks.values())
    n_small = int(np.ceil(TF / (0.8 * dt_max) / 1000.0) * 1000) if np.isfinite(dt_max) else N
    tau_s = TF / n_small
    fine_N = fine_factor * n_small
    log(f"claim 8: step {1e3 * tau_s:.3g} ms (N = {n_small}) for k = {', '.join(map(str, orders))}, "
        f"reference k = {k_hi} at N = {fine_N}")
    fine = discretize(fig1_problem(s, TF / fine_N), fine_N, order=k_hi, jacobian="analytic",
                      threads=s.threads)
    t_cmp = np.arange(N + 1) * TAU                     # compare on the paper's grid
    runs = [(1, N)] + [(k, n_small) for k in orders]
    out, arrays = {}, {}
    for k, n in runs:
        key = f"k{k}_N{n}"
        prob = fig1_problem(s, TF / n)
        disc = discretize(prob, n, order=k, jacobian="analytic", threads=s.threads)
        t0, c0 = time.perf_counter(), time.process_time()
        r = minimize(disc, np.zeros((n, disc.n_u)), method="l-bfgs-b", max_iter=max_iter,
                     ftol=ftol, window=window)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        u = _finite(np.asarray(r.u), key)
        x = _finite(r.states, key)
        tn = np.arange(n + 1) * (TF / n)
        J_fine, Y_fine, phi_fine = fine_evaluation(fine, u, t_cmp)
        J_hold, Y_hold, _ = fine_evaluation(fine, u, t_cmp, hold=True)
        Y_own = np.interp(t_cmp, tn, x[:, IY])
        XR, YR = s.manoeuvre.reference(t_cmp)
        out[key] = {"order": k, "N": n, "tau_s": TF / n, "cost": float(r.cost), "fine_cost": J_fine,
                    "model_error_Y_m": float(np.max(np.abs(Y_own - Y_fine))),
                    "fine_cost_hold": J_hold,
                    "model_error_Y_hold_m": float(np.max(np.abs(Y_own - Y_hold))),
                    "fine_rms_ey_m": float(np.sqrt(np.mean((Y_fine - YR) ** 2))),
                    "fine_peak_roll_deg": float(np.degrees(np.max(np.abs(phi_fine)))),
                    "iterations": int(r.n_iter), "status": r.status, "wall_time_s": round(wall, 2),
                    "cpu_time_s": round(cpu, 2)}
        arrays[f"adams/{key}/u"] = u
        arrays[f"adams/{key}/Y_fine"] = Y_fine
        log(f"  k = {k}, N = {n}: J = {r.cost:.6g}, fine J = {J_fine:.6g}, model error "
            f"{out[key]['model_error_Y_m']:.2e} m, {r.n_iter} iterations ({r.status}), {wall:.0f} s")
    base = arrays[f"adams/k1_N{N}/Y_fine"]
    for key in out:
        out[key]["fine_peak_dY_vs_k1_paper_step_m"] = float(np.max(np.abs(arrays[f"adams/{key}/Y_fine"] - base)))
        same = arrays[f"adams/k1_N{n_small}/Y_fine"]
        out[key]["fine_peak_dY_vs_k1_same_step_m"] = float(np.max(np.abs(arrays[f"adams/{key}/Y_fine"] - same)))
    return ({"setting": {"case": "fig1", "orders": list(orders), "paper_N": N, "small_N": n_small,
                         "fine_N": fine_N, "fine_order": k_hi, "method": "l-bfgs-b from u = 0",
                         "ftol": ftol, "window": window, "max_iter": max_iter,
                         "control_resampling": "linear interpolation of the samples (judged); "
                                               "each sample held over its step (reported, *_hold)"},
             "step_check": checks, "runs": out}, arrays)


# -- claim 9: lower mu -------------------------------------------------------------------
def mu_study(s: Setting, recs, mu=0.4, iterations=400, max_converge=3000, ftol=1e-4, window=50,
             log=print):
    """Claim 9: Figs. 2–5 at ``mu`` with the stored converged Fig. 1 steering and path; the
    chain of :func:`bptt.study.paper.runner.run` (``iterations`` Dai–Yuan + SuperSAB from
    ``u = 0``, its figures kept as ``budget``; then L-BFGS-B to the ``ftol`` test)."""
    df, ref = _converged_fig1(recs)
    names = [c for c in ("fig2", "fig3", "fig4", "fig5") if CASES[c].passive]
    t_mid = s.manoeuvre.t_split
    cases, budget, arrays = {}, {}, {}
    p = passive(s, mu, df)
    cases["passive"] = budget["passive"] = metrics(p, ref, t_mid)
    for name in names:
        c = dataclasses.replace(CASES[name], mu=mu)
        disc = c.build(s, df, ref)
        t0 = time.perf_counter()
        b = minimize(disc, np.zeros((N, disc.n_u)), method="dai-yuan", max_iter=iterations,
                     beta_max=s.beta_max)
        rb = record(_finite(b.states, name), b.u, disc.t, disc.problem.params, c.actuators)
        budget[name] = metrics(rb, ref, t_mid)
        budget[name].update(final_cost=float(b.cost), iterations=int(b.n_iter))
        r = minimize(disc, b.u, method="l-bfgs-b", max_iter=max_converge, ftol=ftol, window=window)
        rec = record(_finite(r.states, name), r.u, disc.t, disc.problem.params, c.actuators)
        cases[name] = metrics(rec, ref, t_mid)
        cases[name].update(final_cost=float(r.cost), iterations=int(b.n_iter + r.n_iter),
                           status=r.status, wall_time_s=round(time.perf_counter() - t0, 2))
        arrays[f"mu/{name}/u"] = np.asarray(r.u)
        log(f"claim 9, {name} at mu = {mu}: J {b.cost:.5g} (M) -> {r.cost:.5g}, rms_ey "
            f"{cases[name]['rms_ey_m']:.3f} m ({r.status})")
    return ({"setting": {"mu": mu, "iterations": iterations, "max_converge": max_converge,
                         "ftol": ftol, "window": window, "steering": "stored converged fig1"},
             "cases": cases, "budget": budget}, arrays)


# -- claim 10: 7-DOF against 10-DOF ------------------------------------------------------
@njit(cache=True)
def tracking_cost7(x, u, t, p):
    """Tracking integrand (40) for the 7-DOF model: :func:`tracking_cost` on its X, Y."""
    x10 = np.zeros(N_STATES)
    x10[IX] = x[J_X]
    x10[IY] = x[J_Y]
    return tracking_cost(x10, u, t, p)


@njit(cache=True)
def tracking_cost7_gradient(x, u, t, p):
    """``[dF0/dx, dF0/du]`` of :func:`tracking_cost7`."""
    x10 = np.zeros(N_STATES)
    x10[IX] = x[J_X]
    x10[IY] = x[J_Y]
    d10 = tracking_cost_gradient(x10, u, t, p)
    d = np.zeros(x.size + u.size)
    d[J_X] = d10[IX]
    d[J_Y] = d10[IY]
    for j in range(u.size):
        d[x.size + j] = d10[N_STATES + j]
    return d


def _fig2_problems(s: Setting, recs):
    """The Fig. 2 problem (ARS + TVD, mu = 0.6, stored Fig. 1 steering and path) posed on
    the 10-DOF model (as stored) and on the 7-DOF model with the same cost and bounds."""
    c = CASES["fig2"]
    df, ref = _converged_fig1(recs)
    man = s.manoeuvre_for(c.actuators)
    p = vehicle.make_params(df, TF, TAU, c.mu, c.actuators, s.vp)
    p10 = man.problem(vehicle.rhs10, vehicle.initial_state(man.U0, s.vp), TF, p, "tracking",
                      ref["t"], ref["X"], ref["Y"])
    p7 = Problem(vehicle.rhs7, vehicle.initial_state7(man.U0, s.vp), TF, man.n_u,
                 running_cost=tracking_cost7, running_cost_gradient=tracking_cost7_gradient,
                 inequality=control_bounds, inequality_jacobian=control_bounds_jacobian,
                 inequality_weight=man.bound_weight, params=p10.params,
                 dynamics_jacobian=vehicle.jac7)
    return {"10dof": p10, "7dof": p7}


def model_benchmark(s: Setting, recs, iterations=30, repeats=5, log=print):
    """Claim 10, a benchmark: the Fig. 2 case by ``iterations`` Dai–Yuan + SuperSAB
    iterations from ``u = 0`` on each model, one thread, ``repeats`` timed runs after one
    untimed (compilation), with forward-difference Jacobians (the paper's) and exact ones.
    Stores the medians of wall and CPU time, their ratio 10-DOF / 7-DOF, and the median time
    of one cost-and-gradient evaluation."""
    if repeats < 5:
        raise ValueError(f"repeats must be >= 5 (medians of at least five runs), got {repeats!r}")
    probs = _fig2_problems(s, recs)
    out = {}
    for jac in ("forward", "analytic"):
        row = {}
        for model, prob in probs.items():
            d = discretize(prob, N, jacobian=jac, threads=1)
            u0 = np.zeros((N, d.n_u))
            minimize(d, u0, method="dai-yuan", max_iter=2, beta_max=s.beta_max)
            walls, cpus, evals = [], [], []
            for _ in range(repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                r = minimize(d, u0, method="dai-yuan", max_iter=iterations, beta_max=s.beta_max)
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
            for _ in range(repeats):
                t0 = time.perf_counter()
                d.value_and_gradient(u0)
                evals.append(time.perf_counter() - t0)
            row[model] = {"wall_s": walls, "cpu_s": cpus, "median_wall_s": float(np.median(walls)),
                          "median_cpu_s": float(np.median(cpus)), "n_eval": int(r.n_eval),
                          "final_cost": float(r.cost), "median_gradient_s": float(np.median(evals))}
        row["ratio_wall"] = row["10dof"]["median_wall_s"] / row["7dof"]["median_wall_s"]
        row["ratio_cpu"] = row["10dof"]["median_cpu_s"] / row["7dof"]["median_cpu_s"]
        row["ratio_gradient"] = row["10dof"]["median_gradient_s"] / row["7dof"]["median_gradient_s"]
        out[jac] = row
        log(f"claim 10, {jac} Jacobians: 10-DOF {row['10dof']['median_wall_s']:.2f} s, 7-DOF "
            f"{row['7dof']['median_wall_s']:.2f} s (x{row['ratio_wall']:.2f}; CPU x{row['ratio_cpu']:.2f})")
    return ({"setting": {"case": "fig2", "method": "dai-yuan + supersab from u = 0",
                         "iterations": iterations, "repeats": repeats, "threads": 1},
             "jacobians": out}, {})


# -- claim 11: CG formulas ---------------------------------------------------------------
def cg_study(s: Setting, recs, iterations=400, methods=CG_METHODS, log=print):
    """Claim 11: each CG formula with SuperSAB and the same cap ``beta_max`` for
    ``iterations`` from ``u = 0`` on the Fig. 1 and the Fig. 2 cases (one thread, so the
    times compare); cost histories against iteration and time."""
    df, ref = _converged_fig1(recs)
    discs = {"fig1": build(s, "driver", 1.0, "tracking", None, None),
             "fig2": CASES["fig2"].build(s, df, ref)}
    out = {}
    for case, d in discs.items():
        d.threads = 1
        u0 = np.zeros((N, d.n_u))
        minimize(d, u0, method="dai-yuan", max_iter=2, beta_max=s.beta_max)   # compile
        out[case] = {}
        for m in methods:
            r = minimize(d, u0, method=m, max_iter=iterations, beta_max=s.beta_max)
            h = r.history
            cost = _finite(np.asarray(h["cost"], float), f"{case} {m}")
            out[case][m] = {"cost": [float(c) for c in cost],
                            "time": [float(v) for v in np.asarray(h["time"]) - h["time"][0]],
                            "final_cost": float(r.cost), "n_iter": int(r.n_iter),
                            "n_eval": int(r.n_eval), "status": r.status}
            log(f"claim 11, {case}, {m}: J = {r.cost:.6g} after {r.n_iter} iterations, "
                f"{out[case][m]['time'][-1]:.1f} s")
    return ({"setting": {"cases": list(discs), "iterations": iterations, "step": "supersab",
                         "beta_max": s.beta_max, "start": "u = 0", "threads": 1},
             "cases": out}, {})


# -- Fig. 7 with the exit conditions (45) -------------------------------------------------
def exit_study(s: Setting, recs, weights=(10.0, 100.0, 1000.0), max_iter=1000, ilqr_iter=10,
               ftol=1e-4, window=50, log=print):
    """Fig. 7 (TVD, Fig. 1 steering, roll cost (43) and corridor (44)) with the exit
    conditions (45), from the stored optimum without them.

    1. Can (45) be met at all? The same problem with ``K_phi = 0`` (only the exit penalty,
       the corridor and the tiny effort left), L-BFGS-B to the stopping test.
    2. Continuation on the exit weight ``weights`` (L-BFGS-B, each from the previous
       optimum), then ``ilqr_iter`` iLQR iterations from the last.
    Per run: the total J, the roll part (the same controls on the problem without (45)),
    Y(t_f), dY/dt(t_f), peak roll and a_y and the corridor use; ``best``: the run (at the last
    weight) whose controls are stored as ``exit/u``."""
    c = dataclasses.replace(CASES["fig7"], exit=True)
    df = np.ascontiguousarray(recs["fig1"]["delta_f"][:N], float)
    u_stored = np.ascontiguousarray(recs["fig7"]["u"], float)
    free = CASES["fig7"].build(s, df)                 # the stored problem, no (45)
    man = s.manoeuvre_for(c.actuators)

    def describe(disc, r, label, states=None, u=None, cost=None, n_iter=None, status=None):
        if r is not None:
            states, u, cost, n_iter, status = r.states, r.u, r.cost, r.n_iter, r.status
        rec = record(_finite(states, label), u, disc.t, disc.problem.params, c.actuators)
        out = {"cost": float(cost), "roll_cost": float(free.cost(u)),
               "final_Y_m": float(rec["Y"][-1]), "final_vy_ms": float(rec["vY"][-1]),
               "peak_roll_deg": float(np.degrees(np.max(np.abs(rec["phi"])))),
               "peak_ay_g": float(np.max(np.abs(rec["ay"])) / 9.81),
               "iterations": int(n_iter), "status": status}
        cm = corridor_metrics(rec, man)
        out.update({k: cm[k] for k in ("max_corridor_violation_m", "corridor_contacts", "contact_times_s")})
        log(f"Fig. 7 with (45), {label}: J {out['cost']:.5g} (roll part {out['roll_cost']:.5g}), "
            f"Y(tf) {out['final_Y_m']:+.3f} m, dY/dt {out['final_vy_ms']:+.3f} m/s, {n_iter} it. ({status})")
        return out

    runs, arrays = {}, {}
    s0 = Setting(iterations=s.iterations, beta_max=s.beta_max, manoeuvre=s.manoeuvre.replace(K_phi=0.0),
                 threads=s.threads)
    d0 = c.build(s0, df)
    r = minimize(d0, u_stored, method="l-bfgs-b", max_iter=max_iter, ftol=ftol, window=window)
    runs["exit_only"] = describe(d0, r, "exit penalty alone (K_phi = 0)")
    u = u_stored
    for w in weights:
        sw = Setting(iterations=s.iterations, beta_max=s.beta_max,
                     manoeuvre=s.manoeuvre.replace(exit_weight=float(w)), threads=s.threads)
        d = c.build(sw, df)
        r = minimize(d, u, method="l-bfgs-b", max_iter=max_iter, ftol=ftol, window=window)
        runs[f"weight_{w:g}"] = describe(d, r, f"exit weight {w:g}")
        u = r.u
    ri = minimize(d, u, method="ilqr", max_iter=ilqr_iter)
    runs["ilqr"] = describe(d, ri, f"then iLQR ({ilqr_iter} iterations)")
    best = "ilqr" if ri.cost <= r.cost else f"weight_{w:g}"     # the same problem (last weight)
    arrays["exit/u"] = np.asarray(ri.u if best == "ilqr" else r.u)
    stored = describe(free, None, "stored optimum (no (45))", free.trajectory(u_stored).x, u_stored,
                      free.cost(u_stored), 0, "stored")
    return ({"setting": {"case": "fig7", "weights": list(weights), "max_iter": max_iter,
                         "ilqr_iter": ilqr_iter, "ftol": ftol, "window": window,
                         "start": "stored fig7 optimum"},
             "stored": stored, "runs": runs, "best": best}, arrays)


def exit_record(s: Setting, recs, u):
    """The record (:func:`bptt.study.case.record`) of the Fig. 7 car driven by the TVD
    controls ``u`` (e.g. ``claims.npz["exit/u"]``), with the stored Fig. 1 steering."""
    c = CASES["fig7"]
    disc = c.build(s, np.ascontiguousarray(recs["fig1"]["delta_f"][:N], float))
    u = disc.check_u(u)
    return record(_finite(disc.trajectory(u).x, "exit record"), u, disc.t, disc.problem.params,
                  c.actuators)


def run(out="results", parts=PARTS, mu=0.4, log=print):
    """Run the ``parts`` and commit ``claims.json`` / ``claims.npz`` to the store ``out``
    (parts not run keep their stored entries)."""
    bad = [p for p in parts if p not in PARTS]
    if bad or not parts:
        raise ValueError(f"parts must be some of {PARTS}, got {parts!r}")
    mu = check_mu(mu)
    st = store.open_store(out)
    results, recs = store.load(out)
    st_set = results["setting"]
    s = Setting(iterations=st_set["iterations"], beta_max=st_set["beta_max"])
    ck = store.Checkpoints(st, {"claim_runs": 1, "mu": mu, "setting": st_set})
    data = st.read_json(FILE) if FILE in st else {}
    arrays = dict(st.read_npz(ARRAYS)) if ARRAYS in st else {}
    conv = results["setting"]["converged"]
    jobs = {"adams": lambda: adams_study(s, ftol=conv["ftol"], window=conv["window"], log=log),
            "mu": lambda: mu_study(s, recs, mu, st_set["iterations"], conv["max_iter"],
                                   conv["ftol"], conv["window"], log=log),
            "model": lambda: model_benchmark(s, recs, log=log),
            "cg": lambda: cg_study(s, recs, st_set["iterations"], log=log),
            "exit": lambda: exit_study(s, recs, ftol=conv["ftol"], window=conv["window"], log=log)}
    for part in parts:
        done = ck.get(part)
        if done is None:
            t0, c0 = time.perf_counter(), time.process_time()
            meta, arr = jobs[part]()
            meta["wall_time_s"] = round(time.perf_counter() - t0, 1)
            meta["cpu_time_s"] = round(time.process_time() - c0, 1)
            ck.put(part, arr, meta)
        else:
            arr, meta = done
            log(f"{part}: finished before, read back")
        data[{"adams": "adams_vehicle", "mu": "lower_mu", "model": "model7_speed",
              "cg": "cg_formulas", "exit": "fig7_exit"}[part]] = meta
        arrays = {k: v for k, v in arrays.items() if not k.startswith(part + "/")}
        arrays.update(arr)
    st.commit({FILE: store.json_bytes(data), ARRAYS: store.npz_bytes(arrays)})
    ck.clear()
    log(f"wrote {FILE} and {ARRAYS} in {st.path}")
    return data


def _mu(text):
    try:
        return check_mu(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.paper.claim_runs",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="results")
    ap.add_argument("--parts", type=names(PARTS, "part"), default=list(PARTS),
                    help=f"comma-separated, some of {', '.join(PARTS)} (default: all)")
    ap.add_argument("--mu", type=_mu, default=0.4, help="friction coefficient of claim 9")
    a = ap.parse_args(argv)
    output_dir(ap, a.out)
    try:
        store.load(a.out)
    except (store.StoreError, OSError) as exc:
        ap.error(f"argument --out: {exc}")
    with interrupt.sticky():    # a Ctrl-C that numba swallows still stops the run
        run(a.out, a.parts, a.mu)


if __name__ == "__main__":
    main()
