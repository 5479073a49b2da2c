"""The co-design study of chapter 9 (``bptt.study.future.codesign``) on a tiny grid: the
joint gradient's design entries against central differences of the cost on the vehicle,
the joint optimum against the sequential one, and the CLI's ``--studies``, which keeps
the other studies' stored files."""
import json

import numpy as np
import pytest

from bptt.study import store
from bptt.study.future import __main__ as cli
from bptt.study.future import codesign as cd

TF, N, HOLD = 1.5, 375, 25          # tau = 4 ms


def tiny_task(**kw):
    """A 1.5 s piece of the Fig. 2 task: a 3 deg steer pulse replayed, a path 1 m to the
    side of the straight line tracked (the car cannot follow it passively)."""
    t = np.linspace(0.0, TF, 501)
    delta_f = np.radians(3.0) * np.sin(np.pi * t / TF) ** 2
    ref = (t, 22.0 * t, 1.0 * np.minimum(t / 0.75, 1.0))
    return cd.Task(delta_f=delta_f, dt_f=t[1] - t[0], ref=ref, **{"N": N, "tf": TF, "hold": HOLD, **kw})


@pytest.fixture(scope="module")
def task():
    return tiny_task()


@pytest.fixture(scope="module")
def disc(task):
    return task.disc()


def test_joint_gradient_against_central_differences(task, disc):
    """The design entries of [P^T dJ/du, scale dJ/dtheta] (parameter adjoint, eq. (15)'s
    weights) and two block entries, against central differences of the joint cost."""
    jd = task.joint(disc)
    rng = np.random.default_rng(1)
    blocks = 0.3 * rng.standard_normal((jd.held.N, 2))
    w = jd.join(blocks, task.nominal * np.array([1.3, 0.7]))
    J, g = jd.value_and_gradient(w)
    assert J == pytest.approx(jd.cost(w), rel=1e-13)
    n = jd.n_u
    for j in (0, 7, n - 2, n - 1):      # two blocks, then both bars (in nominal units)
        h = 1e-5
        e = np.zeros_like(w)
        e[0, j] = h
        fd = (jd.cost(w + e) - jd.cost(w - e)) / (2 * h)
        assert abs(fd - g[0, j]) <= 1e-6 * max(abs(g[0, j]), 1e-3 * abs(J)), (j, fd, g[0, j])
    # the bars matter here: the design gradient is not zero
    assert np.all(np.abs(g[0, n - 2:]) > 1e-6 * J)


def test_scaled_design_round_trip_and_bounds(task, disc):
    jd = task.joint(disc)
    blocks = np.arange(jd.held.N * 2, dtype=float).reshape(-1, 2)
    theta = np.array([5e4, 2e4])
    b, th = jd.split(jd.join(blocks, theta))
    assert np.array_equal(b, blocks) and np.allclose(th, theta, rtol=1e-15)
    assert np.all(jd.u_lower[0, -2:] == task.bounds[0])
    assert np.all(jd.u_upper[0, -2:] == task.bounds[1])
    with pytest.raises(ValueError, match="hold must be"):
        tiny_task(hold=0)
    with pytest.raises(ValueError, match="bounds must be"):
        tiny_task(bounds=(2.0, 1.0))


def test_joint_not_worse_than_sequential(task, disc):
    """The sequential design (best bars for the passive car, then optimal control) is one
    point of the joint problem, and not a stationary one: its design sensitivity is not
    zero, so the joint solve started there must go strictly lower."""
    w0 = np.zeros((task.joint(disc).held.N, 2))
    th_p, J_p, _ = cd.passive_design(disc, task)
    # the passive optimum lowers the passive car's cost below the nominal bars'
    assert J_p < cd.with_design(disc, task.nominal).cost(np.zeros((disc.N, disc.n_u)))
    b_s, J_s, _, _ = cd.solve_controls(disc, task, th_p, w0, max_iter=100, restarts=0)
    dJ = cd.sensitivities(disc, task, th_p, b_s) * task.nominal
    lo, hi = task.bounds
    z = th_p / task.nominal
    # a design entry free to move in its downhill direction
    free = ((dJ < 0) & (z < hi)) | ((dJ > 0) & (z > lo))
    assert np.any(free & (np.abs(dJ) > 1e-4 * J_s)), (z, dJ, J_s)
    b_j, th_j, J_j, _, _ = cd.solve_joint(disc, task, b_s, theta0=th_p, max_iter=40, restarts=0)
    assert J_j < J_s * (1 - 1e-4), (J_j, J_s, th_p, th_j)
    assert np.all((th_j >= lo * task.nominal) & (th_j <= hi * task.nominal))


def _fake_store(path):
    """A store with a minimum-time result and the Fig. 1 run the co-design task replays."""
    st = store.Store(path, create=True)
    t = np.arange(2001) * 0.003
    st.commit({"future.json": store.json_bytes({"minimum_time": {"marker": 1}}),
               "trajectories.npz": store.npz_bytes({
                   "fig1/t": t, "fig1/delta_f": np.zeros_like(t),
                   "fig1_reached/t": t, "fig1_reached/X": 22.0 * t,
                   "fig1_reached/Y": np.zeros_like(t)})})
    return st


def test_cli_studies_keeps_the_other_files(tmp_path, monkeypatch):
    st = _fake_store(tmp_path)
    before = st.manifest["files"]["future.json"]
    seen = {}

    def fake_study(task, max_iter, outer_eval):
        seen["N"], seen["hold"] = task.N, task.hold
        return {"joint": {"J": 1.0}}, {"t": np.zeros(3)}

    monkeypatch.setattr(cli.cd, "study", fake_study)
    monkeypatch.setattr(cli, "run_minimum_time",
                        lambda a, ap: pytest.fail("minimum_time must not run"))
    assert cli.main(["--out", str(tmp_path), "--studies", "codesign", "--codesign-N", "400",
                     "--codesign-hold", "20"]) == 0
    st = store.open_store(tmp_path)
    assert st.manifest["files"]["future.json"] == before          # untouched
    assert st.read_json("future.json") == {"minimum_time": {"marker": 1}}
    assert st.read_json("future_codesign.json")["codesign"] == {"joint": {"J": 1.0}}
    assert "future_codesign.npz" in st and seen == {"N": 400, "hold": 20}
    with open(tmp_path / "manifest.json") as fh:
        assert set(json.load(fh)["files"]) == {"future.json", "trajectories.npz",
                                               "future_codesign.json", "future_codesign.npz"}


def test_cli_refusals(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["--out", str(tmp_path), "--studies", "nonsense"])
    assert "invalid choice" in capsys.readouterr().err
    store.Store(tmp_path, create=True)          # an empty store: no Fig. 1 to replay
    with pytest.raises(SystemExit):
        cli.main(["--out", str(tmp_path), "--studies", "codesign"])
    assert "needs the stored Sec. V runs" in capsys.readouterr().err
