"""The design-space study (python -m bptt.study): engine, store, faults, errors.

One LocalCluster of 2 single-threaded workers is shared by the distributed tests;
the in-process run of the ``tiny`` grid is the reference every other run must
equal (bitwise: same machine, same code, single-threaded BLAS and numba).
"""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("xarray")

import cloudpickle  # noqa: E402

from bptt.study.map import GridError, get_grid, load, run_grid  # noqa: E402
from bptt.study.map.engine import local_cluster  # noqa: E402
from bptt.study.map.store import read_task, scan  # noqa: E402
from bptt.study.map.task import solve, spec  # noqa: E402

# the failing task body below must reach the workers by value (tests/ is no package)
cloudpickle.register_pickle_by_value(sys.modules[__name__])

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: what differs between two runs of the same task: timing and placement
VOLATILE = ("wall_s", "cpu_s", "solve_s", "worker")


def _quiet(**kw):
    kw.setdefault("progress", False)
    kw.setdefault("log", lambda *a: None)
    return kw


def assert_same(a, b):
    """Two map datasets hold bitwise the same results (timing and worker aside)."""
    assert set(a.data_vars) == set(b.data_vars)
    for k in a.data_vars:
        if k.endswith(VOLATILE):
            continue
        x, y = a[k].values, b[k].values
        assert x.shape == y.shape, k
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f"{k} differs"


@pytest.fixture(scope="module")
def client():
    from distributed import Client
    cluster = local_cluster(2)
    c = Client(cluster, set_as_default=False)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("ref"))
    s = run_grid("tiny", out, workers=0, **_quiet())
    assert (s["done"], s["failed"], s["skipped"]) == (7, 0, 0)
    return load(out)


def test_tiny_is_small_and_complete(reference):
    ds = reference
    assert ds.attrs["tasks"] == len(get_grid("tiny").tasks()) <= 8
    assert set(ds.status.values.ravel()) == {"ok"} and ds.driver_status.values[0] == "ok"
    assert float(np.nanmax(ds.wall_s.values)) <= 20.0
    # the actuators track the driver's path closer than the passive car (mu < 1)
    dlc = ds.sel(manoeuvre="dlc", speed=22.0)
    for c in ("ARS", "TVD"):
        assert np.all(dlc.rms_ey_m.sel(configuration=c) < dlc.rms_ey_m.sel(configuration="passive"))
    # the passive car is simulated, not solved; effort is zero there only
    assert np.all(np.isnan(dlc.J.sel(configuration="passive")))
    assert np.all(dlc.effort.sel(configuration="ARS") > 0)


def test_distributed_equals_inprocess(client, reference, tmp_path):
    s = run_grid("tiny", str(tmp_path), client=client, **_quiet())
    assert (s["done"], s["failed"], s["skipped"]) == (7, 0, 0)
    ds = load(str(tmp_path))
    assert_same(ds, reference)
    assert set(ds.worker.values.ravel()) <= {"0", "1"}   # LocalCluster's worker names
    # a rerun computes nothing and says so
    s2 = run_grid("tiny", str(tmp_path), client=client, **_quiet())
    assert (s2["skipped"], s2["done"]) == (7, 0)


def _cli(*args, **kw):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.Popen([sys.executable, "-m", "bptt.study", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_kill_and_resume(reference, tmp_path, sig):
    out = str(tmp_path / "study")
    p = _cli("--grid", "tiny", "--workers", "0", "--out", out, "--no-progress")
    tasks = os.path.join(out, "tasks")
    t0 = time.time()
    while time.time() - t0 < 300:
        done = [f for f in os.listdir(tasks) if f.endswith(".npz")] if os.path.isdir(tasks) else []
        if len(done) >= 3 or p.poll() is not None:
            break
        time.sleep(0.05)
    p.send_signal(sig)
    stdout, _ = p.communicate(timeout=600)   # hang guard
    if sig == signal.SIGINT:   # the client stops cleanly, says so, and exits 130
        assert p.returncode == 130 and "interrupted" in stdout, stdout
    done = [f for f in os.listdir(tasks) if f.endswith(".npz")]
    assert 3 <= len(done) < 7, f"kill came too late to test resume ({len(done)} done)"
    valid = [f for f in done if read_task(os.path.join(tasks, f)) is not None]
    assert valid == done   # committed by rename: nothing half-written under a final name
    lines = []
    s = run_grid("tiny", out, workers=0, progress=False, log=lines.append)
    assert s["skipped"] == len(done) and s["done"] == 7 - len(done) and s["invalid"] == 0
    assert f"{len(done)} skipped as already finished" in lines[-1]
    assert not [f for f in os.listdir(tasks) if f.startswith(".")]
    assert_same(load(out), reference)


def test_resumed_dependants_replay_their_own_driver(client, tmp_path):
    """Resumed with several drivers already finished (read back from their files), every
    dependant replays the steering of the driver at its own speed."""
    grid = {"name": "two-speeds", "configurations": ["passive", "TVD"], "mu": [0.6],
            "speed": [18.0, 22.0, 26.0], "manoeuvres": ["dlc"],
            "method": {"dy_iter": 2, "lbfgs_iter": 2}}
    out = str(tmp_path / "study")
    s = run_grid(grid, out, workers=0, **_quiet())
    assert (s["done"], s["failed"]) == (9, 0)
    tasks = os.path.join(out, "tasks")
    for f in os.listdir(tasks):
        if not f.startswith("driver"):
            os.remove(os.path.join(tasks, f))
    s = run_grid(grid, out, client=client, **_quiet())
    assert (s["skipped"], s["done"], s["failed"]) == (3, 6, 0)
    ds = load(out)
    for v in ds.speed.values:
        own = ds.driver_traj_delta_f.sel(speed=v).values
        for c in ds.configuration.values:
            got = ds.traj_delta_f.sel(configuration=c, speed=v, mu=0.6, manoeuvre="dlc").values
            assert np.array_equal(got, own), (str(c), float(v))
    # and the same as the uninterrupted in-process run
    ref = str(tmp_path / "ref")
    run_grid(grid, ref, workers=0, **_quiet())
    assert_same(ds, load(ref))


def test_half_written_or_corrupt_file_is_not_valid(reference, tmp_path):
    out = str(tmp_path)
    run_grid("tiny", out, workers=0, **_quiet())
    g = get_grid("tiny")
    tasks = g.tasks()
    d = os.path.join(out, "tasks")
    t_trunc, t_flip = tasks[1][0], tasks[3][0]
    with open(os.path.join(d, t_trunc + ".npz"), "r+b") as fh:
        fh.truncate(os.path.getsize(fh.name) // 2)
    with open(os.path.join(d, t_flip + ".npz"), "r+b") as fh:   # one byte of an array
        data = bytearray(fh.read())
        data[len(data) // 2] ^= 0xFF
        fh.seek(0)
        fh.write(data)
    finished, invalid = scan(out, tasks)
    assert sorted(invalid) == sorted([t_trunc, t_flip]) and len(finished) == 5
    ds = load(out)
    assert ds.attrs["missing"] == 2
    s = run_grid("tiny", out, workers=0, **_quiet())
    assert (s["invalid"], s["skipped"], s["done"]) == (2, 5, 2)
    assert_same(load(out), reference)


def test_worker_killed_mid_task(client, reference, tmp_path):
    killed = []

    def killer():
        t0 = time.time()
        while time.time() - t0 < 120 and not killed:
            busy = {w: ks for w, ks in client.processing().items()
                    if any(str(k).startswith("map-ARS") or str(k).startswith("map-TVD")
                           for k in ks)}
            if busy:
                time.sleep(0.3)   # into the solve
                w = next(iter(busy))
                pid = client.run(os.getpid, workers=[w])[w]
                os.kill(pid, signal.SIGKILL)
                killed.append((w, pid))
                return
            time.sleep(0.05)

    th = threading.Thread(target=killer)
    th.start()
    s = run_grid("tiny", str(tmp_path), client=client, **_quiet())
    th.join()
    assert killed, "no task was seen running on a worker"
    assert (s["done"], s["failed"]) == (7, 0)
    assert_same(load(str(tmp_path)), reference)
    client.wait_for_workers(2, timeout=300)  # the nanny restarted it; later tests get two


def _flaky_body(s, steer=None):
    if s["configuration"] == "TVD":
        raise RuntimeError("actuator model unavailable for this test")
    return solve(s, steer)


def test_failing_task_is_recorded_not_fatal(client, tmp_path):
    grid = {"name": "fails", "configurations": ["passive", "ARS", "TVD"], "mu": [0.6],
            "speed": [22.0], "manoeuvres": ["dlc"], "method": {"dy_iter": 5, "lbfgs_iter": 5}}
    s = run_grid(grid, str(tmp_path), client=client, body=_flaky_body, retries=1, **_quiet())
    assert (s["done"], s["failed"]) == (3, 1)
    ds = load(str(tmp_path))
    st = ds.status.sel(mu=0.6, speed=22.0, manoeuvre="dlc")
    assert list(st.values) == ["ok", "ok", "failed"]
    msg = str(ds.message.sel(configuration="TVD", mu=0.6, speed=22.0, manoeuvre="dlc").values)
    assert msg == "RuntimeError: actuator model unavailable for this test"
    assert np.isnan(float(ds.J.sel(configuration="TVD").squeeze()))
    # a finished failure is a result: the rerun does not repeat it
    assert run_grid(grid, str(tmp_path), client=client, body=_flaky_body,
                    **_quiet())["skipped"] == 4


def test_solve_failure_is_a_result():
    r = solve(spec("solve", "TVD", 0.6, 22.0, "dlc"))   # no steering given
    assert r["status"] == "failed"
    assert r["message"].startswith("ValueError: a passive or solve task needs the driver")
    assert np.isnan(r["scalars"]["J"]) and r["scalars"]["wall_s"] >= 0


@pytest.mark.parametrize("text, ext, needle", [
    ('{"configurations": ["ARS"], "mu": [0.6], "speed": [22], "manoeuvres": ["dlc"], '
     '"colour": 1}', ".json", "unknown key(s) ['colour']"),
    ("configurations: [ARS\nmu: [0.6]\n", ".yaml", "not valid YAML"),
    ('{"configurations": ["ARS"], "mu": [0.0], "speed": [22], "manoeuvres": ["dlc"]}',
     ".json", "'mu' values must lie in (0.0, 1.2]"),
    ('{"configurations": ["ABS"], "mu": [0.6], "speed": [22], "manoeuvres": ["dlc"]}',
     ".json", "'configurations' has unknown ['ABS']"),
    ('{"configurations": ["ARS"], "mu": [0.6], "speed": [22], "manoeuvres": ["dlc"], '
     '"method": {"dy_iter": -3}}', ".json", "'dy_iter' must be an integer >= 0"),
    ("[1, 2]", ".json", "a grid must be a mapping"),
])
def test_bad_grid_file_one_line_error(tmp_path, text, ext, needle):
    path = tmp_path / ("grid" + ext)
    path.write_text(text)
    with pytest.raises(GridError) as e:
        get_grid(str(path))
    assert needle in str(e.value) and "\n" not in str(e.value)
    out = tmp_path / "never"
    p = _cli("--grid", str(path), "--workers", "0", "--out", str(out))
    _, err = p.communicate(timeout=600)   # hang guard
    assert p.returncode == 2
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and needle in errors[0], err
    assert not out.exists()   # refused before any work


def test_unreachable_scheduler_one_line_error(tmp_path):
    out = tmp_path / "never"
    t0 = time.time()
    p = _cli("--grid", "tiny", "--scheduler", "tcp://127.0.0.1:9", "--out", str(out))
    _, err = p.communicate(timeout=600)   # hang guard
    assert p.returncode == 2 and time.time() - t0 < 60
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and "no dask scheduler reachable" in errors[0], err
    assert not out.exists()


def test_out_of_another_grid_refused(reference, tmp_path):
    out = str(tmp_path)
    grid = {"configurations": ["passive"], "mu": [0.6], "speed": [22.0], "manoeuvres": ["dlc"],
            "method": {"dy_iter": 2, "lbfgs_iter": 2}}
    run_grid(grid, out, workers=0, **_quiet())
    from bptt.study.map import StoreError
    with pytest.raises(StoreError, match="use another --out"):
        run_grid("tiny", out, workers=0, **_quiet())


def test_projection_schedule():
    from bptt.study.map.scale import project
    # one driver of 2 s, four dependants of 1 s: on 2 workers 2 + 2 = 4 s, on 4 workers 3 s
    deps = [("d", 1.0)] * 4
    assert project({"d": 2.0}, deps, 2)["wall_s"] == pytest.approx(4.0)
    assert project({"d": 2.0}, deps, 4)["wall_s"] == pytest.approx(3.0)
    assert project({"d": 2.0}, deps, 4)["critical_path_s"] == pytest.approx(3.0)
    # two drivers: the dependants of the quick one run while the slow one still solves
    r = project({"a": 1.0, "b": 5.0}, [("a", 1.0)] * 4 + [("b", 1.0)], 2)
    assert r["wall_s"] == pytest.approx(6.0)
    # the per-task costs bound it from below when they dominate
    assert project({"d": 0.0}, [("d", 0.0)] * 99, 512, per_task_s=0.01)["wall_s"] == \
        pytest.approx(1.0)
    assert project({"d": 0.0}, [("d", 0.0)] * 99, 512, writer_s=0.02)["wall_s"] == \
        pytest.approx(2.0)


def test_findings_count_what_the_cells_say():
    """findings() on a hand-made map: wins, mean and extreme gains, losses, and only the
    cells where every configuration finished."""
    import xarray as xr

    from bptt.study.map import figures as F
    confs = ["passive", "ARS", "TVD"]
    mu, speed = [0.5, 1.0], [20.0, 30.0]
    rms = np.array([[[1.0, 2.0], [1.0, 1.0]],          # passive
                    [[0.5, 1.0], [0.8, 1.2]],          # ARS: gains .5 .5 | .2 -.2
                    [[0.2, 1.5], [0.9, 0.5]]])         # TVD: gains .8 .25 | .1 .5
    status = np.full((3, 2, 2), "ok", dtype=object)
    status[2, 0, 1] = "failed"                          # TVD at (0.5, 30): cell dropped
    shape = (3, 2, 2, 1)
    ds = xr.Dataset({"rms_ey_m": (("configuration", "mu", "speed", "manoeuvre"),
                                  rms.reshape(shape)),
                     "peak_roll_deg": (("configuration", "mu", "speed", "manoeuvre"),
                                       np.ones(shape)),
                     "status": (("configuration", "mu", "speed", "manoeuvre"),
                                status.reshape(shape).astype(str))},
                    coords={"configuration": confs, "mu": mu, "speed": speed,
                            "manoeuvre": ["dlc"]})
    f = F.findings(ds)["dlc"]
    assert f["cells"] == 3
    assert f["wins"] == {"ARS": 1, "TVD": 2}
    assert f["mean_gain"]["ARS"] == pytest.approx((0.5 + 0.2 - 0.2) / 3)
    assert f["mean_gain"]["TVD"] == pytest.approx((0.8 + 0.1 + 0.5) / 3)
    assert f["max_gain"]["TVD"] == pytest.approx((0.8, 0.5, 20.0))
    assert f["min_gain"]["ARS"] == pytest.approx(-0.2)
    assert f["losses"] == {"ARS": 1, "TVD": 0}
    assert f["passive_merit"] == (1.0, 1.0)
