"""The exact BPTT gradient (Sec. III): adjoint vs finite differences, vs the paper's recursion,
and the exact cost row of the basic Jacobians (eq. (36)) from derivative callables."""
import numpy as np
import pytest
from numba import njit

import bptt
import conftest
from conftest import (NL_X0, _penalised_running, fd_gradient, make_lq, make_nonlinear, max_rel,
                      nl_dynamics, nl_jacobian, nl_jacobian_time_frozen, penalised_terminal,
                      test_control)

N_GRAD = 40


# ---------------------------------------------------------------- derivatives of the running cost
@njit(cache=True)
def nl_running_gradient(x, u, t, p):
    """[dF0/dx, dF0/du] of conftest.nl_running, derived by hand."""
    d = np.empty(5)
    d[0] = 2.0 * x[0] + 0.05 * x[2] * u[1]
    d[1] = x[1]
    d[2] = 0.2 * np.cos(t) + 0.05 * x[0] * u[1]
    d[3] = 0.2 * u[0]
    d[4] = 0.2 * u[1] + 0.05 * x[0] * x[2]
    return d


@njit(cache=True)
def nl_inequality_jacobian(x, u, t, p):
    """[dg/dx, dg/du] of conftest.nl_inequality."""
    J = np.zeros((2, 5))
    J[0, 0] = 1.0
    J[1, 3] = 1.0
    return J


@njit(cache=True)
def nl_equality_jacobian(x, u, t, p):
    """[dh/dx, dh/du] of conftest.nl_equality."""
    J = np.zeros((1, 5))
    J[0, 0] = x[1]
    J[0, 1] = x[0]
    J[0, 4] = -0.1
    return J


@njit(cache=True)
def nl_running_gradient_wrong(x, u, t, p):
    """A deliberately wrong gradient (u-part dropped): the kernels must use the callable."""
    d = nl_running_gradient(x, u, t, p)
    d[3] = 0.0
    d[4] = 0.0
    return d


#: every derivative callable of the nonlinear problem
NL_DERIVATIVES = dict(dynamics_jacobian=nl_jacobian, running_cost_gradient=nl_running_gradient,
                      inequality_jacobian=nl_inequality_jacobian,
                      equality_jacobian=nl_equality_jacobian)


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
    # (the check at build time would reject it: skipped to see what the kernels use)
    bad = bptt.discretize(make_nonlinear(dynamics_jacobian=nl_jacobian_time_frozen,
                                         check_derivatives=False), N_GRAD,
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


# ---------------------------------------------------------------- exact cost row, eq. (36)
def _central(fn, z, h=1e-6):
    """Central differences of fn(z) (scalar or vector), columns = entries of z."""
    cols = []
    for j in range(z.size):
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        cols.append((np.asarray(fn(zp)) - np.asarray(fn(zm))) / (2 * h))
    return np.stack(cols, axis=-1)


def test_derivative_callables_match_central_differences():
    r = np.random.default_rng(21)
    p = make_nonlinear().params
    for _ in range(5):
        x, u, t = r.standard_normal(3), r.standard_normal(2), float(r.random())
        z = np.concatenate([x, u])
        for fn, dfn in ((conftest.nl_running, nl_running_gradient),
                        (conftest.nl_inequality, nl_inequality_jacobian),
                        (conftest.nl_equality, nl_equality_jacobian)):
            ref = _central(lambda w, fn=fn, t=t: fn.py_func(w[:3], w[3:], t, p), z)
            np.testing.assert_allclose(dfn.py_func(x, u, t, p), ref, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("drop", [(), ("running_cost_gradient",), ("inequality_jacobian",),
                                  ("equality_jacobian",),
                                  ("running_cost_gradient", "equality_jacobian")])
def test_exact_cost_row_matches_central_differences(drop):
    """The cost row of [X U] from the derivative callables (pieces without one by central
    differences) against central differences of the penalised F of eq. (8), at points
    where inequalities are active and inactive."""
    kw = {k: v for k, v in NL_DERIVATIVES.items() if k not in drop}
    pr = make_nonlinear(**kw)
    d = bptt.discretize(pr, 12, jacobian="analytic")
    u = test_control(12, seed=31)
    X, U = d.jacobians(u)
    xs = d.simulate(u)
    active = 0
    for i in range(12):
        t = d.t[i]
        z = np.concatenate([xs[i], u[i]])
        ref = _central(lambda w, t=t: _penalised_running(pr, w[:3], w[3:], t), z)
        row = np.concatenate([X[i, 3, :3], U[i, 3]])
        np.testing.assert_allclose(row, ref, rtol=1e-7, atol=1e-7)
        active += np.sum(conftest.nl_inequality.py_func(xs[i], u[i], t, pr.params) >= 0)
    assert 0 < active < 24        # both sides of the H+ switch of eq. (10) were checked


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_adjoint_with_exact_cost_row_matches_fd(k):
    """Every derivative given: the gradient against FD of the cost and the central mode;
    the teaching recursion sees the same Jacobians (bitwise columns)."""
    d = bptt.discretize(make_nonlinear(**NL_DERIVATIVES), N_GRAD, order=k, jacobian="analytic")
    u = test_control(N_GRAD, seed=500 + k)
    G = d.gradient(u)
    assert max_rel(G, fd_gradient(d.cost, u)) <= 1e-6
    central = bptt.discretize(make_nonlinear(), N_GRAD, order=k, jacobian="central")
    assert max_rel(G, central.gradient(u)) <= 1e-7
    assert max_rel(d.gradient(u, method="paper"), G) <= 1e-10
    # the callable is what is used: a wrong one gives a wrong gradient
    bad = bptt.discretize(make_nonlinear(**dict(NL_DERIVATIVES,
                                                running_cost_gradient=nl_running_gradient_wrong,
                                                check_derivatives=False)),
                          N_GRAD, order=k, jacobian="analytic")
    assert max_rel(bad.gradient(u), G) > 1e-3


def test_derivative_callables_unused_by_finite_differences():
    """With jacobian="forward"/"central" the derivative callables change nothing (bitwise)."""
    u = test_control(N_GRAD, seed=41)
    for jac in ("forward", "central"):
        plain = bptt.discretize(make_nonlinear(), N_GRAD, order=3, jacobian=jac)
        given = bptt.discretize(make_nonlinear(**NL_DERIVATIVES), N_GRAD, order=3, jacobian=jac)
        np.testing.assert_array_equal(given.gradient(u), plain.gradient(u))


@pytest.mark.parametrize("name, base", [("running_cost_gradient", "running_cost"),
                                        ("inequality_jacobian", "inequality"),
                                        ("equality_jacobian", "equality")])
def test_derivative_without_its_function_rejected(name, base):
    with pytest.raises(ValueError, match=rf"^{name} is given but {base} is not"):
        make_nonlinear(**{name: NL_DERIVATIVES[name], base: None})


@pytest.mark.parametrize("name, bad, exc, msg", [
    ("running_cost_gradient", nl_jacobian, TypeError,
     r"^running_cost_gradient must be a numba function dF0\(x, u, t, p\) -> float64\[::1\]"),
    ("inequality_jacobian", nl_equality_jacobian, ValueError,
     r"^inequality_jacobian must return shape \(2, 5\)"),
    ("equality_jacobian", nl_inequality_jacobian, ValueError,
     r"^equality_jacobian must return shape \(1, 5\)"),
])
def test_derivative_callable_checked_when_built(name, bad, exc, msg):
    with pytest.raises(exc, match=msg):
        make_nonlinear(**{name: bad})

