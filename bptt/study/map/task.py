"""One task of the map: a (configuration, mu, speed, manoeuvre) case solved to a dict.

A task is a plain JSON-serialisable spec (:func:`spec`); :func:`solve` turns it into
``{"scalars": {...}, "arrays": {...}}`` and never raises for a failed solve: the
failure is the result (``status = "failed"`` and the error message).

Cases, as in Sec. V.B of the paper but over a grid:

- ``driver``: the ideal driver on a dry road (mu = 1) at entry speed ``speed``,
  front steering optimised for the tracking cost (40) (Fig. 1's problem). Every
  other task at that speed replays its front steering and judges against its path.
- ``passive``: the car with that steering and no actuator (simulated, no solve).
- an actuator configuration (``ARS``, ``TVD``, ``ALSD``, ``ARS+TVD``) at friction
  ``mu``: its control optimised with the driver's steering fixed, for

  - manoeuvre ``dlc``: tracking the driver's reached path, cost (40) (Figs. 2-5);
  - manoeuvre ``roll``: roll minimisation (43) in the corridor (44), no exit
    conditions (Fig. 7).

The road is the same at every speed: the lane change (42) keeps its shape
(``sigma``, ``Y_max``) and sits in the middle of the 6 s horizon
(``X0 = 3 s * speed``), so a faster car meets a sharper demand, ``speed^2 Y''``.

Method (the package's converged chain of ``python -m bptt.paper``): ``dy_iter``
Dai-Yuan + SuperSAB iterations (eqs. (34)-(39), ``beta_max`` = 1) from u = 0, then
L-BFGS-B on the same exact gradient (eqs. (24)-(27), exact Jacobians) until the
best cost falls by at most ``ftol`` (relative) over ``window`` iterations, or
``lbfgs_iter`` iterations. (L-BFGS-B alone from u = 0 stalled after 3 iterations
on Fig. 7's problem; coarse-to-fine ended Fig. 3 in another basin at 16x the cost.)
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import traceback

import numpy as np

__all__ = ["CONFIGURATIONS", "MANOEUVRES", "METHOD", "SCALARS", "spec", "task_id", "solve",
           "STEER_KEYS"]

#: actuator configurations of the map (``passive``: no actuator, no solve)
CONFIGURATIONS = ("passive", "ARS", "TVD", "ALSD", "ARS+TVD")
#: manoeuvres of the map
MANOEUVRES = ("dlc", "roll")
#: default method options (the converged chain of ``python -m bptt.paper``)
METHOD = {"dy_iter": 400, "lbfgs_iter": 3000, "ftol": 1e-4, "window": 50, "beta_max": 1.0}

#: scalar results of every task (float; NaN where a quantity does not apply)
SCALARS = ("J", "J0", "rms_ey_m", "peak_ey_m", "peak_ay_g", "peak_beta_deg", "peak_roll_deg",
           "effort", "int_dT2_kNm2s", "int_dr2_deg2s", "max_corridor_violation_m",
           "final_U", "iterations", "dy_iterations", "solve_s", "wall_s", "cpu_s")

#: arrays of a driver task that its dependants need
STEER_KEYS = ("delta_f", "X", "Y")

#: trajectories kept per task
TRAJ_KEYS = ("t", "X", "Y", "psi", "beta", "ay", "phi", "delta_f", "delta_r", "dT", "U")


def spec(kind, configuration, mu, speed, manoeuvre, method=None):
    """The JSON-able spec of one task (``kind``: "driver", "passive" or "solve")."""
    m = dict(METHOD)
    m.update(method or {})
    return {"kind": kind, "configuration": configuration, "mu": float(mu),
            "speed": float(speed), "manoeuvre": manoeuvre, "method": m}


def task_id(s) -> str:
    """A readable, unique file name of a spec: its labels and a hash of all of it."""
    h = hashlib.sha256(json.dumps(s, sort_keys=True).encode()).hexdigest()[:12]
    conf = s["configuration"].replace("+", "-")
    return f"{conf}_mu{s['mu']:g}_v{s['speed']:g}_{s['manoeuvre']}_{h}"


def _setting(s):
    from ..case import Setting
    # one thread per task: a worker process is one core; results do not depend on it
    st = Setting(iterations=s["method"]["dy_iter"], beta_max=s["method"]["beta_max"],
                 threads=1)
    v = s["speed"]
    st.manoeuvre = st.manoeuvre.replace(U0=v, X0=3.0 * v)
    return st


def _chain(disc, m, n_u):
    from ...optimize import minimize
    u0 = np.zeros((disc.N, n_u))
    dy = minimize(disc, u0, method="dai-yuan", max_iter=m["dy_iter"], beta_max=m["beta_max"])
    res = minimize(disc, dy.u, method="l-bfgs-b", max_iter=m["lbfgs_iter"], ftol=m["ftol"],
                   window=m["window"])
    hist = np.concatenate([dy.history["cost"], res.history["cost"][1:]])
    return res, dy, hist


def _effort(rec, man, t):
    """Control effort: integral of the controls squared, each over its bound, s."""
    u = np.asarray(rec["u"], float)
    if u.size == 0 or not np.any(u):
        return 0.0
    w = (u[:, 0] / man.u0_max) ** 2 + (u[:, 1] / man.u1_max) ** 2
    return float(np.sum(w) * (t[1] - t[0]))


def solve(s, steer=None):
    """Solve one task; ``steer`` = the driver task's arrays (``STEER_KEYS``) for the
    dependants. Returns ``{"scalars", "arrays", "status", "message"}``; a solve that
    raises is returned as ``status = "failed"`` with the error's one-line message."""
    t_start, cpu_start = time.perf_counter(), time.process_time()
    try:
        out = _solve(s, steer)
        out["status"], out["message"] = "ok", out.pop("message", "")
    except Exception as exc:   # a failed solve is a result of the study, not a crash
        line = f"{type(exc).__name__}: {exc}".splitlines()[0]
        out = {"scalars": {}, "arrays": {}, "status": "failed", "message": line,
               "solver_status": "",
               "traceback": traceback.format_exc(limit=4)}
    sc = {k: float("nan") for k in SCALARS}
    sc.update(out["scalars"])
    sc["wall_s"] = time.perf_counter() - t_start
    sc["cpu_s"] = time.process_time() - cpu_start
    out["scalars"] = sc
    return out


def _solve(s, steer):
    from ..case import N, build, passive, record
    from ..paper.claims import corridor_metrics, metrics
    st = _setting(s)
    man = st.manoeuvre
    t = st.t
    m = s["method"]
    kind, mu = s["kind"], s["mu"]
    t_mid = man.X0 / man.U0
    sc = {}
    if kind == "driver":
        disc = build(st, "driver", mu, "tracking", None, None)
        t0 = time.perf_counter()
        res, dy, hist = _chain(disc, m, 2)
        sc["solve_s"] = time.perf_counter() - t0
        rec = record(res.states, res.u, disc.t, disc.problem.params, "driver")
        XR, YR = man.reference(t)
        ref = {"t": t, "X": XR, "Y": YR}
        msg = res.message
    else:
        if steer is None:
            raise ValueError("a passive or solve task needs the driver's steering (steer=)")
        df = np.asarray(steer["delta_f"], float)[:N].copy()
        ref = {"t": t, "X": np.asarray(steer["X"], float), "Y": np.asarray(steer["Y"], float)}
        if kind == "passive":
            rec = passive(st, mu, df)
            hist, msg = None, "simulated"
            sc["solve_s"] = 0.0
        else:
            task = "tracking" if s["manoeuvre"] == "dlc" else "roll"
            exit = s["manoeuvre"] == "dlc"
            disc = build(st, s["configuration"], mu, task, df,
                         ref if task == "tracking" else None, exit)
            t0 = time.perf_counter()
            res, dy, hist = _chain(disc, m, 2)
            sc["solve_s"] = time.perf_counter() - t0
            rec = record(res.states, res.u, disc.t, disc.problem.params, s["configuration"])
            msg = res.message
    for k in ("X", "Y", "U", "phi", "ay", "beta"):
        if not np.all(np.isfinite(rec[k])):
            raise FloatingPointError(f"non-finite {k} in the trajectory")
    mt = metrics(rec, ref, t_mid)
    cm = corridor_metrics(rec, man)
    sc.update({k: mt[k] for k in ("rms_ey_m", "peak_ey_m", "peak_ay_g", "peak_beta_deg",
                                  "peak_roll_deg", "int_dT2_kNm2s", "int_dr2_deg2s", "final_U")})
    sc["max_corridor_violation_m"] = cm["max_corridor_violation_m"]
    sc["effort"] = _effort(rec, man, t) if kind == "solve" else 0.0
    if hist is not None:
        sc.update(J=float(res.cost), J0=float(hist[0]), iterations=float(hist.size - 1),
                  dy_iterations=float(dy.history["cost"].size - 1))
        # "no_progress" from a start already at the optimum (mu = 1 replays the
        # driver's own path: J(0) = 0) is a result; a non-finite cost is not
        if str(res.status) in ("diverged", "non_finite") or not math.isfinite(sc["J"]):
            raise FloatingPointError(f"the solve ended {res.status}: {res.message}")
    arrays = {k: np.asarray(rec[k], float) for k in TRAJ_KEYS}
    arrays["u"] = np.asarray(rec["u"], float)
    if hist is not None:
        arrays["cost_history"] = np.asarray(hist, float)
    if kind == "driver":   # what the dependants replay, at full resolution
        arrays.update({"steer_" + k: np.asarray(rec[k], float) for k in STEER_KEYS})
    return {"scalars": sc, "arrays": arrays, "message": msg,
            "solver_status": "simulated" if hist is None else str(res.status)}
