"""The study layer's results store and command lines: atomic commits, refusals, resuming,
and one-line CLI errors before any work."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bptt.study import store
from bptt.study.case import CASES, Case

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = ["--iterations", "2", "--gd-iterations", "2", "--max-converge", "2", "--no-progress"]


def _contents(path):
    st = store.open_store(path)
    return {n: open(st.file(n), "rb").read() for n in st.files}


def test_commit_interrupted_at_every_step_leaves_old_or_new(tmp_path, monkeypatch):
    """Interrupt a commit at each of its file-system steps in turn: afterwards the store
    opens and holds exactly the old files or exactly the new ones, never a mix."""
    d = tmp_path / "r"
    st = store.Store(d, create=True)
    old = {"results.json": b'{"a": 1}', "trajectories.npz": b"x" * 5000, "gone.png": b"g"}
    st.commit(old)
    new = {"results.json": b'{"a": 2}', "trajectories.npz": b"y" * 7000, "fig1.png": b"f"}
    outcomes = set()
    for k in range(200):
        calls = [0]

        def trap(fn):
            def wrapped(*a, **kw):
                calls[0] += 1
                if calls[0] == k + 1:
                    raise KeyboardInterrupt
                return fn(*a, **kw)
            return wrapped

        real = {n: getattr(os, n) for n in ("replace", "unlink", "fsync")}
        for n, fn in real.items():
            monkeypatch.setattr(os, n, trap(fn))
        try:
            store.Store(d).commit(new, remove=["gone.png"])
            finished = True
        except KeyboardInterrupt:
            finished = False
        for n, fn in real.items():
            monkeypatch.setattr(os, n, fn)
        got = _contents(d)
        assert got in (old, new), (k, sorted(got))
        assert not [f for f in os.listdir(d) if f.startswith(".tmp-") or f.endswith(".pending")]
        outcomes.add("new" if got == new else "old")
        # back to the old output for the next interruption point
        store.Store(d).commit(old, remove=["fig1.png"])
        assert _contents(d) == old
        if finished:
            break
    assert finished and k > 5 and outcomes == {"old", "new"}, (k, outcomes)


def test_refusals(tmp_path):
    d = tmp_path / "old"
    d.mkdir()
    (d / "results.json").write_text("{}")
    with pytest.raises(store.StoreError, match="no manifest.json"):
        store.load(d)
    with pytest.raises(store.StoreError, match="no manifest.json"):
        store.Store(d, create=True)
    st = store.adopt(d)
    assert st.read_json("results.json") == {}
    man = json.loads((d / "manifest.json").read_text())
    (d / "manifest.json").write_text(json.dumps({**man, "schema": "bptt.study.store/0"}))
    with pytest.raises(store.StoreError, match="schema"):
        store.open_store(d)
    (d / "manifest.json").write_text(json.dumps(man))
    (d / "results.json").write_text('{"edited": 1}')
    with pytest.raises(store.StoreError, match="does not match"):
        store.read_json(d, "results.json")
    with pytest.raises(store.StoreError, match="not a directory"):
        store.open_store(tmp_path / "nothing")
    with pytest.raises(ValueError, match="plain file names"):
        store.open_store(d).commit({"../x": b""})


def test_checkpoints_keyed_by_settings(tmp_path):
    st = store.Store(tmp_path / "r", create=True)
    cp = store.Checkpoints(st, {"iterations": 2})
    cp.put("budget_fig1", {"history": np.arange(3.0)}, {"final_cost": 0.1})
    arrays, meta = store.Checkpoints(st, {"iterations": 2}).get("budget_fig1")
    assert np.array_equal(arrays["history"], np.arange(3.0)) and meta == {"final_cost": 0.1}
    assert store.Checkpoints(st, {"iterations": 3}).get("budget_fig1") is None


def test_the_published_results_are_a_complete_store():
    st = store.open_store(os.path.join(ROOT, "results"))
    for name in st.files:
        st.file(name)                       # size and checksum as listed
    results, recs = store.load(os.path.join(ROOT, "results"))
    assert set(results["cases"]) >= set(CASES)
    assert all(n in recs for n in CASES)


def test_case_rows_are_checked():
    with pytest.raises(ValueError, match="actuators"):
        Case("x", "X", "rocket", 1.0, "tracking")
    with pytest.raises(ValueError, match="mu"):
        Case("x", "X", "driver", 2.5, "tracking")
    with pytest.raises(ValueError, match="task"):
        Case("x", "X", "driver", 1.0, "drift")
    with pytest.raises(ValueError, match="driver"):
        Case("x", "X", "ARS", 1.0, "tracking")                 # who steers the front?
    assert Case("x", "X", "ars + tvd", 0.6, "tracking", "fig1").actuators == "ARS+TVD"
    assert CASES["fig7"].exit is False and all(c.exit for n, c in CASES.items() if n != "fig7")
    assert [c.name for c in CASES.values() if not c.depends_on] == ["fig1", "fig6"]


def _cli(*args, timeout=600):   # a hang guard: imports and compiles on a loaded machine
    env = {**os.environ, "PYTHONPATH": ROOT}
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                       timeout=timeout, cwd=ROOT)
    return r, time.perf_counter() - t0


@pytest.mark.parametrize("args, word", [
    (["--iterations", "-1"], "--iterations"), (["--window", "0"], "--window"),
    (["--ftol", "nan"], "--ftol"), (["--out", "/proc/bptt_out"], "--out"),
])
def test_paper_cli_errors_are_one_line_before_any_work(tmp_path, args, word):
    out = tmp_path / "never"
    argv = ["-m", "bptt.paper", "--out", str(out), *args]
    r, wall = _cli(*argv)
    assert r.returncode == 2, r.stderr
    err = [line for line in r.stderr.splitlines() if "error" in line]
    assert len(err) == 1 and word in err[0] and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()


def test_best_cli_checks_cases_and_out_first(tmp_path):
    out = tmp_path / "never"
    r, _ = _cli("-m", "bptt.study.paper.best", "--out", str(out), "--cases", "fig1,fig9")
    assert r.returncode == 2 and "fig9" in r.stderr and "Traceback" not in r.stderr
    r, _ = _cli("-m", "bptt.study.paper.best", "--formulation", "--out", "/proc/bptt_out")
    assert r.returncode == 2 and "--out" in r.stderr and "Traceback" not in r.stderr
    r, _ = _cli("-m", "bptt.study.paper.best", "--out", str(out))
    assert r.returncode == 2 and "--out" in r.stderr and not out.exists()
    old = tmp_path / "old"
    old.mkdir()
    (old / "results.json").write_text("{}")
    for argv in (["-m", "bptt.paper"], ["-m", "bptt.study.paper.best"]):
        r, _ = _cli(*argv, "--out", str(old))
        assert r.returncode == 2 and "no manifest.json" in r.stderr, r.stderr


def test_sigint_mid_run_keeps_the_old_output(tmp_path):
    """A run interrupted by SIGINT leaves the previous complete output untouched and its
    finished cases in .partial/ for the rerun."""
    out = tmp_path / "r"
    st = store.Store(out, create=True)
    before = {"results.json": b'{"old": true}', "trajectories.npz": b"old"}
    st.commit(before)
    env = {**os.environ, "PYTHONPATH": ROOT}
    proc = subprocess.Popen([sys.executable, "-m", "bptt.paper", "--out", str(out),
                             "--no-figures", *TINY], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    partial = out / store.PARTIAL
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 600:
        if partial.is_dir() and len([f for f in os.listdir(partial) if f.endswith(".npz")]) >= 3:
            break
        if proc.poll() is not None:
            pytest.fail("the run ended before it could be interrupted:\n" + proc.stdout.read())
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    # a hang guard, not a timing: the interrupt lands when the run is back in Python, which
    # on a loaded machine with a cold numba cache can be minutes (compiles do not yield)
    proc.communicate(timeout=600)
    assert proc.returncode != 0
    assert _contents(out) == before
    assert len([f for f in os.listdir(partial) if f.endswith(".npz")]) >= 3


def test_rerun_resumes_finished_cases_and_equals_an_uninterrupted_run(tmp_path, monkeypatch):
    from bptt.study.paper import runner
    # claim 7's study is not what is tested here: a small stand-in keeps the runs short
    monkeypatch.setattr(runner, "adams_order_accuracy",
                        lambda: {"adams": {"lq": {"error": {"1": 0.5}}}})
    kw = dict(iterations=2, gd_iterations=2, max_converge=2, progress=False, figures=False)
    ref = runner.run(str(tmp_path / "ref"), log=lambda m: None, **kw)

    class Stop(Exception):
        pass

    seen = []

    def log(msg):
        seen.append(msg)
        if msg.startswith("[converged] Fig. 4"):
            raise Stop
    # a figure of an earlier run in the same directory: stale once new records are in
    store.Store(tmp_path / "r", create=True).commit({"fig1.png": b"earlier"})
    with pytest.raises(Stop):
        runner.run(str(tmp_path / "r"), log=log, **kw)
    assert store.open_store(tmp_path / "r").files == ["fig1.png"]   # nothing committed yet
    again = []
    res = runner.run(str(tmp_path / "r"), log=again.append, **kw)
    read_back = [m for m in again if "finished before" in m]
    assert len(read_back) == len(CASES) + 3, again              # budget chain + Figs. 1-3
    assert res["resumed_parts"][:2] == ["budget_fig1", "budget_fig2"]
    a, ra = store.load(tmp_path / "ref")
    b, rb = store.load(tmp_path / "r")
    skip = {"wall_time_s", "wall", "total_wall_time_s", "total_cpu_time_s", "resumed_parts"}

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k not in skip}
        return x
    assert strip(a) == strip(b)
    assert ra.keys() == rb.keys()
    for k in ra:
        for f in ra[k]:
            assert np.array_equal(ra[k][f], rb[k][f]), (k, f)
    assert not (tmp_path / "r" / store.PARTIAL).exists()
    assert store.open_store(tmp_path / "r").files == ["results.json", "trajectories.npz"]
    assert not (tmp_path / "r" / "fig1.png").exists()


def test_one_reach_for_positive_and_negative_costs():
    from bptt.study import book
    from bptt.study.compare import casadi as CC
    t = np.array([0.0, 1.0, 2.0, 3.0])
    # within 30 % of J_best = -2 means J <= -2 + 0.3 * 2 = -1.4 (not -2.6)
    assert book.reach([3.0, -1.5, -1.9, -2.0], t, -2.0, 0.3) == (1, 1.0)
    assert book.reach([3.0, 2.5, 2.1, 2.0], t, 2.0, 0.1) == (2, 2.0)
    assert book.reach([3.0, 2.5], t[:2], 2.0, 0.1) == (None, None)
    tr = {"cost": np.array([3.0, -1.5, -2.0]), "time": t[:3], "iteration": np.array([0, 4, 9])}
    assert CC.reach(tr, -2.0, 0.3) == (4, 1.0)       # the solver's count, same test


def test_an_interrupt_swallowed_on_the_way_stops_the_run_before_any_write(tmp_path):
    """numba swallows a KeyboardInterrupt raised while it compiles; under
    ``interrupt.sticky()`` the store still refuses the next write (commit or checkpoint),
    so the old output stays, and the record is cleared when the block ends."""
    from bptt.study import interrupt
    st = store.Store(tmp_path / "r", create=True)
    before = {"results.json": b'{"old": true}'}
    st.commit(before)
    parts = store.Checkpoints(st, {"run": 1})
    kept = sorted(os.listdir(parts.path))
    with interrupt.sticky():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)              # the handler runs here
        except KeyboardInterrupt:
            pass                         # swallowed, as by a compile
        with pytest.raises(interrupt.Interrupted):
            st.commit({"results.json": b'{"new": true}'})
        with pytest.raises(interrupt.Interrupted):
            parts.put("fig1", {"u": np.zeros(3)}, {})
    assert _contents(tmp_path / "r") == before
    assert sorted(os.listdir(parts.path)) == kept
    st.commit({"results.json": b'{"new": true}'})      # outside the block: writes again
    assert _contents(tmp_path / "r") == {"results.json": b'{"new": true}'}
