"""Control bounds as bounds: ``Problem(u_bounds=...)``, the box QP, control-limited iLQR/DDP
and L-BFGS-B with ``bounds=``.

References: the exact solution of each small box QP by enumerating its faces; the
exact discrete optimum of a bounded LQ problem from a dense QP (the Euler map
written out as ``x = Phi x0 + Gamma u`` in numpy, solved by scipy's bounded
least squares, an active-set method, ``lsq_linear(method="bvls")``); scipy's
L-BFGS-B with bounds on a nonlinear, penalty-free problem.
"""
import itertools

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import bptt
from bptt import _boxqp, examples
from bptt.controls import HeldControls
from bptt.ilqr import ddp, ilqr
from bptt.lbfgsb import lbfgsb


# ---------------------------------------------------------------- the box QP
def _faces_solution(H, q, lo, hi):
    """Exact box-QP minimiser by enumeration: every assignment of each entry to lower
    bound / upper bound / free, the face's stationary point, kept if it is feasible."""
    m = q.size
    best, best_v = None, np.inf
    for face in itertools.product((0, 1, 2), repeat=m):
        d = np.zeros(m)
        fixed = np.array([f != 2 for f in face])
        for j, f in enumerate(face):
            if f == 0:
                d[j] = lo[j]
            elif f == 1:
                d[j] = hi[j]
        if np.any(~np.isfinite(d[fixed])):
            continue
        fr = ~fixed
        if fr.any():
            d[fr] = np.linalg.solve(H[np.ix_(fr, fr)], -(q[fr] + H[np.ix_(fr, fixed)] @ d[fixed]))
        if np.all(d >= lo - 1e-12) and np.all(d <= hi + 1e-12):
            v = 0.5 * d @ H @ d + q @ d
            if v < best_v:
                best, best_v = d, v
    return best


def test_box_qp_is_the_exact_minimiser():
    rng = np.random.default_rng(7)
    worst = 0.0
    for trial in range(300):
        m = int(rng.integers(1, 5))
        A = rng.standard_normal((m, m))
        H = A @ A.T + 0.05 * np.eye(m)
        q = 3.0 * rng.standard_normal(m)
        lo, hi = -rng.uniform(0.0, 1.0, m), rng.uniform(0.0, 1.0, m)
        if trial % 4 == 0:
            lo[0] = -np.inf                 # an open side
        if trial % 5 == 0:
            hi[-1] = lo[-1] = 0.3 * lo[-1] if np.isfinite(lo[-1]) else -0.2   # a fixed entry
        d = 2.0 * rng.standard_normal(m)    # warm start, possibly outside the box
        idx, free, L, grad, step, trial_ = _boxqp.scratch(m)
        nf = _boxqp.solve(H, q, lo, hi, d, idx, free, L, grad, step, trial_)
        assert nf >= 0
        assert np.all(d >= lo) and np.all(d <= hi)
        ref = _faces_solution(H, q, lo, hi)
        worst = max(worst, np.max(np.abs(d - ref)) / max(1.0, np.max(np.abs(ref))))
        # the free set and the factor describe the solution: KKT signs, and L L^T = H_ff
        g = H @ d + q
        assert nf == int(free.sum()) and list(idx[:nf]) == list(np.flatnonzero(free))
        np.testing.assert_allclose(np.abs(g[free]), 0.0, atol=1e-9 * (1 + np.abs(q).max()))
        c = ~free
        assert np.all(((d[c] <= lo[c]) & (g[c] >= 0)) | ((d[c] >= hi[c]) & (g[c] <= 0)))
        f = np.flatnonzero(free)
        np.testing.assert_allclose(L[:nf, :nf] @ L[:nf, :nf].T, H[np.ix_(f, f)], rtol=1e-12,
                                   atol=1e-12)
    assert worst <= 1e-10, worst


def test_box_qp_refuses_an_indefinite_free_block():
    H = np.array([[1.0, 0.0], [0.0, -1.0]])
    d = np.zeros(2)
    sc = _boxqp.scratch(2)
    assert _boxqp.solve(H, np.array([0.5, 0.1]), -np.ones(2), np.ones(2), d, *sc) == -1


# ---------------------------------------------------------------- a bounded LQ problem
_A = [[0.0, 1.0], [-1.0, -0.2]]
_B = [[0.0, 0.4], [1.0, 0.0]]
_Q, _R, _S = np.diag([10.0, 1.0]), np.diag([0.1, 0.1]), np.diag([20.0, 2.0])
_X0, _TF, _N = np.array([2.0, 0.0]), 2.0, 80


def _lq(u_bounds=None):
    base = examples.linear_quadratic(_A, _B, _Q, _R, _S, _X0, _TF)
    return bptt.Problem(base.dynamics, base.x0, base.tf, base.n_u,
                        running_cost=base.running_cost, terminal_cost=base.terminal_cost,
                        params=base.params, dynamics_jacobian=base.dynamics_jacobian,
                        u_bounds=u_bounds)


def _lq_bounds(N):
    """u1 in [-3, 3]; u2 >= -1 - t/2 (time-varying), no upper bound; t_i = i tau."""
    t = np.arange(N) * (_TF / N)
    return (np.column_stack([np.full(N, -3.0), -1.0 - 0.5 * t]),
            np.column_stack([np.full(N, 3.0), np.full(N, np.inf)]))


def _dense_qp(N):
    """``J(u) = u^T H u / 2 + g^T u + c`` of the Euler map with the cost state of eq. (11)
    (``J = sum_i tau F0(x_i, u_i) + Phi0(x_N)``), written out independently."""
    A, B = np.array(_A), np.array(_B)
    n, m, tau = 2, 2, _TF / N
    Ad, Bd = np.eye(n) + tau * A, tau * B
    Phi, Gam = np.eye(n), np.zeros((n, N * m))
    H, g, c = np.zeros((N * m, N * m)), np.zeros(N * m), 0.0
    for i in range(N + 1):
        W = tau * _Q if i < N else _S
        xi = Phi @ _X0
        H += 2.0 * Gam.T @ W @ Gam
        g += 2.0 * Gam.T @ W @ xi
        c += xi @ W @ xi
        if i < N:
            Phi, Gam = Ad @ Phi, Ad @ Gam
            Gam[:, i * m:(i + 1) * m] += Bd
    H += 2.0 * tau * np.kron(np.eye(N), _R)
    return H, g, c


@pytest.fixture(scope="module")
def bounded_lq():
    lo, hi = _lq_bounds(_N)
    disc = bptt.discretize(_lq((lo, hi)), _N, order=1, jacobian="analytic")
    H, g, c = _dense_qp(_N)
    L = np.linalg.cholesky(H)
    ref = lsq_linear(L.T, -np.linalg.solve(L, g), bounds=(lo.ravel(), hi.ravel()),
                     method="bvls", tol=1e-15)
    u_star = ref.x.reshape(_N, 2)
    J_star = 0.5 * ref.x @ H @ ref.x + g @ ref.x + c
    return disc, u_star, J_star, (H, g, c)


def test_reference_is_the_discrete_problem_with_active_bounds(bounded_lq):
    disc, u_star, J_star, (H, g, c) = bounded_lq
    # the dense model is the package's discrete cost (at the optimum and elsewhere)
    assert abs(disc.cost(u_star) - J_star) <= 1e-12 * J_star
    w = np.random.default_rng(1).standard_normal(2 * _N)
    assert abs(disc.cost(w.reshape(_N, 2)) - (0.5 * w @ H @ w + g @ w + c)) <= 1e-11 * abs(c)
    # the unconstrained optimum (the discrete Riccati cost) violates the box
    u_free = np.linalg.solve(H, -g).reshape(_N, 2)
    lo, hi = disc.u_lower, disc.u_upper
    assert np.any(u_free < lo - 0.5)
    assert abs(0.5 * u_free.ravel() @ H @ u_free.ravel() + g @ u_free.ravel() + c
               - examples.lq_discrete_optimum(_lq(), _N)) <= 1e-12 * J_star
    # both bounds active over part of the horizon only, for both controls
    on = np.isclose(u_star, lo, rtol=0, atol=1e-12) | np.isclose(u_star, hi, rtol=0, atol=1e-12)
    assert np.all((0.1 < on.mean(axis=0)) & (on.mean(axis=0) < 0.9)), on.mean(axis=0)


def _feasible(disc, u):
    return bool(np.all(u >= disc.u_lower) and np.all(u <= disc.u_upper))


@pytest.mark.parametrize("solver", [ilqr, ddp])
def test_box_ddp_reaches_the_exact_discrete_optimum(bounded_lq, solver):
    disc, u_star, J_star, _ = bounded_lq
    seen = []

    def cb(it, u, J, gn):
        seen.append(_feasible(disc, u))
        return False

    res = solver(disc, np.zeros((_N, 2)), callback=cb)
    assert res.status == "converged", res.message
    assert seen and all(seen) and _feasible(disc, res.u)
    # FD Hessians of the running cost (~1e-8 relative) limit the controls, not the cost
    assert abs(res.cost - J_star) <= 1e-12 * J_star, (res.cost, J_star)
    assert np.max(np.abs(res.u - u_star)) <= 1e-6 * np.max(np.abs(u_star))
    # the projected gradient vanishes (KKT), the full one does not
    G = disc.gradient(res.u)
    assert res.history["grad_norm"][-1] <= 1e-6 * res.history["grad_norm"][0]
    assert np.linalg.norm(G) > 1e3 * res.history["grad_norm"][-1]
    assert res.n_iter <= 15


def test_lbfgsb_with_bounds_reaches_the_same_optimum(bounded_lq):
    disc, u_star, J_star, _ = bounded_lq
    seen = []
    res = lbfgsb(disc, np.zeros((_N, 2)), max_iter=2000,
                 callback=lambda it, u, J, gn: seen.append(_feasible(disc, u)) or False)
    assert res.success and all(seen) and _feasible(disc, res.u), res.message
    assert abs(res.cost - J_star) <= 1e-10 * J_star
    assert np.max(np.abs(res.u - u_star)) <= 1e-4 * np.max(np.abs(u_star))


def test_start_outside_the_box_is_clipped(bounded_lq):
    disc, u_star, J_star, _ = bounded_lq
    u0 = np.full((_N, 2), -10.0)
    for solver in (ilqr, lbfgsb):
        res = solver(disc, u0, max_iter=1)
        assert _feasible(disc, res.u)
        assert res.history["cost"][0] == disc.cost(np.maximum(u0, disc.u_lower))


def test_inactive_bounds_give_the_unbounded_optimum():
    loose = bptt.discretize(_lq((-1e6, 1e6)), _N, order=1, jacobian="analytic")
    free = bptt.discretize(_lq(), _N, order=1, jacobian="analytic")
    a, b = ilqr(loose, np.zeros((_N, 2))), ilqr(free, np.zeros((_N, 2)))
    assert a.status == b.status == "converged" and a.n_iter == b.n_iter == 1
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9 * np.max(np.abs(b.u)))


# ---------------------------------------------------------------- nonlinear: vs L-BFGS-B
def _reactions(u_max, N):
    pr = bptt.Problem(examples._pr_dynamics, [1.0, 0.0], 1.0, 1,
                      terminal_cost=examples._pr_terminal, u_bounds=(0.0, u_max))
    return bptt.discretize(pr, N, order=1)


@pytest.mark.parametrize("solver", [ilqr, ddp])
def test_nonlinear_box_ddp_matches_lbfgsb(solver):
    """Parallel reactions without the penalty of eq. (8): the bound u <= 1.5 is active over
    the last part of the horizon, u >= 0 nowhere."""
    disc = _reactions(1.5, 100)
    u0 = np.full((100, 1), 0.5)
    ref = lbfgsb(disc, u0, max_iter=3000)
    assert ref.success, ref.message
    seen = []
    # iLQR drops the dynamics' curvature that carries this problem (a cost linear in x(N)):
    # ~100 regularised steps, DDP ~6
    res = solver(disc, u0, max_iter=400,
                 callback=lambda it, u, J, gn: seen.append(_feasible(disc, u)) or False)
    assert res.status == "converged" and all(seen) and _feasible(disc, res.u), res.message
    on = np.isclose(res.u[:, 0], 1.5, rtol=0, atol=1e-12)
    assert 0.1 < on.mean() < 0.9, on.mean()
    assert res.cost <= ref.cost + 1e-9 * abs(ref.cost), (res.cost, ref.cost)
    assert abs(res.cost - ref.cost) <= 1e-8 * abs(ref.cost)
    assert np.max(np.abs(res.u - ref.u)) <= 1e-4


# ---------------------------------------------------------------- the bounds themselves
def test_bounds_forms_agree():
    N = 40
    t = np.arange(N) * (_TF / N)
    lo_arr, hi_arr = _lq_bounds(N)
    by_array = bptt.discretize(_lq((lo_arr, hi_arr)), N)
    by_callable = bptt.discretize(
        _lq((lambda s: np.array([-3.0, -1.0 - 0.5 * s]), lambda s: [3.0, np.inf])), N)
    np.testing.assert_array_equal(by_array.u_lower, by_callable.u_lower)
    np.testing.assert_array_equal(by_array.u_upper, by_callable.u_upper)
    const = bptt.discretize(_lq((-2.0, [1.0, 4.0])), N)
    assert const.u_lower.shape == (N, 2) and np.all(const.u_lower == -2.0)
    assert np.all(const.u_upper == [1.0, 4.0])
    assert not by_array.u_lower.flags.writeable
    assert bptt.discretize(_lq(), N).u_lower is None
    assert bptt.discretize(_lq((-np.inf, np.inf)), N).u_lower is None
    np.testing.assert_array_equal(t, by_array.t[:-1])
    # a changed copy keeps the bounds unless told otherwise
    pr = _lq((lo_arr, hi_arr))
    kept = bptt.discretize(pr.with_params(pr.params), N)
    np.testing.assert_array_equal(kept.u_lower, by_array.u_lower)
    assert bptt.discretize(pr.replace(u_bounds=None), N).u_lower is None


@pytest.mark.parametrize("u_bounds, match", [
    ((1.0, 0.0), r"lo <= hi.*lo = 1 > hi = 0"),
    (([0.0, np.nan], 1.0), "NaN"),
    ((np.inf, np.inf), r"lower bound is \+inf"),
    ((-1.0, -np.inf), "upper bound is -inf"),
    (([0.0, 1.0, 2.0], 3.0), r"shape \(n_u,\) = \(2,\)"),
    ((0.0,), "pair"),
    ("box", "pair"),
    ((None, 1.0), "lower side"),
    ((True, 1.0), "bool"),
])
def test_bad_bounds_are_refused(u_bounds, match):
    with pytest.raises((ValueError, TypeError), match=match):
        _lq(u_bounds)


@pytest.mark.parametrize("u_bounds, match", [
    ((np.zeros((7, 2)), 1.0), "7 rows but the grid has N = 40"),
    ((lambda t: [0.0, np.nan], 1.0), "NaN at t = 0"),
    ((lambda t: np.zeros(3), 1.0), r"shape \(2,\)"),
    ((0.0, lambda t: -1.0 if t > 1.0 else 1.0), r"lo <= hi"),
    ((lambda t: 1 / 0, 1.0), "callable failed"),
])
def test_bad_bounds_on_the_grid_are_refused(u_bounds, match):
    pr = _lq(u_bounds)
    with pytest.raises(ValueError, match=match):
        bptt.discretize(pr, 40)


def test_the_paper_methods_refuse_a_bounded_problem(bounded_lq):
    disc = bounded_lq[0]
    u0 = np.zeros((_N, 2))
    for method in ("dai-yuan", "gd", "momentum"):
        with pytest.raises(ValueError, match="does not honour the problem's u_bounds"):
            bptt.minimize(disc, u0, method=method, max_iter=1)
    with pytest.raises(ValueError, match="does not carry the problem's u_bounds"):
        bptt.minimize(HeldControls(disc, 4), np.zeros((_N // 4, 2)), method="l-bfgs-b")
    with pytest.raises(ValueError, match="does not carry the problem's u_bounds"):
        lbfgsb(HeldControls(disc, 4), np.zeros((_N // 4, 2)))
    for method in ("ilqr", "ddp", "l-bfgs-b"):
        res = bptt.minimize(disc, u0, method=method, max_iter=2)
        assert _feasible(disc, res.u)
