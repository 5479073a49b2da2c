"""Problem / Discretization construction, penalty formulas (8)-(9), and bad input."""
import numpy as np
import pytest
from numba import njit

import bptt
from conftest import (NL_PARAMS, NL_X0, make_nonlinear, nl_dynamics, nl_equality,
                      nl_final, nl_inequality, nl_terminal, penalised_terminal,
                      reference_cost, reference_simulate, test_control)


# ---------------------------------------------------------------- helper callables
@njit(cache=True)
def dyn_wrong_length(x, u, t, p):
    return np.zeros(x.size + 1)


@njit(cache=True)
def dyn_nan_at_x0(x, u, t, p):
    out = np.empty(x.size)
    for r in range(x.size):
        out[r] = np.sqrt(-1.0 - x[r] * x[r])
    return out


@njit(cache=True)
def dyn_nan_after_half(x, u, t, p):
    # finite at t = 0 (passes the probe), NaN for t > 0.5: sqrt of a negative number
    out = np.empty(1)
    out[0] = -x[0] + u[0] + np.sqrt(0.5 - t)
    return out


@njit(cache=True)
def dyn_scalar(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0]
    return out


@njit(cache=True)
def running_nan(x, u, t, p):
    return np.nan


@njit(cache=True)
def jac_wrong_shape(x, u, t, p):
    return np.zeros((1, 1))


def python_dynamics(x, u, t, p):
    return -x


# ---------------------------------------------------------------- construction
def test_problem_sizes_and_repr(nonlinear):
    assert (nonlinear.n_x, nonlinear.n_u) == (3, 2)
    assert (nonlinear.n_g, nonlinear.n_h, nonlinear.n_b) == (2, 1, 2)
    np.testing.assert_array_equal(nonlinear.inequality_weight, [20.0, 20.0])
    np.testing.assert_array_equal(nonlinear.equality_weight, [5.0])
    np.testing.assert_array_equal(nonlinear.final_weight, [10.0, 10.0])
    assert "n_x=3" in repr(nonlinear) and "n_g=2" in repr(nonlinear)
    d = bptt.discretize(nonlinear, 10, order=3)
    assert isinstance(d, bptt.Discretization)
    assert "N=10" in repr(d) and "order=3" in repr(d)


def test_x0_and_params_are_copied():
    """The validated x0/params must not alias the caller's arrays (else the finiteness
    check and the probe of the callables at x0 can be bypassed afterwards)."""
    x0 = NL_X0.copy()
    params = NL_PARAMS.copy()
    pr = bptt.Problem(nl_dynamics, x0, 1.0, 2, inequality=nl_inequality, params=params)
    x0[0] = np.nan
    params[0] = np.nan
    assert np.isfinite(pr.x0[0]) and np.isfinite(pr.params[0])


@pytest.mark.parametrize("k", [1, 2, 4, 6])
def test_cost_matches_independent_reference(nonlinear, k):
    N = 30
    u = test_control(N, seed=3)
    d = bptt.discretize(nonlinear, N, order=k)
    assert d.cost(u) == pytest.approx(reference_cost(nonlinear, N, k, u), rel=1e-13)


def test_every_penalty_is_active(nonlinear):
    """At the test control each term of eqs. (8)-(9) contributes, and H+ switches."""
    N = 40
    u = test_control(N)
    X = reference_simulate(nonlinear, N, 1, u)[:, :3]
    tau = nonlinear.tf / N
    g = np.array([nl_inequality.py_func(X[i], u[i], i * tau, NL_PARAMS) for i in range(N)])
    h = np.array([nl_equality.py_func(X[i], u[i], i * tau, NL_PARAMS) for i in range(N)])
    b = nl_final.py_func(X[N], NL_PARAMS)
    for j in range(2):          # each inequality is violated at some steps and slack at others
        assert np.any(g[:, j] > 0.05) and np.any(g[:, j] < -0.05)
    assert np.max(np.abs(h)) > 0.1 and np.min(np.abs(b)) > 0.05
    J = bptt.discretize(nonlinear, N).cost(u)
    for name in ("inequality_weight", "equality_weight", "final_weight"):
        J0 = bptt.discretize(make_nonlinear(**{name: 0.0}), N).cost(u)
        assert J - J0 > 0.02 * abs(J), name


def test_per_constraint_weights_and_h_plus():
    """Vector weights: only violated inequalities (g >= 0) are penalised, K_g g^2 each."""
    N = 20
    u = test_control(N)
    base = make_nonlinear(inequality_weight=0.0, equality_weight=0.0, final_weight=0.0)
    d0 = bptt.discretize(base, N)
    for w in ([3.0, 0.0], [0.0, 7.0], [3.0, 7.0]):
        pr = make_nonlinear(inequality_weight=w, equality_weight=0.0, final_weight=0.0)
        X = d0.simulate(u)
        tau = pr.tf / N
        pen = 0.0
        for i in range(N):
            gv = nl_inequality.py_func(X[i], u[i], i * tau, NL_PARAMS)
            pen += tau * np.sum(np.array(w) * gv ** 2 * (gv >= 0))
        # Euler: the penalty adds tau * sum_i K g^2 H+(g) at the (unchanged) states
        assert bptt.discretize(pr, N).cost(u) - d0.cost(u) == pytest.approx(pen, rel=1e-12)


def test_terminal_penalty_formula(nonlinear):
    N = 20
    u = test_control(N)
    d = bptt.discretize(nonlinear, N)
    X = d.simulate(u, include_cost=True)
    want = X[-1, -1] + nl_terminal.py_func(X[-1, :3], NL_PARAMS) + 10.0 * np.sum(
        nl_final.py_func(X[-1, :3], NL_PARAMS) ** 2)
    assert d.cost(u) == pytest.approx(want, rel=1e-14)
    assert penalised_terminal(nonlinear, X[-1, :3]) == pytest.approx(want - X[-1, -1], rel=1e-14)


def test_with_params_changes_cost_and_keeps_callables(nonlinear):
    N = 20
    u = test_control(N)
    other = nonlinear.with_params([0.5, 0.0])
    assert other.dynamics is nonlinear.dynamics
    np.testing.assert_array_equal(other.inequality_weight, nonlinear.inequality_weight)
    J1 = bptt.discretize(nonlinear, N).cost(u)
    J2 = bptt.discretize(other, N).cost(u)
    assert J2 == pytest.approx(reference_cost(other, N, 1, u), rel=1e-13)
    assert abs(J1 - J2) > 1e-3


def test_flat_control_is_accepted(nonlinear):
    N = 15
    u = test_control(N)
    d = bptt.discretize(nonlinear, N, order=2)
    assert d.cost(u.ravel()) == d.cost(u)


def test_problem_without_optional_parts():
    pr = bptt.Problem(dyn_scalar, [1.0], 1.0, 1)
    assert (pr.n_g, pr.n_h, pr.n_b) == (0, 0, 0)
    d = bptt.discretize(pr, 10)
    assert d.cost(np.zeros((10, 1))) == 0.0
    np.testing.assert_allclose(d.simulate(np.zeros((10, 1)))[-1], [(1 - 0.1) ** 10], rtol=1e-14)


# ---------------------------------------------------------------- bad input: Problem
@pytest.mark.parametrize("x0", [[np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0], [0.0, -np.inf, 1.0]])
def test_nonfinite_x0(x0):
    with pytest.raises(ValueError, match="x0"):
        bptt.Problem(nl_dynamics, x0, 1.0, 2)


@pytest.mark.parametrize("x0, exc", [(np.zeros((3, 1)), ValueError), ([], ValueError),
                                     ("abc", TypeError)])
def test_bad_x0_shape(x0, exc):
    with pytest.raises(exc, match="x0"):
        bptt.Problem(nl_dynamics, x0, 1.0, 2)


@pytest.mark.parametrize("tf", [0.0, -1.0, np.nan, np.inf, "1.0", None])
def test_bad_tf(tf):
    with pytest.raises(ValueError, match="tf"):
        bptt.Problem(nl_dynamics, NL_X0, tf, 2)


@pytest.mark.parametrize("n_u", [0, -1, 1.5, True, "2"])
def test_bad_n_u(n_u):
    with pytest.raises(ValueError, match="n_u"):
        bptt.Problem(nl_dynamics, NL_X0, 1.0, n_u)


def test_python_function_as_dynamics():
    with pytest.raises(TypeError, match="dynamics must be a numba @njit"):
        bptt.Problem(python_dynamics, NL_X0, 1.0, 2)


@pytest.mark.parametrize("name", ["running_cost", "terminal_cost", "inequality", "equality",
                                  "final", "dynamics_jacobian"])
def test_python_function_as_optional_callable(name):
    with pytest.raises(TypeError, match=name):
        bptt.Problem(nl_dynamics, NL_X0, 1.0, 2, **{name: python_dynamics})


def test_missing_dynamics():
    with pytest.raises(TypeError, match="dynamics"):
        bptt.Problem(None, NL_X0, 1.0, 2)


def test_dynamics_wrong_length():
    with pytest.raises(ValueError, match=r"dynamics must return an array of length 3"):
        bptt.Problem(dyn_wrong_length, NL_X0, 1.0, 2)


def test_dynamics_nan_at_x0():
    with pytest.raises(FloatingPointError, match="dynamics"):
        bptt.Problem(dyn_nan_at_x0, NL_X0, 1.0, 2)


def test_running_cost_nan_at_x0():
    with pytest.raises(FloatingPointError, match="running_cost"):
        bptt.Problem(dyn_scalar, [1.0], 1.0, 1, running_cost=running_nan)


def test_dynamics_jacobian_wrong_shape():
    with pytest.raises(ValueError, match="dynamics_jacobian"):
        bptt.Problem(dyn_scalar, [1.0], 1.0, 1, dynamics_jacobian=jac_wrong_shape)


@pytest.mark.parametrize("name, value", [("inequality_weight", [1.0, 2.0, 3.0]),
                                         ("inequality_weight", np.ones((2, 1))),
                                         ("equality_weight", [1.0, 1.0]),
                                         ("final_weight", [1.0]),
                                         ("final_weight", -1.0),
                                         ("equality_weight", np.nan),
                                         ("inequality_weight", [1.0, -2.0])])
def test_bad_weights(name, value):
    with pytest.raises(ValueError, match=name):
        make_nonlinear(**{name: value})


def test_bad_params():
    with pytest.raises(ValueError, match="params"):
        bptt.Problem(nl_dynamics, NL_X0, 1.0, 2, params=np.zeros((2, 2)))
    with pytest.raises(TypeError, match="params"):
        bptt.Problem(nl_dynamics, NL_X0, 1.0, 2, params="abc")


# ---------------------------------------------------------------- bad input: Discretization
def test_discretize_needs_problem():
    with pytest.raises(TypeError, match="problem"):
        bptt.discretize("not a problem", 10)


@pytest.mark.parametrize("N, order", [(2, 3), (0, 1), (5, 6), (-4, 1)])
def test_N_smaller_than_order(nonlinear, N, order):
    with pytest.raises(ValueError, match="N must be >= order"):
        bptt.discretize(nonlinear, N, order=order)


@pytest.mark.parametrize("N", [10.0, "10", True])
def test_N_not_integer(nonlinear, N):
    with pytest.raises(TypeError, match="N"):
        bptt.discretize(nonlinear, N)


@pytest.mark.parametrize("order, exc", [(0, ValueError), (7, ValueError), (2.0, TypeError)])
def test_discretize_bad_order(nonlinear, order, exc):
    with pytest.raises(exc, match="order"):
        bptt.discretize(nonlinear, 10, order=order)


def test_unknown_jacobian(nonlinear):
    with pytest.raises(ValueError, match="jacobian"):
        bptt.discretize(nonlinear, 10, jacobian="backward")


def test_analytic_jacobian_needs_callable(nonlinear):
    with pytest.raises(ValueError, match="dynamics_jacobian"):
        bptt.discretize(nonlinear, 10, jacobian="analytic")


@pytest.mark.parametrize("shape", [(10, 1), (9, 2), (2, 10), (10, 2, 1), (21,)])
@pytest.mark.parametrize("what", ["cost", "simulate", "gradient", "costate"])
def test_wrong_u_shape(nonlinear, shape, what):
    d = bptt.discretize(nonlinear, 10)
    with pytest.raises(ValueError, match=r"u must have shape \(N, n_u\) = \(10, 2\)"):
        getattr(d, what)(np.zeros(shape))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("what", ["cost", "gradient"])
def test_nonfinite_u(nonlinear, bad, what):
    d = bptt.discretize(nonlinear, 10)
    u = np.zeros((10, 2))
    u[4, 1] = bad
    with pytest.raises(ValueError, match="u must be finite"):
        getattr(d, what)(u)


def test_u_not_numeric(nonlinear):
    d = bptt.discretize(nonlinear, 10)
    with pytest.raises(TypeError, match="u must be a float array"):
        d.cost([["a", "b"]] * 10)


def test_unknown_gradient_method(nonlinear):
    d = bptt.discretize(nonlinear, 10)
    with pytest.raises(ValueError, match="method"):
        d.gradient(np.zeros((10, 2)), method="backprop")


@pytest.mark.parametrize("order", [1, 3])
def test_nan_mid_trajectory_raises_nonfinite(order):
    pr = bptt.Problem(dyn_nan_after_half, [0.0], 1.0, 1)
    d = bptt.discretize(pr, 20, order=order)
    u = np.zeros((20, 1))
    with pytest.raises(bptt.NonFiniteError, match="step"):
        d.cost(u)
    with pytest.raises(bptt.NonFiniteError):
        d.gradient(u)
    assert issubclass(bptt.NonFiniteError, FloatingPointError)
    # a problem that stays finite afterwards still works on the same object
    ok = bptt.discretize(bptt.Problem(dyn_nan_after_half, [0.0], 0.4, 1), 20, order=order)
    assert np.isfinite(ok.cost(u))
