"""Feedback gains through the parameter gradient (``bptt.feedback``): a constant gain of a
scalar LQ problem against the closed form of the discrete closed loop, alone and over a
scenario set (mean, smooth maximum, worst case)."""
import numpy as np
import pytest
from numba import njit
from scipy.optimize import minimize_scalar

import bptt
from bptt.feedback import Scenarios, closed_loop, gains_index

# x' = a x + b u, J = int (q x^2 + r u^2) dt, u = -k x; p = [a, b, q, r]
P = np.array([0.5, 1.0, 1.0, 0.25])
N, TF = 200, 8.0


@njit(cache=True)
def plant(x, u, t, p):
    out = np.empty(1)
    out[0] = p[0] * x[0] + p[1] * u[0]
    return out


@njit(cache=True)
def cost(x, u, t, p):
    return p[2] * x[0] * x[0] + p[3] * u[0] * u[0]


@njit(cache=True)
def gain_law(x, t, theta):
    out = np.empty(1)
    out[0] = -theta[0] * x[0]
    return out


def scalar_lq(a=P[0], x0=1.0):
    return bptt.Problem(plant, [x0], TF, 1, running_cost=cost,
                        params=[a, P[1], P[2], P[3]])


def closed_form(k, a=P[0], x0=1.0):
    """J of the Euler-discretised closed loop x(i+1) = rho x(i), rho = 1 + tau (a - b k):
    tau (q + r k^2) x0^2 sum_{i<N} rho^(2i)."""
    _, b, q, r = P
    tau = TF / N
    rho2 = (1.0 + tau * (a - b * k)) ** 2
    return tau * (q + r * k * k) * x0 * x0 * np.sum(rho2 ** np.arange(N))


def test_constant_gain_matches_the_discrete_closed_form_and_lqr():
    pr = closed_loop(scalar_lq(), gain_law, [1.0])
    gi = gains_index(scalar_lq(), 1)
    assert gi == [4] and pr.params[4] == 1.0
    disc = bptt.discretize(pr, N, jacobian="central")
    # the closed loop is the closed form
    for k in (0.8, 2.0, 3.5):
        d = disc.with_params(np.append(P, k))
        assert abs(d.cost(np.zeros((N, 1))) - closed_form(k)) < 1e-12 * closed_form(k)
    sc = Scenarios(disc, gi, [(None, None)], gain_bounds=(0.0, 20.0))
    res = bptt.minimize(sc, [[1.0]], method="l-bfgs-b", max_iter=200, gtol=1e-12)
    k_ref = minimize_scalar(closed_form, bounds=(0.0, 20.0), method="bounded",
                            options={"xatol": 1e-12}).x
    assert abs(res.u[0, 0] - k_ref) < 1e-6 * k_ref, (res.u, k_ref, res.message)
    # and, for this long horizon and small step, near the infinite-horizon LQR gain
    a, b, q, r = P
    k_lqr = (a + np.sqrt(a * a + b * b * q / r)) / b
    assert abs(res.u[0, 0] - k_lqr) < 0.05 * k_lqr
    assert res.states.shape == (1, N + 1, 1)


@pytest.mark.parametrize("aggregate, sharpness", [("mean", None), ("smooth-max", 4.0)])
def test_scenario_aggregates_match_their_closed_forms(aggregate, sharpness):
    base = scalar_lq()
    disc = bptt.discretize(closed_loop(base, gain_law, [1.0]), N, jacobian="central")
    scen = [(None, [0.2, *P[1:], 0.0]), ([1.5], [0.9, *P[1:], 0.0]), ([0.5], None)]
    wts = [1.0, 2.0, 1.0]
    sc = Scenarios(disc, gains_index(base, 1), scen, aggregate=aggregate, weights=wts,
                   sharpness=sharpness)
    cases = [(0.2, 1.0), (0.9, 1.5), (P[0], 0.5)]
    w = np.array(wts) / 4.0

    def ref(k):
        J = np.array([closed_form(k, a, x0) for a, x0 in cases])
        if aggregate == "mean":
            return w @ J
        return np.log(w @ np.exp(sharpness * J)) / sharpness
    for k in (1.0, 2.5):
        assert abs(sc.cost([[k]]) - ref(k)) < 1e-12 * ref(k)
    # gradient against central differences of the aggregate
    J, g = sc.value_and_gradient([[2.0]])
    h = 1e-6
    fd = (ref(2.0 + h) - ref(2.0 - h)) / (2 * h)
    assert abs(g[0, 0] - fd) < 1e-6 * abs(fd)
    res = bptt.minimize(sc, [[1.0]], method="l-bfgs-b", max_iter=200, gtol=1e-12)
    k_ref = minimize_scalar(ref, bounds=(0.0, 20.0), method="bounded",
                            options={"xatol": 1e-12}).x
    assert abs(res.u[0, 0] - k_ref) < 1e-6 * k_ref, (res.u, k_ref, res.message)


def test_worst_case_is_the_maximum():
    base = scalar_lq()
    disc = bptt.discretize(closed_loop(base, gain_law, [1.0]), N, jacobian="central")
    sc = Scenarios(disc, [4], [(None, [0.2, *P[1:], 0.0]), ([1.5], None)], aggregate="worst")
    for k in (0.5, 3.0):
        J = [closed_form(k, 0.2, 1.0), closed_form(k, P[0], 1.5)]
        assert abs(sc.cost([[k]]) - max(J)) < 1e-12 * max(J)
        Jv, g = sc.value_and_gradient([[k]])
        # the gradient of the maximising scenario
        a, x0 = ((0.2, 1.0), (P[0], 1.5))[int(np.argmax(J))]
        fd = (closed_form(k + 1e-6, a, x0) - closed_form(k - 1e-6, a, x0)) / 2e-6
        assert abs(g[0, 0] - fd) < 1e-6 * abs(fd)


@pytest.mark.parametrize("kw, err, text", [
    (dict(aggregate="median"), ValueError, "aggregate must be one of"),
    (dict(aggregate="smooth-max"), ValueError, "sharpness must be a finite float > 0"),
    (dict(sharpness=2.0), TypeError, 'sharpness is used only by aggregate "smooth-max"'),
    (dict(weights=[1.0, -1.0]), ValueError, "weights must be 1 finite floats"),
    (dict(gains=[7]), ValueError, "gains holds index 7, out of range"),
    (dict(scenarios=[]), TypeError, "scenarios must be a non-empty sequence"),
    (dict(scenarios=[([1.0, 2.0], None)]), ValueError, r"scenarios\[0\] x0 must have shape"),
    (dict(scenarios=[(None,)]), TypeError, r"scenarios\[0\] must be a pair"),
])
def test_bad_scenario_arguments(kw, err, text):
    base = scalar_lq()
    disc = bptt.discretize(closed_loop(base, gain_law, [1.0]), N, jacobian="central")
    args = dict(gains=[4], scenarios=[(None, None)])
    args.update(kw)
    with pytest.raises(err, match=text):
        Scenarios(disc, **args)


@njit(cache=True)
def wrong_length_law(x, t, theta):
    return np.zeros(2)


def test_bad_closed_loop_arguments():
    base = scalar_lq()
    with pytest.raises(ValueError, match=r"control\(x0, 0.0, theta0\) must return a float64 "
                                         r"array of shape \(1,\)"):
        closed_loop(base, wrong_length_law, [1.0])
    with pytest.raises(TypeError, match="control must be a numba @njit function"):
        closed_loop(base, gain_law.py_func, [1.0])
    with pytest.raises(ValueError, match="theta0 must be a non-empty"):
        closed_loop(base, gain_law, [])
    with pytest.raises(ValueError, match="u_bounds cannot be kept by closed_loop"):
        closed_loop(base.replace(u_bounds=(-1.0, 1.0)), gain_law, [1.0])
