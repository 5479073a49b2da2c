"""Controls and design parameters optimised jointly (``bptt.minimize(..., design=...)``),
checked against an outer scalar minimisation of the exact discrete LQ optimum."""
import numpy as np
import pytest
from numba import njit
from scipy.optimize import minimize_scalar

import bptt

# p = [a, theta, q, r, s, kappa]: x' = a x + theta u,
# J = int (q x^2 + r u^2) dt + s x(T)^2 + kappa theta^2 (the price of the actuator gain)
P0 = np.array([1.0, 1.0, 1.0, 0.5, 2.0, 0.3])
THETA_BOUNDS = (0.1, 5.0)
N = 50


@njit(cache=True)
def lq_dyn(x, u, t, p):
    out = np.empty(1)
    out[0] = p[0] * x[0] + p[1] * u[0]
    return out


@njit(cache=True)
def lq_jac(x, u, t, p):
    J = np.empty((1, 2))
    J[0, 0] = p[0]
    J[0, 1] = p[1]
    return J


@njit(cache=True)
def lq_run(x, u, t, p):
    return p[2] * x[0] * x[0] + p[3] * u[0] * u[0]


@njit(cache=True)
def lq_term(x, p):
    return p[4] * x[0] * x[0] + p[5] * p[1] * p[1]


def lq_design_problem(**kw):
    return bptt.Problem(lq_dyn, [1.0], 1.0, 1, running_cost=lq_run, terminal_cost=lq_term,
                        params=P0, dynamics_jacobian=lq_jac, **kw)


def exact_inner_optimum(theta, N=N, T=1.0, x0=1.0):
    """min over u of the Euler-discretised J at a fixed theta, by the discrete Riccati
    recursion, plus the design price kappa theta^2."""
    a, _, q, r, s, kappa = P0
    tau = T / N
    A, B = 1.0 + tau * a, tau * theta
    P = s
    for _ in range(N):
        P = tau * q + A * A * P - (A * P * B) ** 2 / (tau * r + B * B * P)
    return P * x0 * x0 + kappa * theta * theta


def outer_reference():
    res = minimize_scalar(exact_inner_optimum, bounds=THETA_BOUNDS, method="bounded",
                          options={"xatol": 1e-12})
    return res.x, res.fun


def test_joint_lq_design_matches_outer_scalar_minimisation():
    theta_ref, J_ref = outer_reference()
    assert THETA_BOUNDS[0] + 0.1 < theta_ref < THETA_BOUNDS[1] - 0.1   # an interior optimum
    disc = bptt.discretize(lq_design_problem(), N, jacobian="analytic")
    res = bptt.minimize(disc, np.zeros((N, 1)), method="l-bfgs-b", design=[1],
                        design_bounds=THETA_BOUNDS, max_iter=3000, gtol=1e-12)
    assert res.design.shape == (1,) and res.params.shape == P0.shape
    assert res.params[1] == res.design[0]
    assert np.array_equal(np.delete(res.params, 1), np.delete(P0, 1))
    assert abs(res.design[0] - theta_ref) < 1e-5, (res.design, theta_ref, res.message)
    assert abs(res.cost - J_ref) < 1e-8 * abs(J_ref), (res.cost, J_ref)
    # the result's cost and states are those of (u, params)
    d = disc.with_params(res.params)
    assert d.cost(res.u) == res.cost
    assert np.array_equal(d.simulate(res.u), res.states)


def test_design_bound_is_kept():
    # an upper bound below the interior optimum: the design ends on it
    theta_ref, _ = outer_reference()
    hi = 0.8 * theta_ref
    disc = bptt.discretize(lq_design_problem(), N, jacobian="analytic")
    res = bptt.minimize(disc, np.zeros((N, 1)), method="l-bfgs-b", design=[1],
                        design_bounds=(0.1, hi), max_iter=3000, gtol=1e-12)
    assert res.design[0] == hi
    J_hi = exact_inner_optimum(hi)    # J*(theta) decreases up to theta_ref: the optimum is hi
    assert exact_inner_optimum(hi - 1e-3) > J_hi
    assert abs(res.cost - J_hi) < 1e-8 * abs(J_hi)


def test_unbounded_design_with_the_papers_cg():
    theta_ref, J_ref = outer_reference()
    disc = bptt.discretize(lq_design_problem(), N, jacobian="analytic")
    res = bptt.minimize(disc, np.zeros((N, 1)), method="dai-yuan", design=[1], max_iter=3000,
                        gtol=1e-9)
    assert abs(res.design[0] - theta_ref) < 1e-4, (res.design, theta_ref, res.message)
    assert abs(res.cost - J_ref) < 1e-7 * abs(J_ref)


# the same problem with the gain in "physical units": theta_phys = UNIT theta
UNIT = 4.0e4


@njit(cache=True)
def lq_dyn_units(x, u, t, p):
    out = np.empty(1)
    out[0] = p[0] * x[0] + (p[1] / 4.0e4) * u[0]
    return out


@njit(cache=True)
def lq_term_units(x, p):
    th = p[1] / 4.0e4
    return p[4] * x[0] * x[0] + p[5] * th * th


def test_design_scale_brings_a_design_in_physical_units_to_the_outer_optimum():
    """With design_scale the optimiser works on theta / scale: the design in units 4e4
    times larger reaches the outer scalar minimisation's optimum (in its own units), the
    bounds and the result stay in those units, and a scale of 1 is the unscaled run."""
    theta_ref, J_ref = outer_reference()
    p = P0.copy()
    p[1] *= UNIT
    pr = bptt.Problem(lq_dyn_units, [1.0], 1.0, 1, running_cost=lq_run,
                      terminal_cost=lq_term_units, params=p)
    disc = bptt.discretize(pr, N)
    lo, hi = (UNIT * b for b in THETA_BOUNDS)
    seen = []
    res = bptt.minimize(disc, np.zeros((N, 1)), method="l-bfgs-b", design=[1],
                        design_bounds=(lo, hi), design_scale=UNIT, max_iter=3000, gtol=1e-12,
                        callback=lambda it, w, J, g: seen.append(w[0, -1]) and False)
    assert abs(res.design[0] / UNIT - theta_ref) < 1e-5, (res.design, theta_ref, res.message)
    assert abs(res.cost - J_ref) < 1e-7 * abs(J_ref), (res.cost, J_ref)
    assert res.params[1] == res.design[0] and lo <= res.design[0] <= hi
    assert max(seen) < 10.0      # the callback's row holds theta / scale, of order 1
    # what the scale is for: in 10 iterations the unscaled design barely moves (its
    # gradient entry is 1/UNIT of the controls' scale; measured 0.417 from theta_ref
    # unscaled, 0.059 scaled)
    err = {}
    for sc in (None, UNIT):
        r = bptt.minimize(disc, np.zeros((N, 1)), method="l-bfgs-b", design=[1],
                          design_bounds=(lo, hi), design_scale=sc, max_iter=10)
        err[sc] = abs(r.design[0] / UNIT - theta_ref)
    assert err[UNIT] < 0.5 * err[None], err
    # a scale of 1 changes nothing (bitwise the run without design_scale)
    d0 = bptt.discretize(lq_design_problem(), N, jacobian="analytic")
    a = bptt.minimize(d0, np.zeros((N, 1)), method="l-bfgs-b", design=[1],
                      design_bounds=THETA_BOUNDS, max_iter=30)
    b = bptt.minimize(d0, np.zeros((N, 1)), method="l-bfgs-b", design=[1],
                      design_bounds=THETA_BOUNDS, design_scale=1.0, max_iter=30)
    assert a.cost == b.cost and np.array_equal(a.u, b.u) and a.design[0] == b.design[0]


@pytest.mark.parametrize("method", ["ilqr", "ddp"])
def test_riccati_methods_refuse_a_design(method):
    disc = bptt.discretize(lq_design_problem(), N, jacobian="analytic")
    with pytest.raises(ValueError, match=f"method '{method}' cannot optimise design "
                                         "parameters"):
        bptt.minimize(disc, np.zeros((N, 1)), method=method, design=[1])


def test_cg_refuses_design_bounds():
    disc = bptt.discretize(lq_design_problem(), N, jacobian="analytic")
    with pytest.raises(ValueError, match="method 'dai-yuan' does not keep bounds.*design_bounds"):
        bptt.minimize(disc, np.zeros((N, 1)), design=[1], design_bounds=THETA_BOUNDS)


@pytest.mark.parametrize("kw, err, text", [
    (dict(design=[6]), ValueError, "design holds index 6, out of range"),
    (dict(design=[]), ValueError, "design must name at least one entry"),
    (dict(design="1"), TypeError, "design must be a sequence of integer indices"),
    (dict(design=[1], design_bounds=(1.0,)), TypeError, r"design_bounds must be a pair"),
    (dict(design=[1], design_bounds=(2.0, 1.0)), ValueError, "lo > hi for design entry 0"),
    (dict(design=[1], design_bounds=([0.0, 1.0], 2.0)), ValueError,
     r"design_bounds\[0\] \(lo\) must be a float or an array of shape \(1,\)"),
    (dict(design=[1], design_bounds=(np.nan, 2.0)), ValueError, "must not hold NaN"),
    (dict(design_bounds=(0.0, 1.0)), TypeError, "design_bounds is given without design"),
    (dict(design_scale=2.0), TypeError, "design_scale is given without design"),
    (dict(design=[1], design_scale=0.0), ValueError, "design_scale must be finite and > 0"),
    (dict(design=[1], design_scale=[1.0, 2.0]), ValueError,
     r"design_scale must be a float or an array of shape \(1,\)"),
])
def test_bad_design_arguments(kw, err, text):
    disc = bptt.discretize(lq_design_problem(), N, jacobian="analytic")
    with pytest.raises(err, match=text):
        bptt.minimize(disc, np.zeros((N, 1)), method="l-bfgs-b", **kw)


def test_design_needs_a_discretization():
    disc = bptt.discretize(lq_design_problem(), N, jacobian="analytic")
    held = bptt.controls.HeldControls(disc, 5)
    with pytest.raises(TypeError, match="disc must be a bptt.Discretization for a design"):
        bptt.minimize(held, np.zeros((10, 1)), method="l-bfgs-b", design=[1])
