"""The study of every Sec. V case by the Riccati sweeps (bptt.study.paper.second_order): what it
records, how a new lowest cost enters best_known.json, and its command line."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bptt.study.paper import second_order as SO

RESULTS = Path(__file__).resolve().parent.parent / "results"


def _best_file():
    return {"runs": {}, "cases": {"fig2": {"start_cost": 0.2, "best_cost": 0.12, "by": "a",
                                           "tries": {"a": 0.12, "b": 0.13}}}}


def _rows(cost):
    return {"cases": {"fig2": {"runs": {
        "ilqr_box": {"cost_paper_problem": cost + 0.1},
        "ddp_box": {"cost_paper_problem": cost}}}}}


def test_a_lower_cost_becomes_the_best_and_replaces_the_studys_earlier_try():
    best = _best_file()
    assert SO._new_bests(best, _rows(0.11))
    c = best["cases"]["fig2"]
    label = SO.TRY_PREFIX + "ddp_box"
    assert c["best_cost"] == 0.11 and c["by"] == label
    assert c["tries"] == {"a": 0.12, "b": 0.13, label: 0.11}
    assert not SO._new_bests(best, _rows(0.11))          # nothing new
    # a later run of the study that ends higher: its try replaces the earlier one, and the
    # best goes back to the other tries
    assert SO._new_bests(best, _rows(0.125))
    c = best["cases"]["fig2"]
    assert c["best_cost"] == 0.12 and c["by"] == "a" and c["tries"][label] == 0.125
    assert sum(k.startswith(SO.TRY_PREFIX) for k in c["tries"]) == 1


@pytest.fixture(scope="module")
def short_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("so") / "results"
    shutil.copytree(RESULTS, out, ignore=shutil.ignore_patterns("map"))
    before = json.loads((out / "best_known.json").read_text())
    rows = SO.study(str(out), budget=0.3, run_for=0.6, cases=["fig2"],
                    runs=["ilqr_box", "fddp_fig1"], log=lambda *a: None)
    return out, before, rows


def test_short_study_records_honest_traces(short_study):
    out, before, rows = short_study
    assert json.loads((out / "second_order.json").read_text()) == rows
    r = rows["cases"]["fig2"]
    others = {k: v for k, v in before["cases"]["fig2"]["tries"].items()
              if not k.startswith(SO.TRY_PREFIX)}
    assert r["best_known"] == min(others.values())
    il = r["runs"]["ilqr_box"]
    # iLQR accepts only decreasing steps: the traced true costs fall, and the cost read off
    # at the budget is at or above the final one
    assert np.all(np.diff(il["trace_cost"]) < 0)
    assert il["cost_at_budget"] >= il["cost"] == il["trace_cost"][-1]
    # inside the limits the bounded problem's cost is the paper's (penalty) problem's
    for run in r["runs"].values():
        assert abs(run["cost_paper_problem"] - run["cost"]) <= 1e-13 * run["cost"]
        assert run["status"] == "callback" or run["wall_time_s"] < 0.6 + run["warm_start_s"]
    fd = r["runs"]["fddp_fig1"]
    assert fd["warm_start_s"] > 0 and fd["trace_t"][0] >= fd["warm_start_s"]


def test_short_study_keeps_the_best_known_consistent(short_study):
    out, before, rows = short_study
    after = json.loads((out / "best_known.json").read_text())
    c = after["cases"]["fig2"]
    lowest = min(run["cost_paper_problem"] for run in rows["cases"]["fig2"]["runs"].values())
    assert c["best_cost"] == min(c["tries"].values())
    assert c["by"] == min(c["tries"], key=c["tries"].get)
    assert min(v for k, v in c["tries"].items() if k.startswith(SO.TRY_PREFIX)) == lowest
    results = json.loads((out / "results.json").read_text())
    assert results["cases"]["fig2"]["best_known_cost"] == c["best_cost"]
    # the other cases' entries are untouched
    for name in before["cases"]:
        if name != "fig2":
            assert after["cases"][name] == before["cases"][name]


@pytest.mark.parametrize("args, word", [
    (["--budget", "5", "--run-for", "2"], "budget"),
    (["--runs", "ilqr_box,bfgs"], "bfgs"),
    (["--cases", "fig9"], "fig9"),
])
def test_cli_errors_are_one_line_before_any_work(tmp_path, args, word):
    out = tmp_path / "results"
    shutil.copytree(RESULTS, out, ignore=shutil.ignore_patterns("map"))
    files = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    r = subprocess.run([sys.executable, "-m", "bptt.study.paper.second_order", "--out", str(out),
                        *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert word in r.stderr.strip().splitlines()[-1]
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == files


def test_bad_budget_and_first_run():
    with pytest.raises(ValueError, match="need 0 < budget <= run_for"):
        SO.study(str(RESULTS), budget=3.0, run_for=1.0)
    with pytest.raises(ValueError, match="must start from u = 0"):
        SO.study(str(RESULTS), budget=0.1, run_for=0.1, runs=["fddp_fig1"], cases=["fig2"])


def test_runs_table_is_consistent():
    assert list(SO.RUNS)[0] == "ilqr_box" and SO.RUNS["ilqr_box"].start == "zero"
    for run in SO.RUNS.values():
        assert run.limits in ("penalty", "box") and run.start in ("zero", "fig1")
        assert (run.method == "fddp") == bool(run.options())


def test_gaps_and_table_read_the_traces_against_the_given_best():
    rows = {"setting": {"runs": {"ilqr_box": "x", "ddp_box": "y"}, "budget_s": 1.0,
                        "run_for_s": 2.0},
            "cases": {"fig2": {"runs": {
                "ilqr_box": {"trace_t": [0.5, 1.5], "trace_cost": [3.0, 2.02],
                             "cost_at_budget": 3.0, "cost": 2.02, "n_iter": 2,
                             "status": "callback"},
                "ddp_box": {"trace_t": [0.4, 0.9], "trace_cost": [2.5, 2.0],
                            "cost_at_budget": 2.0, "cost": 2.0, "n_iter": 2,
                            "status": "converged"}}}}}
    g = SO.gaps(rows, {"fig2": 2.0})["fig2"]
    assert g["ilqr_box"]["at_budget"] == 0.5 and abs(g["ilqr_box"]["end"] - 0.01) < 1e-15
    assert g["ilqr_box"]["t_within"] is None          # 1 % above: never within 0.5 %
    assert g["ddp_box"]["t_within"] == 0.9 and g["ddp_box"]["end"] == 0.0
    t = SO.table(rows, {"fig2": 2.0})
    assert "| fig2 | 2 | 50 % · never · 1.00 % | 0.000 % · 0.9 s · 0.000 % |" in t
