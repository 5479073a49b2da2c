"""Basic Jacobians evaluated in parallel over the time steps.

The results must not depend on the number of threads (bitwise, within one
process), must agree with the serial column-by-column sweep the package had
before (``tests/data/gradient_fixture.npz``, recorded by
``tests/data/make_gradient_fixture.py`` on another machine, so to rounding:
see ``FIXTURE_TOL``), and a failing or non-finite step must be reported as the
serial sweep reported it. Also: the exact cost rows of the vehicle manoeuvres
and the exact vehicle gradient against central differences.
"""
import os
import sys

import numba
import numpy as np
import pytest
from numba import njit

import bptt
from bptt import _kernels
from bptt.study.manoeuvres import lane_change as M
from bptt.study.case import Setting, build
from conftest import make_nonlinear, nl_jacobian, test_control
from test_gradient import NL_DERIVATIVES

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "data"))
import make_gradient_fixture as fixture  # noqa: E402

TWO = min(2, numba.config.NUMBA_NUM_THREADS)


def _all_outputs(d, u):
    J, G = d.value_and_gradient(u)
    X, U = d.jacobians(u)
    return J, G, d.costate(u), X, U


def _assert_bitwise(a, b):
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


# ---------------------------------------------------------------- the serial sweep
# Largest difference allowed from the recorded serial sweep, relative to the largest entry
# of the array, per Jacobian mode. The fixture was recorded on another CPU: the rounding of the
# function values differs between CPUs and numeric back-ends, and a difference quotient
# amplifies it by 1/h (forward h ~ eps^(1/2), central h ~ eps^(1/3)). Measured against the
# fixture on an AMD EPYC (Zen 2) under the default, NUMBA_CPU_NAME=generic,
# NPY_DISABLE_CPU_FEATURES=X86_V3 + OPENBLAS_CORETYPE=Sandybridge and glibc's libm without
# its FMA variants (GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA): forward at most 1.7e-8,
# central and analytic 0 (bitwise). A step or column mixed up between threads or chunks is
# an O(1) error.
FIXTURE_TOL = {"forward": 1e-6, "central": 1e-9, "analytic": 1e-12}


def test_serial_sweep_fixture_to_rounding():
    """Finite-difference modes and analytic dynamics rows without derivatives of the running
    cost: the gradients and costates of the serial sweep, to the rounding of the machine."""
    ref = np.load(os.path.join(os.path.dirname(__file__), "data", "gradient_fixture.npz"))
    cases = fixture.cases()
    assert 2 * len(cases) == len(ref.files)
    for name, (d, u) in cases.items():
        tol = FIXTURE_TOL[name.rsplit("_", 1)[1]]
        got = fixture.record(d, u)
        for key, val in got.items():
            want = ref[f"{name}/{key}"]
            assert val.shape == want.shape, (name, key)
            err = np.abs(val - want).max() / np.abs(want).max()
            assert err <= tol, f"{name}/{key}: {err:.2e} > {tol:.0e} relative to the largest entry"


def test_serial_sweep_cases_bitwise_on_one_and_two_threads():
    """The fixture's cases, regenerated here: 1 and 2 threads give bitwise the same numbers."""
    for name, (d, u) in fixture.cases().items():
        d.threads = 1
        one = fixture.record(d, u)
        d.threads = TWO
        two = fixture.record(d, u)
        for key in one:
            np.testing.assert_array_equal(one[key], two[key], err_msg=f"{name}/{key}")


# ---------------------------------------------------------------- bitwise: threads
@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("jacobian, derivatives", [("forward", False), ("central", False),
                                                   ("analytic", False), ("analytic", True)])
def test_threads_give_bitwise_equal_results(k, jacobian, derivatives):
    pr = make_nonlinear(**(NL_DERIVATIVES if derivatives else dict(dynamics_jacobian=nl_jacobian)))
    u = test_control(60, seed=k)
    one = _all_outputs(bptt.discretize(pr, 60, order=k, jacobian=jacobian, threads=1), u)
    two = _all_outputs(bptt.discretize(pr, 60, order=k, jacobian=jacobian, threads=TWO), u)
    default = _all_outputs(bptt.discretize(pr, 60, order=k, jacobian=jacobian), u)
    _assert_bitwise(one, two)
    _assert_bitwise(one, default)


@pytest.mark.parametrize("jacobian", ["forward", "analytic"])
def test_vehicle_threads_bitwise(jacobian):
    """The Fig. 2 problem (ARS + TVD at mu = 0.6), 1 vs 2 threads."""
    d1, d2, u = _vehicle(jacobian, threads=(1, TWO))
    _assert_bitwise(_all_outputs(d1, u), _all_outputs(d2, u))


def test_chunked_sweep_bitwise(monkeypatch):
    """A horizon swept in chunks of the Jacobian buffer gives the one-chunk numbers."""
    pr = make_nonlinear(**NL_DERIVATIVES)
    u = test_control(50, seed=3)
    whole = [bptt.discretize(pr, 50, order=k, jacobian=j).value_and_gradient(u)[1]
             for k in (1, 4) for j in ("forward", "analytic")]
    monkeypatch.setattr(_kernels, "BUFFER_FLOATS", 7 * (3 + 2) * (3 + 1))   # 7 steps a chunk
    for threads in (1, TWO):
        chunked = [bptt.discretize(pr, 50, order=k, jacobian=j, threads=threads)
                   .value_and_gradient(u)[1] for k in (1, 4) for j in ("forward", "analytic")]
        _assert_bitwise(whole, chunked)


def test_thread_count_restored():
    before = numba.get_num_threads()
    d = bptt.discretize(make_nonlinear(), 20, threads=1)
    d.gradient(test_control(20))
    assert numba.get_num_threads() == before


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2", numba.config.NUMBA_NUM_THREADS + 1])
def test_bad_thread_count(threads):
    with pytest.raises(ValueError, match=r"^threads must be None or an integer from 1 to "):
        bptt.discretize(make_nonlinear(), 20, threads=threads)


# ---------------------------------------------------------------- failures, as the serial sweep
T_LO, T_HI = 0.5, 0.8     # the window in which the Jacobians below fail


@njit(cache=True)
def jac_raising_in_window(x, u, t, p):
    if T_LO < t < T_HI:
        raise ValueError("no Jacobian here")
    return nl_jacobian(x, u, t, p)


@njit(cache=True)
def jac_nan_in_window(x, u, t, p):
    J = nl_jacobian(x, u, t, p)
    if T_LO < t < T_HI:
        J[1, 0] = np.nan
    return J


def _last_step_in_window(d):
    return max(i for i in range(d.N) if T_LO < d.t[i] < T_HI)


@pytest.mark.parametrize("threads", [1, 2])
def test_exception_reported_at_the_step_the_serial_sweep_meets_first(threads):
    pr = make_nonlinear(dynamics_jacobian=jac_raising_in_window)
    d = bptt.discretize(pr, 40, order=2, jacobian="analytic", threads=min(threads, TWO))
    i = _last_step_in_window(d)
    with pytest.raises(ValueError, match=rf"^dynamics_jacobian raised ValueError: no Jacobian "
                                         rf"here at step {i} \(t = {d.t[i]:.6g}\)"):
        d.gradient(test_control(40))
    with pytest.raises(ValueError, match=rf"at t = {d.t[i]:.6g}"):
        d.jacobians(test_control(40))


@pytest.mark.parametrize("threads", [1, 2])
def test_nonfinite_reported_at_the_step_the_serial_sweep_meets_first(threads):
    pr = make_nonlinear(dynamics_jacobian=jac_nan_in_window)
    d = bptt.discretize(pr, 40, order=2, jacobian="analytic", threads=min(threads, TWO))
    i = _last_step_in_window(d)
    with pytest.raises(bptt.NonFiniteError, match=rf"^dynamics_jacobian returned a non-finite "
                                                  rf"value .* at step {i} "):
        d.gradient(test_control(40))


# ---------------------------------------------------------------- the vehicle's exact gradient
def _vehicle(jacobian, threads=(None,), actuators="ARS+TVD", task="tracking"):
    """A case of Sec. V.B as the reproduction builds it (t_f = 6 s, tau = 3 ms), with a
    stand-in front steering and the reference (41)-(42); the Fig. 2 problem by default."""
    s = Setting(jacobian=jacobian)
    t = s.t
    df = np.radians(2.0) * np.sin(2 * np.pi * t[:-1] / t[-1])
    XR, YR = s.manoeuvre.reference(t)
    ref = None if task == "roll" else {"t": t, "X": XR, "Y": YR}
    pr = build(s, actuators, 0.6 if task == "tracking" else 1.0, task, df, ref).problem
    N = t.size - 1
    ds = [bptt.discretize(pr, N, jacobian=jacobian, threads=th) for th in threads]
    u = 0.2 * np.random.default_rng(5).standard_normal((N, 2))
    u[::9] = 6.0                       # beyond the bounds: the penalties are active
    return (*ds, u)


@pytest.mark.parametrize("task", ["tracking", "roll"])
def test_vehicle_exact_gradient_against_central_differences(task):
    """jac10 and the manoeuvre's exact cost row against the central-difference gradient:
    far below the error of the paper's forward differences."""
    de, ue = _vehicle("analytic", task=task)
    dc, _ = _vehicle("central", task=task)
    df, _ = _vehicle("forward", task=task)
    Gc = dc.gradient(ue)
    scale = np.abs(Gc).max()
    err_exact = np.abs(de.gradient(ue) - Gc).max() / scale
    err_fd = np.abs(df.gradient(ue) - Gc).max() / scale
    assert err_exact <= 1e-6
    assert err_exact < err_fd


# ---------------------------------------------------------------- exact cost rows of Sec. V
def _central(fn, z, h=1e-6):
    cols = []
    for j in range(z.size):
        zp, zm = z.copy(), z.copy()
        zp[j] += h * max(1.0, abs(z[j]))
        zm[j] -= h * max(1.0, abs(z[j]))
        cols.append((np.asarray(fn(zp)) - np.asarray(fn(zm))) / (zp[j] - zm[j]))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("lag", [False, True])
def test_manoeuvre_derivatives_match_central_differences(lag):
    """Each derivative callable of bptt.study.manoeuvres against central differences of
    its function, at random states around the manoeuvre (X across the reference's centre,
    where the corridor's slope changes sign)."""
    d, _ = _vehicle("forward", actuators="driver" if lag else "ARS+TVD")
    p = d.problem.params
    n = d.n_x
    r = np.random.default_rng(11 + lag)
    pairs = [(M.tracking_cost, M.tracking_cost_gradient), (M.roll_cost, M.roll_cost_gradient),
             (M.control_bounds, M.control_bounds_jacobian),
             (M.corridor_and_bounds, M.corridor_and_bounds_jacobian),
             (M.corridor, M.corridor_jacobian),
             (M.tracking_cost_gradient, M.tracking_cost_hessian),
             (M.roll_cost_gradient, M.roll_cost_hessian)]
    if lag:
        pairs += [(M.driver_tracking_cost, M.driver_tracking_cost_gradient),
                  (M.driver_roll_cost, M.driver_roll_cost_gradient),
                  (M.driver_tracking_cost_gradient, M.driver_tracking_cost_hessian),
                  (M.driver_roll_cost_gradient, M.driver_roll_cost_hessian)]
    for X in (10.0, 60.0, 65.9, 66.1, 80.0, 130.0):
        x = d.problem.x0 + 0.1 * r.standard_normal(n)
        x[M.IX], x[M.IY] = X, 2.0 + r.standard_normal()
        uu = r.standard_normal(2) * 3.0
        t = float(r.uniform(0.0, 6.0))
        z = np.concatenate([x, uu])
        for fn, dfn in pairs:
            ref = _central(lambda w, fn=fn, t=t: fn.py_func(w[:n], w[n:], t, p), z)
            got = dfn(x, uu, t, p)
            np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-6 * max(1, np.abs(ref).max()),
                                       err_msg=f"{dfn.__name__} at X = {X}")
