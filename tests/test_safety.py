"""Memory safety of the user callables, argument checks of the public methods, an
immutable Problem, non-finite values that name their callable, and user derivatives
checked at build time.

Each misbehaving callable is a module-level ``@njit(cache=True)`` function that
misbehaves only off the probe points of ``Problem`` (x0, u = 0 or 0.1, t = 0, tf/2,
tf): inside a time window, for large controls, or at the final state. So what is
tested is the verification of the visited path (``Discretization.verify``, run by
default at the first pass) and the kernels' copies of the arguments.
"""
import numpy as np
import pytest
from numba import njit

import bptt
from conftest import cost, dyn

N, TF = 20, 1.0          # tau = 0.05: the window 0.6 < t < 0.9 holds steps 12..18 (12 tau > 0.6)
U = 0.3 * np.ones((N, 1))
BIG = U.copy()
BIG[10:12] = 3.0         # u > 2 only at steps 10 and 11


@njit(cache=True)
def term(x, p):
    return x[0] * x[0]


def problem(**kw):
    kw.setdefault("running_cost", cost)
    return bptt.Problem(kw.pop("dynamics", dyn), [1.0], TF, 1, **kw)


# ------------------------------------------------------------------ writes into arguments
@njit(cache=True)
def dyn_writes_x_late(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0]
    if 0.6 < t < 0.9:
        x[0] += 0.1
    return out


@njit(cache=True)
def dyn_writes_p_late(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0] + p[0]
    if 0.6 < t < 0.9:
        p[0] += 1.0
    return out


@njit(cache=True)
def cost_writes_u_late(x, u, t, p):
    v = x[0] * x[0] + 0.1 * u[0] * u[0]
    if 0.6 < t < 0.9:
        u[0] = 5.0
    return v


@njit(cache=True)
def term_writes_xN(x, p):       # x(N) < 0.9 (x0 = 1): only at the final state
    v = x[0] * x[0]
    if x[0] < 0.9:
        x[0] = 100.0
    return v


@pytest.mark.parametrize("kw, name, arg", [
    (dict(dynamics=dyn_writes_x_late), "dynamics", "x[0]"),
    (dict(dynamics=dyn_writes_p_late, params=[0.0]), "dynamics", "p[0]"),
    (dict(running_cost=cost_writes_u_late), "running_cost", "u[0]"),
])
def test_a_write_on_the_visited_path_names_callable_argument_step_and_time(kw, name, arg):
    """Before: the write changed the trajectory and the gradient silently (the kernels
    passed live rows of the state array)."""
    d = bptt.discretize(problem(**kw), N)
    with pytest.raises(ValueError, match=rf"^{name} writes into its argument "
                                         rf"{arg[0]} \({arg[0]}\[0\] changed .* at step 1[2-8] "
                                         r"\(t = 0\.[6-9]\d*\)"):
        d.cost(U)


def test_a_terminal_cost_writing_into_x_N_is_named():
    d = bptt.discretize(problem(terminal_cost=term_writes_xN), N)
    with pytest.raises(ValueError, match=r"^terminal_cost writes into its argument x "
                                         r"\(x\[0\] changed from .* to 100 at the final "
                                         r"state x\(N\), step N = 20"):
        d.cost(U)


@pytest.mark.parametrize("kw, clean", [
    (dict(dynamics=dyn_writes_x_late), {}),
    (dict(running_cost=cost_writes_u_late), {}),
    (dict(terminal_cost=term_writes_xN), dict(terminal_cost=term)),
])
def test_writes_cannot_change_results_even_unverified(kw, clean):
    """With check=False the write still reaches only the callable's own copy: states,
    cost and gradient are bitwise those of the same callable without the write, on 1
    and 2 threads (before: up to 1e41 relative, and thread-count dependent)."""
    ref = bptt.discretize(problem(**clean), N, order=2)
    J0, G0 = ref.value_and_gradient(U)
    for threads in (1, 2):
        d = bptt.discretize(problem(**kw), N, order=2, threads=threads, check=False)
        J, G = d.value_and_gradient(U)
        assert J == J0
        np.testing.assert_array_equal(G, G0)
        np.testing.assert_array_equal(d.simulate(U), ref.simulate(U))


# ------------------------------------------------------------------ out-of-range indices
@njit(cache=True)
def dyn_reads_oob_big_u(x, u, t, p):
    out = np.empty(1)
    k = 5 if u[0] > 2.0 else 0
    out[0] = -x[k] + u[0]
    return out


@njit(cache=True)
def dyn_writes_oob_big_u(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0]
    if u[0] > 2.0:
        x[40] = 1.0
    return out


@njit(cache=True)
def cost_reads_oob_at_stages(x, u, t, p):    # only at RK4 stage times (t = 0.025, 0.05)
    k = 3 if 0.0 < t < 0.06 and abs(t - 0.05) > 0.01 else 0
    return x[k] * x[k]


@pytest.mark.parametrize("fn, what", [(dyn_reads_oob_big_u, r"reads x\[5\]"),
                                      (dyn_writes_oob_big_u, r"writes x\[40\]")])
def test_out_of_range_on_the_visited_path_only_is_an_error(fn, what):
    """Before: unnoticed (run-to-run different costs) or the process aborted."""
    d = bptt.discretize(problem(dynamics=fn), N)
    assert np.isfinite(d.cost(U))          # u <= 2: the branch is not visited
    d = bptt.discretize(problem(dynamics=fn), N)
    with pytest.raises(IndexError, match=rf"^dynamics {what} at step 1[01] \(t = 0\.5"
                                         r".*but x has n_x = len\(x0\) = 1 entries"):
        d.cost(BIG)


def test_out_of_range_at_rk4_stage_points_is_an_error():
    d = bptt.discretize(problem(running_cost=cost_reads_oob_at_stages), N, order=3)
    with pytest.raises(IndexError, match=r"^running_cost reads x\[3\] at step 0 \(t = 0\), "
                                         r"at RK4 stage [23] of the start-up step"):
        d.cost(U)


def test_the_first_gradient_is_verified_and_verify_is_public():
    """The adjoint's points (finite differences) are verified at the first gradient,
    and ``verify`` can be called on any controls (the optimiser's final iterate)."""
    d = bptt.discretize(problem(dynamics=dyn_reads_oob_big_u), N)
    d.cost(U)
    with pytest.raises(IndexError, match=r"^dynamics reads x\[5\] at step 1[01]"):
        d.gradient(BIG)
    d = bptt.discretize(problem(dynamics=dyn_reads_oob_big_u), N, check=False)
    d.verify(U)
    with pytest.raises(IndexError, match=r"^dynamics reads x\[5\]"):
        d.verify(BIG, gradient=False)
    with pytest.raises(ValueError, match=r'^check must be True, False or "always"'):
        bptt.discretize(problem(), N, check=1)


# ------------------------------------------------------------------ aliasing results
@njit(cache=True)
def ineq_alias(x, u, t, p):         # g = u <= 0, returned as a view of the argument
    return u[:1]


@njit(cache=True)
def ineq_plain(x, u, t, p):
    return u[:1].copy()


@njit(cache=True)
def dyn_alias(x, u, t, p):          # dx/dt = x: the argument itself
    return x


@njit(cache=True)
def dyn_plain(x, u, t, p):
    return x.copy()


@pytest.mark.parametrize("method", ["ilqr", "ddp"])
def test_aliasing_results_change_nothing_in_ilqr(method):
    """``return u[:1]`` / ``return x``: bitwise the results of the same callables
    returning copies (before: iLQR's result changed, the stencil point it perturbed
    afterwards was the returned array)."""
    def run(dynamics, ineq):
        pr = bptt.Problem(dynamics, [1.0], TF, 1, running_cost=cost, inequality=ineq,
                          inequality_weight=10.0)
        d = bptt.discretize(pr, N)
        return bptt.minimize(d, 2.0 * np.ones((N, 1)), method=method, max_iter=5)
    a, b = run(dyn_plain, ineq_plain), run(dyn_alias, ineq_alias)
    assert np.all(np.isfinite(a.u)) and a.cost < 1e3
    np.testing.assert_array_equal(a.u, b.u)
    assert a.cost == b.cost


# ------------------------------------------------------------------ arguments
def test_every_public_method_checks_its_arguments():
    """Before: wrong lengths aborted the process or gave numba-internal messages."""
    d = bptt.discretize(problem(terminal_cost=term), N, order=2)
    tr = d.trajectory(U)
    with pytest.raises(ValueError, match=r"^x must have shape \(1,\), got \(64,\)"):
        d.terminal_gradient(np.ones(64))
    with pytest.raises(ValueError, match=r"^u must have shape \(1,\), got \(3,\)"):
        d.point_jacobian(tr.x[0], np.ones(3), 0.0, tr.f[0], tr.fc[0])
    with pytest.raises(ValueError, match=r"^f must have shape \(1,\)"):
        d.point_jacobian(tr.x[0], tr.u[0], 0.0, np.ones(2), tr.fc[0])
    with pytest.raises(TypeError, match=r"^t must be a finite float"):
        d.point_jacobian(tr.x[0], tr.u[0], "0", tr.f[0], tr.fc[0])
    with pytest.raises(ValueError, match=r"^x must be finite"):
        d.terminal_gradient([np.nan])
    with pytest.raises(ValueError, match=r"^i must be a step index from 0 to N - 1 = 19"):
        d.rk4_stages(tr, 20)
    with pytest.raises(TypeError, match=r"^tr must be a bptt.Trajectory"):
        d.rk4_stages(tr.x, 0)
    other = bptt.discretize(problem(), 2 * N).trajectory(np.zeros((2 * N, 1)))
    with pytest.raises(ValueError, match=r"^u\.u must be a float64 array of shape \(20, 1\)"):
        d.jacobians(other)
    with pytest.raises(ValueError, match=r"^u must have shape \(N, n_u\) = \(20, 1\)"):
        d.cost(np.ones(7))
    with pytest.raises(TypeError, match=r"^u must be a float array"):
        d.cost("u")
    with pytest.raises(TypeError, match=r"^include_cost must be True or False"):
        d.simulate(U, include_cost="yes")
    # read-only and list inputs are fine
    ro = U.copy()
    ro.flags.writeable = False
    assert d.cost(ro) == d.cost(U.tolist())
    np.testing.assert_array_equal(d.terminal_gradient(tuple(tr.x[-1])),
                                  d.terminal_gradient(tr.x[-1]))


def test_problem_is_immutable_after_construction():
    """Before: changing params, tf, dynamics or a weight after discretize gave stale or
    garbage results."""
    pr = problem(params=[0.5], inequality=ineq_plain)
    d = bptt.discretize(pr, N)
    J = d.cost(U)
    for name, value in (("params", np.ones(1)), ("tf", 2.0), ("dynamics", dyn_plain),
                        ("inequality_weight", np.ones(1))):
        with pytest.raises(AttributeError, match=rf"^Problem is immutable .*cannot set "
                                                 rf"{name}; .*with_params"):
            setattr(pr, name, value)
    for arr in (pr.params, pr.x0, pr.inequality_weight, pr.final_weight):
        with pytest.raises(ValueError, match="read-only"):
            arr[...] = 7.0
    assert d.cost(U) == J
    q = pr.replace(tf=2.0, params=[0.0])
    assert q.tf == 2.0 and q.params[0] == 0.0 and pr.tf == TF
    with pytest.raises(TypeError, match=r"^replace\(\) got unknown Problem arguments \['tff'\]"):
        pr.replace(tff=1.0)
    x0 = [1.0]
    pr2 = bptt.Problem(dyn, x0, TF, 1)        # a list x0 is copied
    x0[0] = 5.0
    assert pr2.x0[0] == 1.0


# ------------------------------------------------------------------ non-finite values
@njit(cache=True)
def ineq_nan_late(x, u, t, p):
    out = np.empty(1)
    out[0] = np.nan if 0.6 < t < 0.9 else u[0] - 1.0
    return out


@njit(cache=True)
def dyn_nan_late(x, u, t, p):
    out = np.empty(1)
    out[0] = np.nan if 0.6 < t < 0.9 else -x[0] + u[0]
    return out


@njit(cache=True)
def jac_nan_late(x, u, t, p):
    J = np.empty((1, 2))
    J[0, 0] = np.nan if 0.6 < t < 0.9 else -1.0
    J[0, 1] = 1.0
    return J


def test_a_nan_inequality_mid_horizon_is_an_error_naming_it():
    """Before: treated as satisfied (H+(NaN) = 0), the cost finite and wrong."""
    d = bptt.discretize(problem(inequality=ineq_nan_late), N)
    with pytest.raises(bptt.NonFiniteError,
                       match=r"^inequality returned a non-finite value \(nan at index 0\) "
                             r"at step 12 \(t = 0\.6\)"):
        d.cost(U)


def test_nan_from_any_callable_names_it_forward_and_adjoint():
    d = bptt.discretize(problem(dynamics=dyn_nan_late), N)
    with pytest.raises(bptt.NonFiniteError, match=r"^dynamics returned a non-finite value "
                                                  r"\(nan at index 0\) at step 12 "):
        d.cost(U)
    pr = problem(dynamics_jacobian=jac_nan_late, check_derivatives=False)
    d = bptt.discretize(pr, N, jacobian="analytic")
    assert np.isfinite(d.cost(U))
    with pytest.raises(bptt.NonFiniteError, match=r"^dynamics_jacobian returned a non-finite "
                                                  r"value \(nan at index \(0, 0\)\) at step "
                                                  r"1[78] \(t = 0\.8"):
        d.gradient(U)


def test_an_overflowing_recursion_says_every_callable_was_finite():
    @njit
    def fast(x, u, t, p):           # a finite slope whose integral overflows
        out = np.empty(1)
        out[0] = 1e307
        return out
    d = bptt.discretize(bptt.Problem(fast, [1.0], 100.0, 1), N)
    with pytest.raises(bptt.NonFiniteError, match=r"^the state x\(i\+1\) of the forward "
                                                  r"pass became non-finite at step \d+ .*"
                                                  r"every callable returned finite values"):
        d.cost(U)


# ------------------------------------------------------------------ user derivatives
@njit(cache=True)
def jac_wrong(x, u, t, p):
    J = np.empty((1, 2))
    J[0, 0] = -1.0
    J[0, 1] = 2.0            # d(-x + u)/du is 1
    return J


@njit(cache=True)
def cost_grad_wrong(x, u, t, p):
    g = np.empty(2)
    g[0] = 2.0 * x[0]
    g[1] = 0.2 * u[0] + (0.05 if t > 0.4 else 0.0)    # wrong only off t = 0
    return g


@njit(cache=True)
def cost_grad(x, u, t, p):
    g = np.empty(2)
    g[0] = 2.0 * x[0]
    g[1] = 0.2 * u[0]
    return g


def test_a_wrong_user_derivative_is_caught_when_the_problem_is_built():
    """Before: a wrong Jacobian gave a wrong gradient and, with iLQR, 'converged'."""
    with pytest.raises(ValueError, match=r"^dynamics_jacobian\[0, 1\] = 2 at the probe point "
                                         r"x = x0, u = 0, t = 0, but central differences of "
                                         r"dynamics give d dynamics\[0\] / d u\[0\] = 1"):
        problem(dynamics_jacobian=jac_wrong)
    with pytest.raises(ValueError, match=r"^running_cost_gradient\[1\] = 0\.07 at the probe "
                                         r"point x = x0, u = 0\.1, t = 0\.5, .*d running_cost "
                                         r"/ d u\[0\] = 0\.02"):
        problem(running_cost_gradient=cost_grad_wrong)
    problem(dynamics_jacobian=jac_wrong, check_derivatives=False)   # skipped on request
    problem(running_cost_gradient=cost_grad)                          # a right one passes
