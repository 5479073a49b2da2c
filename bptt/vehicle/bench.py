"""Vehicle benchmark: ``python -m bptt.vehicle.bench``.

Prints medians over repeats of: one right-hand-side evaluation (10-DOF and 7-DOF),
one forward-difference Jacobian [df/dx, df/du] (n_x + n_u + 1 evaluations, the
base point included), one exact Jacobian (:mod:`bptt.vehicle.jacobian`), a passive
6 s manoeuvre at tau = 3 ms (N = 2000, Euler) through
``bptt.discretize(...).simulate`` and one BPTT gradient with either Jacobian.
Not a test.
"""

import time

import numpy as np
from numba import njit

from . import layout as L
from .jacobian import jac7, jac10
from .model7 import rhs7
from .model10 import rhs10
from .params import VehicleParams
from .sim import initial_state, initial_state7, make_params, make_problem


@njit  # no cache: a model passed as an argument breaks numba's disk cache
def _loop_rhs(fn, x, u, p, n):
    s = 0.0
    for i in range(n):
        s += fn(x, u, 1e-6 * i, p)[0]
    return s


@njit  # no cache: a model passed as an argument breaks numba's disk cache
def fd_jacobian(fn, x, u, t, p, J):
    """Forward-difference Jacobian into J (n_x, n_x + n_u), base point included."""
    f0 = fn(x, u, t, p)
    nx = x.size
    xx = x.copy()
    uu = u.copy()
    for j in range(nx):
        h = 1e-7 * max(1.0, abs(x[j]))
        xx[j] = x[j] + h
        h = xx[j] - x[j]
        f1 = fn(xx, u, t, p)
        for i in range(nx):
            J[i, j] = (f1[i] - f0[i]) / h
        xx[j] = x[j]
    for j in range(u.size):
        h = 1e-7 * max(1.0, abs(u[j]))
        uu[j] = u[j] + h
        h = uu[j] - u[j]
        f1 = fn(x, uu, t, p)
        for i in range(nx):
            J[i, nx + j] = (f1[i] - f0[i]) / h
        uu[j] = u[j]


@njit  # no cache: a model passed as an argument breaks numba's disk cache
def _loop_jac(fn, x, u, p, J, n):
    for i in range(n):
        fd_jacobian(fn, x, u, 1e-6 * i, p, J)


@njit  # no cache: a model passed as an argument breaks numba's disk cache
def _loop_exact(jac, x, u, p, n):
    s = 0.0
    for i in range(n):
        s += jac(x, u, 1e-6 * i, p)[0, 0]
    return s


def _median_time(f, repeats=7, clock=time.perf_counter):
    ts = []
    for _ in range(repeats):
        t0 = clock()
        f()
        ts.append(clock() - t0)
    return float(np.median(ts))


def _cpu_time(f, repeats=7):
    """Median CPU time of this process (single-threaded loops: robust to other load)."""
    return _median_time(f, repeats, time.process_time)


def main():
    vp = VehicleParams()
    tf, dt = 6.0, 0.003
    df = lambda t: np.radians(2.0) * np.sin(np.pi * t / 3.0)  # noqa: E731
    p = make_params(df, tf, dt, 1.0, "ARS+TVD", vp)
    u = np.array([0.3, 0.2])
    print("bptt.vehicle benchmark (median of 7 repeats; per-evaluation times in CPU time)")
    for name, fn, jac, x in (("10-DOF", rhs10, jac10, initial_state(22.0, vp)),
                             ("7-DOF", rhs7, jac7, initial_state7(22.0, vp))):
        x = x.copy()
        x[1] = 0.3
        x[L.IR if name == "10-DOF" else L.J_R] = 0.2
        n = 200_000
        _loop_rhs(fn, x, u, p, 10)
        t_rhs = _cpu_time(lambda: _loop_rhs(fn, x, u, p, n)) / n
        J = np.empty((x.size, x.size + 2))
        m = 20_000
        _loop_jac(fn, x, u, p, J, 2)
        t_jac = _cpu_time(lambda: _loop_jac(fn, x, u, p, J, m)) / m
        _loop_exact(jac, x, u, p, 2)
        t_ex = _cpu_time(lambda: _loop_exact(jac, x, u, p, m)) / m
        print(f"  {name}: rhs {t_rhs * 1e6:7.3f} us (target <= 1 us)   "
              f"FD Jacobian ({x.size}+2 columns) {t_jac * 1e6:7.2f} us (target <= 25 us)")
        print(f"  {name}: exact Jacobian {t_ex * 1e6:7.2f} us per step (target <= 4 us) = "
              f"{t_ex / t_rhs:4.1f} rhs; FD / exact = {t_jac / t_ex:4.1f}")
    try:
        import bptt
        for model, jac in (("10dof", jac10), ("7dof", jac7)):
            prob = make_problem(df, tf, dt, 1.0, 22.0, "none", vp, model, dynamics_jacobian=jac)
            N = round(tf / dt)
            disc = bptt.discretize(prob, N, order=1)
            uu = np.zeros((N, prob.n_u))
            disc.simulate(uu)
            t_sim = _median_time(lambda: disc.simulate(uu))
            print(f"  {model}: passive 6 s manoeuvre, tau = 3 ms, N = {N}, Euler: "
                  f"{t_sim * 1e3:7.3f} ms (target <= 10 ms)")
            t_grad = _median_time(lambda: disc.gradient(uu), repeats=3)
            exact = bptt.discretize(prob, N, order=1, jacobian="analytic")
            exact.gradient(uu)
            t_ex = _median_time(lambda: exact.gradient(uu), repeats=3)
            print(f"  {model}: one BPTT gradient (Jacobians + adjoint, no running cost): "
                  f"FD {t_grad * 1e3:7.2f} ms, exact {t_ex * 1e3:7.2f} ms "
                  f"= {t_ex / t_sim:4.1f} simulations")
    except (ImportError, AttributeError) as exc:   # pragma: no cover
        print("  core package not available:", exc)


if __name__ == "__main__":
    main()
