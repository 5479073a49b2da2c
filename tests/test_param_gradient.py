"""The exact gradient with respect to the parameters, dJ/dp, through the adjoint of Sec. III
(:meth:`bptt.Discretization.param_gradient`), against central differences of the cost."""
import numpy as np
import pytest
from numba import njit

import bptt
from bptt import examples

ORDERS = range(1, 7)
RULES = ("adams", "gregory")
N = 30
#: worst relative error of dJ/dp against central differences of J (both by differences with
#: steps ~1e-5 relative: truncation ~1e-10, rounding ~1e-11 of J)
RTOL = 1e-6

# ------------------------------------------------ a problem in which p enters every piece
PNL_P = np.array([0.8, 1.0, 0.3, 1.0, 2.0, 0.4])


@njit(cache=True)
def pnl_dynamics(x, u, t, p):
    out = np.empty(2)
    out[0] = x[1] + p[0] * u[0]
    out[1] = -p[1] * np.sin(x[0]) - p[2] * x[1] + u[1] * np.cos(x[0])
    return out


@njit(cache=True)
def pnl_jacobian(x, u, t, p):
    J = np.zeros((2, 4))
    J[0, 1] = 1.0
    J[0, 2] = p[0]
    J[1, 0] = -p[1] * np.cos(x[0]) - u[1] * np.sin(x[0])
    J[1, 1] = -p[2]
    J[1, 3] = np.cos(x[0])
    return J


@njit(cache=True)
def pnl_running(x, u, t, p):
    return p[3] * x[0] * x[0] + 0.5 * x[1] * x[1] + 0.1 * (u[0] * u[0] + u[1] * u[1])


@njit(cache=True)
def pnl_terminal(x, p):
    return p[4] * x[0] * x[0] + x[1] * x[1]


@njit(cache=True)
def pnl_inequality(x, u, t, p):
    out = np.empty(1)
    out[0] = x[0] - p[5]
    return out


@njit(cache=True)
def pnl_equality(x, u, t, p):
    out = np.empty(1)
    out[0] = x[0] * x[1] - 0.1 * p[0]
    return out


@njit(cache=True)
def pnl_final(x, p):
    out = np.empty(1)
    out[0] = x[1] - p[5]
    return out


@njit(cache=True)
def pnl_dphi_dp(x, u, t, p):
    J = np.zeros((2, 6))
    J[0, 0] = u[0]
    J[1, 1] = -np.sin(x[0])
    J[1, 2] = -x[1]
    return J


@njit(cache=True)
def pnl_dF0_dp(x, u, t, p):
    d = np.zeros(6)
    d[3] = x[0] * x[0]
    return d


@njit(cache=True)
def pnl_dPhi0_dp(x, p):
    d = np.zeros(6)
    d[4] = x[0] * x[0]
    return d


@njit(cache=True)
def pnl_dPhi0_dp_wrong(x, p):
    d = np.zeros(6)
    d[4] = 2.0 * x[0] * x[0]
    return d


def make_pnl(exact=False, **kw):
    extra = dict(dynamics_param_jacobian=pnl_dphi_dp, running_cost_param_gradient=pnl_dF0_dp,
                 terminal_cost_param_gradient=pnl_dPhi0_dp) if exact else {}
    extra.update(kw)
    return bptt.Problem(pnl_dynamics, [1.0, 0.0], 1.5, 2, running_cost=pnl_running,
                        terminal_cost=pnl_terminal, inequality=pnl_inequality,
                        equality=pnl_equality, final=pnl_final, inequality_weight=20.0,
                        equality_weight=5.0, final_weight=10.0, params=PNL_P,
                        dynamics_jacobian=pnl_jacobian, **extra)


def pnl_control(n):
    r = np.random.default_rng(7)
    return np.column_stack([0.3 + 0.6 * r.standard_normal(n), 0.2 + 0.5 * r.standard_normal(n)])


def lq_problem():
    return examples.linear_quadratic([[0.0, 1.0], [-2.0, -0.3]], [[0.0], [1.0]],
                                     np.diag([1.0, 0.5]), [[0.2]], S=np.diag([2.0, 1.0]),
                                     x0=[1.0, -0.5], tf=1.0)


#: name -> (problem builder, jacobian mode, select, control builder); the controls make every
#: penalty active somewhere (parallel reactions and catalyst mixing: u outside its bounds)
CASES = {
    "nonlinear, differences": (make_pnl, "central", None, pnl_control),
    "nonlinear, exact dp": (lambda: make_pnl(exact=True), "analytic", None, pnl_control),
    "linear-quadratic": (lq_problem, "analytic", [2, 3, 4, 5, 6, 7, 8, 11, 14],
                         lambda n: np.sin(np.linspace(0, 3, n))[:, None]),
    "parallel reactions": (lambda: examples.parallel_reactions(u_max=0.6), "central", None,
                           lambda n: 0.55 + 0.3 * np.sin(np.linspace(0, 6, n))[:, None]),
    "catalyst mixing": (examples.catalyst_mixing, "central", None,
                        lambda n: 0.5 + 0.7 * np.cos(np.linspace(0, 5, n))[:, None]),
}
_PROBLEMS = {}


def _problem(name):
    if name not in _PROBLEMS:
        _PROBLEMS[name] = CASES[name][0]()
    return _PROBLEMS[name]


def central_reference(pr, order, rule, u, sel):
    """dJ/dp by central differences of Discretization.cost on perturbed problems."""
    out = []
    for j in sel:
        h = 1e-5 * max(1.0, abs(pr.params[j]))
        J = []
        for s in (1.0, -1.0):
            p = pr.params.copy()
            p[j] += s * h
            d = bptt.discretize(pr.replace(params=p, check_derivatives=False), N, order=order,
                                cost_rule=rule, check=False)
            J.append(d.cost(u))
        out.append((J[0] - J[1]) / (2 * h))
    return np.array(out)


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("name", list(CASES))
def test_param_gradient_matches_central_differences(name, order, rule):
    pr = _problem(name)
    _, jac, select, control = CASES[name]
    u = control(N)
    disc = bptt.discretize(pr, N, order=order, jacobian=jac, cost_rule=rule)
    J, G, dp = disc.param_gradient(u, select=select)
    sel = disc.check_select(select)
    ref = central_reference(pr, order, rule, u, sel)
    assert np.max(np.abs(ref)) > 1e-3        # the parameters do act on the cost
    err = np.max(np.abs(dp - ref)) / np.max(np.abs(ref))
    assert err < RTOL, (name, order, rule, err, dp, ref)
    # the same J and dJ/du as value_and_gradient (the same adjoint)
    J2, G2 = disc.value_and_gradient(u)
    assert J == J2 and np.array_equal(G, G2)


def test_exact_and_difference_paths_agree_and_subsets_are_columns():
    u = pnl_control(N)
    for order in (1, 4):
        d_fd = bptt.discretize(make_pnl(), N, order=order, jacobian="analytic")
        d_ex = bptt.discretize(_problem("nonlinear, exact dp"), N, order=order,
                               jacobian="analytic")
        full = d_fd.param_gradient(u)[2]
        exact = d_ex.param_gradient(u)[2]
        assert np.max(np.abs(full - exact)) < 1e-8 * np.max(np.abs(exact))
        part = d_fd.param_gradient(u, select=[5, 1])[2]
        assert np.array_equal(part, full[[5, 1]])


def test_param_gradient_is_bitwise_independent_of_threads():
    import numba
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread only")
    u = pnl_control(N)
    out = [bptt.discretize(make_pnl(), N, order=3, jacobian="central",
                           threads=t).param_gradient(u)[2] for t in (1, 2)]
    assert np.array_equal(out[0], out[1])


@pytest.mark.parametrize("select, err, text", [
    ([6], ValueError, "select holds index 6, out of range"),
    ([-1], ValueError, "select holds index -1"),
    ([0.5], TypeError, "select must be a 1-D sequence of integer indices"),
    ("a", TypeError, "select must be a sequence of integer indices"),
    ([True], TypeError, "select must be a 1-D sequence of integer indices"),
    ([[0, 1]], TypeError, "select must be a 1-D sequence"),
    ([0, 0], ValueError, "select must not repeat an index"),
    (1.0, TypeError, "select must be a sequence of integer indices"),
])
def test_bad_select_is_refused(select, err, text):
    disc = bptt.discretize(make_pnl(), N, order=2, jacobian="central")
    with pytest.raises(err, match=text):
        disc.param_gradient(pnl_control(N), select=select)


def test_bad_controls_are_refused():
    disc = bptt.discretize(make_pnl(), N, order=2, jacobian="central")
    with pytest.raises(ValueError, match="u must have shape"):
        disc.param_gradient(np.zeros((N + 1, 2)))
    u = pnl_control(N)
    u[3, 0] = np.nan
    with pytest.raises(ValueError, match="u must be finite"):
        disc.param_gradient(u)


def test_wrong_param_derivative_is_refused():
    with pytest.raises(ValueError, match=r"terminal_cost_param_gradient\[4\].*p\[4\]"):
        make_pnl(exact=True, terminal_cost_param_gradient=pnl_dPhi0_dp_wrong)
    # unchecked, the exact path then disagrees with the differences: the check is needed
    bad = make_pnl(exact=True, terminal_cost_param_gradient=pnl_dPhi0_dp_wrong,
                   check_derivatives=False)
    u = pnl_control(N)
    dp_bad = bptt.discretize(bad, N, jacobian="analytic").param_gradient(u, [4])[2]
    dp = bptt.discretize(make_pnl(), N, jacobian="analytic").param_gradient(u, [4])[2]
    assert abs(dp_bad[0] - dp[0]) > 1e-3 * abs(dp[0])


def test_param_derivative_needs_its_function_and_shape():
    with pytest.raises(ValueError, match="running_cost_param_gradient is given but "
                                         "running_cost is not"):
        bptt.Problem(pnl_dynamics, [1.0, 0.0], 1.5, 2, params=PNL_P,
                     running_cost_param_gradient=pnl_dF0_dp)
    with pytest.raises(ValueError, match=r"dynamics_param_jacobian must return shape \(2, 5\)"):
        bptt.Problem(pnl_dynamics, [1.0, 0.0], 1.5, 2, params=PNL_P[:5],
                     dynamics_param_jacobian=pnl_dphi_dp)
    with pytest.raises(TypeError, match="dynamics_param_jacobian must be a numba"):
        bptt.Problem(pnl_dynamics, [1.0, 0.0], 1.5, 2, params=PNL_P,
                     dynamics_param_jacobian=pnl_dphi_dp.py_func)


@njit(cache=True)
def sqrt_dynamics(x, u, t, p):
    out = np.empty(1)
    out[0] = -np.sqrt(p[0]) * x[0] + u[0]
    return out


@njit(cache=True)
def raising_dynamics(x, u, t, p):
    if p[0] < 0.0:
        raise ValueError("p[0] must be >= 0")
    out = np.empty(1)
    out[0] = -p[0] * x[0] + u[0]
    return out


@njit(cache=True)
def square_cost(x, u, t, p):
    return x[0] * x[0] + u[0] * u[0]


def test_non_finite_or_raising_parameter_terms_are_reported():
    # p[0] = 0: the central difference at p[0] - h leaves the domain of sqrt
    pr = bptt.Problem(sqrt_dynamics, [1.0], 1.0, 1, running_cost=square_cost, params=[0.0])
    disc = bptt.discretize(pr, 10, jacobian="central")
    with pytest.raises(bptt.NonFiniteError, match="param_gradient: the derivative with "
                                                  "respect to p.* is NaN or inf at step 0"):
        disc.param_gradient(np.zeros((10, 1)))
    pr = bptt.Problem(raising_dynamics, [1.0], 1.0, 1, running_cost=square_cost, params=[0.0])
    disc = bptt.discretize(pr, 10, order=2, jacobian="central")
    J, G = disc.value_and_gradient(np.zeros((10, 1)))     # the unperturbed path is fine
    with pytest.raises(RuntimeError, match="param_gradient: a callable raised at step"):
        disc.param_gradient(np.zeros((10, 1)))


def test_no_parameters_gives_an_empty_gradient():
    pr = examples.parallel_reactions(u_max=np.inf)
    disc = bptt.discretize(pr, 10, order=3)
    J, G, dp = disc.param_gradient(np.full((10, 1), 0.5))
    assert dp.shape == (0,)
    J2, G2 = disc.value_and_gradient(np.full((10, 1), 0.5))
    assert J == J2 and np.array_equal(G, G2)


@njit(cache=True)
def pnl_dPhi0_dp0124(x, p):
    d = np.zeros(4)
    d[3] = x[0] * x[0]
    return d


@njit(cache=True)
def pnl_dphi_dp0124(x, u, t, p):
    J = np.zeros((2, 4))
    J[0, 0] = u[0]
    J[1, 1] = -np.sin(x[0])
    J[1, 2] = -x[1]
    return J


def test_derivatives_for_some_columns_only():
    """param_derivative_columns: the callables return the columns of the named entries; the
    others are differenced. Same gradient as all by differences."""
    pr = make_pnl(terminal_cost_param_gradient=pnl_dPhi0_dp0124,
                  dynamics_param_jacobian=pnl_dphi_dp0124, param_derivative_columns=[0, 1, 2, 4])
    assert pr.param_derivative_columns.tolist() == [0, 1, 2, 4]
    assert pr.replace(final_weight=10.0).param_derivative_columns.tolist() == [0, 1, 2, 4]
    u = pnl_control(N)
    for order in (1, 3):
        part = bptt.discretize(pr, N, order=order, jacobian="analytic")
        fd = bptt.discretize(make_pnl(), N, order=order, jacobian="analytic")
        for sel in (None, [4], [3, 5], [2, 4, 5]):
            a, b = part.param_gradient(u, sel)[2], fd.param_gradient(u, sel)[2]
            assert np.max(np.abs(a - b)) < 1e-8 * np.max(np.abs(b)), (sel, a, b)


def test_bad_param_derivative_columns():
    with pytest.raises(ValueError, match="param_derivative_columns must be distinct indices"):
        make_pnl(param_derivative_columns=[4, 4])
    with pytest.raises(ValueError, match="param_derivative_columns must be distinct indices"):
        make_pnl(param_derivative_columns=[6])
    with pytest.raises(TypeError, match="param_derivative_columns must be a 1-D sequence"):
        make_pnl(param_derivative_columns=[1.0])
    with pytest.raises(ValueError, match=r"terminal_cost_param_gradient must return shape "
                                         r"\(2,\)"):
        make_pnl(terminal_cost_param_gradient=pnl_dPhi0_dp0124, param_derivative_columns=[3, 4])


# ------------------------------------------------------------------ on the vehicle
@pytest.mark.parametrize("actuators", ["none", "ARS", "TVD", "ALSD", "ARS+TVD"])
@pytest.mark.parametrize("mu", [1.0, 0.6])
def test_vehicle_param_gradient_matches_central_differences(actuators, mu):
    """dJ/dp on the car (double lane change, tracking task, exact Jacobians: jac10 for
    [X U], jac10_params for the design parameters) against Richardson-extrapolated
    central differences of the discrete cost in each parameter, for every actuator
    configuration at mu 1 and 0.6, on a 1.2 s piece (tau = 3 ms) under nonzero controls."""
    from bptt.study.manoeuvres import DoubleLaneChange, vehicle_problem
    from bptt.vehicle import initial_state, layout as L, make_params, rhs10
    man = DoubleLaneChange()
    tf, dt = 1.2, 0.003
    N = round(tf / dt)
    t = np.arange(N + 1) * dt
    df = np.radians(2.5) * np.sin(np.pi * t / 1.2)
    p = make_params(df, tf, dt, mu, actuators)
    pr = vehicle_problem(rhs10, initial_state(man.U0), tf, p, man, "tracking")
    assert pr.dynamics_param_jacobian is not None
    disc = bptt.discretize(pr, N, jacobian="analytic")
    rng = np.random.default_rng(3)
    u = 0.3 * np.sin(np.linspace(0.0, 4.0, N))[:, None] + 0.05 * rng.standard_normal((N, pr.n_u))
    sel = [L.P_KARBF, L.P_KARBR, L.P_IZZ, L.P_MU, L.P_LKYR, L.P_SDR, L.P_SDT, L.P_TACT]
    J, G, dp = disc.param_gradient(u, sel)
    assert J == disc.cost(u)
    for k, c in enumerate(sel):
        def cost(h):
            q = pr.params.copy()
            q[c] += h
            return disc.with_params(q).cost(u)
        h = 1e-4 * max(1.0, abs(pr.params[c]))
        d1 = (cost(h) - cost(-h)) / (2 * h)
        d2 = (cost(0.5 * h) - cost(-0.5 * h)) / h
        fd = (4 * d2 - d1) / 3
        assert abs(dp[k] - fd) <= 1e-6 * max(abs(fd), 1e-8 * abs(J) / max(1.0, abs(pr.params[c]))), \
            (actuators, mu, c, dp[k], fd)
