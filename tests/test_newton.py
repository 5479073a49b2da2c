"""Second derivatives of the dynamics in the Riccati sweeps (bptt.ilqr): the stagewise
Newton step against the dense Newton step of the discrete cost, and the second
derivatives from differences of the exact Jacobian against second differences of the
dynamics; the parallel stage model against the serial one."""
import numpy as np
import pytest
from numba import njit

import bptt
from bptt import _ilqr_kernels as IK
from bptt.ilqr import Model, ddp, ilqr, newton
from conftest import make_nonlinear, nl_jacobian
from test_gradient import nl_equality_jacobian, nl_inequality_jacobian, nl_running_gradient


@njit(cache=True)
def nl_running_hessian(x, u, t, p):
    """Second derivatives of conftest.nl_running (its gradient: test_gradient's)."""
    H = np.zeros((5, 5))
    H[0, 0], H[1, 1], H[3, 3], H[4, 4] = 2.0, 1.0, 0.2, 0.2
    H[0, 2] = H[2, 0] = 0.05 * u[1]
    H[0, 4] = H[4, 0] = 0.05 * x[2]
    H[2, 4] = H[4, 2] = 0.05 * x[0]
    return H


N = 12


def smooth(jacobian=True):
    """The nonlinear test problem without penalties (their model is Gauss–Newton), exact
    running-cost derivatives, with or without the exact dynamics Jacobian."""
    kw = dict(inequality=None, equality=None, final=None, inequality_weight=0.0,
              equality_weight=0.0, final_weight=0.0, running_cost_gradient=nl_running_gradient,
              running_cost_hessian=nl_running_hessian)
    if jacobian:
        kw["dynamics_jacobian"] = nl_jacobian
    return bptt.discretize(make_nonlinear(**kw), N, order=1,
                           jacobian="analytic" if jacobian else "forward")


def start():
    t = np.arange(N) / N
    return np.column_stack([0.8 * np.cos(3 * t), 0.5 - t])


def linear_step(m):
    """The step ``du`` of the sweep's feedback law on the linearised map (no rollout)."""
    n = m.disc.n_x
    dx, du = np.zeros(n), np.empty_like(m.tr.u)
    for i in range(m.disc.N):
        du[i] = m.KFF[i] + m.KFB[i] @ dx
        A = np.eye(n) + m.tau * m.XJ[i, :n, :n]
        B = m.tau * m.UJ[i, :n, :]
        dx = A @ dx + B @ du[i]
    return du


def _central(d, u, h):
    w = u.ravel()
    H = np.empty((w.size, w.size))
    for j in range(w.size):
        e = np.zeros_like(w)
        e[j] = h
        H[:, j] = (d.gradient((w + e).reshape(u.shape)).ravel()
                   - d.gradient((w - e).reshape(u.shape)).ravel()) / (2 * h)
    return H


def dense_hessian(d, u, h=4e-3):
    """Hessian of the discrete cost: Richardson-extrapolated central differences of the
    exact adjoint gradient (error O(h^4))."""
    H = (4.0 * _central(d, u, h / 2) - _central(d, u, h)) / 3.0
    return 0.5 * (H + H.T)


@pytest.mark.parametrize("jacobian", [True, False])
def test_stagewise_newton_step_is_newtons_step(jacobian):
    """With mu = 0 the sweep's step is -H^-1 g, H the dense Hessian of J(u) from central
    differences of the exact gradient: the costate-weighted second derivatives make the
    quadratic model the Taylor model of the discrete cost (Pantoja 1988). From the exact
    Jacobian (forward differences of it) or second differences of lam . phi."""
    d = smooth(jacobian)
    u = start()
    m = Model(d, "newton")
    assert m.linearize(d.trajectory(u)) and m.sweep(0.0)
    du = linear_step(m)
    exact = smooth(True)            # the reference always from the exact gradient
    g = exact.gradient(u).ravel()
    H = dense_hessian(exact, u)
    assert np.all(np.linalg.eigvalsh(H) > 0)
    ref = -np.linalg.solve(H, g)
    err = np.max(np.abs(du.ravel() - ref)) / np.max(np.abs(ref))
    # measured: 6e-8 (forward differences of the exact Jacobian, h ~ sqrt(eps)) and 1.2e-4
    # (second differences with h ~ eps^1/4 and difference Jacobians)
    assert err <= (5e-7 if jacobian else 1e-3)
    # the Gauss-Newton sweep (iLQR) is not Newton's step here: the dynamics are curved
    gn = Model(d, "gauss-newton")
    assert gn.linearize(d.trajectory(u)) and gn.sweep(0.0)
    assert np.max(np.abs(linear_step(gn).ravel() - ref)) / np.max(np.abs(ref)) > 1e-3


def test_newton_converges_quadratically_ilqr_linearly():
    """From the same start: stagewise Newton gets |g| to 1e-10 |g0| in a few iterations,
    each (above the round-off floor) squaring the error; iLQR (Gauss–Newton, the
    dynamics' curvature dropped) only shrinks it by a constant factor per iteration.
    Measured: Newton 0.90, 0.14, 6.6e-3, 6.9e-5, 1.2e-9, 8.6e-13 (5 iterations); iLQR
    after 5 iterations 1.1e-4, a factor ~0.3 per iteration."""
    d = smooth()
    u0 = start()
    nw = newton(d, u0, max_iter=30, tol=0.0, gtol=1e-10)
    assert nw.status == "converged" and "|g| <= 1e-10 |g0|" in nw.message
    g = np.asarray(nw.history["grad_norm"])
    assert nw.n_iter <= 8 and np.all(np.isfinite(g))
    pairs = [(a, b) for a, b in zip(g[:-1], g[1:]) if b > 1e-10]
    assert len(pairs) >= 3
    for a, b in pairs:
        assert b <= 5.0 * a * a
    gn = ilqr(d, u0, max_iter=nw.n_iter, tol=0.0)
    assert gn.history["grad_norm"][-1] > 1e4 * g[-2]
    assert abs(nw.cost - gn.cost) <= 1e-6 * abs(nw.cost) and nw.cost <= gn.cost + 1e-15


def test_ddp_from_the_exact_jacobian_matches_second_differences():
    """DDP's V_x-weighted second derivatives from forward differences of the exact
    Jacobian (1 + n + m calls per step) give the sweep of the second differences of
    V_x . phi to their O(eps^1/4) accuracy, and the same optimum."""
    u = start()
    sweeps = []
    for jac in (True, False):
        d = smooth(jac)
        m = Model(d, "ddp")
        assert m.has_jac == int(jac)
        assert m.linearize(d.trajectory(u)) and m.sweep(0.0)
        sweeps.append(m.KFF.copy())
    assert np.max(np.abs(sweeps[0] - sweeps[1])) <= 1e-4 * np.max(np.abs(sweeps[0]))
    a = ddp(smooth(True), u, tol=1e-13)
    b = ddp(smooth(False), u, tol=1e-13)
    assert a.status == b.status == "converged"
    assert abs(a.cost - b.cost) <= 1e-12 * abs(b.cost)


def test_parallel_stage_model_is_bitwise_the_serial():
    """The stage model on two threads is bitwise the serial kernel's, with exact and
    with differenced constraint Jacobians; the exact ones agree with the differences."""
    pr = make_nonlinear(running_cost_gradient=nl_running_gradient)
    d = bptt.discretize(pr, 40, order=1)
    u = np.random.default_rng(3).normal(size=(40, 2))
    tr = d.trajectory(u)
    m = Model(d)
    XJ, UJ = d.jacobians(tr)
    fns = pr.functions()
    outs = []
    for cmode in (0, IK.CMODE_G | IK.CMODE_H):
        for workers in (0, 1, 2):
            HZ, G0, GZ = np.empty_like(m.HZ), np.zeros_like(m.G0), np.zeros_like(m.GZ)
            args = (fns.running_cost, fns.inequality, fns.equality, m.dF0, m.d2F0,
                    nl_inequality_jacobian, nl_equality_jacobian, m.hmode, cmode, m.w[0], m.w[1], m.p, 1, d.tau, tr.x, tr.u, XJ,
                    UJ, HZ, G0, GZ)
            if workers == 0:
                assert IK.stage_hessians(*args) == -1
            else:
                st = np.ones(40, dtype=np.int64)
                IK.stage_hessians_parallel(*args, st, workers)
                assert not st.any()
            outs.append((HZ, GZ))
    for H, G in outs[1:3]:
        np.testing.assert_array_equal(H, outs[0][0])
        np.testing.assert_array_equal(G, outs[0][1])
    for H, G in outs[4:]:
        np.testing.assert_array_equal(H, outs[3][0])
    assert np.max(np.abs(outs[3][0] - outs[0][0])) <= 1e-6 * np.max(np.abs(outs[0][0]))


@njit(cache=True)
def _gradient_raises(x, u, t, p):
    if x[0] > 1e3:
        raise ValueError("running cost gradient: state out of range")
    return nl_running_gradient(x, u, t, p)


def test_user_exception_in_the_parallel_stage_model_keeps_its_message():
    pr = make_nonlinear(running_cost_gradient=_gradient_raises)
    d = bptt.discretize(pr, N, order=1)
    tr = d.trajectory(start())
    bad = tr.x.copy()
    bad[5, 0] = 2e3
    tr_bad = type(tr)(u=tr.u, x=bad, c=tr.c, f=tr.f, fc=tr.fc, cost=tr.cost)
    with pytest.raises(ValueError, match="state out of range"):
        Model(d).linearize(tr_bad)


def test_newton_routes_and_checks():
    d = smooth()
    u0 = start()
    a = bptt.minimize(d, u0, method="newton", max_iter=3)
    b = newton(d, u0, max_iter=3)
    assert a.method == b.method == "newton"
    np.testing.assert_array_equal(a.u, b.u)
    with pytest.raises(ValueError, match="curvature must be one of"):
        Model(d, "hessian")
    with pytest.raises(ValueError, match="second_order must be True, False or 'newton'"):
        bptt.minimize(d, u0, method="fddp", second_order="yes")
    with pytest.raises(ValueError, match="cannot optimise design parameters"):
        bptt.minimize(d, u0, method="newton", design=[0])
