"""The claims table: its measures against exact references, and its thresholds bite."""

import copy
from pathlib import Path

import numpy as np
import pytest

from bptt.study.manoeuvres import DoubleLaneChange
from bptt.study.paper import claims as C
from bptt.study.paper import load

ROOT = Path(__file__).resolve().parent.parent
VERDICTS = {"holds", "partly", "does not", C.NOT_TESTED}
FIELDS = ("id", "claim", "quote", "test", "threshold", "origin", "measured", "margin", "verdict",
          "verdict_other", "judged_on", "other_on")


def _turn(U=20.0, L=2.7, delta=0.02, gain=1.0, n=201):
    """A steady left turn with r = gain * U delta / L (gain 1: neutral steer)."""
    t = np.linspace(0.0, 2.0, n)
    r = np.full(n, gain * U * delta / L)
    return {"t": t, "U": np.full(n, U), "r": r, "delta_f": np.full(n, delta), "ay": U * r}


def test_understeer_angle_is_zero_for_neutral_steer_and_positive_for_understeer():
    L = 2.7
    assert abs(C.understeer_angle(_turn(L=L), 1.0, L)) < 1e-12
    # a car that turns 20 % less for the same steer needs delta - L r / U = 0.2 delta more
    assert np.isclose(C.understeer_angle(_turn(L=L, gain=0.8), 1.0, L), np.degrees(0.2 * 0.02))
    assert C.understeer_angle(_turn(L=L, gain=1.2), 1.0, L) < 0          # oversteer


def test_road_error_is_the_distance_to_the_road_curve():
    man = DoubleLaneChange()
    X = np.linspace(0.0, 130.0, 500)
    rec = {"X": X, "Y": man.Y_R(X) + 0.1}
    rms, peak = C.road_error(rec, man)
    assert np.isclose(rms, 0.1) and np.isclose(peak, 0.1)


def test_corridor_band_is_a_threshold_and_the_default_is_unchanged():
    man = DoubleLaneChange()
    t = np.linspace(0.0, 6.0, 601)
    X = man.U0 * t
    Y = man.Y_R(X)
    Y[(t > 1.0) & (t < 1.2)] += 0.97 * man.Y_offset      # within 3 % of the upper bound
    rec = {"t": t, "X": X, "Y": Y, "vY": np.zeros_like(t)}
    assert C.corridor_metrics(rec, man)["corridor_contacts"] == 0
    assert C.corridor_metrics(rec, man, band=0.02)["corridor_contacts"] == 0
    m = C.corridor_metrics(rec, man, band=0.05)
    assert m["corridor_contacts"] == 1 and m["contact_sides"] == [1]


@pytest.fixture(scope="module")
def stored():
    if not (ROOT / "results" / "results.json").exists():
        pytest.skip("no stored results")
    return load(ROOT / "results")


def test_every_claim_has_its_quote_test_threshold_and_both_chains(stored):
    results, records = stored
    rows = C.claims(results, records)
    assert len({r["id"] for r in rows}) == len(rows)
    for r in rows:
        assert all(k in r for k in FIELDS), r["id"]
        assert r["verdict"] in VERDICTS and r["quote"] and r["test"], r["id"]
        if r["judged_on"] == "converged runs":
            assert r["verdict_other"] in VERDICTS, r["id"]
    # the claims whose tests need no trajectory are judged the same without them
    plain = {r["id"]: r["verdict"] for r in C.claims(results)}
    for r in rows:
        if r["id"] in ("1", "2a", "2b", "2c", "2d", "5", "6", "7"):
            assert plain[r["id"]] == r["verdict"], r["id"]


def test_the_thresholds_decide_the_verdicts(stored):
    """Move a figure of merit across its threshold and the verdict moves with it."""
    results, records = stored

    def verdicts(res):
        return {r["id"]: r["verdict"] for r in C.claims(res, records)}

    worse = copy.deepcopy(results)
    worse["cases"]["fig3"]["rms_ey_m"] = 0.3               # above claim 1's "accurate" 0.25 m
    assert verdicts(worse)["2a"] != "holds"
    good = copy.deepcopy(results)
    good["cases"]["fig3"]["rms_ey_m"] = 0.2
    good["cases"]["passive_mu06"]["rms_ey_m"] = 1.0
    assert verdicts(good)["2a"] == "holds"
    three = copy.deepcopy(results)
    c = three["cases"]
    c["fig6"]["corridor_contacts"] = 3
    c["fig6"]["rms_ey_m"] = c["fig7"]["rms_ey_m"] + 0.1
    c["fig6"]["peak_ay_g"] = 0.5 * c["passive_mu1"]["peak_ay_g"]
    c["fig6"]["peak_roll_deg"] = 0.5 * c["passive_mu1"]["peak_roll_deg"]
    assert verdicts(three)["3"] == "holds"
    c["fig6"]["rms_ey_m"] = c["fig7"]["rms_ey_m"] - 0.1  # tracking not further deteriorated than Fig. 7's
    assert verdicts(three)["3"] != "holds"


# -- claims 8-11: the judges on constructed numbers, then on the stored runs ------------
def test_speed_verdict_band():
    assert C.speed_verdict(4.0) == "holds" and C.speed_verdict(3.0) == "holds"
    assert C.speed_verdict(2.0) == "partly"
    assert C.speed_verdict(1.2) == "does not"


def _hist(costs, dt=0.1):
    return {"cost": list(costs), "time": [dt * i for i in range(len(costs))]}


def test_cg_reach_and_verdict_follow_the_definition():
    # best of all 1.0; within 1 %: <= 1.01
    runs = {"dai-yuan": _hist([5, 2, 1.005, 1.0]), "fletcher-reeves": _hist([5, 3, 1.2, 1.009, 1.0], dt=0.01),
            "polak-ribiere": _hist([5, 4, 3])}
    reach, best = C.cg_reach(runs)
    assert best == 1.0
    assert reach["dai-yuan"] == (2, 0.2) and reach["fletcher-reeves"] == (3, 0.03)
    assert reach["polak-ribiere"] == (None, None)
    v, wins = C.cg_verdict({"a": runs})
    assert wins == {("a", "iterations"): True, ("a", "time"): False} and v == "partly"
    slow = {**runs, "dai-yuan": _hist([5, 4, 3, 2, 1.0])}
    assert C.cg_verdict({"a": slow})[0] == "does not"


def _adams_runs(J, dY):
    """k = 1, 2, 3 at one step with re-simulated costs J and path changes dY"""
    return {f"k{k}_N5000": {"order": k, "N": 5000, "fine_cost": j, "fine_peak_dY_vs_k1_same_step_m": d,
                            "fine_peak_dY_vs_k1_paper_step_m": d} for k, j, d in zip((1, 2, 3), J, dY)}


def test_adams_verdict_thresholds():
    assert C.adams_verdict(_adams_runs((1.0, 0.995, 1.002), (0, 0.01, 0.02)), "k1_N5000")[0] == "holds"
    assert C.adams_verdict(_adams_runs((1.0, 0.98, 1.0), (0, 0.01, 0.02)), "k1_N5000")[0] == "does not"
    v, fall, dY = C.adams_verdict(_adams_runs((1.0, 1.0, 1.0), (0, 0.2, 0.0)), "k1_N5000")
    assert v == "partly" and fall == 0.0 and dY == 0.2


@pytest.fixture(scope="module")
def claim_runs():
    path = ROOT / "results" / "claims.json"
    if not path.exists():
        pytest.skip("no stored claims.json (python -m bptt.study.paper.claim_runs)")
    from bptt.study import store
    st = store.open_store(ROOT / "results")
    return st.read_json("claims.json"), dict(st.read_npz("claims.npz"))


def test_claims_8_to_11_are_judged_from_the_stored_runs(stored, claim_runs):
    results, records = stored
    data, _ = claim_runs
    rows = {r["id"]: r for r in C.claims(results, records, data)}
    untested = {r["id"]: r for r in C.claims(results, records)}
    for cid in ("8", "9", "10", "11"):
        assert untested[cid]["verdict"] == C.NOT_TESTED
        assert rows[cid]["verdict"] in VERDICTS - {C.NOT_TESTED}, cid
        assert rows[cid]["threshold"] != "–" and rows[cid]["origin"] == C.BEFORE, cid
    # claim 10 recomputed from the stored samples, independently of the stored ratio
    for jac, key in (("forward", "verdict"), ("analytic", "verdict_other")):
        j = data["model7_speed"]["jacobians"][jac]
        assert len(j["10dof"]["wall_s"]) >= 5 and len(j["7dof"]["wall_s"]) >= 5
        ratio = np.median(j["10dof"]["wall_s"]) / np.median(j["7dof"]["wall_s"])
        assert np.isclose(ratio, j["ratio_wall"], rtol=1e-12)
        expect = "holds" if 3.0 <= ratio <= 5.0 else ("partly" if ratio >= 1.5 else "does not")
        assert rows["10"][key] == expect
    # claim 11: Dai-Yuan fastest iff no other formula gets within 1 % of the best in fewer
    # iterations, recomputed here from the histories
    wins = []
    for case, runs in data["cg_formulas"]["cases"].items():
        best = min(min(r["cost"]) for r in runs.values())
        first = {}
        for m, r in runs.items():
            ok = [i for i, c in enumerate(r["cost"]) if c <= 1.01 * best]
            first[m] = ok[0] if ok else np.inf
        wins.append(first["dai-yuan"] <= min(v for m, v in first.items() if m != "dai-yuan"))
    assert (rows["11"]["verdict"] == "does not") == (not any(wins))
    # claim 8: the measured fall of J, recomputed
    a = data["adams_vehicle"]
    small = a["setting"]["small_N"]
    J1 = a["runs"][f"k1_N{small}"]["fine_cost"]
    fall = max((J1 - r["fine_cost"]) / J1 for r in a["runs"].values() if r["order"] >= 2 and r["N"] == small)
    assert (fall > 0.01) == (rows["8"]["verdict"] == "does not")


def test_stored_claim_runs_replay(claim_runs):
    """Short live reruns: the stored controls give the stored costs on problems rebuilt here,
    and a few iterations of a CG formula retrace the stored history."""
    import dataclasses
    from bptt.discrete import discretize
    from bptt.optimize import minimize
    from bptt.study.case import CASES, N, Setting, build
    from bptt.study.paper import claim_runs as CR
    data, arrays = claim_runs
    results, recs = load(ROOT / "results")
    s = Setting(iterations=results["setting"]["iterations"], beta_max=results["setting"]["beta_max"])
    # claim 9: Fig. 3 at the lower mu
    lm = data["lower_mu"]
    df = np.ascontiguousarray(recs["fig1"]["delta_f"][:N])
    ref = {k: recs["fig1_reached"][k] for k in ("t", "X", "Y")}
    d = dataclasses.replace(CASES["fig3"], mu=lm["setting"]["mu"]).build(s, df, ref)
    assert np.isclose(d.cost(arrays["mu/fig3/u"]), lm["cases"]["fig3"]["final_cost"], rtol=1e-9)
    # claim 8: the k = 3 optimum, its discrete and its re-simulated cost
    a = data["adams_vehicle"]
    st = a["setting"]
    key = f"k3_N{st['small_N']}"
    u = arrays[f"adams/{key}/u"]
    d3 = discretize(CR.fig1_problem(s, 6.0 / st["small_N"]), st["small_N"], order=3, jacobian="analytic")
    assert np.isclose(d3.cost(u), a["runs"][key]["cost"], rtol=1e-9)
    fine = discretize(CR.fig1_problem(s, 6.0 / st["fine_N"]), st["fine_N"], order=st["fine_order"],
                      jacobian="analytic")
    J_fine, _, _ = CR.fine_evaluation(fine, u, np.arange(N + 1) * 0.003)
    assert np.isclose(J_fine, a["runs"][key]["fine_cost"], rtol=1e-9)
    # Fig. 7 with (45): the stored controls of the final run reach the stored exit state
    e = data["fig7_exit"]
    rec = CR.exit_record(s, recs, arrays["exit/u"])
    best = e["runs"][e["best"]]
    assert abs(rec["Y"][-1] - best["final_Y_m"]) < 1e-9 and abs(rec["vY"][-1] - best["final_vy_ms"]) < 1e-9
    assert abs(e["stored"]["final_Y_m"] - results["cases"]["fig7"]["final_Y_m"]) < 1e-9
    # claim 11: 10 iterations of Fletcher-Reeves on Fig. 1 retrace the stored history
    d1 = build(s, "driver", 1.0, "tracking", None, None)
    r = minimize(d1, np.zeros((N, d1.n_u)), method="fletcher-reeves", max_iter=10,
                 beta_max=s.beta_max)
    stored = data["cg_formulas"]["cases"]["fig1"]["fletcher-reeves"]["cost"][:11]
    assert np.allclose(r.history["cost"], stored, rtol=1e-7)


def test_the_7dof_tracking_cost_is_the_10dof_cost_on_its_states():
    from bptt.study.manoeuvres import tracking_cost, tracking_cost_gradient
    from bptt.study.paper import claim_runs as CR
    from bptt.vehicle import IX, IY, N_STATES
    from bptt.vehicle.layout import J_X, J_Y, N_STATES_7
    from bptt import vehicle
    man = DoubleLaneChange()
    p = np.concatenate([vehicle.make_params(None, 6.0, 0.003, 0.6, "ARS+TVD"), man.block(6.0)])
    rng = np.random.default_rng(1)
    x7, u, t = rng.normal(size=N_STATES_7), rng.normal(size=2), 1.3
    x7[J_X] = 30.0
    x10 = np.zeros(N_STATES)
    x10[IX], x10[IY] = x7[J_X], x7[J_Y]
    assert CR.tracking_cost7(x7, u, t, p) == tracking_cost(x10, u, t, p)
    g = CR.tracking_cost7_gradient(x7, u, t, p)
    h = 1e-6
    for i in range(N_STATES_7 + 2):
        e = np.zeros(N_STATES_7 + 2)
        e[i] = h
        fd = (CR.tracking_cost7(x7 + e[:N_STATES_7], u + e[N_STATES_7:], t, p)
              - CR.tracking_cost7(x7 - e[:N_STATES_7], u - e[N_STATES_7:], t, p)) / (2 * h)
        assert abs(fd - g[i]) <= 1e-6 * max(1.0, abs(g[i])), i
    assert g[N_STATES_7:].tolist() == tracking_cost_gradient(x10, u, t, p)[N_STATES:].tolist()


def test_claim_runs_cli_refuses_bad_arguments_in_one_line_before_any_work(tmp_path):
    import subprocess
    import sys
    out = tmp_path / "never"
    for args, word in ((["--parts", "adams,foo"], "foo"), (["--mu", "2"], "--mu"),
                       (["--out", str(out)], "--out")):
        argv = [sys.executable, "-m", "bptt.study.paper.claim_runs"] + (
            args if args[0] == "--out" else ["--out", str(out), *args])
        r = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=120)
        err = [line for line in r.stderr.splitlines() if "error" in line]
        assert r.returncode == 2 and len(err) == 1 and word in err[0], r.stderr
        assert "Traceback" not in r.stderr and not out.exists()
