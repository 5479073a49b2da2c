"""Free final time by time scaling (``bptt.free_final_time``): the scaled discrete map is the
original one on [0, T], and a minimum-time problem with a known answer."""
import numpy as np
import pytest
from numba import njit

import bptt
from conftest import make_nonlinear, nl_jacobian, test_control


@njit(cache=True)
def di_dynamics(x, u, t, p):
    out = np.empty(2)
    out[0] = x[1]
    out[1] = u[0]
    return out


@njit(cache=True)
def one(x, u, t, p):
    return 1.0


@njit(cache=True)
def rest_at_one(x, p):
    out = np.empty(2)
    out[0] = x[0] - 1.0
    out[1] = x[1]
    return out


T_BOUNDS = (1.0, 4.0)


@pytest.mark.parametrize("order", [1, 2, 4])
def test_scaled_problem_is_the_original_on_0_T(order):
    """Same controls on the same number of steps: the scaled map on [0, 1] at T is the
    original map on [0, T] (time-dependent dynamics, every penalty active), so the costs and
    control gradients agree, and dJ/dT is the derivative of the cost in tf."""
    pr = make_nonlinear(dynamics_jacobian=nl_jacobian)
    N, T = 30, 1.3
    u = test_control(N)
    ft = bptt.free_final_time(pr, T_BOUNDS, T)
    assert ft.tf == 1.0 and np.array_equal(ft.params, np.append(pr.params, T))
    d_s = bptt.discretize(ft, N, order=order, jacobian="analytic")
    d_o = bptt.discretize(pr.replace(tf=T), N, order=order, jacobian="analytic")
    J_s, G_s, dp = d_s.param_gradient(u, [pr.params.size])
    J_o, G_o = d_o.value_and_gradient(u)
    assert abs(J_s - J_o) <= 1e-12 * abs(J_o)
    assert np.max(np.abs(G_s - G_o)) <= 1e-9 * np.max(np.abs(G_o))
    h = 1e-5
    ref = (bptt.discretize(pr.replace(tf=T + h), N, order=order).cost(u)
           - bptt.discretize(pr.replace(tf=T - h), N, order=order).cost(u)) / (2 * h)
    assert abs(dp[0] - ref) <= 1e-6 * abs(ref), (dp, ref)


@pytest.mark.parametrize("order", [1, 3])
def test_minimum_time_double_integrator(order):
    """Rest to rest over a distance 1 with |u| <= 1: T* = 2, bang-bang switching at s = 1/2.
    The final conditions are penalties K_b |b|^2 (eq. (9)): the optimum of T + K_b |b|^2
    misses them by O(1/K_b), T = 2 - O(1/K_b)."""
    pr = bptt.Problem(di_dynamics, [0.0, 0.0], 1.0, 1, running_cost=one, final=rest_at_one,
                      final_weight=1e3, u_bounds=(-1.0, 1.0))
    N = 40
    ft = bptt.free_final_time(pr, T_BOUNDS, 3.0)
    disc = bptt.discretize(ft, N, order=order, jacobian="central")
    res = bptt.minimize(disc, np.zeros((N, 1)), method="l-bfgs-b", design=[0],
                        design_bounds=T_BOUNDS, max_iter=2000, gtol=1e-10)
    assert res.success, res.message
    T = res.design[0]
    assert abs(T - 2.0) < 0.01 * 2.0, (T, res.message)
    u = res.u[:, 0]
    switch = np.flatnonzero(u < 0.0)[0] / N          # first step of the braking arc
    assert abs(switch - 0.5) <= 1.0 / N + 1e-12, switch
    assert np.all(np.abs(u[np.abs(np.arange(N) / N - 0.5) > 1.5 / N]) > 0.98)   # bang-bang
    assert np.max(np.abs(res.states[-1] - [1.0, 0.0])) < 0.01


@pytest.mark.parametrize("args, err, text", [
    (((0.0, 4.0), 1.0), ValueError, "T_bounds must satisfy 0 < lo <= hi"),
    (((2.0, 1.0), 1.5), ValueError, "T_bounds must satisfy 0 < lo <= hi"),
    (((1.0,), 1.0), TypeError, "T_bounds must be a pair"),
    (((1.0, np.inf), 1.0), TypeError, "T_bounds must be a pair .* of finite floats"),
    (((1.0, 4.0), 5.0), ValueError, r"T0 must be a finite float within T_bounds = \(1, 4\)"),
    (((1.0, 4.0), "2"), ValueError, "T0 must be a finite float"),
])
def test_bad_arguments(args, err, text):
    pr = bptt.Problem(di_dynamics, [0.0, 0.0], 1.0, 1, running_cost=one, final=rest_at_one)
    with pytest.raises(err, match=text):
        bptt.free_final_time(pr, *args)


def test_time_dependent_bounds_are_refused():
    pr = bptt.Problem(di_dynamics, [0.0, 0.0], 1.0, 1, running_cost=one,
                      u_bounds=(lambda t: -1.0 - t, 1.0))
    with pytest.raises(ValueError, match="u_bounds must be constant in time"):
        bptt.free_final_time(pr, T_BOUNDS, 2.0)
    with pytest.raises(TypeError, match="problem must be a bptt.Problem"):
        bptt.free_final_time("pr", T_BOUNDS, 2.0)
