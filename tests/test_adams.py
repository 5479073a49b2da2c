"""Adams–Bashforth coefficients, order of accuracy and the extended state form (Sec. II.C)."""
from fractions import Fraction

import numpy as np
import pytest

import bptt
from bptt.adams import (adams_bashforth_coefficients, adams_bashforth_fractions,
                        extended_jacobians, extended_state, extended_step)
from conftest import (AB_TABLE, ODE_X0, ode_exact, reference_simulate, test_control)


# ---------------------------------------------------------------- coefficients
@pytest.mark.parametrize("k", range(1, 7))
def test_fractions_equal_textbook_table(k):
    got = adams_bashforth_fractions(k)
    assert all(isinstance(c, Fraction) for c in got)
    assert tuple(got) == tuple(AB_TABLE[k])


@pytest.mark.parametrize("k", range(1, 7))
def test_coefficients_sum_to_one_and_match_floats(k):
    a = adams_bashforth_coefficients(k)
    assert a.dtype == np.float64 and a.shape == (k,)
    assert sum(adams_bashforth_fractions(k)) == 1
    np.testing.assert_array_equal(a, [float(c) for c in AB_TABLE[k]])


@pytest.mark.parametrize("k", range(1, 7))
def test_coefficients_integrate_polynomials_exactly(k):
    # a_j are exact for slopes that are polynomials of degree < k in s (nodes s = 1 - j)
    a = adams_bashforth_fractions(k)
    for deg in range(k):
        quad = sum(aj * Fraction(1 - j) ** deg for j, aj in enumerate(a, start=1))
        assert quad == Fraction(1, deg + 1)


@pytest.mark.parametrize("bad, exc", [(0, ValueError), (7, ValueError), (-1, ValueError),
                                      (2.5, TypeError), (True, TypeError), ("2", TypeError),
                                      (None, TypeError)])
def test_bad_order_raises(bad, exc):
    with pytest.raises(exc, match="order"):
        adams_bashforth_fractions(bad)
    with pytest.raises(exc, match="order"):
        adams_bashforth_coefficients(bad)


def test_numpy_integer_order_accepted():
    assert adams_bashforth_fractions(np.int64(3)) == tuple(AB_TABLE[3])


# ---------------------------------------------------------------- order of accuracy
# Step counts where the leading error term dominates (tf = 2).  For k = 6 the
# RK4 start-up (local error O(tau^5) in 5 steps) limits the asymptotic global
# order to 5, so k = 6 is measured at coarse steps where the AB6 term dominates.
_GRIDS = {1: [20, 40, 80, 160], 2: [20, 40, 80, 160], 3: [20, 40, 80, 160],
          4: [20, 40, 80, 160], 5: [20, 40, 80, 160], 6: [10, 16, 20, 28, 40]}


def _slope(Ns, errs):
    return np.polyfit(np.log(2.0 / np.asarray(Ns)), np.log(errs), 1)[0]


@pytest.mark.parametrize("k", range(1, 7))
def test_observed_order_of_states_and_cost_state(ode_problem, k):
    xe, Ce = ode_exact(2.0)
    ex, ec = [], []
    for N in _GRIDS[k]:
        X = bptt.discretize(ode_problem, N, order=k).simulate(np.zeros((N, 1)), include_cost=True)
        assert X.shape == (N + 1, 4)
        np.testing.assert_array_equal(X[0], np.append(ODE_X0, 0.0))
        ex.append(np.max(np.abs(X[-1, :3] - xe)))
        ec.append(abs(X[-1, 3] - Ce))
    tol = 0.3 if k < 6 else 0.5
    assert abs(_slope(_GRIDS[k], ex) - k) < tol, ex
    assert abs(_slope(_GRIDS[k], ec) - k) < tol, ec


def test_order_6_is_at_least_5_asymptotically(ode_problem):
    # documents the RK4 start-up limit: between N = 80 and 160 the slope is ~5, not 6
    xe, _ = ode_exact(2.0)
    e = [np.max(np.abs(bptt.discretize(ode_problem, N, order=6).simulate(np.zeros((N, 1)))[-1]
                       - xe))
         for N in (80, 160)]
    assert np.log2(e[0] / e[1]) > 4.5


def test_time_grid(ode_problem):
    d = bptt.discretize(ode_problem, 8, order=2)
    np.testing.assert_allclose(d.t, np.linspace(0.0, 2.0, 9), rtol=0, atol=1e-15)
    assert d.tau == 0.25


@pytest.mark.parametrize("k", range(1, 7))
def test_simulate_matches_independent_reference_map(nonlinear, k):
    N = 25
    u = test_control(N)
    d = bptt.discretize(nonlinear, N, order=k)
    X = d.simulate(u, include_cost=True)
    np.testing.assert_allclose(X, reference_simulate(nonlinear, N, k, u), rtol=1e-13, atol=1e-13)
    # slopes() are phi(x(i), u(i), t_i)
    F = d.slopes(u)
    ref = np.array([nonlinear.dynamics.py_func(X[i, :3], u[i], i * d.tau, nonlinear.params)
                    for i in range(N)])
    np.testing.assert_allclose(F, ref, rtol=1e-14, atol=1e-14)


# ---------------------------------------------------------------- extended state, eq. (17)
@pytest.mark.parametrize("k", range(2, 7))
def test_extended_state_reproduces_simulate(nonlinear, k):
    N = 30
    u = test_control(N, seed=7)
    d = bptt.discretize(nonlinear, N, order=k)
    xs = d.simulate(u)
    fs = d.slopes(u)
    n = nonlinear.n_x
    xt = extended_state(xs, fs, k - 1, d.tau, k)          # hand-over from RK4 start-up
    assert xt.shape == (n * k,)
    np.testing.assert_array_equal(xt[:n], xs[k - 1])
    for i in range(k - 1, N):
        # slope from the extended state's own first block, not from the stored fs
        f_i = nonlinear.dynamics.py_func(xt[:n].copy(), u[i], i * d.tau, nonlinear.params)
        xt = extended_step(xt, f_i, d.tau, k)
        np.testing.assert_allclose(xt[:n], xs[i + 1], rtol=1e-13, atol=1e-13)
        if i + 1 < N:
            np.testing.assert_allclose(xt, extended_state(xs, fs, i + 1, d.tau, k),
                                       rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("k", range(2, 7))
def test_handover_blocks_hold_weighted_history(k, rng):
    # block q of x~(k-1) is tau * sum_{l=q..k} a_l f(k - l + q - 2) (eq. (17))
    n, tau = 2, 0.1
    xs = rng.standard_normal((k + 2, n))
    fs = rng.standard_normal((k + 2, n))
    a = [float(c) for c in AB_TABLE[k]]
    xt = extended_state(xs, fs, k - 1, tau, k)
    for q in range(2, k + 1):
        want = tau * sum(a[l - 1] * fs[k - l + q - 2] for l in range(q, k + 1))
        np.testing.assert_allclose(xt[(q - 1) * n:q * n], want, rtol=1e-14, atol=1e-15)
    # and the first block of the next step is eq. (15) at i = k - 1
    nxt = extended_step(xt, fs[k - 1], tau, k)
    want = xs[k - 1] + tau * sum(a[j] * fs[k - 1 - j] for j in range(k))
    np.testing.assert_allclose(nxt[:n], want, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("k", range(1, 7))
def test_extended_jacobians_are_the_linearisation_of_extended_step(k, rng):
    # extended_step is linear in (x~, f); with f = X x_1 + U u it equals X~ x~ + U~ u (33)-(34)
    n, m, tau = 3, 2, 0.07
    X = rng.standard_normal((n, n))
    U = rng.standard_normal((n, m))
    Xt, Ut = extended_jacobians(X, U, tau, k)
    assert Xt.shape == (n * k, n * k) and Ut.shape == (n * k, m)
    for _ in range(3):
        xt = rng.standard_normal(n * k)
        u = rng.standard_normal(m)
        np.testing.assert_allclose(extended_step(xt, X @ xt[:n] + U @ u, tau, k),
                                   Xt @ xt + Ut @ u, rtol=1e-13, atol=1e-13)
