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
RECORD_KEYS = ("t", "X", "Y", "U", "V", "psi", "r", "phi", "beta", "ay", "delta_f", "delta_r", "dT")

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
    return {"t": np.asarray(t), "X": x[:, L.IX], "Y": x[:, L.IY], "U": x[:, L.IU],
            "V": x[:, L.IV], "psi": x[:, L.IPSI], "r": x[:, L.IR], "phi": x[:, L.IPHI], "beta": out[:, L.O_BETA],
            "ay": out[:, L.O_AY], "delta_f": out[:, L.O_DF], "delta_r": x[:, L.IDR],
            "dT": x[:, L.IDT], "u": np.asarray(u), "actuators": actuators}


def metrics(rec: dict, ref: dict | None) -> dict:
    """The figures of the results file for one trajectory."""
    t = rec["t"]
    m = {"peak_beta_deg": float(np.degrees(np.max(np.abs(rec["beta"])))),
         "peak_ay_g": float(np.max(np.abs(rec["ay"])) / 9.81),
         "peak_roll_deg": float(np.degrees(np.max(np.abs(rec["phi"])))),
         "int_dT2_kNm2s": float(np.trapezoid((np.asarray(rec["dT"]) / 1e3) ** 2, t)),
         "int_dr2_deg2s": float(np.trapezoid(np.degrees(rec["delta_r"]) ** 2, t)),
         "final_U": float(rec["U"][-1]), "final_X": float(rec["X"][-1])}
    if ref is not None:
        ey = rec["Y"] - np.interp(t, ref["t"], ref["Y"])
        ex = rec["X"] - np.interp(t, ref["t"], ref["X"])
        m.update(rms_ey_m=float(np.sqrt(np.mean(ey ** 2))), peak_ey_m=float(np.max(np.abs(ey))),
                 rms_e_m=float(np.sqrt(np.mean(ex ** 2 + ey ** 2))))
    return m


def _finite_check(rec, name):
    for k in ("X", "Y", "U", "phi", "ay"):
        if not np.all(np.isfinite(rec[k])):
            raise FloatingPointError(f"{name}: non-finite {k} in the optimised trajectory")


def build(setting: Setting, actuators, mu, task, delta_f, ref):
    """The discretised problem of one case; ``ref`` = dict(t, X, Y) for tracking."""
    p = vehicle.make_params(delta_f, TF, TAU, mu, actuators, setting.vp)
    x0 = vehicle.initial_state(setting.manoeuvre.U0, setting.vp)
    man = setting.manoeuvre_for(actuators)
    if ref is None:
        prob = vehicle_problem(vehicle.rhs10, x0, TF, p, man, task)
    else:
        prob = vehicle_problem(vehicle.rhs10, x0, TF, p, man, task, ref["t"], ref["X"], ref["Y"])
    return discretize(prob, N, order=setting.order, jacobian=setting.jacobian)


def run_case(setting: Setting, actuators, mu, task, delta_f=None, ref=None, u0=None,
             progress=True, label="", **opt):
    """Optimise one case; returns ``(record, result, wall time, disc)``."""
    disc = build(setting, actuators, mu, task, delta_f, ref)
    u0 = np.zeros((N, 2)) if u0 is None else u0
    t0 = time.perf_counter()
    kw = dict(method="dai-yuan", max_iter=setting.iterations, beta_max=setting.beta_max,
              progress=progress)
    kw.update(opt)
    res = minimize(disc, u0, **kw)
    wall = time.perf_counter() - t0
    rec = record(res.x, res.u, disc.t, disc.problem.params, actuators)
    _finite_check(rec, label or actuators)
    return rec, res, wall, disc


def passive(setting: Setting, mu, delta_f):
    """The uncontrolled car with the given front steering (same integrator)."""
    sim = vehicle.simulate(delta_f, tf=TF, dt=TAU, mu=mu, U0=setting.manoeuvre.U0,
                           actuators="none", params=setting.vp)
    return record(sim.x, np.zeros((N, 2)), sim.t, sim.p, "none")


def _strip(rec):
    return {k: v for k, v in rec.items() if k != "actuators"}


def run(out="results", iterations=400, gd_iterations=4000, beta_fast=1.2, progress=True,
        figures=True, log=print):
    """Run every case; write results.json, trajectories.npz and the figures to ``out``."""
    os.makedirs(out, exist_ok=True)
    s = Setting(iterations=iterations)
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

    def done(name, rec, res, wall, ref, extra=None):
        m = metrics(rec, ref)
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
    rec1, res1, wall, _ = run_case(s, "driver", 1.0, "tracking", progress=progress, label="fig1")
    done("fig1", rec1, res1, wall, ref0)
    df1 = rec1["delta_f"][:N].copy()
    ref1 = {"t": t, "X": rec1["X"], "Y": rec1["Y"]}
    recs["fig1_reached"] = ref1

    # Figs. 2-5: mu = 0.6, steering replayed, reference = Fig. 1's trajectory
    p06 = passive(s, 0.6, df1)
    results["cases"]["passive_mu06"] = metrics(p06, ref1)
    recs["passive_mu06"] = _strip(p06)
    for name in ("fig2", "fig3", "fig4", "fig5"):
        fig, act, mu, task, _, desc = CASES[name]
        log(f"{fig}: {desc}")
        rec, res, wall, _ = run_case(s, act, mu, task, df1, ref1, progress=progress, label=name)
        done(name, rec, res, wall, ref1)

    # Figs. 6-7: roll minimisation with corridor (44) and exit conditions (45)
    log("Fig. 6: roll minimisation, driver, mu = 1")
    rec6, res6, wall, _ = run_case(s, "driver", 1.0, "roll", u0=res1.u, progress=progress,
                                   label="fig6")
    done("fig6", rec6, res6, wall, ref0, _corridor_metrics(rec6, man))
    log("Fig. 7: roll minimisation, TVD, mu = 1, steering from Fig. 1")
    rec7, res7, wall, _ = run_case(s, "TVD", 1.0, "roll", df1, progress=progress, label="fig7")
    done("fig7", rec7, res7, wall, ref0, _corridor_metrics(rec7, man))
    p10 = passive(s, 1.0, df1)
    results["cases"]["passive_mu1"] = {**metrics(p10, ref0), **_corridor_metrics(p10, man)}
    recs["passive_mu1"] = _strip(p10)

    # Convergence claim: plain gradient (constant eta) vs Dai-Yuan, and beta_max
    log(f"Convergence: gradient descent, constant eta, {gd_iterations} iterations")
    conv = {}
    disc1 = build(s, "driver", 1.0, "tracking", None, None)
    u0 = np.zeros((N, 2))
    eta_gd = _best_constant_eta(disc1, u0)
    t0 = time.perf_counter()
    gd = minimize(disc1, u0, method="gd", step="constant", eta0=eta_gd, max_iter=gd_iterations,
                  progress=progress)
    conv["gd_constant"] = {"eta": eta_gd, "cost": gd.history["cost"],
                           "wall": time.perf_counter() - t0}
    t0 = time.perf_counter()
    fast = minimize(disc1, u0, method="dai-yuan", max_iter=iterations, beta_max=beta_fast,
                    progress=progress)
    conv["dy_beta_fast"] = {"beta_max": beta_fast, "cost": fast.history["cost"],
                            "wall": time.perf_counter() - t0}
    conv["dy_beta_1"] = {"beta_max": 1.0, "cost": res1.history["cost"]}
    results["convergence"] = _convergence_summary(conv, iterations)
    recs["convergence"] = {k: np.asarray(v["cost"]) for k, v in conv.items()}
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


def _corridor_metrics(rec, man):
    Yr = man.Y_R(rec["X"])
    viol = np.abs(rec["Y"] - Yr) - man.Y_offset
    touch = viol > -0.02 * man.Y_offset
    # count separate contact episodes with the bounds
    episodes = int(np.sum(np.diff(touch.astype(int)) == 1) + int(touch[0]))
    vy = rec["U"][-1] * np.sin(rec["psi"][-1]) + rec["V"][-1] * np.cos(rec["psi"][-1])
    return {"max_corridor_violation_m": float(viol.max()), "corridor_contacts": episodes,
            "final_Y_m": float(rec["Y"][-1]), "final_vy_ms": float(vy)}


def _best_constant_eta(disc, u0, max_iter=40):
    """Largest constant rate, out of a 2x ladder, that decreases J over a short run."""
    J0, g = disc.value_and_gradient(u0)
    eta = 1e-3 * max(1.0, np.abs(u0).max()) / max(np.abs(g).max(), 1e-300)
    best = None
    for _ in range(30):
        r = minimize(disc, u0, method="gd", step="constant", eta0=eta, max_iter=max_iter)
        J = r.history["cost"]
        if r.success and np.all(np.diff(J) <= 1e-12 * abs(J0)):
            best = eta
            eta *= 2.0
        else:
            break
    return best if best is not None else eta / 2.0


def _convergence_summary(conv, iterations):
    dy = np.minimum.accumulate(conv["dy_beta_1"]["cost"])
    target = dy[min(iterations, dy.size - 1)]
    out = {}
    for name, c in conv.items():
        J = np.minimum.accumulate(np.asarray(c["cost"]))
        hit = np.nonzero(J <= target * (1 + 1e-9) + 1e-12)[0]
        out[name] = {k: v for k, v in c.items() if k != "cost"}
        out[name].update(final_cost=float(J[-1]), n_iter=int(J.size - 1),
                         iterations_to_dy400=int(hit[0]) if hit.size else None)
    out["target_cost_dy_beta1_at_M"] = float(target)
    return out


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
    ap.add_argument("--beta-fast", type=float, default=1.2, help="the larger beta_max tried")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    run(a.out, a.iterations, a.gd_iterations, a.beta_fast, progress=not a.no_progress)


if __name__ == "__main__":
    main()
