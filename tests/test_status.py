"""Statuses never claim more than happened, and options a method does not read are rejected.

Each outcome class is produced by a real problem (an unbounded cost, a Jacobian
that turns NaN, a constant step beyond the stability limit of eq. (21), an
all-zero user Jacobian, a cost whose rounding stalls L-BFGS-B) and checked
against an independent fact about it (the cost is unbounded below, the
stability limit is ``2 / lambda_max`` of the exact Hessian, the true slope is
nonzero by central differences, the gradient test does not hold).
"""
import inspect

import numpy as np
import pytest
from numba import njit

import bptt
from bptt.study.book import quadratic_hessian
from bptt.controls import coarse_to_fine
from bptt.directions import DaiYuan, Momentum
from bptt.ilqr import ddp, ilqr
from bptt.status import Status, zero_gradient_refuted
from bptt.steps import ConstantStep, SuperSAB
from conftest import decay_no_control, make_lq, square_terminal

N = 20
ALL = ("dai-yuan", "fletcher-reeves", "polak-ribiere", "hestenes-stiefel", "momentum", "gd",
       "l-bfgs-b", "ilqr", "ddp")
# a deliberately wrong Jacobian must get past the build-time derivative check
NO_CHECK = ({"check_derivatives": False}
            if "check_derivatives" in inspect.signature(bptt.Problem).parameters else {})


@njit(cache=True)
def _lin(x, u, t, p):
    out = np.empty(1)
    out[0] = u[0]
    return out


@njit(cache=True)
def _x2_minus_u2(x, u, t, p):
    return x[0] * x[0] - u[0] * u[0]


@njit(cache=True)
def _quad(x, u, t, p):
    return x[0] * x[0] + u[0] * u[0]


@njit(cache=True)
def _far(x, p):
    return (x[0] - 3.0) ** 2


@njit(cache=True)
def _target(x, p):
    return 3.0 * (x[0] - 1.0) ** 2


@njit(cache=True)
def _jac_nan_above_one(x, u, t, p):
    out = np.zeros((1, 2))
    out[0, 1] = 1.0 if u[0] <= 1.0 else np.nan      # exact for u <= 1, NaN beyond
    return out


@njit(cache=True)
def _zero_jac(x, u, t, p):
    return np.zeros((1, 2))                          # wrong: d phi / du = 1


@njit(cache=True)
def _lin2(x, u, t, p):
    out = np.empty(2)
    out[0] = u[0]
    out[1] = u[0] * u[0] + u[1]
    return out


@njit(cache=True)
def _offset_run(x, u, t, p):
    # the offset leaves ~8 significant digits for the part that depends on u
    return 1e8 + (x[0] - 1.0) ** 2 + 10.0 * (x[1] - 2.0) ** 2 + 0.01 * u[1] * u[1]


def _run(method, d, u0, **kw):
    return bptt.minimize(d, u0, method=method, **kw)


# ---------------------------------------------------------------- the enumeration
def test_status_is_one_string_valued_enumeration():
    assert [s.value for s in Status] == list(bptt.result.STATUSES)
    assert Status.CONVERGED == "converged" and f"{Status.NO_PROGRESS}" == "no_progress"
    assert [s.success for s in Status] == [True, True, True, False, False, False]
    with pytest.raises(ValueError, match="status must be one of"):
        Status.of("ok")


def test_result_success_must_follow_the_status():
    d = bptt.discretize(make_lq(), N, jacobian="analytic")
    r = bptt.minimize(d, np.zeros((N, 1)), max_iter=0)
    assert r.status is Status.MAX_ITER
    with pytest.raises(ValueError, match="success must be False for status 'diverged'"):
        bptt.OptimizeResult(**{**r.__dict__, "status": "diverged"})


# ---------------------------------------------------------------- diverged: unbounded below
@pytest.mark.parametrize("method", ["l-bfgs-b", "dai-yuan", "gd", "ilqr"])
def test_unbounded_cost_is_diverged(method):
    """J = int x^2 - u^2 with x' = u: u = c gives J = c^2 / 3 - c^2, unbounded below."""
    d = bptt.discretize(bptt.Problem(_lin, [0.0], 1.0, 1, running_cost=_x2_minus_u2), N)
    assert d.cost(np.full((N, 1), 1e3)) < -1e5                  # independent fact
    r = _run(method, d, np.zeros((N, 1)), max_iter=300)
    assert r.status == "diverged" and not r.success
    assert "unbounded below" in r.message and "1e+08 max(|J0|, 1)" in r.message
    assert np.isfinite(r.cost) and r.cost == d.cost(r.u)


# ---------------------------------------------------------------- non-finite
@pytest.mark.parametrize("method", ["l-bfgs-b", "dai-yuan"])
def test_jacobian_nan_region_is_non_finite_not_converged(method):
    """The optimum needs u > 1 (the forward-difference run finds a lower cost there), where
    the user Jacobian is NaN: the run must say that it met NaN, never "converged"."""
    pr = bptt.Problem(_lin, [0.0], 1.0, 1, running_cost=_quad, terminal_cost=_far,
                      dynamics_jacobian=_jac_nan_above_one)
    d = bptt.discretize(pr, N, jacobian="analytic")
    ref = bptt.minimize(bptt.discretize(pr, N, jacobian="forward"), np.zeros((N, 1)),
                        method="l-bfgs-b", max_iter=200, gtol=1e-8)
    r = _run(method, d, np.zeros((N, 1)), max_iter=200)
    assert r.status == "non_finite" and not r.success
    assert "non-finite" in r.message and "not converged" in r.message
    assert ref.status == "converged" and ref.cost < r.cost and np.max(ref.u) > 1.0


# ---------------------------------------------------------------- diverged: unstable step
def test_constant_step_beyond_the_stability_limit_is_diverged():
    """GD with a constant eta on a quadratic is stable iff eta < 2 / lambda_max(H), eq. (21)."""
    d = bptt.discretize(make_lq(), 50, jacobian="analytic")
    H, _ = quadratic_hessian(d)
    limit = 2.0 / np.max(np.linalg.eigvalsh(H))
    u0 = np.zeros((50, 1))
    bad = bptt.minimize(d, u0, method="gd", step="constant", eta0=1.25 * limit, max_iter=40)
    assert bad.status == "diverged" and not bad.success and "exceeds the best" in bad.message
    assert "grows without bound" in bad.message
    assert bad.cost == d.cost(u0)                    # the best iterate is the start
    good = bptt.minimize(d, u0, method="gd", step="constant", eta0=0.9 * limit, max_iter=40)
    assert good.status == "max_iter" and good.success and good.cost < 0.5 * d.cost(u0)


# ---------------------------------------------------------------- a zero gradient is checked
@pytest.mark.parametrize("method", ALL)
def test_wrong_all_zero_jacobian_is_not_converged(method):
    """An all-zero user Jacobian makes the BPTT (and iLQR) gradient exactly zero at cost 3,
    while the true slope is not zero: the zero must be refuted, never "converged"."""
    pr = bptt.Problem(_lin, [0.0], 1.0, 1, running_cost=_quad, terminal_cost=_target,
                      dynamics_jacobian=_zero_jac, **NO_CHECK)
    d = bptt.discretize(pr, N, jacobian="analytic")
    u0 = np.zeros((N, 1))
    np.testing.assert_array_equal(d.gradient(u0), 0.0)
    assert d.cost(np.full((N, 1), 0.5)) < d.cost(u0) - 0.5         # independent fact
    r = _run(method, d, u0, max_iter=50)
    assert r.status == "no_progress" and not r.success
    assert "exactly zero" in r.message and "central difference" in r.message


@pytest.mark.parametrize("method", ALL)
def test_true_zero_gradient_is_converged(method):
    """A cost that does not depend on u: the zero gradient is confirmed."""
    d = bptt.discretize(bptt.Problem(decay_no_control, [1.0], 1.0, 1,
                                     terminal_cost=square_terminal), 10)
    u0 = np.full((10, 1), 0.3)
    r = _run(method, d, u0, max_iter=5)
    assert r.status == "converged" and r.success and "confirmed" in r.message
    np.testing.assert_array_equal(r.u, u0)


def test_zero_gradient_check_at_a_true_minimum():
    """At the minimum of a smooth cost the odd part of the difference is O(h^3): confirmed;
    off it, the slope is measured."""
    def cost(w):
        return float(np.sum((w - 1.0) ** 2) + 7.0)
    assert zero_gradient_refuted(cost, np.ones(5), 7.0) is None
    w = np.zeros(5)
    s = zero_gradient_refuted(cost, w, cost(w))
    assert s == pytest.approx(-2.0 * np.sqrt(5.0), rel=1e-6)   # slope along ones / sqrt(5)


# ---------------------------------------------------------------- stalled L-BFGS-B
def test_stalled_lbfgsb_is_no_progress():
    """With forward differences on a cost offset by 1e8, the gradient has a few digits only:
    the line search stops decreasing J far from |g| <= gtol |g0| (scipy reports
    CONVERGENCE: RELATIVE REDUCTION OF F <= FACTR*EPSMCH, which with its ftol = 0 says the
    last step did not decrease J)."""
    pr = bptt.Problem(_lin2, [0.0, 0.0], 1.0, 2, running_cost=_offset_run)
    d = bptt.discretize(pr, N)
    gtol = 1e-9
    r = bptt.minimize(d, np.zeros((N, 2)), method="l-bfgs-b", max_iter=500, gtol=gtol)
    g = r.history["grad_norm"]
    assert g[-1] > gtol * g[0]                               # the stated test does not hold
    assert r.n_iter < 500
    assert r.status == "no_progress" and not r.success
    assert "no stopping test holds" in r.message and "not converged" in r.message
    assert "> 1e-12 |J|" in r.message


def test_lbfgsb_at_the_optimum_is_converged_at_working_precision():
    """Without gtol/ftol, L-BFGS-B on the LQ problem ends when J stops falling; that is
    "converged" only because the quasi-Newton model predicts nothing left (checked against
    the discrete Riccati optimum)."""
    d = bptt.discretize(make_lq(), 50, jacobian="analytic")
    J_opt = bptt.examples.lq_discrete_optimum(make_lq(), 50)
    r = bptt.minimize(d, np.zeros((50, 1)), method="l-bfgs-b", max_iter=400)
    assert r.status == "converged" and "<= 1e-12 |J|" in r.message
    assert abs(r.cost - J_opt) <= 1e-9 * abs(J_opt)


# ---------------------------------------------------------------- options
@pytest.mark.parametrize("method, kw, match", [
    ("l-bfgs-b", {"step": "armijo"}, "'step' is not used by method 'l-bfgs-b'"),
    ("l-bfgs-b", {"eta0": 1.0}, "'eta0' is not used by method 'l-bfgs-b'"),
    ("l-bfgs-b", {"beta_max": 1.0}, "'beta_max' is not used by method 'l-bfgs-b'"),
    ("ilqr", {"ftol": 1e-3}, "'ftol' is not used by method 'ilqr'"),
    ("ddp", {"window": 5}, "'window' is not used by method 'ddp'"),
    ("ilqr", {"maxcor": 5}, "'maxcor' is not used by method 'ilqr'"),
    ("dai-yuan", {"beta": 0.3}, "'beta' is not used by method 'dai-yuan'"),
    ("dai-yuan", {"maxcor": 5}, "'maxcor' is not used by method 'dai-yuan'"),
    ("dai-yuan", {"mu0": 1.0}, "'mu0' is not used by method 'dai-yuan'"),
    ("gd", {"step": "constant", "d_plus": 1.5}, "'d_plus' is not used by step 'constant'"),
    ("gd", {"step": "constant", "on_increase": "paper"}, "'on_increase' is not used by step"),
    ("gd", {"step": SuperSAB(), "d_minus": 0.4}, "'d_minus' is not used by step 'SuperSAB'"),
    (DaiYuan(), {"beta_max": 2.0}, "'beta_max' is not used by method 'dai-yuan'"),
])
def test_unused_options_are_rejected(method, kw, match):
    d = bptt.discretize(make_lq(), N)
    with pytest.raises(TypeError, match=match):
        bptt.minimize(d, np.zeros((N, 1)), method=method, **kw)


@pytest.mark.parametrize("method, kw, match", [
    ("dai-yuan", {"gtol": np.nan}, "gtol must be a finite float >= 0"),
    ("l-bfgs-b", {"gtol": -1.0}, "gtol must be a finite float >= 0"),
    ("momentum", {"beta": np.nan}, "beta must be a finite float for method 'momentum'"),
    ("l-bfgs-b", {"maxcor": -1}, "maxcor must be a positive integer for method 'l-bfgs-b'"),
    ("l-bfgs-b", {"maxcor": 2.5}, "maxcor must be a positive integer"),
    ("dai-yuan", {"ftol": np.inf}, "ftol must be a finite float >= 0"),
    ("dai-yuan", {"window": 0}, "window must be a positive integer"),
    ("dai-yuan", {"beta_max": np.nan}, "beta_max must be a float >= 0"),
    (42, {}, "method must be one of"),
])
def test_bad_option_values_are_rejected(method, kw, match):
    d = bptt.discretize(make_lq(), N)
    with pytest.raises(ValueError, match=match):
        bptt.minimize(d, np.zeros((N, 1)), method=method, **kw)


def test_callback_must_be_callable():
    d = bptt.discretize(make_lq(), N)
    with pytest.raises(TypeError, match="callback must be callable"):
        bptt.minimize(d, np.zeros((N, 1)), callback=3)


@pytest.mark.parametrize("holds", [(0, 1), (4, 2.5, 1), (N + 1, 1), (True, 1), (4, 2)])
def test_coarse_to_fine_rejects_bad_holds(holds):
    d = bptt.discretize(make_lq(), N)
    with pytest.raises(ValueError, match=f"holds must be integers from 1 to N = {N}"):
        coarse_to_fine(d, np.zeros((N, 1)), holds=holds)


@pytest.mark.parametrize("method", ALL)
def test_max_iter_zero_takes_no_step(method):
    d = bptt.discretize(make_lq(), N, jacobian="analytic")
    u0 = np.full((N, 1), 0.1)
    r = bptt.minimize(d, u0, method=method, max_iter=0)
    assert (r.status, r.n_iter, r.history["cost"].size) == ("max_iter", 0, 1)
    assert r.cost == d.cost(u0)
    np.testing.assert_array_equal(r.u, u0)


# ---------------------------------------------------------------- rule objects
def test_rule_objects_give_the_named_runs_bitwise():
    d = bptt.discretize(make_lq(), N, jacobian="analytic")
    u0 = np.zeros((N, 1))
    pairs = [({"method": "dai-yuan", "beta_max": 1.2},
              {"method": DaiYuan(beta_max=1.2), "step": SuperSAB()}),
             ({"method": "momentum", "beta": 0.3, "step": "constant", "eta0": 0.2},
              {"method": Momentum(beta=0.3), "step": ConstantStep(), "eta0": 0.2})]
    for names, rules in pairs:
        a = bptt.minimize(d, u0, max_iter=30, **names)
        b = bptt.minimize(d, u0, max_iter=30, **rules)
        np.testing.assert_array_equal(a.u, b.u)
        np.testing.assert_array_equal(a.history["cost"], b.history["cost"])
        assert a.method == b.method == names["method"]
    rule = SuperSAB()
    bptt.minimize(d, u0, step=rule, max_iter=5)
    assert np.isnan(rule.eta)                        # the caller's instance is not changed


def test_ilqr_result_is_built_by_make_result():
    d = bptt.discretize(make_lq(), N, jacobian="analytic")
    for solver in (ilqr, ddp):
        r = solver(d, np.zeros((N, 1)), max_iter=3)
        assert isinstance(r.status, Status)
        assert set(r.history) == {"cost", "grad_norm", "eta", "beta", "time", "accepted", "reg"}
        assert r.success == r.status.success
