"""The quadratic stage model of iLQR/DDP from exact derivatives, and the line search's
single forward pass (bptt.ilqr), against independent references: the discrete Riccati
optimum of the Euler LQ problem, central differences, and Discretization.trajectory."""
import numpy as np
import pytest
from numba import njit

import bptt
from bptt import examples
from bptt.ilqr import Model, ddp, ilqr
from bptt.study.compare.exact import lq_gradient, lq_hessian, with_exact_derivatives
from conftest import make_lq, make_nonlinear, test_control


def _rel(a, b):
    return abs(a - b) / abs(b)


@pytest.mark.parametrize("which, jacobian", [("hessian", "analytic"), ("gradient", "analytic"),
                                             ("gradient", "forward"), ("none", "forward")])
def test_lq_one_step_to_the_riccati_optimum(which, jacobian):
    """Every source of F0's second derivatives gives the exact discrete optimum in one
    undamped step (the model is the problem); the exact Hessian to round-off."""
    kw = {"none": {}, "gradient": {"running_cost_gradient": lq_gradient},
          "hessian": {"running_cost_gradient": lq_gradient,
                      "running_cost_hessian": lq_hessian}}[which]
    pr = make_lq().replace(**kw)
    N = 200
    d = bptt.discretize(pr, N, order=1, jacobian=jacobian)
    J_star = examples.lq_discrete_optimum(pr, N)
    one = ilqr(d, np.zeros((N, 1)), max_iter=1)
    assert one.history["eta"][1] == 1.0 and one.history["reg"][1] == 0.0
    assert _rel(one.cost, J_star) <= (1e-13 if which == "hessian" else 1e-10)
    assert _rel(one.history["cost"][0], J_star) > 1.0


def test_chain_exact_derivatives_same_optimum():
    """The chain with exact Jacobian and Hessians converges to the optimum of the
    finite-difference run (two independent derivative sources)."""
    pr = examples.oscillator_chain()
    N = 300
    fd = ilqr(bptt.discretize(pr, N, order=1), np.zeros((N, 2)), tol=1e-12)
    ex = ilqr(bptt.discretize(with_exact_derivatives("chain", pr), N, order=1,
                              jacobian="analytic"), np.zeros((N, 2)), tol=1e-12)
    assert fd.status == ex.status == "converged"
    assert _rel(ex.cost, fd.cost) <= 1e-9
    assert np.max(np.abs(ex.u - fd.u)) <= 1e-4 * np.max(np.abs(fd.u))


@njit(cache=True)
def lq_hessian_wrong(x, u, t, p):
    H = lq_hessian(x, u, t, p)
    H[0, 0] *= 2.0
    return H


@njit(cache=True)
def _hessian_wrong_shape(x, u, t, p):
    return np.zeros((2, 2))


def test_hessian_checked_when_the_problem_is_built():
    pr = make_lq()
    with pytest.raises(ValueError, match=r"running_cost_hessian\[0, 0\].*central differences"):
        pr.replace(running_cost_gradient=lq_gradient, running_cost_hessian=lq_hessian_wrong)
    with pytest.raises(ValueError, match="running_cost_hessian is given but "
                                         "running_cost_gradient is not"):
        pr.replace(running_cost_hessian=lq_hessian)
    with pytest.raises(ValueError, match="running_cost_hessian"):
        pr.replace(running_cost_gradient=lq_gradient, running_cost_hessian=_hessian_wrong_shape)


@pytest.mark.parametrize("cost_rule", ["adams", "gregory"])
def test_line_search_rollout_is_the_forward_pass(cost_rule):
    """The closed-loop trial of the line search is bitwise disc.trajectory of its controls
    (penalties, bounds clamped), so it can serve as the next linearisation's trajectory."""
    N = 60
    pr = make_nonlinear()
    for bounds in (None, (-0.4, 0.5)):
        d = bptt.discretize(pr.replace(u_bounds=bounds) if bounds else pr, N, order=1,
                            cost_rule=cost_rule)
        u = np.clip(test_control(N), -0.4, 0.5) if bounds else test_control(N)
        m = Model(d, False)
        assert m.linearize(d.trajectory(u)) and m.sweep(1.0)
        for alpha in (1.0, 0.25):
            tr = m.trial(alpha)
            ref = d.trajectory(tr.u.copy())
            for f in ("u", "x", "c", "f", "fc"):
                np.testing.assert_array_equal(getattr(tr, f), getattr(ref, f), err_msg=f)
            assert tr.cost == ref.cost
            if bounds:
                assert np.all((tr.u >= -0.4) & (tr.u <= 0.5))


@njit(cache=True)
def _raising_dynamics(x, u, t, p):
    if u[0] > 2.0:
        raise ValueError("control beyond 2")
    out = np.empty(1)
    out[0] = u[0] - x[0]
    return out


@njit(cache=True)
def _raising_cost(x, u, t, p):
    return x[0] * x[0] + u[0] * u[0]


def test_user_exception_in_the_line_search_is_named():
    pr = bptt.Problem(_raising_dynamics, [1.0], 1.0, 1, running_cost=_raising_cost)
    d = bptt.discretize(pr, 20, order=1)
    m = Model(d, False)
    assert m.linearize(d.trajectory(np.zeros((20, 1)))) and m.sweep(0.0)
    m.KFF[:] = 0.0
    m.KFF[7:] = 5.0          # the step pushes u past 2 from step 7 on
    m.KFB[:] = 0.0
    with pytest.raises(Exception, match=r"dynamics.*step 7"):
        m.trial(1.0)


@pytest.mark.parametrize("solver", [ilqr, ddp])
def test_exact_hessian_same_iterates_as_differences_on_nonlinear(solver):
    """On a nonlinear problem with penalties, the gradient-difference Hessian gives the
    same converged cost as second differences of F0."""
    from test_gradient import NL_DERIVATIVES
    N = 40
    a = solver(bptt.discretize(make_nonlinear(), N, order=1), test_control(N), tol=1e-12)
    b = solver(bptt.discretize(make_nonlinear(**NL_DERIVATIVES), N, order=1,
                               jacobian="analytic"), test_control(N), tol=1e-12)
    assert a.status == b.status == "converged"
    assert _rel(a.cost, b.cost) <= 1e-8


# ---------------------------------------------------------------- FDDP (multiple shooting)
from bptt.ilqr import fddp  # noqa: E402


def _gaps(d, u, X):
    F = np.array([X[i] + d.tau * d.problem.dynamics(X[i].copy(), u[i].copy(), i * d.tau,
                                                    d.problem.params.copy())
                  for i in range(d.N)])
    return np.max(np.abs(F - X[1:]))


@pytest.mark.parametrize("seed", [0, 1])
def test_fddp_lq_from_an_infeasible_guess(seed):
    """From random shooting nodes the gaps close and the exact discrete optimum is reached
    (one full Newton step of the multiple-shooting LQ problem), via minimize too."""
    pr = make_lq()
    N = 200
    d = bptt.discretize(pr, N, order=1, jacobian="analytic")
    J_star = examples.lq_discrete_optimum(pr, N)
    X = np.random.default_rng(seed).standard_normal((N + 1, 2))
    assert _gaps(d, np.zeros((N, 1)), np.vstack([pr.x0, X[1:]])) > 0.5
    res = bptt.minimize(d, np.zeros((N, 1)), method="fddp", x_guess=X)
    assert res.method == "fddp" and res.status == "converged", res.message
    assert _rel(res.cost, J_star) <= 1e-8
    assert res.history["gap"][0] > 0.5 and res.history["gap"][-1] == 0.0
    assert res.cost == d.cost(res.u)
    np.testing.assert_array_equal(res.states, d.simulate(res.u))


@pytest.mark.parametrize("guess", ["rollout", "line", "noisy"])
def test_fddp_parallel_reactions_same_optimum_as_ddp(guess):
    d = bptt.discretize(examples.parallel_reactions(weight=1e3), 1000, order=1)
    u0 = np.ones((1000, 1))
    ref = ddp(d, u0)
    X = {"rollout": None, "line": np.linspace([1.0, 0.0], [0.2, 0.5], 1001),
         "noisy": np.linspace([1.0, 0.0], [0.2, 0.5], 1001)
         + 0.05 * np.random.default_rng(3).standard_normal((1001, 2))}[guess]
    res = fddp(d, u0, x_guess=X, second_order=True, max_iter=100)
    assert ref.status == res.status == "converged", res.message
    assert _rel(res.cost, ref.cost) <= 1e-9
    assert res.history["gap"][-1] == 0.0
    if X is not None:
        assert res.history["gap"][0] > 1e-4
        # while gaps remain the history's cost is the multiple-shooting cost, not disc.cost
        assert np.all(np.isnan(res.history["grad_norm"][res.history["gap"] > 0]))


def test_fddp_bounded_lq_feasible_iterates_and_kkt():
    """Box bounds with gaps: every accepted iterate's controls stay in the box and the
    result agrees with iLQR's box-constrained optimum."""
    pr = make_lq().replace(u_bounds=(-0.6, 0.6))
    N = 200
    d = bptt.discretize(pr, N, order=1, jacobian="analytic")
    ref = ilqr(d, np.zeros((N, 1)), tol=1e-13)
    seen = []
    X = np.random.default_rng(5).standard_normal((N + 1, 2))
    res = fddp(d, np.zeros((N, 1)), x_guess=X, tol=1e-13,
               callback=lambda it, u, J, gn: seen.append(u.copy()) and False)
    assert ref.status == res.status == "converged", res.message
    assert np.any(np.abs(ref.u) == 0.6)                      # bounds active
    assert all(np.all(np.abs(u) <= 0.6) for u in seen) and np.all(np.abs(res.u) <= 0.6)
    assert _rel(res.cost, ref.cost) <= 1e-10
    assert np.max(np.abs(res.u - ref.u)) <= 1e-6


def test_fddp_status_honest_when_gaps_remain():
    pr = make_lq()
    N = 100
    d = bptt.discretize(pr, N, order=1, jacobian="analytic")
    X = 10.0 * np.random.default_rng(2).standard_normal((N + 1, 2))
    res = fddp(d, np.zeros((N, 1)), x_guess=X, max_iter=0)
    assert res.status == "max_iter" and "did not close" in res.message
    assert res.cost == d.cost(res.u)      # the rollout's cost, not the shooting cost


def test_fddp_bad_arguments():
    d = bptt.discretize(make_lq(), 20, order=1)
    with pytest.raises(ValueError, match="x_guess must be an array of shape"):
        fddp(d, np.zeros((20, 1)), x_guess=np.zeros((20, 2)))
    with pytest.raises(ValueError, match="x_guess must be finite"):
        fddp(d, np.zeros((20, 1)), x_guess=np.full((21, 2), np.nan))
    with pytest.raises(TypeError, match="option 'armijoo' is not used by method 'fddp'"):
        fddp(d, np.zeros((20, 1)), armijoo=0.1)
    with pytest.raises(TypeError, match="not used by method 'fddp'"):
        bptt.minimize(d, np.zeros((20, 1)), method="fddp", bogus=1)


# ---------------------------------------------------------------- memoised callable look-ups
def test_memoised_addresses_are_numbas():
    """The memo returns exactly numba's addresses, also after a recompile, and exceptions
    of user code still reach the caller with their message."""
    from numba.experimental import function_type as ft

    from bptt import _dispatch
    from bptt._signatures import VECTOR_FN
    assert _dispatch.installed()
    sig = VECTOR_FN.signature
    for get in (ft._get_wrapper_address, ft._get_jit_address):
        a = get(_raising_dynamics, sig)
        assert a == get(_raising_dynamics, sig) == get.__wrapped__(_raising_dynamics, sig) != 0
    pr = bptt.Problem(_raising_dynamics, [1.0], 1.0, 1, running_cost=_raising_cost)
    d = bptt.discretize(pr, 20, order=1)
    with pytest.raises(Exception, match="dynamics.*control beyond 2"):
        d.cost(np.full((20, 1), 3.0))
    _raising_dynamics.recompile()
    assert ft._get_jit_address(_raising_dynamics, sig) == \
        ft._get_jit_address.__wrapped__(_raising_dynamics, sig)
    assert d.cost(np.zeros((20, 1))) == bptt.discretize(pr, 20, order=1).cost(np.zeros((20, 1)))
    # overloads dropped without a recompile: the next look-up compiles afresh, never
    # returns the freed address
    _raising_dynamics._reset_overloads()
    assert not _raising_dynamics.overloads
    for get in (ft._get_wrapper_address, ft._get_jit_address):
        assert get(_raising_dynamics, sig) == get.__wrapped__(_raising_dynamics, sig) != 0
    assert d.cost(np.zeros((20, 1))) == bptt.discretize(pr, 20, order=1).cost(np.zeros((20, 1)))


def test_kept_numba_type_is_numbas():
    """The type kept on a jitted function is the interned object numba builds for it."""
    from numba import njit, types

    @njit
    def f(x):
        return x + 1.0

    assert f._numba_type_ is f._numba_type_ is types.Dispatcher(f)
    assert f(1.0) == 2.0
    assert isinstance(f._numba_type_, types.Dispatcher) and f._numba_type_.dispatcher is f


def test_fddp_user_exception_is_named():
    pr = bptt.Problem(_raising_dynamics, [1.0], 1.0, 1, running_cost=_raising_cost)
    d = bptt.discretize(pr, 20, order=1)
    X = np.linspace([1.0], [0.0], 21)
    with pytest.raises(Exception, match="dynamics.*control beyond 2"):
        fddp(d, np.full((20, 1), 3.0), x_guess=X)
    res = fddp(d, np.zeros((20, 1)), x_guess=X)       # the same problem, inside the region
    assert res.status == "converged" and res.history["gap"][0] > 0
