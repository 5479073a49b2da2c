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
