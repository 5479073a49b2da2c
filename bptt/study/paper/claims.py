"""Figures of merit of a trajectory and the claims of Sec. V.C judged on them.

Every threshold that turns a number into a verdict is stated in :func:`claims`
next to the claim it judges (they are judgement calls, printed with the
numbers in chapter 7).
"""

from __future__ import annotations

import numpy as np

__all__ = ["metrics", "corridor_metrics", "convergence_summary", "claims", "verdict", "understeer_angle",
           "road_error", "NOT_TESTED", "claim_run_rows", "adams_verdict", "speed_verdict", "cg_reach",
           "cg_verdict"]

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


def corridor_metrics(rec, man, merge_gap=0.25, band=0.02):
    """Corridor use of a trajectory: worst violation and the contacts with the bounds.

    A contact is a stretch within ``band`` (a fraction of the half-width of eq. (44))
    from a bound, or beyond it; stretches on the same bound separated by less than
    ``merge_gap`` seconds count as one contact (``corridor_contacts``);
    ``corridor_contacts_raw`` counts them all.
    """
    t = rec["t"]
    Yr = man.Y_R(rec["X"])
    d = rec["Y"] - Yr
    viol = np.abs(d) - man.Y_offset
    touch = viol > -band * man.Y_offset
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
            "contact_sides": [int(side) for _, _, side in merged],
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


NOT_TESTED = "not tested"

#: where each kind of threshold comes from (printed with every claim)
BOOK = "the book's reading of the paper's words, fixed when the claims table was written"
AFTER = "chosen after looking at the stored runs"


def understeer_angle(rec, t0, wheelbase, half=0.25):
    """Mean of sign(a_y) (delta_f - L r / U) in degrees over ``t0 +- half`` seconds.

    A neutral-steer car (equal axle characteristics, understeer gradient 0) turns at
    r = U delta_f / L in a steady turn, so this angle is 0 for it; an understeering car
    needs more steer for the same yaw rate (a positive angle)."""
    t = np.asarray(rec["t"])
    w = np.abs(t - t0) <= half
    ua = np.asarray(rec["delta_f"])[:t.size] - wheelbase * np.asarray(rec["r"]) / np.asarray(rec["U"])
    return float(np.degrees(np.mean(np.sign(np.asarray(rec["ay"])[w]) * ua[w])))


def road_error(rec, man):
    """RMS and peak of Y - Y_R(X): the lateral distance to the road curve at the car's own X
    (eq. (42) read as a road), against the error in time Y - Y_R(X_R(t)) that cost (40) weighs."""
    e = np.asarray(rec["Y"]) - man.Y_R(np.asarray(rec["X"]))
    return float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))


def _chains(results):
    return {"converged": results["cases"], "budget": results["budget"]}


def claims(results, records=None, claim_runs=None) -> list:
    """The claims of Sec. V.C, each judged on both stored chains.

    Every row: ``id``, ``claim`` (short), ``quote`` (the paper's words, from its text),
    ``test`` (the operational test), ``threshold`` and its ``origin``, ``measured``,
    ``margin`` (how far the deciding number is from its threshold; positive = passes),
    ``verdict`` (on the chain the statement is about, ``judged_on``) and
    ``verdict_other`` (the other chain, ``other_on``; "–" where there is none).

    Claims 1–5 are about optimal controls: the verdict is the converged chain's, the
    budgeted chain's (M iterations from u = 0, the paper's budget) is ``verdict_other``.
    Claim 6 is about iteration counts at the paper's budget; claim 7 is judged on test
    problems solved to convergence; claims 8–11 are judged on ``claim_runs`` (the contents
    of ``claims.json``, written by :mod:`bptt.study.paper.claim_runs`; see
    :func:`claim_run_rows`), and are "not tested" without it.

    ``records`` (the trajectories of ``load``) add the tests that need trajectories: the
    error against the road curve (claim 1), the contact count over a range of thresholds
    (claim 3), and the understeer against a neutral-steer reference and the side of the
    contact (claim 4). Without them those parts are left out and the verdicts rest on the
    stored figures of merit alone, so pass them whenever they are at hand."""
    ch = _chains(results)
    M = results["setting"]["iterations"]
    tf = results["setting"]["tf"]
    have_rec = records is not None
    if have_rec:
        from ...vehicle import VehicleParams
        from ..manoeuvres import DoubleLaneChange
        manoeuvre = DoubleLaneChange(**results["setting"]["manoeuvre"])     # the stored runs' eqs. (41)-(45)
        wheelbase = VehicleParams().wheelbase
    rows = []

    def add(cid, claim, quote, test, threshold, origin, judge, on="converged runs"):
        """judge(chain dict, chain name) -> (verdict, measured, margin)"""
        v, meas, marg = judge(ch["converged"], "converged")
        vb, measb, _ = judge(ch["budget"], "budget")
        rows.append({"id": cid, "claim": claim, "quote": quote, "test": test, "threshold": threshold,
                     "origin": origin, "measured": meas, "margin": marg, "verdict": v,
                     "verdict_other": vb, "measured_other": measb, "judged_on": on,
                     "other_on": f"budgeted runs (M = {M})"})

    def rec(name, chain):
        return records[name if chain == "converged" else f"budget_{name}"] if have_rec else None

    # 1. Fig. 1
    def j1(c, chain):
        f1 = c["fig1"]
        ok_track, ok_ay = f1["rms_ey_m"] < 0.25, 0.85 <= f1["peak_ay_g"] <= 1.1
        meas = (f"RMS Y − Y_R(X_R(t)) {f1['rms_ey_m']:.3f} m (peak {f1['peak_ey_m']:.2f} m); "
                f"peak |a_y| {f1['peak_ay_g']:.2f} g")
        if have_rec:
            rr, rp = road_error(rec("fig1", chain), manoeuvre)
            meas += f"; against the road curve Y − Y_R(X): RMS {rr:.3f} m, peak {rp:.2f} m"
        marg = f"{0.25 - f1['rms_ey_m']:+.3f} m; {min(f1['peak_ay_g'] - 0.85, 1.1 - f1['peak_ay_g']):+.2f} g"
        return verdict(ok_track and ok_ay, ok_track or ok_ay), meas, marg
    add("1", "1. Fig. 1 (ideal driver, μ = 1): accurate tracking, |a_y| saturates at about 1 g",
        "the “ideal” driver can provide accurate tracking of the reference trajectory, where the absolute "
        "value of lateral acceleration saturates to its maximum value a_y ≈ 1 g",
        "RMS lateral error in time (the error cost (40) weighs) below 0.25 m, and peak |a_y| in "
        "[0.85, 1.1] g; the error against the road curve is reported, not judged",
        "0.25 m; 0.85–1.1 g",
        f"0.25 m: {BOOK}; 0.85 g: this car's steady-state limit on μ = 1 (chapter 5), 1.1 g: the paper's "
        "1 g + 10 %", j1)

    # 2a. ARS
    def j2a(c, chain):
        f3, p = c["fig3"], c["passive_mu06"]
        rel_ok, abs_ok = f3["rms_ey_m"] < 0.5 * p["rms_ey_m"], f3["rms_ey_m"] < 0.25
        meas = f"RMS error {f3['rms_ey_m']:.3f} m vs {p['rms_ey_m']:.3f} m with no control"
        marg = f"{0.25 - f3['rms_ey_m']:+.3f} m; ratio to passive {f3['rms_ey_m'] / p['rms_ey_m']:.2f} (limit 0.5)"
        return verdict(rel_ok and abs_ok, rel_ok or abs_ok), meas, marg
    add("2a", "2a. ARS (Fig. 3, μ = 0.6): quite accurate tracking despite the wet road",
        "The ARS intervention provides quite accurate trajectory tracking despite the worsen road condition",
        "RMS lateral error below the 0.25 m of claim 1 (“accurate”) and below half the passive car's",
        "0.25 m; 0.5 × passive", BOOK, j2a)

    # 2b. TVD
    def j2b(c, chain):
        f3, f4 = c["fig3"], c["fig4"]
        worse = f4["rms_ey_m"] > f3["rms_ey_m"]
        br = f4["peak_beta_deg"] / f3["peak_beta_deg"]
        meas = (f"RMS error {f4['rms_ey_m']:.3f} m (ARS {f3['rms_ey_m']:.3f} m); peak β "
                f"{f4['peak_beta_deg']:.2f}° vs {f3['peak_beta_deg']:.2f}° (×{br:.2f})")
        marg = f"{f4['rms_ey_m'] - f3['rms_ey_m']:+.3f} m; β ratio {br:.2f} against [1.10, 1.35]"
        return verdict(worse and 1.1 <= br <= 1.35, worse or br > 1.0), meas, marg
    add("2b", "2b. TVD (Fig. 4): tracking somewhat worse than ARS; peak β about 20 % higher",
        "The tracking accuracy is somewhat worse for TVD control (Fig. 4), and the peak of side slip angle "
        "β = atan(V/U) is increased by about 20%",
        "RMS error above ARS's, and peak β of TVD / ARS in [1.10, 1.35]", "[1.10, 1.35]", BOOK, j2b)

    # 2c. ARS + TVD
    def j2c(c, chain):
        f2, f3, f4 = c["fig2"], c["fig3"], c["fig4"]
        comparable = f2["rms_ey_m"] <= 1.3 * f3["rms_ey_m"]
        less_dr, less_dT = f2["int_dr2_deg2s"] < f3["int_dr2_deg2s"], f2["int_dT2_kNm2s"] < f4["int_dT2_kNm2s"]
        meas = (f"RMS error {f2['rms_ey_m']:.3f} m (ARS {f3['rms_ey_m']:.3f} m); ∫δ_r² {f2['int_dr2_deg2s']:.2f} "
                f"vs {f3['int_dr2_deg2s']:.2f} deg² s (ARS); ∫ΔT² {f2['int_dT2_kNm2s']:.3f} vs "
                f"{f4['int_dT2_kNm2s']:.3f} kN² m² s (TVD)")
        marg = (f"error ratio {f2['rms_ey_m'] / f3['rms_ey_m']:.2f} (limit 1.3); effort ratios "
                f"{f2['int_dr2_deg2s'] / f3['int_dr2_deg2s']:.2f}, {f2['int_dT2_kNm2s'] / f4['int_dT2_kNm2s']:.2f} (limit 1)")
        return verdict(comparable and less_dr and less_dT, comparable and (less_dr or less_dT)), meas, marg
    add("2c", "2c. ARS + TVD (Fig. 2): tracking comparable to ARS, less control effort than either alone",
        "The combined ARS and TVD control (Fig. 2) gives comparable tracking accuracy as in the case of "
        "individual ARS control. However, the control effort is reduced",
        "RMS error at most 1.3 × ARS's; ∫δ_r² below ARS's and ∫ΔT² below TVD's", "1.3; 1", BOOK, j2c)

    # 2d. ALSD
    def j2d(c, chain):
        f5, p = c["fig5"], c["passive_mu06"]
        r1 = f5["rms_ey_first_m"] / max(p["rms_ey_first_m"], 1e-12)
        r2 = f5["rms_ey_second_m"] / max(p["rms_ey_second_m"], 1e-12)
        first_like, second_better = 0.7 <= r1 <= 1.3, r2 < 0.8
        bands = {b: 1 - b <= r1 <= 1 + b for b in (0.2, 0.3, 0.5)}
        meas = (f"RMS error first part {f5['rms_ey_first_m']:.3f} m vs passive {p['rms_ey_first_m']:.3f} m "
                f"(×{r1:.2f}); second part {f5['rms_ey_second_m']:.3f} m vs {p['rms_ey_second_m']:.3f} m (×{r2:.2f}); "
                "first part 'similar' with a band of " +
                ", ".join(f"±{100 * b:.0f} %: {'yes' if v else 'no'}" for b, v in bands.items()))
        marg = f"first {0.3 - abs(r1 - 1):+.2f} (band ±0.3); second {0.8 - r2:+.2f} (limit 0.8)"
        return verdict(first_like and second_better, first_like or second_better), meas, marg
    add("2d", "2d. ALSD (Fig. 5): cannot correct the understeer of the first part (error like the passive "
        "car's); stabilises the second part",
        "The ALSD cannot compensate for the understeer behavior in the first part of maneuver, and the "
        "corresponding tracking error is similar as in the case of passive vehicle … the ALSD effectively "
        "stabilizes the vehicle in the second part of maneuver",
        "first-part RMS error within ±30 % of the passive car's (reported also for ±20 % and ±50 %); "
        "second-part error below 0.8 × the passive car's", "±30 %; 0.8", BOOK, j2d)

    # 3. Fig. 6
    def j3(c, chain):
        f6, f7, p = c["fig6"], c["fig7"], c["passive_mu1"]
        touches = f6["corridor_contacts"]
        red = f6["peak_ay_g"] < 0.85 * p["peak_ay_g"] and f6["peak_roll_deg"] < 0.85 * p["peak_roll_deg"]
        worse = f6["rms_ey_m"] > f7["rms_ey_m"]
        meas = (f"{touches} contacts ({f6.get('corridor_contacts_raw', touches)} before merging); peak a_y "
                f"{f6['peak_ay_g']:.2f} g, roll {f6['peak_roll_deg']:.2f}° (passive {p['peak_ay_g']:.2f} g, "
                f"{p['peak_roll_deg']:.2f}°); RMS error {f6['rms_ey_m']:.2f} m vs {f7['rms_ey_m']:.2f} m (Fig. 7)")
        if have_rec:
            counts = {(b, g): corridor_metrics(rec("fig6", chain), manoeuvre, merge_gap=g, band=b)["corridor_contacts"]
                      for b in (0.01, 0.02, 0.05) for g in (0.0, 0.25, 0.5)}
            n3 = sum(v == 3 for v in counts.values())
            meas += (f"; over bands 1/2/5 % × merge gaps 0/0.25/0.5 s the count is "
                     f"{min(counts.values())}–{max(counts.values())}, three in {n3} of {len(counts)}")
        marg = (f"{touches - 3:+d} contacts; a_y ratio {f6['peak_ay_g'] / p['peak_ay_g']:.2f}, roll ratio "
                f"{f6['peak_roll_deg'] / p['peak_roll_deg']:.2f} (limit 0.85)")
        return verdict(touches == 3 and red and worse, red and worse), meas, marg
    add("3", "3. Fig. 6 (roll minimisation, driver): touches the bounds in three points; large reduction of "
        "a_y and roll; tracking worse still than Fig. 7's",
        "The “ideal” driver “cuts” the road even more, so that the vehicle touches the trajectory bounds in "
        "three points (Fig. 6). This results in a substantial reduction of lateral acceleration and roll "
        "angle (Fig. 8). However, the trajectory tracking performance is further deteriorated",
        "three contacts (within 2 % of the half-width of a bound, same-bound stretches < 0.25 s apart merged); "
        "peak a_y and roll below 0.85 × the passive car's; RMS error above Fig. 7's",
        "3 contacts; 0.85",
        f"count rule and the 1.25 m half-width: {AFTER} (the width by trial against this count, the merge "
        f"gap when the raw count rose); 0.85: {BOOK}", j3)

    # 4. Fig. 7
    def j4(c, chain):
        f7, p = c["fig7"], c["passive_mu1"]
        fell = f7["peak_roll_deg"] < p["peak_roll_deg"] and f7["peak_ay_g"] < p["peak_ay_g"]
        worse = f7["rms_ey_m"] > p["rms_ey_m"]
        inner = [(a, b) for a, b in f7["contact_times_s"] if b < tf - 1e-6]    # not the end of the run
        meas = (f"peak roll {f7['peak_roll_deg']:.2f}° vs {p['peak_roll_deg']:.2f}° passive, peak a_y "
                f"{f7['peak_ay_g']:.2f} vs {p['peak_ay_g']:.2f} g; {len(inner)} contact(s) before the end "
                f"({len(f7['contact_times_s'])} in all); RMS error {f7['rms_ey_m']:.2f} vs {p['rms_ey_m']:.2f} m")
        marg = f"roll {p['peak_roll_deg'] - f7['peak_roll_deg']:+.2f}°, a_y {p['peak_ay_g'] - f7['peak_ay_g']:+.2f} g"
        parts = [fell, worse, bool(inner)]
        if have_rec:
            r7, r1 = rec("fig7", chain), rec("passive_mu1", chain)
            t1, ay1 = np.asarray(r1["t"]), np.abs(np.asarray(r1["ay"]))
            t_max = float(t1[np.argmax(ay1)])                               # this car's a_y peak
            first = (t1 >= 1.0) & (t1 <= 3.0)                                # the paper's instant, t = 2 s
            t_pk = float(t1[first][np.argmax(ay1[first])])
            us7, us1 = understeer_angle(r7, t_pk, wheelbase), understeer_angle(r1, t_pk, wheelbase)
            r_fell = np.abs(r7["r"]).max() < np.abs(r1["r"]).max()
            ay_sign = np.sign(np.interp(t_pk, r1["t"], r1["ay"]))
            sides = f7.get("contact_sides", [0] * len(f7["contact_times_s"]))
            near = [s for (a, b), s in zip(f7["contact_times_s"], sides)
                    if b < tf - 1e-6 and a - 0.75 <= t_pk <= b + 0.75]
            inner_side = any(s == ay_sign for s in near)          # inside of the turn at the a_y peak
            meas += (f"; the passive car's a_y peaks at t = {t_max:.2f} s, in the first lane change at "
                     f"t = {t_pk:.2f} s; understeer angle δ_f − Lr/U there: "
                     f"{us7:+.2f}° with TVD, {us1:+.2f}° passive (neutral steer: 0); peak |r| "
                     f"{np.degrees(np.abs(r7['r']).max()):.1f} vs {np.degrees(np.abs(r1['r']).max()):.1f} deg/s; "
                     f"a contact on the inner bound within 0.75 s of that instant: {'yes' if inner_side else 'no'}")
            marg += f"; understeer {us7 - us1:+.2f}°"
            parts += [us7 > us1, r_fell, inner_side]
        ok = all(parts)
        return verdict(ok, fell), meas, marg
    add("4", "4. Fig. 7 (roll minimisation, TVD): understeer near the a_y peak (t ≈ 2 s), touches the inner "
        "bound; r, a_y and roll fall against the passive car; worse tracking",
        "the TVD generates understeer around the instant of maximum lateral acceleration (t=2s; Fig. 7) and "
        "forces the vehicle to touch the inner trajectory bound. This results in reduction of the yaw rate r, "
        "the lateral acceleration a_y, and finally the roll angle φ when compared to the passive vehicle",
        "against the passive car: peak roll, a_y and r lower, RMS error higher; understeer angle δ_f − Lr/U "
        "(0 for neutral steer) larger with the TVD over ±0.25 s around the passive car's a_y peak in the first "
        "lane change (1–3 s, the paper's t = 2 s), and a contact with the bound on the inside of the turn "
        "within 0.75 s of it (contacts at the end of the run do not count)",
        "±0.25 s; 1–3 s; 0.75 s", BOOK, j4)

    # 5. Fig. 8
    def j5(c, chain):
        p, f7, f6 = c["passive_mu1"], c["fig7"], c["fig6"]
        order = p["peak_roll_deg"] > f7["peak_roll_deg"] > f6["peak_roll_deg"]
        meas = f"peak roll {p['peak_roll_deg']:.2f} / {f7['peak_roll_deg']:.2f} / {f6['peak_roll_deg']:.2f}°"
        marg = f"{min(p['peak_roll_deg'] - f7['peak_roll_deg'], f7['peak_roll_deg'] - f6['peak_roll_deg']):+.2f}°"
        return verdict(order, f7["peak_roll_deg"] < p["peak_roll_deg"]), meas, marg
    add("5", "5. Fig. 8: roll falls from the passive car to the TVD to the roll-minimising driver",
        "The comparative results from Figs. 6 and 7, including passive vehicle response, are shown in Fig. 8",
        "peak roll: passive > TVD (Fig. 7) > ideal driver (Fig. 6)", "strict order", BOOK, j5)

    # 6. iteration counts (the budgeted runs only)
    cv = results["convergence"]
    gd, fig1, oth = cv["gd_constant"], cv["dy_fig1"], cv["dy_beta_other"]
    gd_hit = gd["iterations_to_dy400"]
    dy_hit = fig1["iterations_to_dy400"] or M
    ratio = (gd_hit / dy_hit) if gd_hit else None
    txt = (f"target: DY's cost after M = {M} (β_max = {fig1['beta_max']}), J = {cv['target_cost_dy_at_M']:.4g}; "
           f"GD (constant η = {gd['eta']:.3g}) "
           + (f"reached it in {gd_hit} iterations (×{ratio:.1f})" if gd_hit else
              f"did not reach it in {gd['n_iter']} iterations (final J {gd['final_cost']:.4g})")
           + f"; DY with β_max = {oth['beta_max']}: final J {oth['final_cost']:.4g} after M")
    many = (gd_hit is None and gd["n_iter"] >= 10 * dy_hit) or (ratio is not None and ratio >= 8)
    b_lo, b_hi = sorted([(fig1["beta_max"], cv["target_cost_dy_at_M"]), (oth["beta_max"], oth["final_cost"])])
    faster_big_beta = b_hi[1] < b_lo[1]
    v6 = verdict(many and faster_big_beta, many or (ratio is not None and ratio >= 3))
    rows.append({"id": "6", "claim": "6. Dai–Yuan CG needs about 10× fewer iterations than the plain gradient; "
                 "β_max around 1.2 speeds convergence",
                 "quote": "The number of iterations of the Dai-Yuan conjugate gradient algorithm is M=400, while the "
                 "standard gradient algorithm (with η = const.) required M = 4000 iterations for the same level of "
                 "accuracy",
                 "test": "plain gradient (best constant rate) needs ≥ 8× DY's iterations to DY's cost at M, or does "
                 "not reach it in 10 M; the larger cap ends lower after M",
                 "threshold": "×8", "origin": BOOK, "measured": txt,
                 "margin": (f"×{ratio:.1f} against ×8" if ratio else f"not reached in {gd['n_iter']} (≥ {10 * dy_hit})"),
                 "verdict": v6, "verdict_other": "–", "measured_other": "", "judged_on": f"budgeted runs (M = {M})",
                 "other_on": "–"})

    # 7. Adams order on test problems
    ao = results["adams_order"]

    def falls(a):
        e = [a["error"][k] for k in sorted(a["error"], key=int)]
        return all(b < a_ for a_, b in zip(e, e[1:]))

    def summary(res):       # short: the errors themselves are the table of chapter 7, Sec. 7.6
        parts = []
        for key, name in (("lq", "LQ"), ("parallel_reactions", "reactions")):
            a = res[key]
            ks = sorted(a["error"], key=int)
            e = [a["error"][k] for k in ks]
            parts.append(f"{name}: error {e[0]:.1e} (k = {ks[0]}) → {e[-1]:.1e} (k = {ks[-1]}), "
                         + ("falling" if falls(a) else "not monotone")
                         + (f", unbounded for k = {', '.join(map(str, sorted(a['unbounded'])))}" if a["unbounded"] else ""))
        return "; ".join(parts)

    paper = ao["adams"]
    txt = "paper's cost rule: " + summary(paper)
    if "gregory" in ao:
        txt += "; non-negative cost weights: " + summary(ao["gregory"])
    whole = any(not r["lq"]["unbounded"] and not r["parallel_reactions"]["unbounded"]
                and falls(r["lq"]) and falls(r["parallel_reactions"]) for r in ao.values())
    rows.append({"id": "7", "claim": "7. Higher-order Adams methods give more accurate optima at the same step",
                 "quote": "The optimization accuracy can generally be improved by using higher-order Adams numerical "
                 "integration schemes instead of the basic Euler method",
                 "test": "the error of the discrete optimum falls with k = 1…6 on both test problems, every order bounded",
                 "threshold": "monotone", "origin": BOOK, "measured": txt,
                 "margin": f"orders with a bounded optimum (paper's rule): LQ {len(paper['lq']['error'])}, reactions "
                 f"{len(paper['parallel_reactions']['error'])} of 6",
                 "verdict": verdict(whole, falls(paper["lq"]) or falls(paper["parallel_reactions"])),
                 "verdict_other": "–", "measured_other": "", "judged_on": "LQ and parallel reactions, converged",
                 "other_on": "–"})

    # 8-11: judged on the runs of bptt.study.paper.claim_runs (claims.json), if given
    rows += claim_run_rows(claim_runs, results, {"2a": j2a, "2b": j2b, "2c": j2c, "2d": j2d})
    return rows


#: thresholds of claims 8-11, written down before their runs were made
BEFORE = "fixed before the runs of bptt.study.paper.claim_runs were made (the book's reading of the paper's words)"
ADAMS_J_REL = 0.01          # claim 8: a "notable" fall of the re-simulated cost
ADAMS_DY_M = 0.05           # claim 8: a "notable" change of the re-simulated path, peak |dY|
SPEED_BAND = (3.0, 5.0)     # claim 10: "about four times", +-25 %
SPEED_FASTER = 1.5          # claim 10: 'partly' if the 7-DOF run is still this much faster
CG_REACH = 0.01             # claim 11: "fastest" = first to within 1 % of the best cost of all

_PAPER_ROWS = (
    ("8", "8. Higher Adams orders gave no notable improvement on the vehicle",
     "the simple first-order Adams method is used, because the higher-order Adams methods have not given "
     "notable improvements for the particular example",
     "vehicle runs with k ≥ 2; chapter 5 finds the car's wheel-spin eigenvalues outside the stability "
     "intervals of k ≥ 2 at τ = 3 ms, so such runs need a smaller step"),
    ("9", "9. Qualitatively similar results at lower μ",
     "Qualitatively similar results to those in Figs. 2-5 have been obtained for lower μ values, as well",
     "runs of Figs. 2–5 at μ < 0.6"),
    ("10", "10. The 7-DOF model makes the run about four times faster",
     "it can be reduced by four times if the simplified 7 DOF vehicle dynamics model [5] is used",
     "a timed optimisation with bptt.vehicle.rhs7 against rhs10"),
    ("11", "11. Dai–Yuan is the fastest CG formula on the vehicle",
     "A comparison of these methods on the vehicle dynamics control example [25] have pointed that the "
     "following Dai-Yuan approach gives the fastest convergence",
     "vehicle runs with the other CG formulas"),
)


def adams_verdict(runs, base_key):
    """Claim 8 on the ``runs`` of ``claims.json["adams_vehicle"]`` against the k = 1 run
    ``base_key``: ``(verdict, largest relative fall of the re-simulated J, largest peak
    |dY| of the re-simulated path)`` over the runs with k >= 2."""
    base = runs[base_key]
    hi = [r for r in runs.values() if r["order"] >= 2]
    fall = max((base["fine_cost"] - r["fine_cost"]) / abs(base["fine_cost"]) for r in hi)
    key = ("fine_peak_dY_vs_k1_same_step_m" if all(r["N"] == base["N"] for r in hi)
           else "fine_peak_dY_vs_k1_paper_step_m")
    dY = max(r[key] for r in hi)
    better_J, other_path = fall > ADAMS_J_REL, dY > ADAMS_DY_M
    return (verdict(not better_J and not other_path, not better_J), fall, dY)


def speed_verdict(ratio):
    """Claim 10 from the ratio of median times 10-DOF / 7-DOF."""
    lo, hi = SPEED_BAND
    return verdict(lo <= ratio <= hi, ratio >= SPEED_FASTER)


def cg_reach(case_runs, reach=CG_REACH):
    """Per CG formula: ``(iterations, seconds)`` to a cost within ``reach`` of the best cost any
    formula reached (``None``: never), and that best cost."""
    best = min(min(r["cost"]) for r in case_runs.values())
    target = best + reach * abs(best)
    out = {}
    for m, r in case_runs.items():
        J = np.minimum.accumulate(np.asarray(r["cost"], float))
        hit = np.flatnonzero(J <= target)
        out[m] = (int(hit[0]), float(r["time"][hit[0]])) if hit.size else (None, None)
    return out, best


def cg_verdict(cases, method="dai-yuan"):
    """Claim 11: ``method`` is fastest on a (case, measure) if no other formula reaches the
    target in fewer iterations (seconds); returns ``(verdict, {(case, measure): fastest?})``."""
    wins = {}
    for case, runs in cases.items():
        reach, _ = cg_reach(runs)
        for j, measure in enumerate(("iterations", "time")):
            val = {m: (np.inf if v[j] is None else v[j]) for m, v in reach.items()}
            wins[(case, measure)] = bool(np.isfinite(val[method]) and
                                         val[method] <= min(v for m, v in val.items() if m != method))
    return verdict(all(wins.values()), any(wins.values())), wins


def _rank(chain):
    return sorted(("fig2", "fig3", "fig4", "fig5"), key=lambda n: chain[n]["rms_ey_m"])


def claim_run_rows(data, results, judges) -> list:
    """Rows of claims 8–11 from ``data`` (``claims.json``; None: "not tested")."""
    data = data or {}
    rows = []

    def row(i, test, threshold, measured, margin, v, v_other="–", m_other="", on="–", other_on="–",
            origin=BEFORE):
        cid, claim, quote, need = _PAPER_ROWS[i]
        return {"id": cid, "claim": claim, "quote": quote, "test": test, "threshold": threshold,
                "origin": origin, "measured": measured, "margin": margin, "verdict": v,
                "verdict_other": v_other, "measured_other": m_other, "judged_on": on, "other_on": other_on}

    def untested(i):
        r = row(i, f"would need: {_PAPER_ROWS[i][3]}", "–", "no stored run", "–", NOT_TESTED, origin="–")
        return r

    a = data.get("adams_vehicle")
    if a:
        runs, st = a["runs"], a["setting"]
        small, paper_n = st["small_N"], st["paper_N"]
        same, paper_k1 = f"k1_N{small}", f"k1_N{paper_n}"
        v, fall, dY = adams_verdict({k: r for k, r in runs.items() if r["N"] == small}, same)
        vo, fall_o, dY_o = adams_verdict({**{k: r for k, r in runs.items() if r["order"] >= 2},
                                          paper_k1: runs[paper_k1]}, paper_k1)
        tau_ms = 1e3 * runs[same]["tau_s"]
        meas = ("; ".join(f"k = {r['order']}, τ = {1e3 * r['tau_s']:g} ms: J {r['cost']:.5g}, re-simulated "
                          f"{r['fine_cost']:.5g}, model error {r['model_error_Y_m']:.1e} m"
                          for r in runs.values())
                + f"; largest fall of the re-simulated J against k = 1 at τ = {tau_ms:g} ms: {100 * fall:+.2f} %, "
                  f"largest change of the path {dY:.3f} m")
        rows.append(row(0, f"the Fig. 1 problem optimised (L-BFGS-B from u = 0, the converged runs' stopping "
                           f"test) with k = 1, 2, 3 at τ = {tau_ms:g} ms (stable for k = 3) and k = 1 at 3 ms; "
                           f"each optimum re-simulated with k = {st['fine_order']} on a grid {st['fine_N'] // small}× "
                           f"finer than {tau_ms:g} ms; 'notable': the re-simulated J of k ≥ 2 more than 1 % below k = 1's, or its "
                           "path more than 0.05 m from k = 1's",
                        "1 %; 0.05 m", meas,
                        f"{100 * (ADAMS_J_REL - fall):+.2f} % of J; {ADAMS_DY_M - dY:+.3f} m", v, vo,
                        f"against k = 1 at 3 ms: fall {100 * fall_o:+.2f} %, path change {dY_o:.3f} m",
                        f"same step, τ = {tau_ms:g} ms", "k = 1 at the paper's 3 ms (the step changes too)"))
    else:
        rows.append(untested(0))

    lm = data.get("lower_mu")
    if lm:
        mu = lm["setting"]["mu"]

        def judge9(low, ref):
            alias = {**low, "passive_mu06": low["passive"]}
            sub = {k: (judges[k](alias, "")[0], judges[k](ref, "")[0]) for k in ("2a", "2b", "2c", "2d")}
            same_rank = _rank(low) == _rank(ref)
            red = {n: (low[n]["rms_ey_m"] < low["passive"]["rms_ey_m"],
                       ref[n]["rms_ey_m"] < ref["passive_mu06"]["rms_ey_m"]) for n in ("fig2", "fig3", "fig4", "fig5")}
            same_red = all(x == y for x, y in red.values())
            same_sub = all(x == y for x, y in sub.values())
            parts = (same_rank, same_red, same_sub)
            txt = (f"rank by RMS error at μ = {mu:g}: {', '.join(_rank(low))}; at 0.6: {', '.join(_rank(ref))}; "
                   "below the passive car's error: " + ", ".join(
                       f"{n} {'yes' if x else 'no'} ({'yes' if y else 'no'} at 0.6)" for n, (x, y) in red.items())
                   + "; sub-claims at μ = %g (at 0.6): " % mu + ", ".join(f"{k} {x} ({y})" for k, (x, y) in sub.items())
                   + f"; RMS error passive {low['passive']['rms_ey_m']:.3f} m, " + ", ".join(
                       f"{n} {low[n]['rms_ey_m']:.3f} m" for n in ("fig2", "fig3", "fig4", "fig5")))
            return verdict(all(parts), any(parts)), txt, f"{sum(parts)} of 3 checks"
        v, meas, marg = judge9(lm["cases"], results["cases"])
        vb, measb, _ = judge9(lm["budget"], results["budget"])
        rows.append(row(1, f"Figs. 2–5 at μ = {mu:g} with the stored chain (M Dai–Yuan iterations from u = 0, "
                           "then L-BFGS-B to the stopping test; Fig. 1 steering and path as stored), against the "
                           "stored runs at μ = 0.6: the same ranking of the four actuators by RMS error, the same "
                           "reductions against the passive car, and the same verdicts of sub-claims 2a–2d",
                        "all three the same", meas, marg, v, vb, measb, "converged runs",
                        "after the M Dai–Yuan iterations, against the stored budgeted runs (which replay the "
                        "budgeted Fig. 1 steering; these the converged one)"))
    else:
        rows.append(untested(1))

    ms = data.get("model7_speed")
    if ms:
        jf, ja = ms["jacobians"]["forward"], ms["jacobians"]["analytic"]
        st = ms["setting"]

        def txt(j):
            return (f"median of {st['repeats']} runs of {st['iterations']} iterations: 10-DOF "
                    f"{j['10dof']['median_wall_s']:.2f} s, 7-DOF {j['7dof']['median_wall_s']:.2f} s (×{j['ratio_wall']:.2f}; "
                    f"CPU ×{j['ratio_cpu']:.2f}; one gradient ×{j['ratio_gradient']:.2f})")
        rows.append(row(2, "the Fig. 2 case (ARS + TVD, μ = 0.6) by the same number of Dai–Yuan iterations from "
                           "u = 0 with rhs10 and with rhs7, one thread, medians of ≥ 5 timed runs; ratio of the "
                           "median wall times in [3, 5] ('about four'); 'partly' if ≥ 1.5",
                        "[3, 5]; 1.5", "forward differences (the paper's): " + txt(jf),
                        f"×{jf['ratio_wall']:.2f} against [3, 5]", speed_verdict(jf["ratio_wall"]),
                        speed_verdict(ja["ratio_wall"]), "exact Jacobians: " + txt(ja),
                        "forward-difference Jacobians (the paper's)", "exact Jacobians (the package's)"))
    else:
        rows.append(untested(2))

    cg = data.get("cg_formulas")
    if cg:
        v, wins = cg_verdict(cg["cases"])
        parts = []
        for case, runs in cg["cases"].items():
            reach, best = cg_reach(runs)
            parts.append(f"{case} (best J {best:.5g}): " + ", ".join(
                f"{m} " + ("never" if it is None else f"{it} it. / {sec:.1f} s") for m, (it, sec) in reach.items()))
        meas = "; ".join(parts) + "; Dai–Yuan fastest on " + ", ".join(
            f"{c} by {m}: {'yes' if w else 'no'}" for (c, m), w in wins.items())
        rows.append(row(3, f"Dai–Yuan, Fletcher–Reeves, Polak–Ribière (PR+) and Hestenes–Stiefel with SuperSAB and "
                           f"β_max = {cg['setting']['beta_max']:g}, {cg['setting']['iterations']} iterations from "
                           "u = 0 on the Fig. 1 and Fig. 2 cases; 'fastest': fewest iterations (and, separately, "
                           "seconds) to within 1 % of the best cost any formula reached",
                        "1 % of the best", meas, f"fastest on {sum(wins.values())} of {len(wins)}", v,
                        on="iterations and time, Figs. 1 and 2"))
    else:
        rows.append(untested(3))
    return rows
