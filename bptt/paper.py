"""Reproduce Sec. V.B–C: every optimisation behind Figs. 1–8 and the convergence claim.

    python -m bptt.paper --out results/            # full runs (M = 400, as the paper)
    python -m bptt.paper --out /tmp/r --iterations 60 --gd-iterations 300   # quick look

Writes ``results.json`` (per figure: RMS and peak tracking error, peak beta,
peak |a_y|, peak roll, integral of dT^2 and delta_r^2, iterations, final cost,
wall time), ``trajectories.npz`` (the records the figures are drawn from) and
``fig1.png`` ... ``fig8.png``, ``convergence.png``.

Setting as in the paper: t_f = 6 s, tau = 3 ms (N = 2000), first-order Adams,
forward-difference Jacobians, Dai–Yuan CG with SuperSAB. Manoeuvre choices
are documented in :class:`bptt.manoeuvres.DoubleLaneChange`.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from . import vehicle
from .discrete import discretize
from .manoeuvres import DoubleLaneChange, vehicle_problem
from .optimize import minimize

__all__ = ["Setting", "record", "metrics", "run_case", "run", "load", "CASES"]

TF, TAU = 6.0, 0.003
N = int(round(TF / TAU))

#: name -> (figure, actuators, mu, task, steering source, description)
CASES = {
    "fig1": ("Fig. 1", "driver", 1.0, "tracking", "optimised", "ideal driver, mu = 1"),
    "fig2": ("Fig. 2", "ARS+TVD", 0.6, "tracking", "fig1", "ARS + TVD, mu = 0.6"),
    "fig3": ("Fig. 3", "ARS", 0.6, "tracking", "fig1", "ARS, mu = 0.6"),
    "fig4": ("Fig. 4", "TVD", 0.6, "tracking", "fig1", "TVD, mu = 0.6"),
    "fig5": ("Fig. 5", "ALSD", 0.6, "tracking", "fig1", "ALSD, mu = 0.6"),
    "fig6": ("Fig. 6", "driver", 1.0, "roll", "optimised", "roll minimisation, driver, mu = 1"),
    "fig7": ("Fig. 7", "TVD", 1.0, "roll", "fig1", "roll minimisation, TVD, mu = 1"),
}


class Setting:
    """Shared configuration of the reproduction (manoeuvre, vehicle, optimiser)."""

    def __init__(self, iterations=400, beta_max=1.0, manoeuvre=None, vehicle_params=None,
                 order=1, jacobian="forward"):
        self.iterations = iterations
        self.beta_max = beta_max
        self.manoeuvre = manoeuvre or DoubleLaneChange()
        self.vp = vehicle_params or vehicle.VehicleParams()
        self.order = order
        self.jacobian = jacobian
        self.t = np.arange(N + 1) * TAU

    def manoeuvre_for(self, actuators):
        # the driver's control is the front road-wheel angle: allow more than a rear steer
        if actuators == "driver":
            return self.manoeuvre.replace(u0_max=10.0)
        return self.manoeuvre


def record(x, u, t, p, actuators) -> dict:
    """Named signals of a trajectory (SI units, angles in rad) for figures and metrics."""
    out = vehicle.trajectory_outputs(x, u, t, p)
    L = vehicle.layout
    psi = x[:, L.IPSI]
    ug, vg = out[:, L.O_UG], out[:, L.O_VG]
    return {"t": np.asarray(t), "X": x[:, L.IX], "Y": x[:, L.IY], "U": x[:, L.IU],
            "V": x[:, L.IV], "psi": psi, "r": x[:, L.IR], "phi": x[:, L.IPHI],
            "beta": out[:, L.O_BETA], "ay": out[:, L.O_AY], "delta_f": out[:, L.O_DF],
            "delta_r": x[:, L.IDR], "dT": x[:, L.IDT],
            "vY": np.sin(psi) * ug + np.cos(psi) * vg,   # dY/dt, as the model integrates it
            "u": np.asarray(u), "actuators": actuators}


def metrics(rec: dict, ref: dict | None, t_split: float | None = None) -> dict:
    """The figures of the results file for one trajectory.

    Tracking errors are split at ``t_split`` (default: half the horizon; the
    runner passes the manoeuvre's centre ``X0 / U0``) into the first lane
    change and the return.
    """
    t = rec["t"]
    t_split = 0.5 * t[-1] if t_split is None else t_split
    m = {"peak_beta_deg": float(np.degrees(np.max(np.abs(rec["beta"])))),
         "peak_ay_g": float(np.max(np.abs(rec["ay"])) / 9.81),
         "peak_roll_deg": float(np.degrees(np.max(np.abs(rec["phi"])))),
         "int_dT2_kNm2s": float(np.trapezoid((np.asarray(rec["dT"]) / 1e3) ** 2, t)),
         "int_dr2_deg2s": float(np.trapezoid(np.degrees(rec["delta_r"]) ** 2, t)),
         "final_U": float(rec["U"][-1]), "final_X": float(rec["X"][-1])}
    if ref is not None:
        ey = rec["Y"] - np.interp(t, ref["t"], ref["Y"])
        ex = rec["X"] - np.interp(t, ref["t"], ref["X"])
        first = t <= t_split
        m.update(rms_ey_m=float(np.sqrt(np.mean(ey ** 2))), peak_ey_m=float(np.max(np.abs(ey))),
                 rms_e_m=float(np.sqrt(np.mean(ex ** 2 + ey ** 2))),
                 rms_ey_first_m=float(np.sqrt(np.mean(ey[first] ** 2))),
                 rms_ey_second_m=float(np.sqrt(np.mean(ey[~first] ** 2))))
    return m


def _finite_check(rec, name):
    for k in ("X", "Y", "U", "phi", "ay"):
        if not np.all(np.isfinite(rec[k])):
            raise FloatingPointError(f"{name}: non-finite {k} in the optimised trajectory")


def build(setting: Setting, actuators, mu, task, delta_f, ref, exit=True):
    """The discretised problem of one case; ``ref`` = dict(t, X, Y) for tracking."""
    p = vehicle.make_params(delta_f, TF, TAU, mu, actuators, setting.vp)
    x0 = vehicle.initial_state(setting.manoeuvre.U0, setting.vp)
    man = setting.manoeuvre_for(actuators)
    if ref is None:
        prob = vehicle_problem(vehicle.rhs10, x0, TF, p, man, task, exit=exit)
    else:
        prob = vehicle_problem(vehicle.rhs10, x0, TF, p, man, task, ref["t"], ref["X"], ref["Y"],
                               exit=exit)
    return discretize(prob, N, order=setting.order, jacobian=setting.jacobian)


def run_case(setting: Setting, actuators, mu, task, delta_f=None, ref=None, u0=None,
             progress=True, label="", exit=True, **opt):
    """Optimise one case; returns ``(record, result, wall time, disc)``."""
    disc = build(setting, actuators, mu, task, delta_f, ref, exit)
    u0 = np.zeros((N, 2)) if u0 is None else u0
    t0 = time.perf_counter()
    kw = dict(method="dai-yuan", max_iter=setting.iterations, beta_max=setting.beta_max,
              progress=progress)
    kw.update(opt)
    res = minimize(disc, u0, **kw)
    wall = time.perf_counter() - t0
    rec = record(res.states, res.u, disc.t, disc.problem.params, actuators)
    _finite_check(rec, label or actuators)
    return rec, res, wall, disc


def passive(setting: Setting, mu, delta_f):
    """The uncontrolled car with the given front steering (same integrator)."""
    sim = vehicle.simulate(delta_f, tf=TF, dt=TAU, mu=mu, U0=setting.manoeuvre.U0,
                           actuators="none", params=setting.vp)
    return record(sim.x, np.zeros((N, 2)), sim.t, sim.p, "none")


def _strip(rec):
    return {k: v for k, v in rec.items() if k != "actuators"}


def run(out="results", iterations=400, gd_iterations=4000, beta_max=1.0, progress=True,
        figures=True, log=print):
    """Run every case; write results.json, trajectories.npz and the figures to ``out``.

    All cases use Dai–Yuan with ``beta_max`` (default 1, the paper's safe value); the
    convergence study repeats Fig. 1 with the other cap (1.2, the paper's faster one)
    and with plain gradient descent at a constant rate. (Measured with 1.2 for every
    case: Fig. 1 tracks better, rms 0.19 m at a peak a_y of 0.80 g, but that path is
    beyond the wet road's grip and every controlled car of Figs. 2-5 spun.)
    """
    os.makedirs(out, exist_ok=True)
    s = Setting(iterations=iterations, beta_max=beta_max)
    man = s.manoeuvre
    results = {"setting": {"tf": TF, "tau": TAU, "N": N, "order": s.order,
                           "jacobian": s.jacobian, "method": "dai-yuan + supersab",
                           "iterations": iterations, "beta_max": s.beta_max,
                           "manoeuvre": {k: getattr(man, k) for k in man.__dataclass_fields__}},
               "cases": {}}
    recs = {}
    t = s.t
    XR, YR = man.reference(t)
    ref0 = {"t": t, "X": XR, "Y": YR}
    recs["reference"] = ref0
    t_start = time.perf_counter()

    t_mid = man.X0 / man.U0

    def done(name, rec, res, wall, ref, extra=None):
        m = metrics(rec, ref, t_mid)
        m.update(iterations=int(res.n_iter), final_cost=float(res.cost),
                 initial_cost=float(res.history["cost"][0]), wall_time_s=round(wall, 2),
                 message=res.message, success=bool(res.success))
        if extra:
            m.update(extra)
        results["cases"][name] = m
        recs[name] = _strip(rec)
        recs[name + "_history"] = {"cost": res.history["cost"]}
        log(f"{name}: J {m['initial_cost']:.5g} -> {m['final_cost']:.5g} in {m['iterations']} "
            f"iterations, {wall:.1f} s; " + ", ".join(
                f"{k}={v:.3g}" for k, v in m.items() if isinstance(v, float) and k.startswith(
                    ("rms", "peak"))))

    # Fig. 1: ideal driver, front steering optimised
    log("Fig. 1: ideal driver at mu = 1 (tracking)")
    rec1, res1, wall, disc1 = run_case(s, "driver", 1.0, "tracking", progress=progress,
                                       label="fig1")
    done("fig1", rec1, res1, wall, ref0)
    df1 = rec1["delta_f"][:N].copy()
    ref1 = {"t": t, "X": rec1["X"], "Y": rec1["Y"]}
    recs["fig1_reached"] = ref1

    # Figs. 2-5: mu = 0.6, steering replayed, reference = Fig. 1's trajectory
    p06 = passive(s, 0.6, df1)
    results["cases"]["passive_mu06"] = metrics(p06, ref1, t_mid)
    recs["passive_mu06"] = _strip(p06)
    for name in ("fig2", "fig3", "fig4", "fig5"):
        fig, act, mu, task, _, desc = CASES[name]
        log(f"{fig}: {desc}")
        rec, res, wall, _ = run_case(s, act, mu, task, df1, ref1, progress=progress, label=name)
        done(name, rec, res, wall, ref1)

    # Figs. 6-7: roll minimisation with corridor (44) and exit conditions (45)
    log("Fig. 6: roll minimisation, driver, mu = 1")
    # from straight driving: warm-started from Fig. 1 the run stalled in a local minimum
    # (measured: roll unchanged after 400 iterations)
    rec6, res6, wall, _ = run_case(s, "driver", 1.0, "roll", progress=progress, label="fig6")
    done("fig6", rec6, res6, wall, ref0, _corridor_metrics(rec6, man))
    log("Fig. 7: roll minimisation, TVD, mu = 1, steering from Fig. 1")
    # corridor, no exit conditions: with the steering fixed, the TVD has too little
    # authority to enforce (45), whose penalty then dominated (measured: roll unchanged)
    rec7, res7, wall, _ = run_case(s, "TVD", 1.0, "roll", df1, progress=progress, label="fig7",
                                   exit=False)
    done("fig7", rec7, res7, wall, ref0, _corridor_metrics(rec7, man))
    p10 = passive(s, 1.0, df1)
    results["cases"]["passive_mu1"] = {**metrics(p10, ref0, t_mid), **_corridor_metrics(p10, man)}
    recs["passive_mu1"] = _strip(p10)

    # Convergence claim: plain gradient (constant eta) vs Dai-Yuan, and beta_max
    log(f"Convergence: gradient descent, constant eta, {gd_iterations} iterations")
    conv = {}
    u0 = np.zeros((N, 2))
    eta_gd, eta_ok = _best_constant_eta(disc1, u0)
    if not eta_ok:
        log(f"warning: no constant rate tried gave a monotone start; using eta = {eta_gd:.3g}")
    t0 = time.perf_counter()
    gd = minimize(disc1, u0, method="gd", step="constant", eta0=eta_gd, max_iter=gd_iterations,
                  progress=progress)
    conv["gd_constant"] = {"eta": eta_gd, "eta_monotone": eta_ok, "cost": gd.history["cost"],
                           "wall": time.perf_counter() - t0}
    t0 = time.perf_counter()
    other = 1.0 if s.beta_max != 1.0 else 1.2
    alt = minimize(disc1, u0, method="dai-yuan", max_iter=iterations, beta_max=other,
                   progress=progress)
    conv["dy_beta_other"] = {"beta_max": other, "cost": alt.history["cost"],
                             "wall": time.perf_counter() - t0}
    conv["dy_fig1"] = {"beta_max": s.beta_max, "cost": res1.history["cost"]}
    results["convergence"] = _convergence_summary(conv, iterations)
    recs["convergence"] = {k: np.asarray(v["cost"]) for k, v in conv.items()}
    log("Claim 7: accuracy of the discrete optimum against the Adams order")
    results["adams_order"] = adams_order_accuracy()
    results["total_wall_time_s"] = round(time.perf_counter() - t_start, 1)

    with open(os.path.join(out, "results.json"), "w") as fh:
        json.dump(results, fh, indent=1, default=float)
    flat = {f"{name}/{k}": np.asarray(v) for name, rec in recs.items() for k, v in rec.items()}
    np.savez_compressed(os.path.join(out, "trajectories.npz"), **flat)
    if figures:
        save_figures(out)
    log(f"wrote {out}/results.json, trajectories.npz and figures; "
        f"total {results['total_wall_time_s']} s")
    return results


def _corridor_metrics(rec, man, merge_gap=0.25):
    """Corridor use of a trajectory: worst violation and the contacts with the bounds.

    A contact is a stretch within 2 % of the half-width from a bound; stretches on
    the same bound separated by less than ``merge_gap`` seconds count as one
    contact (``corridor_contacts``); ``corridor_contacts_raw`` counts them all.
    """
    t = rec["t"]
    Yr = man.Y_R(rec["X"])
    d = rec["Y"] - Yr
    viol = np.abs(d) - man.Y_offset
    touch = viol > -0.02 * man.Y_offset
    edges = np.flatnonzero(np.diff(np.concatenate([[0], touch.astype(int), [0]])))
    episodes = [(t[a], t[b - 1], np.sign(d[a])) for a, b in zip(edges[::2], edges[1::2])]
    merged = []
    for start, end, side in episodes:
        if merged and merged[-1][2] == side and start - merged[-1][1] < merge_gap:
            merged[-1] = (merged[-1][0], end, side)
        else:
            merged.append((start, end, side))
    return {"max_corridor_violation_m": float(viol.max()), "corridor_contacts": len(merged),
            "corridor_contacts_raw": len(episodes),
            "contact_times_s": [[round(float(a), 3), round(float(b), 3)] for a, b, _ in merged],
            "final_Y_m": float(rec["Y"][-1]), "final_vy_ms": float(rec["vY"][-1])}


def _best_constant_eta(disc, u0, trial_iter=15, max_trials=8):
    """A good constant rate for plain gradient descent (21).

    Starting from the parabolic estimate of ``minimize``'s automatic eta0: the
    largest rate on a 2x ladder for which a short run decreases J monotonically.
    Returns ``(eta, found)``; ``found`` is False if no tried rate was monotone.
    """
    eta = minimize(disc, u0, method="gd", max_iter=0).eta0

    def monotone(e):
        r = minimize(disc, u0, method="gd", step="constant", eta0=e, max_iter=trial_iter)
        J = r.history["cost"]
        return r.success and bool(np.all(np.diff(J) <= 0.0))

    if monotone(eta):
        for _ in range(max_trials):
            if not monotone(2.0 * eta):
                break
            eta *= 2.0
        return eta, True
    for _ in range(max_trials):
        eta *= 0.5
        if monotone(eta):
            return eta, True
    return eta, False


def _convergence_summary(conv, iterations):
    dy = np.minimum.accumulate(conv["dy_fig1"]["cost"])
    target = dy[min(iterations, dy.size - 1)]
    out = {}
    for name, c in conv.items():
        J = np.minimum.accumulate(np.asarray(c["cost"]))
        hit = np.nonzero(J <= target * (1 + 1e-9) + 1e-12)[0]
        out[name] = {k: v for k, v in c.items() if k != "cost"}
        out[name].update(final_cost=float(J[-1]), n_iter=int(J.size - 1),
                         iterations_to_dy400=int(hit[0]) if hit.size else None)
    out["target_cost_dy_at_M"] = float(target)
    return out


def adams_order_accuracy(orders=(1, 2, 3, 4), N_lq=50, N_pr=100):
    """Claim 7 on problems with known optima: |J*_N - J*| at a fixed step, per Adams order.

    LQ (smooth optimum; continuous J* from the Riccati ODE) at ``tau = 1/N_lq``
    and parallel reactions (J* = -0.573545, bound as a penalty of weight 1e3)
    at ``tau = 1/N_pr``; each discrete problem is solved to convergence by
    L-BFGS-B with the exact gradient.
    """
    from . import examples as ex
    lq = ex.linear_quadratic([[0.0, 1.0], [-1.0, 0.5]], [[0.0], [1.0]], np.diag([1.0, 0.5]),
                             [[0.2]], np.diag([2.0, 1.0]), x0=[1.0, -0.5], tf=1.0)
    J_lq = ex.lq_continuous_optimum(lq)
    pr = ex.parallel_reactions(weight=1e3)
    out = {"lq": {"tau": 1.0 / N_lq, "J_exact": J_lq, "error": {}, "unbounded": []},
           "parallel_reactions": {"tau": 1.0 / N_pr, "J_exact": ex.PARALLEL_REACTIONS_J,
                                  "error": {}, "unbounded": []}}
    for k in orders:
        # k >= 4: negative tail weights (bptt.adams.tail_weights) can make the discrete
        # problem unbounded below; a physically impossible optimum flags it.
        d = discretize(lq, N_lq, order=k, jacobian="analytic")
        r = minimize(d, np.zeros((N_lq, 1)), method="l-bfgs-b", max_iter=500)
        out["lq"].setdefault("messages", {})[str(k)] = r.message
        if np.isfinite(r.cost) and r.cost >= 0.0:
            out["lq"]["error"][str(k)] = abs(r.cost - J_lq)
        else:
            out["lq"]["unbounded"].append(k)
        d = discretize(pr, N_pr, order=k, jacobian="central")
        r = minimize(d, np.ones((N_pr, 1)), method="l-bfgs-b", max_iter=500)
        x2 = float(r.states[-1, 1])
        out["parallel_reactions"].setdefault("messages", {})[str(k)] = r.message
        out["parallel_reactions"].setdefault("penalty", {})[str(k)] = float(r.cost + x2)
        if np.isfinite(x2) and 0.0 <= x2 <= 1.0:
            out["parallel_reactions"]["error"][str(k)] = abs(-x2 - ex.PARALLEL_REACTIONS_J)
        else:
            out["parallel_reactions"]["unbounded"].append(k)
    return out


def _verdict(ok, partly=False):
    return "holds" if ok else ("partly" if partly else "does not")


def claims(results) -> list:
    """The claims of Sec. V.C checked against the measured numbers: list of dicts
    with ``claim``, ``measured`` and ``verdict`` (holds / partly / does not)."""
    c = results["cases"]
    f1, f2, f3, f4, f5 = (c[k] for k in ("fig1", "fig2", "fig3", "fig4", "fig5"))
    f6, f7, p06, p1 = c["fig6"], c["fig7"], c["passive_mu06"], c["passive_mu1"]
    rows = []

    def add(claim, measured, verdict):
        rows.append({"claim": claim, "measured": measured, "verdict": verdict})

    ok_track = f1["rms_ey_m"] < 0.25
    ok_ay = 0.85 <= f1["peak_ay_g"] <= 1.1
    add("1. Fig. 1 (ideal driver, mu = 1): accurate tracking, |a_y| saturates at about 1 g",
        f"RMS lateral error {f1['rms_ey_m']:.3f} m (peak {f1['peak_ey_m']:.2f} m); "
        f"peak |a_y| {f1['peak_ay_g']:.2f} g", _verdict(ok_track and ok_ay, ok_track or ok_ay))
    ok = f3["rms_ey_m"] < 0.5 * p06["rms_ey_m"]
    add("2a. ARS (Fig. 3, mu = 0.6): quite accurate tracking despite the wet road",
        f"RMS error {f3['rms_ey_m']:.3f} m vs {p06['rms_ey_m']:.3f} m with no control",
        _verdict(ok, f3["rms_ey_m"] < p06["rms_ey_m"]))
    worse = f4["rms_ey_m"] > f3["rms_ey_m"]
    beta_ratio = f4["peak_beta_deg"] / f3["peak_beta_deg"]
    add("2b. TVD (Fig. 4): tracking somewhat worse than ARS; peak beta about 20 % higher",
        f"RMS error {f4['rms_ey_m']:.3f} m (ARS {f3['rms_ey_m']:.3f} m); peak beta "
        f"{f4['peak_beta_deg']:.2f} deg vs {f3['peak_beta_deg']:.2f} deg (x{beta_ratio:.2f})",
        _verdict(worse and 1.1 <= beta_ratio <= 1.35, worse or beta_ratio > 1.0))
    comparable = f2["rms_ey_m"] <= 1.3 * f3["rms_ey_m"]
    less_dr = f2["int_dr2_deg2s"] < f3["int_dr2_deg2s"]
    less_dT = f2["int_dT2_kNm2s"] < f4["int_dT2_kNm2s"]
    add("2c. ARS+TVD (Fig. 2): tracking comparable to ARS, less control effort than either "
        "actuator alone",
        f"RMS error {f2['rms_ey_m']:.3f} m (ARS {f3['rms_ey_m']:.3f} m); int dr^2 "
        f"{f2['int_dr2_deg2s']:.2f} vs {f3['int_dr2_deg2s']:.2f} deg^2 s (ARS); int dT^2 "
        f"{f2['int_dT2_kNm2s']:.3f} vs {f4['int_dT2_kNm2s']:.3f} kN^2m^2 s (TVD)",
        _verdict(comparable and less_dr and less_dT, comparable and (less_dr or less_dT)))
    first_like = 0.7 <= f5["rms_ey_first_m"] / max(p06["rms_ey_first_m"], 1e-12) <= 1.3
    second_better = f5["rms_ey_second_m"] < 0.8 * p06["rms_ey_second_m"]
    add("2d. ALSD (Fig. 5): cannot correct the understeer of the first part (error like the "
        "passive car); stabilises the second part",
        f"RMS error first part {f5['rms_ey_first_m']:.3f} m vs passive "
        f"{p06['rms_ey_first_m']:.3f} m; second part {f5['rms_ey_second_m']:.3f} m vs "
        f"{p06['rms_ey_second_m']:.3f} m",
        _verdict(first_like and second_better, first_like or second_better))
    touches = f6["corridor_contacts"]
    red = f6["peak_ay_g"] < 0.85 * f1["peak_ay_g"] and f6["peak_roll_deg"] < 0.85 * f1["peak_roll_deg"]
    worse6 = f6["rms_ey_m"] > f1["rms_ey_m"]
    add("3. Fig. 6 (roll minimisation, driver): touches the corridor at three points; large "
        "reduction of a_y and roll; worse tracking",
        f"{touches} contacts ({f6.get('corridor_contacts_raw', touches)} before merging "
        f"same-bound stretches < 0.25 s apart; max violation "
        f"{f6['max_corridor_violation_m']:.3f} m); peak "
        f"a_y {f6['peak_ay_g']:.2f} g vs {f1['peak_ay_g']:.2f} g, roll "
        f"{f6['peak_roll_deg']:.2f} vs {f1['peak_roll_deg']:.2f} deg; RMS error "
        f"{f6['rms_ey_m']:.2f} m vs {f1['rms_ey_m']:.2f} m",
        _verdict(touches == 3 and red and worse6, red and worse6))
    fell = (f7["peak_roll_deg"] < p1["peak_roll_deg"] and f7["peak_ay_g"] < p1["peak_ay_g"])
    add("4. Fig. 7 (roll minimisation, TVD): understeer near the a_y peak, touches the inner "
        "bound; r, a_y and roll fall against the passive car; worse tracking",
        f"peak roll {f7['peak_roll_deg']:.2f} vs {p1['peak_roll_deg']:.2f} deg passive; peak a_y "
        f"{f7['peak_ay_g']:.2f} vs {p1['peak_ay_g']:.2f} g; {f7['corridor_contacts']} contact(s) "
        f"with the corridor; RMS error {f7['rms_ey_m']:.2f} vs {p1['rms_ey_m']:.2f} m passive",
        _verdict(fell and f7["corridor_contacts"] >= 1 and f7["rms_ey_m"] > p1["rms_ey_m"], fell))
    order = p1["peak_roll_deg"] > f7["peak_roll_deg"] > f6["peak_roll_deg"]
    add("5. Fig. 8: roll, a_y, r of passive car, TVD and ideal driver side by side (roll "
        "falls from passive to TVD to the roll-minimising driver)",
        f"peak roll {p1['peak_roll_deg']:.2f} / {f7['peak_roll_deg']:.2f} / "
        f"{f6['peak_roll_deg']:.2f} deg", _verdict(order, f7["peak_roll_deg"] < p1["peak_roll_deg"]))
    cv = results["convergence"]
    M = results["setting"]["iterations"]
    gd, fig1, oth = cv["gd_constant"], cv["dy_fig1"], cv["dy_beta_other"]
    gd_hit = gd["iterations_to_dy400"]
    dy_hit = fig1["iterations_to_dy400"] or M
    ratio = (gd_hit / dy_hit) if gd_hit else None
    txt = (f"target: DY's cost after M = {M} (beta_max = {fig1['beta_max']}), "
           f"J = {cv['target_cost_dy_at_M']:.4g}; GD (constant eta = {gd['eta']:.3g}) "
           + (f"reached it in {gd_hit} iterations (x{ratio:.1f})" if gd_hit else
              f"did not reach it in {gd['n_iter']} iterations (final J {gd['final_cost']:.4g})")
           + f"; DY with beta_max = {oth['beta_max']}: final J {oth['final_cost']:.4g} after M")
    many = (gd_hit is None and gd["n_iter"] >= 10 * dy_hit) or (ratio is not None and ratio >= 8)
    b_lo, b_hi = sorted([(fig1["beta_max"], cv["target_cost_dy_at_M"]),
                         (oth["beta_max"], oth["final_cost"])])
    faster_big_beta = b_hi[1] < b_lo[1]
    add("6. Dai-Yuan CG needs about 10x fewer iterations than the plain gradient; beta_max "
        "around 1.2 speeds convergence", txt,
        _verdict(many and faster_big_beta, many or (ratio is not None and ratio >= 3)))
    ao = results["adams_order"]
    lq = [ao["lq"]["error"][k] for k in sorted(ao["lq"]["error"])]
    pr = [ao["parallel_reactions"]["error"][k] for k in sorted(ao["parallel_reactions"]["error"])]
    mono_lq = all(b < a for a, b in zip(lq, lq[1:]))
    mono_pr = all(b < a for a, b in zip(pr, pr[1:]))
    unb = sorted(set(ao["lq"]["unbounded"]) | set(ao["parallel_reactions"]["unbounded"]))
    add("7. Higher-order Adams methods give more accurate optima at the same step",
        "LQ at tau = {:.3g}: ".format(ao["lq"]["tau"]) + ", ".join(
            f"k={k}: {e:.2e}" for k, e in sorted(ao["lq"]["error"].items()))
        + "; parallel reactions at tau = {:.3g}: ".format(ao["parallel_reactions"]["tau"])
        + ", ".join(f"k={k}: {e:.2e}" for k, e in sorted(ao["parallel_reactions"]["error"].items()))
        + (f"; unbounded below for k = {unb} (negative tail weights of eq. (15))" if unb else ""),
        _verdict(mono_lq and mono_pr and not unb, mono_lq or mono_pr))
    return rows


def load(out="results"):
    """``(results, records)`` written by :func:`run`; records keyed by case name."""
    with open(os.path.join(out, "results.json")) as fh:
        results = json.load(fh)
    recs = {}
    with np.load(os.path.join(out, "trajectories.npz")) as z:
        for key in z.files:
            case, name = key.split("/", 1)
            recs.setdefault(case, {})[name] = z[key]
    return results, recs


def save_figures(out="results"):
    """Draw Figs. 1–8 and the convergence plot from the stored records."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import figures as F
    results, R = load(out)
    man = DoubleLaneChange(**results["setting"]["manoeuvre"])
    fig = F.tracking_figure([("ideal driver", R["fig1"])], R["reference"],
                            title="Fig. 1: ideal driver, mu = 1")
    fig.savefig(os.path.join(out, "fig1.png"), dpi=90)
    for name in ("fig2", "fig3", "fig4", "fig5"):
        fig_, act, *_ , desc = CASES[name]
        steer = "delta_r" if "ARS" in act else "delta_f"
        fig = F.tracking_figure([(act, R[name]), ("no control", R["passive_mu06"])],
                                R["fig1_reached"], steer=steer, title=f"{fig_}: {desc}")
        fig.savefig(os.path.join(out, f"{name}.png"), dpi=90)
    Xc = np.linspace(0, 150, 600)
    corridor = (Xc, man.Y_R(Xc) - man.Y_offset, man.Y_R(Xc) + man.Y_offset)
    fig = F.roll_figure([("roll-minimising driver", R["fig6"]), ("tracking driver", R["fig1"])],
                        corridor, R["reference"], title="Fig. 6: roll minimisation, mu = 1")
    fig.savefig(os.path.join(out, "fig6.png"), dpi=90)
    fig = F.roll_figure([("TVD", R["fig7"]), ("no control", R["passive_mu1"])], corridor,
                        R["reference"], title="Fig. 7: roll minimisation with TVD, mu = 1")
    fig.savefig(os.path.join(out, "fig7.png"), dpi=90)
    fig = F.comparison_figure([("no control", R["passive_mu1"]), ("TVD", R["fig7"]),
                               ("ideal driver", R["fig6"])],
                              title="Fig. 8: passive, TVD and ideal driver (roll minimisation)")
    fig.savefig(os.path.join(out, "fig8.png"), dpi=90)
    fig = F.convergence_figure({k: v for k, v in R["convergence"].items()},
                               title="Fig. 1 problem: convergence")
    fig.savefig(os.path.join(out, "convergence.png"), dpi=90)
    plt.close("all")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.paper", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="results", help="output directory (default: results)")
    ap.add_argument("--iterations", type=int, default=400, help="Dai-Yuan iterations M")
    ap.add_argument("--gd-iterations", type=int, default=4000,
                    help="plain-gradient iterations for the convergence claim")
    ap.add_argument("--beta-max", type=float, default=1.0,
                    help="cap of eq. (39) for every case (default 1)")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    run(a.out, a.iterations, a.gd_iterations, a.beta_max, progress=not a.no_progress)


if __name__ == "__main__":
    main()
