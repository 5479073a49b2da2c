"""The exact BPTT gradient (Sec. III): adjoint vs finite differences, vs the paper's recursion."""
import numpy as np
import pytest

import bptt
from conftest import (NL_X0, _penalised_running, fd_gradient, make_lq, make_nonlinear, max_rel,
                      nl_dynamics, nl_jacobian, nl_jacobian_time_frozen, penalised_terminal,
                      test_control)

N_GRAD = 40


def _u_lq(N, seed=5):
    return 0.5 * np.random.default_rng(seed).standard_normal((N, 1))


# ---------------------------------------------------------------- adjoint vs FD of cost
@pytest.mark.parametrize("k", range(1, 7))
def test_adjoint_central_matches_fd(nonlinear, k):
    u = test_control(N_GRAD, seed=100 + k)
    d = bptt.discretize(nonlinear, N_GRAD, order=k, jacobian="central")
    G = d.gradient(u)
    assert G.shape == (N_GRAD, 2)
    ref = fd_gradient(d.cost, u)
    assert max_rel(G, ref) <= 1e-6
    # the start-up steps are where an Euler-like treatment would be wrong: check them alone
    if k > 1:
        assert np.max(np.abs(G[:k] - ref[:k])) <= 1e-6 * np.max(np.abs(ref))


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_adjoint_forward_jacobian_matches_fd(nonlinear, k):
    u = test_control(N_GRAD, seed=200 + k)
    d = bptt.discretize(nonlinear, N_GRAD, order=k, jacobian="forward")
    assert max_rel(d.gradient(u), fd_gradient(d.cost, u)) <= 1e-5


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_adjoint_analytic_on_lq_matches_fd(k):
    pr = make_lq()
    N = 30
    u = _u_lq(N)
    d = bptt.discretize(pr, N, order=k, jacobian="analytic")
    ref = fd_gradient(d.cost, u)
    assert max_rel(d.gradient(u), ref) <= 1e-8
    # analytic and central-FD Jacobians give the same gradient on this linear plant
    dc = bptt.discretize(pr, N, order=k, jacobian="central")
    assert max_rel(d.gradient(u), dc.gradient(u)) <= 1e-8


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_adjoint_analytic_on_nonlinear_matches_fd(k):
    """Analytic dynamics rows at every RK4 stage point/time of the start-up, too."""
    pr = make_nonlinear(dynamics_jacobian=nl_jacobian)
    u = test_control(N_GRAD, seed=400 + k)
    d = bptt.discretize(pr, N_GRAD, order=k, jacobian="analytic")
    G = d.gradient(u)
    assert max_rel(G, fd_gradient(d.cost, u)) <= 1e-6
    assert max_rel(d.gradient(u, method="paper"), G) <= 1e-10
    # the analytic callable is really what is used: a wrong one gives a wrong gradient
    bad = bptt.discretize(make_nonlinear(dynamics_jacobian=nl_jacobian_time_frozen), N_GRAD,
                          order=k, jacobian="analytic")
    assert max_rel(bad.gradient(u), G) > 1e-3


def test_analytic_jacobian_callable_matches_fd():
    r = np.random.default_rng(9)
    for _ in range(5):
        x, u, t = r.standard_normal(3), r.standard_normal(2), float(r.random())
        z = np.concatenate([x, u])
        ref = np.empty((3, 5))
        for j in range(5):
            zp, zm = z.copy(), z.copy()
            zp[j] += 1e-6
            zm[j] -= 1e-6
            ref[:, j] = (nl_dynamics.py_func(zp[:3], zp[3:], t, None)
                         - nl_dynamics.py_func(zm[:3], zm[3:], t, None)) / 2e-6
        np.testing.assert_allclose(nl_jacobian.py_func(x, u, t, None), ref, atol=1e-8)


@pytest.mark.parametrize("k, N", [(1, 1), (2, 2), (3, 3), (4, 4), (6, 6), (3, 4), (5, 7)])
def test_adjoint_on_short_horizons(k, N):
    """N close to the order: start-up steps and the Adams history windows overlap the end."""
    pr = make_nonlinear()
    u = test_control(N, seed=N * 10 + k)
    d = bptt.discretize(pr, N, order=k, jacobian="central")
    assert max_rel(d.gradient(u), fd_gradient(d.cost, u)) <= 1e-6


def test_parallel_reactions_gradient(parallel_reactions):
    N = 50
    u = 1.0 + 3.0 * np.random.default_rng(1).random((N, 1))   # the u <= 5 bound is hit
    u[::7] = 6.0
    for k in (1, 3):
        d = bptt.discretize(parallel_reactions, N, order=k, jacobian="central")
        assert max_rel(d.gradient(u), fd_gradient(d.cost, u)) <= 1e-6


def test_value_and_gradient_consistent(nonlinear):
    u = test_control(N_GRAD)
    d = bptt.discretize(nonlinear, N_GRAD, order=3)
    J, G = d.value_and_gradient(u)
    assert J == d.cost(u)
    np.testing.assert_array_equal(G, d.gradient(u))
    np.testing.assert_array_equal(d.gradient(u.ravel()), G)


# ---------------------------------------------------------------- paper recursion vs adjoint
@pytest.mark.parametrize("jacobian", ["forward", "central"])
@pytest.mark.parametrize("k", range(1, 7))
def test_paper_recursion_equals_adjoint(nonlinear, k, jacobian):
    N = 25
    u = test_control(N, seed=300 + k)
    d = bptt.discretize(nonlinear, N, order=k, jacobian=jacobian)
    Gp = d.gradient(u, method="paper")
    Ga = d.gradient(u, method="adjoint")
    assert Gp.shape == Ga.shape == (N, 2)
    assert max_rel(Gp, Ga) <= 1e-10


@pytest.mark.parametrize("k", [1, 2, 4, 6])
def test_paper_recursion_equals_adjoint_analytic(k):
    d = bptt.discretize(make_lq(), 20, order=k, jacobian="analytic")
    u = _u_lq(20)
    assert max_rel(d.gradient(u, method="paper"), d.gradient(u)) <= 1e-10


# ---------------------------------------------------------------- costate
@pytest.mark.parametrize("k", [1, 2, 4])
def test_costate_final_row_is_dphi_dx(nonlinear, k):
    N = 30
    u = test_control(N)
    d = bptt.discretize(nonlinear, N, order=k, jacobian="central")
    lam = d.costate(u)
    assert lam.shape == (N + 1, 3)
    xN = d.simulate(u)[-1]
    ref = fd_gradient(lambda x: penalised_terminal(nonlinear, x), xN)
    np.testing.assert_allclose(lam[-1], ref, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_costate_initial_row_is_dJ_dx0(k):
    """lambda(0) = dJ/dx(0): FD over problems with perturbed x0 (independent of the adjoint)."""
    N = 30
    u = test_control(N)
    d = bptt.discretize(make_nonlinear(), N, order=k, jacobian="central")
    lam0 = d.costate(u)[0]

    def cost_x0(x0):
        base = make_nonlinear()
        pr = bptt.Problem(base.dynamics, x0, base.tf, base.n_u, base.running_cost,
                          base.terminal_cost, base.inequality, base.equality, base.final,
                          base.inequality_weight, base.equality_weight, base.final_weight,
                          base.params)
        return bptt.discretize(pr, N, order=k).cost(u)

    ref = fd_gradient(cost_x0, NL_X0)
    assert max_rel(lam0, ref) <= 1e-6


# ---------------------------------------------------------------- basic Jacobians, eq. (36)
@pytest.mark.parametrize("jacobian, tol", [("central", 1e-8), ("forward", 1e-6)])
def test_basic_jacobians_match_fd_of_user_functions(nonlinear, jacobian, tol):
    N = 12
    u = test_control(N)
    d = bptt.discretize(nonlinear, N, jacobian=jacobian)
    X, U = d.jacobians(u)
    assert X.shape == (N, 4, 4) and U.shape == (N, 4, 2)
    assert np.all(X[:, :, 3] == 0.0)               # nothing depends on the cost state
    xs = d.simulate(u)
    p = nonlinear.params
    for i in range(N):
        t = d.t[i]

        def aug(z):
            x, uu = z[:3], z[3:]
            return np.append(nl_dynamics.py_func(x, uu, t, p),
                             _penalised_running(nonlinear, x, uu, t))

        z = np.concatenate([xs[i], u[i]])
        ref = np.empty((4, 5))
        for j in range(5):
            zp, zm = z.copy(), z.copy()
            zp[j] += 1e-6
            zm[j] -= 1e-6
            ref[:, j] = (aug(zp) - aug(zm)) / 2e-6
        np.testing.assert_allclose(X[i, :, :3], ref[:, :3], rtol=tol, atol=tol * 10)
        np.testing.assert_allclose(U[i], ref[:, 3:], rtol=tol, atol=tol * 10)
