"""Shared fixtures for the core tests (adams, problem, gradient, optimize).

The user callables are module-level ``@njit(cache=True)`` functions so that
numba compiles them once and later runs load them from ``NUMBA_CACHE_DIR``.

``nonlinear``: 3 states, 2 controls, time-dependent dynamics and running cost,
with a terminal cost and inequality, equality and final-condition penalties,
all of which contribute to the cost at the test control ``test_control(N)``
(checked in ``test_problem.py::test_every_penalty_is_active``).

``reference_cost`` is an independent pure-Python implementation of the
discrete map (RK4 start-up + Adams–Bashforth, eqs. (8)–(16)) with textbook
coefficients typed in, used to check ``Discretization.cost``/``simulate``.
"""
from __future__ import annotations

import os

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..",
                                                      ".numba_cache"))
os.environ.setdefault("MPLBACKEND", "Agg")

from fractions import Fraction  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from numba import njit  # noqa: E402

import bptt  # noqa: E402
from bptt import examples  # noqa: E402
from bptt.study.book import fd_gradient, max_rel  # noqa: E402,F401  (shared by the tests)

# ---------------------------------------------------------------- scalar problem
# dx/dt = -x + u, F = x^2 + 0.1 u^2: the well-behaved base of the misbehaving
# callables in test_safety.py and test_reliability.py
@njit(cache=True)
def dyn(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0]
    return out


@njit(cache=True)
def cost(x, u, t, p):
    return x[0] * x[0] + 0.1 * u[0] * u[0]


# ---------------------------------------------------------------- nonlinear problem
NL_X0 = np.array([1.0, 0.0, 0.2])
NL_TF = 1.5
NL_PARAMS = np.array([0.8, 0.3])      # g = [x0 - p0 - 0.1 t, u0 - p1]
NL_WEIGHTS = dict(inequality_weight=20.0, equality_weight=5.0, final_weight=10.0)


@njit(cache=True)
def nl_dynamics(x, u, t, p):
    out = np.empty(3)
    out[0] = x[1] + 0.3 * np.sin(2.0 * t) * u[0]
    out[1] = -np.sin(x[0]) - 0.2 * x[1] + u[0] * np.cos(x[2]) + 0.1 * u[1] * u[1]
    out[2] = u[1] - 0.5 * x[0] * x[1] + 0.1 * t
    return out


@njit(cache=True)
def nl_running(x, u, t, p):
    return (x[0] * x[0] + 0.5 * x[1] * x[1] + 0.1 * (u[0] * u[0] + u[1] * u[1])
            + 0.2 * np.cos(t) * x[2] + 0.05 * x[0] * x[2] * u[1])


@njit(cache=True)
def nl_terminal(x, p):
    return x[0] * x[0] + 2.0 * x[2] * x[2] + x[1] * x[2]


@njit(cache=True)
def nl_inequality(x, u, t, p):
    out = np.empty(2)
    out[0] = x[0] - p[0] - 0.1 * t
    out[1] = u[0] - p[1]
    return out


@njit(cache=True)
def nl_equality(x, u, t, p):
    out = np.empty(1)
    out[0] = x[0] * x[1] + 0.2 * np.sin(3.0 * t) - 0.1 * u[1]
    return out


@njit(cache=True)
def nl_final(x, p):
    out = np.empty(2)
    out[0] = x[0] - 0.5
    out[1] = x[1] + x[2]
    return out


@njit(cache=True)
def nl_jacobian(x, u, t, p):
    """Analytic [d phi/dx, d phi/du] of nl_dynamics, derived by hand."""
    J = np.zeros((3, 5))
    J[0, 1] = 1.0
    J[0, 3] = 0.3 * np.sin(2.0 * t)
    J[1, 0] = -np.cos(x[0])
    J[1, 1] = -0.2
    J[1, 2] = -u[0] * np.sin(x[2])
    J[1, 3] = np.cos(x[2])
    J[1, 4] = 0.2 * u[1]
    J[2, 0] = -0.5 * x[1]
    J[2, 1] = -0.5 * x[0]
    J[2, 4] = 1.0
    return J


@njit(cache=True)
def nl_jacobian_time_frozen(x, u, t, p):
    """A deliberately wrong Jacobian (t frozen at 0): the analytic mode must use it."""
    return nl_jacobian(x, u, 0.0, p)


def make_nonlinear(**overrides) -> bptt.Problem:
    kw = dict(running_cost=nl_running, terminal_cost=nl_terminal, inequality=nl_inequality,
              equality=nl_equality, final=nl_final, params=NL_PARAMS, **NL_WEIGHTS)
    kw.update(overrides)
    return bptt.Problem(nl_dynamics, NL_X0, NL_TF, 2, **kw)


def test_control(N: int, seed: int = 12345) -> np.ndarray:
    """Random control with a fixed seed; u0 straddles the bound p1 = 0.3."""
    r = np.random.default_rng(seed)
    u = np.empty((N, 2))
    u[:, 0] = 0.3 + 0.6 * r.standard_normal(N)
    u[:, 1] = 0.2 + 0.5 * r.standard_normal(N)
    return u


test_control.__test__ = False  # not a pytest test


# ---------------------------------------------------------------- ODE with known solution
@njit(cache=True)
def ode_dynamics(x, u, t, p):
    # y' = -y + sin t ; (p, q) rotation p' = q, q' = -p ; u enters additively (u = 0 in tests)
    out = np.empty(3)
    out[0] = -x[0] + np.sin(t) + u[0]
    out[1] = x[2]
    out[2] = -x[1]
    return out


@njit(cache=True)
def ode_running(x, u, t, p):
    return x[1] * x[1]          # integral of cos^2 t


ODE_X0 = np.array([0.3, 1.0, 0.0])


def ode_exact(t):
    """Exact states at time t and the exact integral of the running cost on [0, t]."""
    c = ODE_X0[0] + 0.5
    y = c * np.exp(-t) + 0.5 * (np.sin(t) - np.cos(t))
    return np.array([y, np.cos(t), -np.sin(t)]), t / 2 + np.sin(2 * t) / 4


# ---------------------------------------------------------------- independent reference map
AB_TABLE = {
    1: [Fraction(1)],
    2: [Fraction(3, 2), Fraction(-1, 2)],
    3: [Fraction(23, 12), Fraction(-16, 12), Fraction(5, 12)],
    4: [Fraction(55, 24), Fraction(-59, 24), Fraction(37, 24), Fraction(-9, 24)],
    5: [Fraction(n, 720) for n in (1901, -2774, 2616, -1274, 251)],
    6: [Fraction(n, 1440) for n in (4277, -7923, 9982, -7298, 2877, -475)],
}


def _penalised_running(pr: bptt.Problem, x, u, t):
    p = pr.params
    val = pr.running_cost.py_func(x, u, t, p) if pr.running_cost else 0.0
    if pr.equality is not None:
        hv = pr.equality.py_func(x, u, t, p)
        val += float(np.sum(pr.equality_weight * hv ** 2))
    if pr.inequality is not None:
        gv = pr.inequality.py_func(x, u, t, p)
        val += float(np.sum(pr.inequality_weight * gv ** 2 * (gv >= 0)))
    return val


def penalised_terminal(pr: bptt.Problem, x):
    p = pr.params
    val = pr.terminal_cost.py_func(x, p) if pr.terminal_cost else 0.0
    if pr.final is not None:
        bv = pr.final.py_func(x, p)
        val += float(np.sum(pr.final_weight * bv ** 2))
    return val


def reference_simulate(pr: bptt.Problem, N: int, order: int, u):
    """Pure-Python RK4 start-up + Adams–Bashforth of the augmented system, eqs. (11)–(16)."""
    tau = pr.tf / N
    a = [float(c) for c in AB_TABLE[order]]
    n = pr.n_x

    def f(x, uu, t):
        return np.append(pr.dynamics.py_func(x[:n], uu, t, pr.params),
                         _penalised_running(pr, x[:n], uu, t))

    X = np.zeros((N + 1, n + 1))
    X[0, :n] = pr.x0
    F = []
    for i in range(N):
        t = i * tau
        F.append(f(X[i], u[i], t))
        if i < order - 1:
            k1 = F[i]
            k2 = f(X[i] + 0.5 * tau * k1, u[i], t + 0.5 * tau)
            k3 = f(X[i] + 0.5 * tau * k2, u[i], t + 0.5 * tau)
            k4 = f(X[i] + tau * k3, u[i], t + tau)
            X[i + 1] = X[i] + tau / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        else:
            X[i + 1] = X[i] + tau * sum(a[j] * F[i - j] for j in range(order))
    return X


def reference_cost(pr: bptt.Problem, N: int, order: int, u) -> float:
    X = reference_simulate(pr, N, order, u)
    return X[-1, -1] + penalised_terminal(pr, X[-1, :-1])


# ---------------------------------------------------------------- LQ
LQ_A = np.array([[0.0, 1.0], [-2.0, -0.3]])
LQ_B = np.array([[0.0], [1.0]])
LQ_Q = np.diag([1.0, 0.1])
LQ_R = np.array([[0.05]])
LQ_S = np.diag([2.0, 0.5])


def make_lq(tf=2.0, x0=(1.0, -0.5)):
    return examples.linear_quadratic(LQ_A, LQ_B, LQ_Q, LQ_R, LQ_S, x0=np.array(x0), tf=tf)


# ---------------------------------------------------------------- NaN beyond u = 3
@njit(cache=True)
def sqrt_dynamics(x, u, t, p):
    # rate u + sqrt(3 - u): NaN once u > 3; the optimum u = 2.75 sits 0.25 below that edge
    out = np.empty(1)
    out[0] = u[0] + np.sqrt(3.0 - u[0]) - 0.5 * x[0]
    return out


@njit(cache=True)
def sqrt_terminal(x, p):
    return (x[0] - 10.0) ** 2


# ---------------------------------------------------------------- no control authority
@njit(cache=True)
def decay_no_control(x, u, t, p):
    # u enters with weight 0: the gradient is exactly zero everywhere
    out = np.empty(1)
    out[0] = -x[0] + 0.0 * u[0]
    return out


@njit(cache=True)
def square_terminal(x, p):
    return x[0] * x[0]


# ---------------------------------------------------------------- fixtures
@pytest.fixture
def rng():
    return np.random.default_rng(20110601)


@pytest.fixture(scope="session")
def nonlinear():
    return make_nonlinear()


@pytest.fixture(scope="session")
def lq():
    return make_lq()


@pytest.fixture(scope="session")
def parallel_reactions():
    return examples.parallel_reactions(weight=1e3)


@pytest.fixture(scope="session")
def ode_problem():
    return bptt.Problem(ode_dynamics, ODE_X0, 2.0, 1, running_cost=ode_running)
