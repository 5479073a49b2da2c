"""The non-negative cost quadrature (``cost_rule="gregory"``) against exact references."""
from fractions import Fraction

import numpy as np
import pytest

import bptt
from bptt import examples as ex
from bptt.adams import cost_weights, gregory_fractions, tail_weights
from bptt.study.book import fd_gradient, quadratic_hessian
from conftest import make_lq, ode_exact, test_control


def _exact_weights(k, N):
    left, right = gregory_fractions(k)
    w = [Fraction(1)] * N
    for j, x in enumerate(left):
        w[j] = x
    for i, x in enumerate(right):
        w[N - 1 - i] = x
    return w


@pytest.mark.parametrize("k", range(1, 7))
def test_weights_are_non_negative_and_exact_for_polynomials(k):
    m = len(gregory_fractions(k)[0])
    for N in (2 * m, 2 * m + 3, 50):
        w = _exact_weights(k, N)
        assert min(w) >= 0
        # exact (rational arithmetic) for t^q, q < k, on [0, N] from the samples 0..N-1
        for q in range(k):
            assert sum(wj * Fraction(j) ** q for j, wj in enumerate(w)) == Fraction(N ** (q + 1), q + 1)
        np.testing.assert_array_equal(cost_weights(k, N), [float(x) for x in w])


def test_minimal_stencil_is_classical_gregory():
    # order 2 on two samples per end: left 5/12, 13/12 (the trapezoid's end correction)
    assert gregory_fractions(2)[0] == (Fraction(5, 12), Fraction(13, 12))
    assert gregory_fractions(1) == ((Fraction(1),), (Fraction(1),))
    # the widened stencils: the minimal ones would carry negative weights for k >= 3
    assert [len(gregory_fractions(k)[0]) for k in range(2, 7)] == [2, 4, 6, 8, 11]
    assert min(tail_weights(4)) < 0


def test_quadrature_converges_at_its_order_on_exp():
    for k in range(1, 7):
        e = [abs(cost_weights(k, N) @ np.exp(np.arange(N) / N) / N - (np.e - 1.0))
             for N in (40, 80)]
        assert np.log2(e[0] / e[1]) > k - 0.3, (k, e)


@pytest.mark.parametrize("k", range(2, 7))
def test_cost_state_has_order_k(ode_problem, k):
    _, Ce = ode_exact(2.0)
    Ns = (80, 160, 320) if k <= 4 else (40, 80)
    err = [abs(bptt.discretize(ode_problem, N, order=k, cost_rule="gregory")
               .simulate(np.zeros((N, 1)), include_cost=True)[-1, 3] - Ce) for N in Ns]
    slope = -np.polyfit(np.log(Ns), np.log(err), 1)[0]
    assert slope > k - 0.3, (k, err)


def test_cost_is_weighted_sum_of_running_costs(nonlinear):
    N, k = 30, 4
    d = bptt.discretize(nonlinear, N, order=k, jacobian="central", cost_rule="gregory")
    tr = d.trajectory(test_control(N))
    J_run = d.tau * cost_weights(k, N) @ tr.fc[:N]
    np.testing.assert_allclose(tr.c[-1], J_run, rtol=1e-14)
    # the states are the plant's: the cost rule does not touch them
    ref = bptt.discretize(nonlinear, N, order=k, jacobian="central").trajectory(test_control(N))
    np.testing.assert_array_equal(tr.x, ref.x)


@pytest.mark.parametrize("k", range(1, 7))
def test_gradient_matches_central_differences(nonlinear, k):
    N = 30
    d = bptt.discretize(nonlinear, N, order=k, jacobian="central", cost_rule="gregory")
    u = test_control(N)
    g, gf = d.gradient(u), fd_gradient(d.cost, u)
    assert np.max(np.abs(g - gf)) <= 1e-6 * np.max(np.abs(gf)), k


def test_order_one_is_bitwise_the_paper_rule(nonlinear):
    u = test_control(25)
    a = bptt.discretize(nonlinear, 25, order=1, jacobian="central")
    b = bptt.discretize(nonlinear, 25, order=1, jacobian="central", cost_rule="gregory")
    assert a.cost(u) == b.cost(u)
    np.testing.assert_array_equal(a.gradient(u), b.gradient(u))


@pytest.mark.parametrize("k", (4, 5, 6))
def test_lq_problem_becomes_bounded(k):
    # the discrete LQ cost is quadratic in u: its Hessian from package gradients
    lq = make_lq()
    N = 40
    eig = {}
    for rule in ("adams", "gregory"):
        H, _ = quadratic_hessian(bptt.discretize(lq, N, order=k, jacobian="analytic", cost_rule=rule))
        eig[rule] = np.linalg.eigvalsh(H)[0]
    assert eig["adams"] < 0 < eig["gregory"]


def test_gregory_lq_optimum_is_found_and_converges():
    # bounded and convex: L-BFGS-B reaches the unique stationary point of the quadratic,
    # and the optimum tends to the continuous one (slowly: chapter 4 measures the rate)
    lq = make_lq()
    J = ex.lq_continuous_optimum(lq)
    err = []
    for N in (40, 160):
        d = bptt.discretize(lq, N, order=4, jacobian="analytic", cost_rule="gregory")
        H, g0 = quadratic_hessian(d)
        J_star = d.cost(np.linalg.solve(H, -g0)[:, None])
        r = bptt.minimize(d, np.zeros((N, 1)), method="l-bfgs-b", max_iter=500)
        assert abs(r.cost - J_star) <= 1e-8 * J_star
        err.append(abs(J_star - J))
    assert err[1] < 0.6 * err[0], err


def test_bad_cost_rule_and_short_grid_rejected(nonlinear):
    with pytest.raises(ValueError, match="cost_rule must be one of"):
        bptt.discretize(nonlinear, 20, cost_rule="simpson")
    with pytest.raises(ValueError, match=r"N must be >= 22 for the order-6 cost quadrature"):
        bptt.discretize(nonlinear, 20, order=6, cost_rule="gregory")
    d = bptt.discretize(nonlinear, 20, order=2, jacobian="central", cost_rule="gregory")
    with pytest.raises(ValueError, match="recursion"):
        d.gradient(test_control(20), method="paper")
