"""The feedback-tuning study on the car (``bptt.study.future.tuning``): the gain gradient
against central differences, the tuned law against the passive car on a held-out
scenario, and the classical design against the linear single-track model it comes from."""
import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from bptt import discretize, vehicle
from bptt.study.future import tuning as T

SMALL = T.Setting(tf=1.5, N=300, t0=0.1, Ts=1.2)


@pytest.mark.parametrize("act, gains", [("ARS", (-50.0, 50.0)), ("TVD", (50.0, -50.0))])
def test_gain_gradient_matches_central_differences(act, gains):
    d = T.closed_disc(SMALL, act, 0.5, 22.0, gains=gains)
    sel = list(range(d.params.size - 10, d.params.size - 8))
    assert np.allclose(d.params[sel], gains)
    u = np.zeros((SMALL.N, 2))
    J, _, g = d.param_gradient(u, sel)
    h = 1e-3
    for k, j in enumerate(sel):
        p = d.params.copy()
        p[j] += h
        Jp = d.with_params(p).cost(u)
        p[j] -= 2 * h
        fd = (Jp - d.with_params(p).cost(u)) / (2 * h)
        # the adjoint of the differenced closed-loop Jacobians: measured 1e-9 relative
        assert abs(g[k] - fd) <= 1e-6 * abs(fd), (act, k, g[k], fd)
        assert abs(fd) > 1e-3 * J   # the gains do act on the cost


def test_tuned_law_beats_the_passive_car_on_a_held_out_scenario():
    st = T.Setting(tf=2.0, N=400, t0=0.1, Ts=1.6)
    train, held = [(0.3, 20.0), (1.0, 20.0)], [(0.6, 25.0)]
    s_tr = 1.0 / T.passive_costs(st, "ARS", train)
    s_ho = 1.0 / T.passive_costs(st, "ARS", held)
    r = T.tune(st, "ARS", train, s_tr, max_iter=8)
    assert r["aggregate"] < 0.8                     # the passive car scores 1
    J = T.law_costs(st, "ARS", held, s_ho, r["gains"])[0]
    assert J < 0.7, (r, J)
    # and the law is not better than the open-loop optimum (the upper bound)
    o = T.open_loop(st, "ARS", *held[0], scale=s_ho[0], max_iter=150)
    assert o["cost"] <= J * (1 + 1e-9)


@pytest.mark.parametrize("U", [15.0, 22.5, 30.0])
def test_linear_model_matches_the_steady_gain_and_the_car(U):
    st = T.Setting()
    A, Bd, _ = T.bicycle_matrices(st, "ARS", U)
    # steady-state yaw gain against the understeer-gradient formula
    assert abs(-np.linalg.solve(A, Bd)[1] - vehicle.steady_gains(U, st.vp)[0]) \
        < 1e-12 * vehicle.steady_gains(U, st.vp)[0]


@pytest.mark.parametrize("act", ["ARS", "TVD"])
def test_actuator_column_matches_the_10dof_yaw_response(act):
    """The steady yaw rate of the 10-DOF car under a constant command on a straight road
    against the linear model's ``-(A^-1 B)[1] u`` (measured: 2 % ARS, 6 % TVD)."""
    st = T.Setting(tf=3.0, N=600, t0=0.1, Ts=1.0, ay_demand=0.0)
    A, _, B = T.bicycle_matrices(st, act, 22.5)
    d = discretize(T.scenario_problem(st, act, 1.0, 22.5), st.N, jacobian="analytic")
    u = np.zeros((st.N, 2))
    u[:, T.ACTUATORS[act]] = 0.2
    r = d.simulate(u)[-1, vehicle.IR]
    r_lin = -np.linalg.solve(A, B)[1] * 0.2
    assert np.sign(r) == np.sign(r_lin) and abs(r - r_lin) < 0.1 * abs(r_lin), (r, r_lin)


@pytest.mark.parametrize("act", ["ARS", "TVD"])
def test_classical_gains_are_the_lq_optimum_of_the_linear_model(act):
    st = T.Setting()
    kr, kb, info = T.classical_gains(st, act, 22.5)
    A, _, B = T.bicycle_matrices(st, act, 22.5)
    Q = np.diag([st.w_b, st.w_r])

    def cost_matrix(k):
        """S of int x^T (Q + k^T R k) x dt = x0^T S x0 under u = -k x (Lyapunov)."""
        Acl = A - np.outer(B, k)
        assert np.all(np.linalg.eigvals(Acl).real < 0)
        return solve_continuous_lyapunov(Acl.T, -(Q + st.R * np.outer(k, k)))
    k = np.array([kb, kr])
    S = cost_matrix(k)
    assert all(re < 0 for re, _ in info["poles"])
    rng = np.random.default_rng(0)
    for _ in range(20):
        dk = rng.normal(size=2) * 0.05 * np.abs(k)
        # a minimum: every perturbed gain costs more from every initial state
        assert np.all(np.linalg.eigvalsh(cost_matrix(k + dk) - S) > -1e-12 * np.abs(S).max())
    # and the stationarity of the cost in the gains (zero gradient) by differences
    x0 = np.array([0.02, 0.1])
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1e-4 * abs(k[j])
        g = (x0 @ cost_matrix(k + e) @ x0 - x0 @ cost_matrix(k - e) @ x0) / (2 * e[j])
        assert abs(g) * abs(k[j]) < 1e-6 * (x0 @ S @ x0)


def test_bad_actuators_named():
    with pytest.raises(ValueError, match="actuators must be one of"):
        T.scenario_problem(T.Setting(), "ALSD", 1.0, 20.0)
    with pytest.raises(ValueError, match="Setting needs"):
        T.Setting(tf=1.0, Ts=2.0)


def test_cli_tuning_branch_commits_its_files_alone(tmp_path, monkeypatch):
    """``--studies tuning`` stores future_tuning.json and .npz in one commit and runs
    nothing else (the study itself replaced by a stub: the real one takes minutes)."""
    from bptt.study import store
    from bptt.study.future import __main__ as cli
    calls = []

    def stub(**kw):
        calls.append(kw)
        return {"configurations": {}}, {"x": np.arange(3.0)}
    monkeypatch.setattr(cli.tuning, "tuning_study", stub)
    monkeypatch.setattr(cli, "minimum_time_study", lambda *a, **k: pytest.fail("ran minimum time"))
    assert cli.main(["--out", str(tmp_path), "--studies", "tuning"]) == 0
    st = store.open_store(tmp_path)
    doc = st.read_json("future_tuning.json")
    assert len(calls) == 1 and doc["wall_s"] >= 0
    assert np.array_equal(st.read_npz("future_tuning.npz")["x"], np.arange(3.0))
    with pytest.raises(SystemExit):
        cli.main(["--out", str(tmp_path), "--studies", "nonsense"])
