"""Optimisers of Sec. IV against known optima, and their bookkeeping."""
import numpy as np
import pytest

import bptt
from bptt import examples
from conftest import (decay_no_control, make_lq, make_nonlinear, sqrt_dynamics, sqrt_terminal,
                      square_terminal, test_control)

N_LQ = 50
HIST_KEYS = {"cost", "grad_norm", "eta", "beta", "time", "accepted"}


@pytest.fixture(scope="module")
def lq_disc():
    return bptt.discretize(make_lq(), N_LQ, order=1, jacobian="analytic")


@pytest.fixture(scope="module")
def lq_opt():
    return examples.lq_discrete_optimum(make_lq(), N_LQ)


@pytest.fixture(scope="module")
def nl_disc():
    return bptt.discretize(make_nonlinear(), 40, order=2)


def _rel(J, Js):
    return abs(J - Js) / abs(Js)


def _check_best_iterate(disc, res, hist_min=True):
    assert np.all(np.isfinite(res.u)) and np.isfinite(res.cost)
    assert disc.cost(res.u) == res.cost
    np.testing.assert_array_equal(res.states, disc.simulate(res.u))
    if hist_min:
        assert np.nanmin(res.history["cost"]) == res.cost


# ---------------------------------------------------------------- LQ: exact discrete optimum
def test_lq_reference_is_a_minimum(lq_disc, lq_opt):
    """Independent sanity check of the Riccati value: J(u) >= J* for random u, and the
    Riccati feedback control reproduces J* when simulated by bptt."""
    pr = make_lq()
    A, B, Q, R, S = examples.lq_matrices(pr)
    tau = pr.tf / N_LQ
    Ad, Bd = np.eye(2) + tau * A, tau * B
    Ps, Ks = [S], []
    for _ in range(N_LQ):
        P = Ps[-1]
        K = np.linalg.solve(tau * R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        Ks.append(K)
        Ps.append(tau * Q + Ad.T @ P @ Ad - Ad.T @ P @ Bd @ K)
    Ks = Ks[::-1]
    x = pr.x0.copy()
    u = np.empty((N_LQ, 1))
    for i in range(N_LQ):
        u[i] = -Ks[i] @ x
        x = Ad @ x + Bd @ u[i]
    assert lq_disc.cost(u) == pytest.approx(lq_opt, rel=1e-12)
    r = np.random.default_rng(0)
    for _ in range(5):
        assert lq_disc.cost(u + 0.1 * r.standard_normal(u.shape)) > lq_opt


@pytest.mark.parametrize("jacobian", ["analytic", "forward"])
def test_dai_yuan_reaches_lq_optimum(jacobian, lq_opt):
    d = bptt.discretize(make_lq(), N_LQ, order=1, jacobian=jacobian)
    res = bptt.minimize(d, np.zeros((N_LQ, 1)), method="dai-yuan", max_iter=200)
    assert res.method == "dai-yuan"
    assert _rel(res.cost, lq_opt) <= 1e-8
    _check_best_iterate(d, res)


@pytest.mark.parametrize("method, kw, max_iter, tol", [
    ("fletcher-reeves", {}, 300, 1e-8),
    ("polak-ribiere", {}, 300, 1e-8),
    ("hestenes-stiefel", {}, 300, 1e-8),
    ("momentum", {"beta": 0.5}, 300, 1e-8),
    ("gd", {"step": "supersab"}, 400, 1e-8),
    ("dai-yuan", {"beta_max": 1.2}, 300, 1e-8),
    ("l-bfgs-b", {}, 200, 1e-10),
])
def test_other_methods_reach_lq_optimum(lq_disc, lq_opt, method, kw, max_iter, tol):
    res = bptt.minimize(lq_disc, np.zeros((N_LQ, 1)), method=method, max_iter=max_iter, **kw)
    assert res.method == method
    assert _rel(res.cost, lq_opt) <= tol, res
    _check_best_iterate(lq_disc, res, hist_min=(method != "l-bfgs-b"))
    if method == "l-bfgs-b":
        assert res.cost <= np.min(res.history["cost"]) + 1e-12 * abs(lq_opt)


def test_constant_step_gd_obeys_quadratic_theory(lq_disc, lq_opt):
    """Constant-step GD, eq. (21), on the quadratic LQ cost with eta = 1/L: monotone, and the
    optimality gap shrinks at least by (1 - mu/L)^2 per step (Hessian from exact gradient
    differences, independent of the optimiser)."""
    u0 = np.zeros((N_LQ, 1))
    g0 = lq_disc.gradient(u0).ravel()
    H = np.empty((N_LQ, N_LQ))
    for j in range(N_LQ):
        e = np.zeros((N_LQ, 1))
        e[j] = 1.0
        H[:, j] = lq_disc.gradient(e).ravel() - g0      # exact: the gradient is affine in u
    ev = np.linalg.eigvalsh(0.5 * (H + H.T))
    mu, L = ev[0], ev[-1]
    assert mu > 0
    eta = 1.0 / L
    one = bptt.minimize(lq_disc, u0, method="gd", step="constant", eta0=eta, max_iter=1)
    np.testing.assert_allclose(one.u.ravel(), -eta * g0, rtol=1e-14, atol=1e-300)
    n = 200
    res = bptt.minimize(lq_disc, u0, method="gd", step="constant", eta0=eta, max_iter=n)
    h = res.history
    assert np.all(h["eta"][1:] == eta) and np.all(h["accepted"])
    assert np.all(np.diff(h["cost"]) <= 1e-15 * lq_opt)
    gap0 = h["cost"][0] - lq_opt
    bound = (1.0 - mu / L) ** (2 * np.arange(n + 1)) * gap0
    assert np.all(h["cost"] - lq_opt <= bound * (1 + 1e-9) + 1e-13 * lq_opt)


@pytest.mark.parametrize("on_increase", ["reject", "paper"])
@pytest.mark.parametrize("eta0", [0.05, 2.0])
def test_on_increase_modes_moderate_eta0(lq_disc, lq_opt, on_increase, eta0):
    res = bptt.minimize(lq_disc, np.zeros((N_LQ, 1)), eta0=eta0, on_increase=on_increase,
                        max_iter=300)
    assert res.eta0 == eta0
    assert _rel(res.cost, lq_opt) <= 1e-8
    _check_best_iterate(lq_disc, res)


def test_huge_eta0_default_is_robust(lq_disc, lq_opt):
    res = bptt.minimize(lq_disc, np.zeros((N_LQ, 1)), eta0=1e6, max_iter=300)
    assert _rel(res.cost, lq_opt) <= 1e-8
    assert not np.all(res.history["accepted"])          # big steps were rejected
    _check_best_iterate(lq_disc, res)


def test_huge_eta0_paper_mode_keeps_finite_best_iterate(lq_disc):
    res = bptt.minimize(lq_disc, np.zeros((N_LQ, 1)), eta0=1e6, on_increase="paper",
                        max_iter=50)
    _check_best_iterate(lq_disc, res)
    assert res.cost <= lq_disc.cost(np.zeros((N_LQ, 1)))


# ---------------------------------------------------------------- parallel reactions
def test_parallel_reactions_optimum(parallel_reactions):
    N = 1000
    d = bptt.discretize(parallel_reactions, N, order=1)
    res = bptt.minimize(d, np.ones((N, 1)), max_iter=150)
    assert abs(-res.states[-1, 1] - examples.PARALLEL_REACTIONS_J) <= 1e-3
    assert abs(res.states[-1, 1] - 0.573545) <= 1e-3
    assert abs(res.u[0, 0] - examples.PARALLEL_REACTIONS_U0) <= 2e-2
    assert np.max(res.u) < 5.05                       # the penalised bound u <= 5 holds
    _check_best_iterate(d, res)


# ---------------------------------------------------------------- bookkeeping
def test_history_keys_and_lengths(nl_disc):
    res = bptt.minimize(nl_disc, test_control(40), max_iter=25)
    h = res.history
    assert set(h) == HIST_KEYS
    assert res.n_iter == 25
    for k in HIST_KEYS:
        assert h[k].shape == (res.n_iter + 1,), k
    assert h["accepted"].dtype == bool and h["accepted"][0]
    assert np.isnan(h["eta"][0]) and np.isnan(h["beta"][0])
    assert np.all(np.diff(h["time"]) >= 0)
    assert h["cost"][0] == nl_disc.cost(test_control(40))
    assert h["grad_norm"][0] == pytest.approx(np.linalg.norm(nl_disc.gradient(test_control(40))),
                                              rel=1e-14)
    assert res.n_eval >= res.n_iter + 1
    # accepted costs never increase with the default (reject) rule
    acc = h["cost"][h["accepted"]]
    assert np.all(np.diff(acc) <= 0)
    _check_best_iterate(nl_disc, res)
    assert "reached max_iter" in res.message and res.success


def test_paper_mode_best_iterate_when_cost_rises(nl_disc):
    res = bptt.minimize(nl_disc, test_control(40), eta0=5.0, on_increase="paper", max_iter=40)
    _check_best_iterate(nl_disc, res)


def test_max_iter_zero_returns_u0(nl_disc):
    u0 = test_control(40)
    res = bptt.minimize(nl_disc, u0, max_iter=0)
    np.testing.assert_array_equal(res.u, u0)
    assert res.n_iter == 0 and len(res.history["cost"]) == 1
    assert res.cost == nl_disc.cost(u0)


def test_u0_not_mutated(nl_disc):
    u0 = test_control(40)
    keep = u0.copy()
    bptt.minimize(nl_disc, u0, max_iter=5)
    np.testing.assert_array_equal(u0, keep)


def test_gtol_stops(lq_disc):
    res = bptt.minimize(lq_disc, np.zeros((N_LQ, 1)), gtol=1e-4, max_iter=500)
    assert "converged" in res.message and res.success
    g = res.history["grad_norm"]
    assert g[-1] <= 1e-4 * g[0] and res.n_iter < 500


@pytest.mark.parametrize("method", ["dai-yuan", "l-bfgs-b"])
def test_callback_stops(lq_disc, method):
    calls = []

    def cb(it, u, J, gn):
        assert u.shape == (N_LQ, 1) and np.isfinite(J) and gn >= 0
        calls.append(it)
        return it >= 3

    res = bptt.minimize(lq_disc, np.zeros((N_LQ, 1)), method=method, callback=cb, max_iter=100)
    assert calls == [1, 2, 3]
    assert res.n_iter <= 4
    if method != "l-bfgs-b":
        assert res.n_iter == 3 and "callback" in res.message


def test_dai_yuan_with_beta_max_zero_is_supersab_gd(nl_disc):
    """eq. (37) with beta = 0 is eq. (21): the two runs must be step-for-step identical."""
    u0 = test_control(40)
    a = bptt.minimize(nl_disc, u0, method="dai-yuan", beta_max=0.0, max_iter=40)
    b = bptt.minimize(nl_disc, u0, method="gd", step="supersab", max_iter=40)
    c = bptt.minimize(nl_disc, u0, method="momentum", beta=0.0, max_iter=40)
    for k in HIST_KEYS - {"time"}:
        np.testing.assert_array_equal(a.history[k], b.history[k], err_msg=k)
        np.testing.assert_array_equal(c.history[k], b.history[k], err_msg=k)
    np.testing.assert_array_equal(a.u, b.u)
    assert np.all(np.nan_to_num(a.history["beta"]) == 0.0)
    # and the CG run with the cap in place does differ (beta > 0 is used)
    d = bptt.minimize(nl_disc, u0, method="dai-yuan", max_iter=40)
    assert np.nanmax(d.history["beta"]) > 0 and d.cost != a.cost


def test_beta_max_caps_beta(nl_disc):
    res = bptt.minimize(nl_disc, test_control(40), method="fletcher-reeves", beta_max=0.3,
                        max_iter=40)
    assert np.nanmax(res.history["beta"]) <= 0.3


# ---------------------------------------------------------------- non-finite dynamics
@pytest.mark.parametrize("on_increase", ["reject", "paper"])
def test_nan_dynamics_for_large_u_does_not_raise(on_increase):
    pr = bptt.Problem(sqrt_dynamics, [0.0], 1.0, 1, terminal_cost=sqrt_terminal)
    d = bptt.discretize(pr, 30)
    u0 = np.zeros((30, 1))
    with pytest.raises(bptt.NonFiniteError):
        d.cost(np.full((30, 1), 3.5))
    res = bptt.minimize(d, u0, eta0=10.0, on_increase=on_increase, max_iter=60)
    _check_best_iterate(d, res)
    assert np.max(res.u) <= 3.0
    if on_increase == "paper":
        # eq. (38) as written has no rule for a non-finite J: the run stops, keeping u0
        assert res.status == "non_finite" and not res.success and "non-finite" in res.message
        assert res.cost <= d.cost(u0)
    else:
        # x(1) is largest for the rate-maximising u = 2.75 (d/du (u + sqrt(3-u)) = 0), which
        # lies 0.25 from the NaN edge: the steps into u > 3 were rejected, not fatal
        assert not np.all(res.history["accepted"])
        np.testing.assert_allclose(res.u, 2.75, atol=1e-3)
        assert res.success and res.status in ("converged", "max_iter")


def test_nonfinite_cost_at_u0_raises():
    pr = bptt.Problem(sqrt_dynamics, [0.0], 1.0, 1, terminal_cost=sqrt_terminal)
    d = bptt.discretize(pr, 10)
    with pytest.raises(bptt.NonFiniteError, match="u0"):
        bptt.minimize(d, np.full((10, 1), 4.0))


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw, match", [
    ({"method": "bfgs"}, "method"),
    ({"method": "DY"}, "method"),
    ({"step": "armijo"}, "step"),
    ({"on_increase": "ignore"}, "on_increase"),
    ({"eta0": -1.0}, "eta0"),
    ({"eta0": 0.0}, "eta0"),
    ({"eta0": np.nan}, "eta0"),
    ({"max_iter": -1}, "max_iter"),
    ({"max_iter": 2.5}, "max_iter"),
    ({"beta_max": -0.1}, "beta_max"),
    ({"d_plus": 0.9}, "SuperSAB"),
    ({"d_minus": 0.2, "d_minus2": 0.3}, "SuperSAB"),
])
def test_bad_options(lq_disc, kw, match):
    with pytest.raises(ValueError, match=match):
        bptt.minimize(lq_disc, np.zeros((N_LQ, 1)), **kw)


def test_bad_disc_and_u0(lq_disc):
    with pytest.raises(TypeError, match="disc"):
        bptt.minimize(make_lq(), np.zeros((N_LQ, 1)))
    with pytest.raises(ValueError, match="u must have shape"):
        bptt.minimize(lq_disc, np.zeros((N_LQ + 1, 1)))
    u = np.zeros((N_LQ, 1))
    u[3] = np.nan
    with pytest.raises(ValueError, match="u must be finite"):
        bptt.minimize(lq_disc, u)


@pytest.mark.parametrize("method", ["dai-yuan", "fletcher-reeves", "polak-ribiere",
                                    "hestenes-stiefel", "momentum", "gd", "l-bfgs-b"])
def test_exactly_zero_gradient_does_not_break_the_iteration(method):
    """A cost that does not depend on u has g = 0 exactly (this also happens in practice
    when forward differences round to zero near an optimum, cf. the sqrt problem above).
    Every method must return the finite u0 instead of producing a NaN direction."""
    pr = bptt.Problem(decay_no_control, [1.0], 1.0, 1, terminal_cost=square_terminal)
    d = bptt.discretize(pr, 10)
    u0 = np.full((10, 1), 0.3)
    np.testing.assert_array_equal(d.gradient(u0), 0.0)
    res = bptt.minimize(d, u0, method=method, max_iter=5)
    np.testing.assert_array_equal(res.u, u0)
    assert res.cost == d.cost(u0)


def test_fletcher_reeves_on_the_sqrt_problem_does_not_raise():
    pr = bptt.Problem(sqrt_dynamics, [0.0], 1.0, 1, terminal_cost=sqrt_terminal)
    d = bptt.discretize(pr, 30)
    res = bptt.minimize(d, np.zeros((30, 1)), method="fletcher-reeves", max_iter=60)
    _check_best_iterate(d, res)
    np.testing.assert_allclose(res.u, 2.75, atol=1e-3)
