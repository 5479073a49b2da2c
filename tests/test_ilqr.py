"""iLQR / DDP (bptt.ilqr) against independent references.

References: the discrete Riccati recursion (Euler LQ), the published optima of
parallel reactions and catalyst mixing, scipy's L-BFGS-B on the same discrete
problems, and the adjoint gradient of Sec. III.
"""
import numpy as np
import pytest

import bptt
from bptt import examples
from bptt.ilqr import ddp, ilqr
from conftest import (decay_no_control, make_lq, make_nonlinear, sqrt_dynamics, sqrt_terminal,
                      square_terminal, test_control)

HIST_KEYS = {"cost", "grad_norm", "eta", "beta", "time", "accepted", "reg"}


def _rel(a, b):
    return abs(a - b) / abs(b)


def _riccati_controls(pr, N):
    """Optimal Euler-LQ controls by the textbook discrete Riccati recursion (closed loop)."""
    A, B, Q, R, S = examples.lq_matrices(pr)
    tau = pr.tf / N
    Ad, Bd = np.eye(A.shape[0]) + tau * A, tau * B
    P, gains = S, []
    for _ in range(N):
        K = np.linalg.solve(tau * R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        gains.append(K)
        P = tau * Q + Ad.T @ P @ Ad - Ad.T @ P @ Bd @ K
    x, u = pr.x0.copy(), np.empty((N, B.shape[1]))
    for i, K in enumerate(gains[::-1]):
        u[i] = -K @ x
        x = Ad @ x + Bd @ u[i]
    return u


def _check_result(disc, res):
    """Bookkeeping shared by every run: the result is the last accepted iterate."""
    h = res.history
    assert set(h) == HIST_KEYS
    for k in HIST_KEYS:
        assert h[k].shape == (res.n_iter + 1,), k
    assert h["accepted"].dtype == bool and h["accepted"][0]
    assert np.isnan(h["eta"][0]) and np.all(np.isnan(h["beta"]))
    assert np.all(np.diff(h["time"]) >= 0)
    assert np.all(np.diff(h["cost"][h["accepted"]]) < 0)     # monotone line search
    assert np.all((h["eta"][h["accepted"]][1:] > 0) & (h["eta"][h["accepted"]][1:] <= 1))
    assert res.cost == disc.cost(res.u) == h["cost"][-1] == np.min(h["cost"])
    np.testing.assert_array_equal(res.states, disc.simulate(res.u))
    assert res.eta0 != res.eta0                              # NaN: no learning rate
    assert res.success == (res.status in ("converged", "max_iter", "callback"))


# ---------------------------------------------------------------- Euler LQ: one Newton step
@pytest.mark.parametrize("N, jacobian", [(50, "analytic"), (50, "forward"), (400, "central")])
def test_lq_exact_in_one_iteration(N, jacobian):
    pr = make_lq()
    d = bptt.discretize(pr, N, order=1, jacobian=jacobian)
    J_star = examples.lq_discrete_optimum(pr, N)
    one = ilqr(d, np.zeros((N, 1)), max_iter=1)
    assert one.n_iter == 1 and one.history["eta"][1] == 1.0 and one.history["reg"][1] == 0.0
    assert _rel(one.cost, J_star) <= 1e-10
    assert _rel(one.history["cost"][0], J_star) > 1.0        # the start is far from it
    # the step lands on the Riccati controls (differences only in the FD Hessians)
    u_star = _riccati_controls(pr, N)
    assert np.max(np.abs(one.u - u_star)) <= 1e-6 * np.max(np.abs(u_star))
    # and the next sweep sees nothing left to gain
    res = ilqr(d, np.zeros((N, 1)))
    assert res.status == "converged" and res.n_iter == 1, res
    _check_result(d, res)


def test_lq_gradient_at_the_optimum_is_tiny():
    pr = make_lq()
    d = bptt.discretize(pr, 50, jacobian="analytic")
    res = ilqr(d, np.zeros((50, 1)))
    g = d.gradient(res.u)
    assert res.history["grad_norm"][-1] == np.linalg.norm(g)
    assert np.linalg.norm(g) <= 1e-8 * res.history["grad_norm"][0]


# ---------------------------------------------------------------- the adjoint's gradient
@pytest.mark.parametrize("solver, jacobian", [(ilqr, "forward"), (ddp, "forward"),
                                              (ilqr, "central"), (ilqr, "exact")])
def test_grad_norm_is_the_adjoints(solver, jacobian):
    """Every history entry's |g| is the adjoint gradient of Sec. III at that iterate
    (bitwise: the same Jacobian columns, the same order of operations), also with the
    exact cost row from derivative callables."""
    N = 40
    if jacobian == "exact":
        from test_gradient import NL_DERIVATIVES
        d = bptt.discretize(make_nonlinear(**NL_DERIVATIVES), N, order=1, jacobian="analytic")
    else:
        d = bptt.discretize(make_nonlinear(), N, order=1, jacobian=jacobian)
    seen = []

    def cb(it, u, J, gn):
        seen.append((u.copy(), J, gn))
        return False

    res = solver(d, test_control(N), max_iter=6, callback=cb)
    assert len(seen) >= 3
    for u, J, gn in seen:
        Jd, G = d.value_and_gradient(u)
        assert J == Jd and gn == np.linalg.norm(G)
    _check_result(d, res)


# ---------------------------------------------------------------- parallel reactions
@pytest.fixture(scope="module")
def pr_disc():
    return bptt.discretize(examples.parallel_reactions(weight=1e3), 1000, order=1)


def test_parallel_reactions_ddp(pr_disc):
    res = ddp(pr_disc, np.ones((1000, 1)))
    assert res.status == "converged" and res.n_iter <= 10, res
    # scipy's L-BFGS-B on the same discrete problem (1581 iterations, |g| = 7e-8) reaches
    # -0.5738191386026; the discrete, penalised optimum lies 2.7e-4 below the continuous
    # J* = -0.573545 (Euler error + the penalised bound u <= 5)
    assert abs(res.cost - (-0.5738191386026)) <= 1e-10
    assert abs(res.cost - examples.PARALLEL_REACTIONS_J) <= 5e-4
    assert abs(res.u[0, 0] - examples.PARALLEL_REACTIONS_U0) <= 2e-2
    assert 5.0 < np.max(res.u) < 5.05                       # on the penalised bound at the end
    assert res.history["grad_norm"][-1] <= 1e-6 * res.history["grad_norm"][0]
    _check_result(pr_disc, res)


def test_parallel_reactions_ilqr_stays_in_the_valid_region(pr_disc):
    """With a cost linear in x(N) the Gauss-Newton model has no curvature in u (only the
    dynamics have it): iLQR degrades to a regularised gradient method. It must still
    decrease the cost without jumping into the region where the Euler map blows up
    (|u| large: 1 - tau (u + u^2/2) < -1), where the discrete cost is unbounded below."""
    res = ilqr(pr_disc, np.ones((1000, 1)), max_iter=30)
    _check_result(pr_disc, res)
    assert -0.5738191386026 <= res.cost < -0.57
    assert np.all(np.abs(res.u) < 6)


# ---------------------------------------------------------------- catalyst mixing
def test_catalyst_mixing_ddp():
    N = 1000
    d = bptt.discretize(examples.catalyst_mixing(weight=1e3), N, order=1)
    res = ddp(d, np.full((N, 1), 0.5), max_iter=300)
    _check_result(d, res)
    assert res.status == "converged", res
    assert res.history["grad_norm"][-1] <= 1e-3 * res.history["grad_norm"][0]
    # bang-singular-bang: on the singular arc the cost has no curvature in u and
    # first-order methods crawl; scipy's L-BFGS-B on the same discrete problem stands at
    # -0.0481097 after 20000 iterations (|g| = 1.8e-5), DY + SuperSAB at -0.0480585 after
    # 3000. The discrete, penalised optimum lies below J* = -0.0480557 (Euler error, the
    # penalised bounds, and the Euler map rewards chattering on the singular arc)
    assert res.cost <= -0.0481096
    assert abs(res.cost - examples.CATALYST_J) <= 1.5e-4
    assert np.all(res.u > -1e-3) and np.all(res.u < 1.001)    # the penalised bounds hold
    t = d.t[:N]
    assert np.all(res.u[t < 0.12] > 0.9)                      # the first bang arc, u = 1
    assert np.all(np.abs(res.u[t > 0.75]) < 1e-3)             # the last one, u = 0


# ---------------------------------------------------------------- nonlinear: L-BFGS-B agrees
@pytest.fixture(scope="module")
def chain():
    N = 200
    d = bptt.discretize(examples.oscillator_chain(), N, order=1)
    ref = bptt.minimize(d, np.zeros((N, 2)), method="l-bfgs-b", max_iter=3000, gtol=1e-9)
    return d, ref


@pytest.mark.parametrize("solver", [ilqr, ddp])
def test_chain_agrees_with_lbfgsb(chain, solver):
    d, ref = chain
    res = solver(d, np.zeros((d.N, 2)))
    assert res.status == "converged" and res.n_iter <= 8, res
    assert _rel(res.cost, ref.cost) <= 1e-10
    assert np.max(np.abs(res.u - ref.u)) <= 1e-4 * np.max(np.abs(ref.u))
    _check_result(d, res)


def test_minimize_routes_to_ilqr(chain):
    d, _ = chain
    a = bptt.minimize(d, np.zeros((d.N, 2)), method="ilqr", max_iter=3)
    b = ilqr(d, np.zeros((d.N, 2)), max_iter=3)
    assert a.method == "ilqr"
    np.testing.assert_array_equal(a.history["cost"], b.history["cost"])
    np.testing.assert_array_equal(a.u, b.u)


# ---------------------------------------------------------------- edge cases
@pytest.mark.parametrize("solver", [ilqr, ddp])
def test_zero_gradient_returns_u0(solver):
    d = bptt.discretize(bptt.Problem(decay_no_control, [1.0], 1.0, 1,
                                     terminal_cost=square_terminal), 10)
    u0 = np.full((10, 1), 0.3)
    res = solver(d, u0)
    np.testing.assert_array_equal(res.u, u0)
    assert res.status == "converged" and res.n_iter == 0 and "exactly zero" in res.message


@pytest.mark.parametrize("solver", [ilqr, ddp])
def test_nan_region_is_rejected_not_fatal(solver):
    d = bptt.discretize(bptt.Problem(sqrt_dynamics, [0.0], 1.0, 1,
                                     terminal_cost=sqrt_terminal), 30)
    res = solver(d, np.zeros((30, 1)), max_iter=60)
    _check_result(d, res)
    np.testing.assert_allclose(res.u, 2.75, atol=1e-3)


def test_nonfinite_u0_raises():
    d = bptt.discretize(bptt.Problem(sqrt_dynamics, [0.0], 1.0, 1,
                                     terminal_cost=sqrt_terminal), 10)
    with pytest.raises(bptt.NonFiniteError, match="u0"):
        ilqr(d, np.full((10, 1), 4.0))


def test_callback_max_iter_zero_and_u0_untouched(chain):
    d, _ = chain
    u0 = np.zeros((d.N, 2))
    calls = []
    res = ilqr(d, u0, callback=lambda it, u, J, gn: calls.append(it) or it >= 2)
    assert calls == [1, 2] and res.status == "callback" and res.n_iter == 2 and res.success
    np.testing.assert_array_equal(u0, 0.0)
    zero = ilqr(d, u0, max_iter=0)
    assert zero.n_iter == 0 and zero.status == "max_iter"
    np.testing.assert_array_equal(zero.u, u0)
    assert zero.cost == d.cost(u0)


def test_higher_adams_order_is_refused():
    d = bptt.discretize(make_lq(), 20, order=2)
    with pytest.raises(ValueError, match="order"):
        ilqr(d, np.zeros((20, 1)))


@pytest.mark.parametrize("kw, err, match", [
    ({"max_iter": -1}, ValueError, "max_iter"),
    ({"tol": -1.0}, ValueError, "tol"),
    ({"mu0": np.nan}, ValueError, "mu0"),
    ({"mu_min": 0.0}, ValueError, "mu_min"),
    ({"mu_factor": 1.0}, ValueError, "mu_factor"),
    ({"armijo": 1.0}, ValueError, "armijo"),
    ({"max_halvings": 2.5}, ValueError, "max_halvings"),
    ({"eta0": 1.0}, TypeError, "eta0"),
])
def test_bad_options(kw, err, match):
    d = bptt.discretize(make_lq(), 20)
    with pytest.raises(err, match=match):
        ilqr(d, np.zeros((20, 1)), **kw)


def test_bad_disc_and_u0():
    with pytest.raises(TypeError, match="disc"):
        ilqr(make_lq(), np.zeros((20, 1)))
    d = bptt.discretize(make_lq(), 20)
    with pytest.raises(ValueError, match="u must have shape"):
        ilqr(d, np.zeros((21, 1)))
