"""bptt.study.compare.crocoddyl: Crocoddyl's statement of the problems is bptt's.

References: bptt's own model functions (the Euler map and stage cost of
bptt.examples) with central differences for the derivatives, the exact discrete
Riccati optimum of the LQ problem, and bptt's cost of the controls Crocoddyl
returns.
"""
import numpy as np
import pytest

from bptt import discretize, examples
from bptt.differences import fd_gradient, fd_jacobian
from bptt.study.compare import crocoddyl as K

pytestmark = pytest.mark.skipif(not K.have_crocoddyl(),
                                reason="Crocoddyl not installed (extra [compare])")


@pytest.mark.parametrize("name,N", [("lq5", 50), ("lq5", 2000), ("chain", 60), ("chain", 2000),
                                    ("parallel_reactions", 40)])
def test_same_cost_for_the_same_controls(name, N):
    for seed in (0, 1):
        Jc, Jb, rel = K.check_costs(name, N, seed=seed)
        assert np.isfinite(Jc) and rel <= 1e-13, (name, N, seed, Jc, Jb, rel)


@pytest.mark.parametrize("name", ["chain", "parallel_reactions"])
def test_python_models_are_the_euler_map_with_exact_derivatives(name):
    N = 30
    pr = K.bptt_problem(name)
    running, terminal = K._python_models(name, N)
    tau = pr.tf / N
    rng = np.random.default_rng(3)
    p = pr.params
    for i in (0, 7, N - 1):
        m = running[i]
        t = i * tau
        x = rng.standard_normal(pr.n_x) * 0.7
        u = rng.standard_normal(pr.n_u) * 3.0 + (6.0 if name == "parallel_reactions" and i else 0)
        data = m.createData()
        m.calc(data, x, u)
        m.calcDiff(data, x, u)

        def euler(x_, u_, t_, p_):
            return x_ + tau * pr.dynamics(x_, u_, t_, p_)

        assert np.max(np.abs(data.xnext - euler(x, u, t, p))) <= 1e-14 * (1 + np.max(np.abs(x)))
        J = fd_jacobian(euler, x, u, t, p)
        Fx, Fu = np.asarray(data.Fx), np.asarray(data.Fu).reshape(pr.n_x, pr.n_u)
        assert np.max(np.abs(Fx - J[:, :pr.n_x])) <= 1e-7
        assert np.max(np.abs(Fu - J[:, pr.n_x:])) <= 1e-7
        def stage(z):                   # tau F of eq. (8) from bptt's own model functions
            xz, uz = z[:pr.n_x], z[pr.n_x:]
            F = pr.running_cost(xz, uz, t, p) if pr.running_cost is not None else 0.0
            if pr.inequality is not None:
                g = np.maximum(pr.inequality(xz, uz, t, p), 0.0)
                F += float(np.sum(pr.inequality_weight * g * g))
            return tau * F
        z = np.r_[x, u]
        assert data.cost == pytest.approx(stage(z), rel=1e-14, abs=1e-300)
        g = fd_gradient(stage, z)
        assert np.max(np.abs(np.r_[data.Lx, np.ravel(data.Lu)] - g)) <= 1e-6 * (1 + np.max(np.abs(g)))
    # terminal: Phi and its derivatives
    x = rng.standard_normal(pr.n_x)
    td = terminal.createData()
    terminal.calc(td, x)
    terminal.calcDiff(td, x)
    assert td.cost == pytest.approx(pr.terminal_cost(x, p), rel=1e-15, abs=1e-15)
    g = fd_gradient(lambda z: pr.terminal_cost(z, p), x)
    assert np.max(np.abs(td.Lx - g)) <= 1e-6 * (1 + np.max(np.abs(g)))


def test_lq5_every_solver_reaches_the_exact_discrete_optimum():
    N = 400
    pr = K.bptt_problem("lq5")
    J_star = examples.lq_discrete_optimum(pr, N)
    d = discretize(pr, N, order=1)
    for s in ("ddp", "fddp"):
        tr = K.solve_crocoddyl("lq5", N, solver=s)
        assert tr["status"] == "converged" and tr["gap"] <= 1e-12
        assert abs(tr["bptt_cost"] - J_star) <= 1e-10 * J_star, (s, tr["bptt_cost"], J_star)
        # the first iteration is the Newton step
        assert abs(tr["cost"][1] - J_star) <= 1e-10 * J_star
    from bptt.ilqr import ilqr
    r = ilqr(d, np.zeros((N, 2)), max_iter=1)
    assert abs(r.cost - J_star) <= 1e-10 * J_star


def test_chain_crocoddyl_and_bptt_reach_the_same_optimum():
    N = 200
    from bptt.ilqr import ilqr
    d = discretize(K.bptt_problem("chain"), N, order=1, threads=1)
    J_b = ilqr(d, np.zeros((N, 2)), max_iter=100).cost
    for s in ("ddp", "fddp"):
        tr = K.solve_crocoddyl("chain", N, solver=s)
        assert tr["status"] == "converged" and tr["gap"] <= 1e-12
        assert abs(tr["bptt_cost"] - tr["final_cost"]) <= 1e-13 * abs(J_b)
        assert abs(tr["bptt_cost"] - J_b) <= 1e-8 * abs(J_b), (s, tr["bptt_cost"], J_b)
        assert np.all(np.diff(tr["cost"]) <= 1e-15 * abs(tr["cost"][0]))   # monotone


def test_compare_rows_are_consistent():
    rows = K.compare(("lq5",), N=200, repeats=1, out=lambda *a: None)
    assert {r["method"] for r in rows} == {"bptt ilqr", "bptt ilqr exact", "Crocoddyl DDP",
                                           "Crocoddyl FDDP"}
    J_star = examples.lq_discrete_optimum(K.bptt_problem("lq5"), 200)
    for r in rows:
        assert r["iterations"] == 1 and r["seconds"] > 0 and r["per_iteration"] == r["seconds"]
        assert abs(r["final_cost"] - J_star) <= 1e-10 * J_star
    assert "| lq5, N = 200 | Crocoddyl FDDP | 1 |" in K.markdown_table(rows)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="problem must be one of"):
        K.bptt_problem("pendulum")
    prob = K.shooting_problem("lq5", 10)
    with pytest.raises(ValueError, match='solver must be "ddp" or "fddp"'):
        K.trace_crocoddyl(prob, np.zeros((10, 2)), solver="box-ddp")


def test_profile_names_the_parts_of_an_iteration():
    prof = K.profile_iteration("lq5", N=50, repeats=1)
    assert set(prof) == {"rollout", "jacobians", "linearize", "sweep", "closed_loop", "trial"}
    assert all(np.isfinite(v) and v > 0 for v in prof.values())
    assert set(K.profile_iteration("chain", N=50, repeats=1, exact=True)) == set(prof)


def test_status_says_what_happened():
    prob = K.shooting_problem("chain", 100)
    tr = K.trace_crocoddyl(prob, np.zeros((100, 2)), "fddp", max_iter=1)
    assert tr["status"] == "max_iter" and tr["cost"].size == 2 and tr["cost"][1] < tr["cost"][0]
    tr = K.trace_crocoddyl(prob, np.zeros((100, 2)), "ddp", max_iter=100)
    assert tr["status"] == "converged" and tr["iteration"][-1] < 100
