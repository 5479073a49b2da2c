"""Direction rules (eq. (37), (39)), step rules (eq. (38)) and the statuses of a run, each on its own."""
import numpy as np
import pytest
from numba import njit

import bptt
from bptt import directions as D
from bptt import steps as S
from conftest import make_lq

RULES = ["fletcher-reeves", "polak-ribiere", "hestenes-stiefel", "dai-yuan"]


@pytest.fixture
def vecs():
    rng = np.random.default_rng(7)
    g, g_new, d = rng.normal(size=(3, 12))
    d = -g + 0.3 * d                       # a descent direction for g
    return g_new, g, d


# ---------------------------------------------------------------- directions
def test_beta_formulas(vecs):
    g_new, g, d = vecs
    y = g_new - g
    want = {"fletcher-reeves": (g_new @ g_new) / (g @ g),
            "polak-ribiere": max(0.0, (g_new @ y) / (g @ g)),
            "hestenes-stiefel": (g_new @ y) / (d @ y),
            "dai-yuan": (g_new @ g_new) / (d @ y)}        # eq. (39)
    for name, b in want.items():
        assert D.direction_rule(name, beta_max=np.inf).beta(g_new, g, d) == pytest.approx(b, 1e-14)
    assert D.direction_rule("gd").beta(g_new, g, d) == 0.0
    assert D.direction_rule("momentum", beta=0.3).beta(g_new, g, d) == 0.3


def test_polak_ribiere_plus_is_never_negative():
    g = np.array([1.0, 0.0])
    g_new = np.array([0.5, 0.0])            # g_new . (g_new - g) < 0
    assert D.PolakRibiere(np.inf).beta(g_new, g, -g) == 0.0


def test_dai_yuan_nonpositive_denominator_gives_zero():
    g = np.array([1.0, 0.0])
    d = -g
    g_new = np.array([2.0, 0.0])             # d . (g_new - g) = -1 < 0
    assert D.DaiYuan().beta(g_new, g, d) == 0.0


def test_cap_and_restart(vecs):
    g_new, g, d = vecs
    rule = D.FletcherReeves(beta_max=1e-3)
    d_new, b = rule.next(g_new, g, d)
    assert b == min(rule.beta(g_new, g, d), 1e-3)
    np.testing.assert_array_equal(d_new, -g_new + b * d)
    # a direction that is not a descent direction is replaced by -g_new
    d_bad = 100.0 * g_new
    d_new, b = D.Momentum(beta=1.0, beta_max=1.0).next(g_new, g, d_bad)
    assert b == 0.0 and np.array_equal(d_new, -g_new)
    with pytest.raises(ValueError, match="beta_max"):
        D.DaiYuan(beta_max=-1.0)
    with pytest.raises(ValueError, match="method"):
        D.direction_rule("newton")


@pytest.mark.parametrize("name", RULES)
def test_rules_are_linear_cg_with_exact_line_search(name):
    """On a quadratic with exact line searches all four rules reduce to linear CG, which
    solves an n-dimensional SPD system in n steps (Nocedal & Wright, Thm. 5.2)."""
    rng = np.random.default_rng(3)
    n = 8
    M = rng.normal(size=(n, n))
    A = M @ M.T + n * np.eye(n)
    b = rng.normal(size=n)
    rule = D.direction_rule(name, beta_max=np.inf)
    w = np.zeros(n)
    g = A @ w - b
    d = -g
    for _ in range(n):
        alpha = -(g @ d) / (d @ A @ d)
        w = w + alpha * d
        g_new = A @ w - b
        d, _ = rule.next(g_new, g, d)
        g = g_new
    np.testing.assert_allclose(w, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------- step rules
def test_supersab_updates_of_eq_38():
    r = S.SuperSAB(d_plus=1.2, d_minus=0.5, d_minus2=0.25).start(2.0, 10.0)
    g = np.array([1.0, 1.0])
    r.accepted(5.0, 6.0, np.array([1.0, 0.0]), g)      # gradients agree: eta * d+
    assert r.eta == pytest.approx(2.4)
    r.accepted(5.0, 6.0, np.array([-1.0, 0.0]), g)     # they disagree: eta * d-
    assert r.eta == pytest.approx(1.2)
    r.accepted(7.0, 6.0, np.array([1.0, 0.0]), g)      # cost rose (paper mode): eta * d--
    assert r.eta == pytest.approx(0.3)
    r.rejected()
    assert r.eta == pytest.approx(0.075)


def test_supersab_judgement():
    rej = S.SuperSAB().start(1.0, 10.0)
    assert rej.judge(9.0, 10.0) == "accept"
    assert rej.judge(11.0, 10.0) == "reject"
    assert rej.judge(np.inf, 10.0) == "reject"
    pap = S.SuperSAB(on_increase="paper").start(1.0, 10.0)
    assert pap.judge(11.0, 10.0) == "accept"
    assert pap.judge(np.inf, 10.0) == "non_finite"
    assert pap.judge(2e9, 1e3) == "diverge"            # > 1e8 |J0|
    with pytest.raises(ValueError, match="d_minus2"):
        S.SuperSAB(d_plus=0.9)
    with pytest.raises(ValueError, match="on_increase"):
        S.SuperSAB(on_increase="ignore")


def test_constant_step():
    r = S.step_rule("constant").start(0.1, 1.0)
    r.accepted(2.0, 1.0, np.ones(2), np.ones(2))
    r.rejected()
    assert r.eta == 0.1
    # growth beyond GROWTH_FACTOR max(|J0|, |J_best|) above the best, or a cost unbounded below
    assert r.judge(900.0, 1.0) == "accept" and r.judge(1002.0, 1.0) == "diverge"
    assert r.judge(1002.0, 1.0, J_best=0.5) == "diverge"
    assert r.judge(3000.0, 5.0, J_best=5.0) == "accept"
    assert r.judge(-5e7, 1.0) == "accept" and r.judge(-2e8, 1.0) == "diverge"
    assert r.judge(np.nan, 1.0) == "non_finite"
    assert "unbounded below" in r.describe(-2e8, 1.0)
    # eq. (38) shrinks eta after a rise, so SuperSAB's kept transients may exceed the growth
    # test and recover; only the absolute bounds apply
    pap = S.SuperSAB(on_increase="paper").start(0.1, 1.0)
    assert pap.judge(1e4, 1.0) == "accept" and pap.judge(2e8, 1.0) == "diverge"
    assert pap.judge(-2e8, 1.0) == "diverge"
    with pytest.raises(ValueError, match="step"):
        S.step_rule("armijo")


def test_initial_rate_is_the_parabola_minimiser():
    """For J(w) = 0.5 c |w|^2 the fitted parabola is exact: eta = 1/c."""
    c = 4.0
    w = np.array([1.0, -2.0])
    eta = S.initial_rate(lambda v: 0.5 * c * v @ v, w, 0.5 * c * w @ w, c * w)
    assert eta == pytest.approx(1.0 / c, rel=1e-12)


# ---------------------------------------------------------------- statuses of minimize
@pytest.fixture(scope="module")
def lq_disc():
    return bptt.discretize(make_lq(), 50, jacobian="analytic")


def test_status_max_iter_and_converged(lq_disc):
    u0 = np.zeros((50, 1))
    r = bptt.minimize(lq_disc, u0, max_iter=5)
    assert (r.status, r.success, r.n_iter) == ("max_iter", True, 5)
    r = bptt.minimize(lq_disc, u0, max_iter=500, gtol=1e-6)
    assert r.status == "converged" and r.success and r.n_iter < 500
    assert r.history["grad_norm"][-1] <= 1e-6 * r.history["grad_norm"][0]


def test_status_converged_by_ftol_window(lq_disc):
    r = bptt.minimize(lq_disc, np.zeros((50, 1)), max_iter=2000, ftol=1e-12, window=20)
    assert r.status == "converged" and "over the last 20" in r.message
    J = r.history["cost"][r.history["accepted"]]
    assert np.min(J[:-20]) - r.cost <= 1e-12 * abs(r.cost)


def test_lbfgsb_stops_by_ftol_window(lq_disc):
    u0 = np.zeros((50, 1))
    r = bptt.minimize(lq_disc, u0, method="l-bfgs-b", max_iter=500, ftol=1e-3, window=3)
    assert r.status == "converged" and r.success and "over the last 3" in r.message
    J = np.minimum.accumulate(r.history["cost"])
    assert J[-4] - J[-1] <= 1e-3 * abs(J[-1])                # the test holds at the stop ...
    assert not np.any(J[:-4] - J[3:-1] <= 1e-3 * np.abs(J[3:-1]))   # ... and at no earlier row
    full = bptt.minimize(lq_disc, u0, method="l-bfgs-b", max_iter=r.n_iter)
    np.testing.assert_array_equal(full.history["cost"], r.history["cost"])   # same path


def test_status_converged_when_started_at_the_optimum(lq_disc):
    opt = bptt.minimize(lq_disc, np.zeros((50, 1)), method="l-bfgs-b", max_iter=500, gtol=1e-13)
    r = bptt.minimize(lq_disc, opt.u, max_iter=100)
    assert r.success and r.status in ("converged", "max_iter")
    assert r.cost <= opt.cost


def test_status_diverged_paper_rule_huge_eta0(lq_disc):
    r = bptt.minimize(lq_disc, np.zeros((50, 1)), eta0=1e6, on_increase="paper", max_iter=400)
    assert r.status == "diverged" and not r.success
    assert np.isfinite(r.cost) and r.cost <= lq_disc.cost(np.zeros((50, 1)))


@njit(cache=True)
def _lin(x, u, t, p):
    out = np.empty(1)
    out[0] = u[0]
    return out


@njit(cache=True)
def _wrong_jac(x, u, t, p):
    out = np.empty((1, 2))
    out[0, 0] = 0.0
    out[0, 1] = -1.0             # the true d phi/du is +1: the gradient points uphill
    return out


@njit(cache=True)
def _sq_terminal(x, p):
    return (x[0] - 1.0) ** 2


def test_status_no_progress_with_a_wrong_gradient():
    pr = bptt.Problem(_lin, [0.0], 1.0, 1, terminal_cost=_sq_terminal, dynamics_jacobian=_wrong_jac,
                      check_derivatives=False)    # wrong on purpose
    d = bptt.discretize(pr, 20, jacobian="analytic")
    r = bptt.minimize(d, np.zeros((20, 1)), max_iter=400)
    assert r.status == "no_progress" and not r.success and "no decrease" in r.message
    assert r.cost == d.cost(np.zeros((20, 1)))


def test_status_callback(lq_disc):
    r = bptt.minimize(lq_disc, np.zeros((50, 1)), callback=lambda it, u, J, g: it == 3)
    assert (r.status, r.success, r.n_iter) == ("callback", True, 3)


def test_result_rejects_unknown_status(lq_disc):
    r = bptt.minimize(lq_disc, np.zeros((50, 1)), max_iter=0)
    with pytest.raises(ValueError, match="status"):
        bptt.OptimizeResult(**{**r.__dict__, "status": "ok"})
