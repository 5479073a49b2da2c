"""Figures of merit of a trajectory and the claims of Sec. V.C judged on them.

Every threshold that turns a number into a verdict is stated in :func:`claims`
next to the claim it judges (they are judgement calls, printed with the
numbers in chapter 7).
"""

from __future__ import annotations

import numpy as np

__all__ = ["metrics", "corridor_metrics", "convergence_summary", "claims", "verdict"]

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


def corridor_metrics(rec, man, merge_gap=0.25):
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


def convergence_summary(conv, iterations):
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


def verdict(ok, partly=False):
    return "holds" if ok else ("partly" if partly else "does not")


def claims(results) -> list:
    """The claims of Sec. V.C checked against the measured numbers: list of dicts
    with ``id`` ("1", "2a", ...), ``claim``, ``measured``, ``verdict`` (holds /
    partly / does not) and ``judged_on``.

    Claims 1–5 are about optimal controls: they are judged on the converged runs
    (``results["cases"]``). Claim 6 is about iterations: it is judged on the
    budgeted runs of the paper's method (M iterations of Dai–Yuan + SuperSAB,
    ``results["convergence"]``). Claim 7 is judged on test problems solved to
    convergence."""
    c = results["cases"]
    f1, f2, f3, f4, f5 = (c[k] for k in ("fig1", "fig2", "fig3", "fig4", "fig5"))
    f6, f7, p06, p1 = c["fig6"], c["fig7"], c["passive_mu06"], c["passive_mu1"]
    rows = []

    M = results["setting"]["iterations"]
    on = {"6": f"budgeted runs (M = {M})", "7": "LQ and parallel reactions, converged"}

    def add(cid, claim, measured, verdict):
        rows.append({"id": cid, "claim": claim, "measured": measured, "verdict": verdict,
                     "judged_on": on.get(cid, "converged runs")})

    ok_track = f1["rms_ey_m"] < 0.25
    ok_ay = 0.85 <= f1["peak_ay_g"] <= 1.1
    add("1", "1. Fig. 1 (ideal driver, mu = 1): accurate tracking, |a_y| saturates at about 1 g",
        f"RMS lateral error {f1['rms_ey_m']:.3f} m (peak {f1['peak_ey_m']:.2f} m); "
        f"peak |a_y| {f1['peak_ay_g']:.2f} g", verdict(ok_track and ok_ay, ok_track or ok_ay))
    ok = f3["rms_ey_m"] < 0.5 * p06["rms_ey_m"]
    add("2a", "2a. ARS (Fig. 3, mu = 0.6): quite accurate tracking despite the wet road",
        f"RMS error {f3['rms_ey_m']:.3f} m vs {p06['rms_ey_m']:.3f} m with no control",
        verdict(ok, f3["rms_ey_m"] < p06["rms_ey_m"]))
    worse = f4["rms_ey_m"] > f3["rms_ey_m"]
    beta_ratio = f4["peak_beta_deg"] / f3["peak_beta_deg"]
    add("2b", "2b. TVD (Fig. 4): tracking somewhat worse than ARS; peak beta about 20 % higher",
        f"RMS error {f4['rms_ey_m']:.3f} m (ARS {f3['rms_ey_m']:.3f} m); peak beta "
        f"{f4['peak_beta_deg']:.2f} deg vs {f3['peak_beta_deg']:.2f} deg (x{beta_ratio:.2f})",
        verdict(worse and 1.1 <= beta_ratio <= 1.35, worse or beta_ratio > 1.0))
    comparable = f2["rms_ey_m"] <= 1.3 * f3["rms_ey_m"]
    less_dr = f2["int_dr2_deg2s"] < f3["int_dr2_deg2s"]
    less_dT = f2["int_dT2_kNm2s"] < f4["int_dT2_kNm2s"]
    add("2c", "2c. ARS+TVD (Fig. 2): tracking comparable to ARS, less control effort than either "
        "actuator alone",
        f"RMS error {f2['rms_ey_m']:.3f} m (ARS {f3['rms_ey_m']:.3f} m); int dr^2 "
        f"{f2['int_dr2_deg2s']:.2f} vs {f3['int_dr2_deg2s']:.2f} deg^2 s (ARS); int dT^2 "
        f"{f2['int_dT2_kNm2s']:.3f} vs {f4['int_dT2_kNm2s']:.3f} kN^2m^2 s (TVD)",
        verdict(comparable and less_dr and less_dT, comparable and (less_dr or less_dT)))
    first_like = 0.7 <= f5["rms_ey_first_m"] / max(p06["rms_ey_first_m"], 1e-12) <= 1.3
    second_better = f5["rms_ey_second_m"] < 0.8 * p06["rms_ey_second_m"]
    add("2d", "2d. ALSD (Fig. 5): cannot correct the understeer of the first part (error like the "
        "passive car); stabilises the second part",
        f"RMS error first part {f5['rms_ey_first_m']:.3f} m vs passive "
        f"{p06['rms_ey_first_m']:.3f} m; second part {f5['rms_ey_second_m']:.3f} m vs "
        f"{p06['rms_ey_second_m']:.3f} m",
        verdict(first_like and second_better, first_like or second_better))
    touches = f6["corridor_contacts"]
    red = f6["peak_ay_g"] < 0.85 * f1["peak_ay_g"] and f6["peak_roll_deg"] < 0.85 * f1["peak_roll_deg"]
    worse6 = f6["rms_ey_m"] > f1["rms_ey_m"]
    add("3", "3. Fig. 6 (roll minimisation, driver): touches the corridor at three points; large "
        "reduction of a_y and roll; worse tracking",
        f"{touches} contacts ({f6.get('corridor_contacts_raw', touches)} before merging "
        f"same-bound stretches < 0.25 s apart; max violation "
        f"{f6['max_corridor_violation_m']:.3f} m); peak "
        f"a_y {f6['peak_ay_g']:.2f} g vs {f1['peak_ay_g']:.2f} g, roll "
        f"{f6['peak_roll_deg']:.2f} vs {f1['peak_roll_deg']:.2f} deg; RMS error "
        f"{f6['rms_ey_m']:.2f} m vs {f1['rms_ey_m']:.2f} m",
        verdict(touches == 3 and red and worse6, red and worse6))
    fell = (f7["peak_roll_deg"] < p1["peak_roll_deg"] and f7["peak_ay_g"] < p1["peak_ay_g"])
    add("4", "4. Fig. 7 (roll minimisation, TVD): understeer near the a_y peak, touches the inner "
        "bound; r, a_y and roll fall against the passive car; worse tracking",
        f"peak roll {f7['peak_roll_deg']:.2f} vs {p1['peak_roll_deg']:.2f} deg passive; peak a_y "
        f"{f7['peak_ay_g']:.2f} vs {p1['peak_ay_g']:.2f} g; {f7['corridor_contacts']} contact(s) "
        f"with the corridor; RMS error {f7['rms_ey_m']:.2f} vs {p1['rms_ey_m']:.2f} m passive",
        verdict(fell and f7["corridor_contacts"] >= 1 and f7["rms_ey_m"] > p1["rms_ey_m"], fell))
    order = p1["peak_roll_deg"] > f7["peak_roll_deg"] > f6["peak_roll_deg"]
    add("5", "5. Fig. 8: roll, a_y, r of passive car, TVD and ideal driver side by side (roll "
        "falls from passive to TVD to the roll-minimising driver)",
        f"peak roll {p1['peak_roll_deg']:.2f} / {f7['peak_roll_deg']:.2f} / "
        f"{f6['peak_roll_deg']:.2f} deg", verdict(order, f7["peak_roll_deg"] < p1["peak_roll_deg"]))
    cv = results["convergence"]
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
    add("6", "6. Dai-Yuan CG needs about 10x fewer iterations than the plain gradient; beta_max "
        "around 1.2 speeds convergence", txt,
        verdict(many and faster_big_beta, many or (ratio is not None and ratio >= 3)))
    ao = results["adams_order"]

    def falls(a):     # errors fall with the order, over the orders with a bounded optimum
        e = [a["error"][k] for k in sorted(a["error"], key=int)]
        return all(b < a_ for a_, b in zip(e, e[1:]))

    def summary(res):
        parts = []
        for key, name in (("lq", "LQ"), ("parallel_reactions", "parallel reactions")):
            a = res[key]
            parts.append(f"{name} at tau = {a['tau']:.3g}: " + ", ".join(
                f"k={k}: {e:.2e}" for k, e in sorted(a["error"].items(), key=lambda kv: int(kv[0])))
                + (f", unbounded for k = {', '.join(map(str, sorted(a['unbounded'])))}"
                   if a["unbounded"] else ""))
        return "; ".join(parts)

    paper = ao["adams"]
    txt = "cost state by eq. (15) (paper): " + summary(paper)
    if "gregory" in ao:
        txt += ("; non-negative cost weights (bptt.adams.cost_weights, beyond the paper): "
                + summary(ao["gregory"]))
    whole = any(not r["lq"]["unbounded"] and not r["parallel_reactions"]["unbounded"]
                and falls(r["lq"]) and falls(r["parallel_reactions"]) for r in ao.values())
    add("7", "7. Higher-order Adams methods give more accurate optima at the same step", txt,
        verdict(whole, falls(paper["lq"]) or falls(paper["parallel_reactions"])))
    return rows
