"""Issue 8: hostile but ordinary mistakes end in a clear error, never in a silent wrong answer.

One block per class of the issue: (1) output lengths and layouts, (2) out-of-range
indices, (3) writes into the arguments, (4) exceptions inside compiled callables,
(5) typing mistakes, (7) the vehicle's inputs and step size, (8) an N too large
to allocate. Each user callable is a module-level ``@njit(cache=True)`` function;
most misbehave only inside a time window (0.3 < t < 0.4) or a state region that the
probe of ``Problem`` (x0, t = 0, tf/2, tf) does not visit, so the kernels' own
checks are what is tested.
"""
import warnings

import numpy as np
import pytest
from numba import njit

import bptt
from conftest import cost, dyn
from bptt import _checks
from bptt import vehicle as v
from bptt.vehicle.sim import StepStabilityWarning, step_stability

N, TF = 20, 1.0          # tau = 0.05: the window 0.3 < t < 0.4 holds steps 6 and 7
U = 0.3 * np.ones((N, 1))


@njit(cache=True)
def jac(x, u, t, p):
    J = np.empty((1, 2))
    J[0, 0] = -1.0
    J[0, 1] = 1.0
    return J


def problem(**kw):
    kw.setdefault("running_cost", cost)
    return bptt.Problem(kw.pop("dynamics", dyn), [1.0], TF, 1, **kw)


# ------------------------------------------------------------------ 1. output lengths
@njit(cache=True)
def dyn_len(x, u, t, p):
    out = np.zeros(2 if 0.3 < t < 0.4 else 1)
    out[0] = -x[0] + u[0]
    return out


@njit(cache=True)
def dyn_len_early(x, u, t, p):      # only at the RK4 stage points of step 0 (t = 0.025)
    out = np.zeros(2 if 0.01 < t < 0.04 else 1)
    out[0] = -x[0] + u[0]
    return out


@njit(cache=True)
def ineq_len(x, u, t, p):
    return np.full(3 if 0.3 < t < 0.4 else 1, u[0] - 0.1)


@njit(cache=True)
def eq_len(x, u, t, p):
    return np.full(3 if 0.3 < t < 0.4 else 1, u[0] - 0.1)


@njit(cache=True)
def final_len(x, p):               # x(N) < 0.9, x0 = 1: only at the end
    return np.full(1 if x[0] > 0.9 else 2, x[0])


@njit(cache=True)
def jac_len(x, u, t, p):
    J = np.zeros((1, 3 if 0.3 < t < 0.4 else 2))
    J[0, 0] = -1.0
    J[0, 1] = 1.0
    return J


@njit(cache=True)
def dyn_column(x, u, t, p):
    M = np.zeros((1, 2))
    M[0, 0] = -x[0] + u[0]
    M[0, 1] = 100.0
    return M[:, 0]


@pytest.mark.parametrize("order", [1, 3])
@pytest.mark.parametrize("kw, call, msg", [
    (dict(dynamics=dyn_len), "cost",
     r"^dynamics returned an array of length 2 at step 6 \(t = 0.3\); it must return length "
     r"1 \(n_x = len\(x0\)\) at every call$"),
    (dict(inequality=ineq_len), "cost",
     r"^inequality returned an array of length 3 at step 6 \(t = 0.3\); it must return "
     r"length 1 \(its length at x0, t = 0\) at every call$"),
    (dict(equality=eq_len), "cost", r"^equality returned an array of length 3 at step 6"),
    (dict(final=final_len), "cost",
     r"^final returned an array of length 2 at the final state x\(N\), step N = 20 "
     r"\(t = 1\)"),
    (dict(dynamics_jacobian=jac_len), "gradient",
     r"^dynamics_jacobian returned an array of shape \(1, 3\) at step 7 \(t = 0.35\); it "
     r"must return shape \(1, 2\) \(n_x, n_x \+ n_u\) at every call$"),
])
def test_output_length_checked_at_every_call(kw, call, msg, order):
    """Before: the kernels read whatever came back (a shorter output read memory past its
    end, a longer one was cut, the penalty weights were read past their end)."""
    d = bptt.discretize(problem(**kw), N, order=order,
                        jacobian="analytic" if "dynamics_jacobian" in kw else "forward")
    with pytest.raises(ValueError, match=msg):
        getattr(d, call)(U)


def test_output_length_at_an_rk4_stage():
    d = bptt.discretize(problem(dynamics=dyn_len_early), N, order=3)
    with pytest.raises(ValueError, match=r"^dynamics returned an array of length 2 at step 0 "
                                         r"\(t = 0\), at RK4 stage 2 of the start-up step;"):
        d.cost(U)
    # order 1 never evaluates there: the same callable is then fine
    assert np.isfinite(bptt.discretize(problem(dynamics=dyn_len_early), N).cost(U))


def test_non_contiguous_return_rejected_when_built():
    """Before: M[:, 0] was read as if contiguous: a wrong cost (3502 instead of 0.95)."""
    with pytest.raises(TypeError, match=r"^dynamics must be a numba function phi\(x, u, t, p\) "
                                        r"-> float64\[::1\].*returns array\(float64, 1d, A\) "
                                        r"\(a non-contiguous view such as M\[:, 0\]"):
        problem(dynamics=dyn_column)


def test_valid_problem_unchanged_by_the_checks():
    """The checks cost one comparison per output; results are those of the paper's map."""
    d = bptt.discretize(problem(dynamics_jacobian=jac), N, jacobian="analytic")
    x, tau = 1.0, TF / N
    J = 0.0
    for i in range(N):           # Euler, eq. (15) with k = 1, written out
        J += tau * (x * x + 0.1 * 0.09)
        x += tau * (-x + 0.3)
    assert d.cost(U) == pytest.approx(J, rel=1e-14)
    G = d.gradient(U)
    Gf = bptt.discretize(problem(), N, jacobian="central").gradient(U)
    np.testing.assert_allclose(G, Gf, rtol=1e-8)


# ------------------------------------------------------------------ 2. out-of-range indices
@njit(cache=True)
def dyn_reads_u1(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0] + u[1]
    return out


@njit(cache=True)
def ineq_reads_p5(x, u, t, p):
    out = np.empty(1)
    out[0] = u[0] - p[5]
    return out


@njit(cache=True)
def _helper_reads(p):
    return p[3]


@njit(cache=True)
def dyn_callee_reads_p3(x, u, t, p):      # the read is inside a called function
    out = np.empty(1)
    out[0] = -x[0] + _helper_reads(p)
    return out


@njit(cache=True)
def dyn_reads_u1_late(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + (u[1] if t > 0.9 else u[0])
    return out


@njit(cache=True)
def dyn_reads_own_array(x, u, t, p):
    a = np.zeros(2)
    out = np.empty(1)
    out[0] = -x[0] + a[int(x[0]) + 5]
    return out


@pytest.mark.parametrize("kw, msg", [
    (dict(dynamics=dyn_reads_u1),
     r"^dynamics reads u\[1\] at the probe point x = x0, u = 0, t = 0, but u has n_u = 1 "
     r"entries \(valid indices 0..0\)"),
    (dict(inequality=ineq_reads_p5, params=[1.0, 2.0]),
     r"^inequality reads p\[5\] .*but p has len\(params\) = 2 entries \(valid indices 0..1\)"),
    (dict(dynamics=dyn_callee_reads_p3, params=[1.0, 2.0]), r"^dynamics reads p\[3\]"),
    (dict(dynamics=dyn_reads_u1_late), r"^dynamics reads u\[1\] at the probe point x = x0, "
                                       r"u = 0.1, t = 1,"),
    (dict(dynamics=dyn_reads_own_array), r"^dynamics indexes an array out of range .*not x, "
                                         r"u or p"),
])
def test_out_of_range_index_found_when_built(kw, msg):
    """Before: u[1] with n_u = 1 read arbitrary memory (gradients of 1e112, run to run)."""
    with pytest.raises(IndexError, match=msg):
        problem(**kw)


# ------------------------------------------------------------------ 3. writes into arguments
@njit(cache=True)
def dyn_writes_x(x, u, t, p):
    x[0] += 1.0
    out = np.empty(1)
    out[0] = -x[0] + u[0]
    return out


@njit(cache=True)
def cost_writes_u(x, u, t, p):
    u[0] = 0.0
    return x[0] * x[0]


@njit(cache=True)
def dyn_writes_p(x, u, t, p):
    p[0] += 1.0
    out = np.empty(1)
    out[0] = -x[0] + u[0] + p[0]
    return out


@njit(cache=True)
def dyn_writes_p_late(x, u, t, p):     # only where x < 0.9: never at the probe points
    if x[0] < 0.9:
        p[0] += 1.0
    out = np.empty(1)
    out[0] = -x[0] + u[0] + p[0]
    return out


@pytest.mark.parametrize("kw, arg", [(dict(dynamics=dyn_writes_x), "x"),
                                     (dict(running_cost=cost_writes_u), "u"),
                                     (dict(dynamics=dyn_writes_p, params=[0.0]), "p")])
def test_writes_into_arguments_found_when_built(kw, arg):
    """Before: the probe itself changed problem.x0 (to 2.0), and two equal cost() calls
    differed (19.8 and 156.4) because the dynamics wrote into p."""
    x0 = np.array([1.0])
    with pytest.raises(ValueError, match=rf"writes into its argument {arg} \({arg}\[0\] "
                                         r"changed from .* callables must not modify x, u or p"):
        bptt.Problem(kw.pop("dynamics", dyn), x0, TF, 1, **kw)
    assert x0[0] == 1.0


def test_problem_arrays_protected_from_writes_in_the_kernels():
    pr = problem(dynamics=dyn_writes_p_late, params=[0.0])
    with pytest.raises(ValueError, match=r"^dynamics writes into its argument p \(p\[0\] "
                                         r"changed from 0 to 1 at step \d+ \(t = "):
        bptt.discretize(pr, N).cost(U)          # the verification of the visited path
    d = bptt.discretize(pr, N, check=False)
    J1, J2 = d.cost(U), d.cost(U)
    assert J1 == J2                                    # each kernel call gets its own p
    np.testing.assert_array_equal(pr.params, [0.0])
    np.testing.assert_array_equal(pr.x0, [1.0])
    u = U.copy()
    d.gradient(u)
    np.testing.assert_array_equal(u, U)                # and never the caller's controls


# ------------------------------------------------------------------ 4. exceptions
@njit(cache=True)
def dyn_div(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0] / (0.0 if 0.3 < t < 0.4 else 1.0)
    return out


@njit(cache=True)
def cost_div(x, u, t, p):
    return x[0] * x[0] / (0.0 if 0.3 < t < 0.4 else 1.0)


@njit(cache=True)
def terminal_div(x, p):
    return 1.0 / (0.0 if x[0] < 0.9 else 1.0)


@njit(cache=True)
def jac_div(x, u, t, p):
    J = np.empty((1, 2))
    J[0, 0] = -1.0
    J[0, 1] = 1.0 / (0.0 if 0.3 < t < 0.4 else 1.0)
    return J


@njit(cache=True)
def dyn_div_perturbed(x, u, t, p):      # only at the finite-difference point u + h
    out = np.empty(1)
    out[0] = -x[0] + 1.0 / (0.0 if u[0] > 0.3 else 1.0)
    return out


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("kw, call, msg", [
    (dict(dynamics=dyn_div), "cost",
     r"^dynamics raised ZeroDivisionError: division by zero at step 6 \(t = 0.3\)$"),
    (dict(running_cost=cost_div), "gradient",
     r"^running_cost raised ZeroDivisionError: division by zero at step 6 \(t = 0.3\)$"),
    (dict(terminal_cost=terminal_div), "cost",
     r"^terminal_cost raised ZeroDivisionError: division by zero at the final state x\(N\), "
     r"step N = 20 \(t = 1\)$"),
    (dict(dynamics_jacobian=jac_div), "gradient",
     r"^dynamics_jacobian raised ZeroDivisionError: division by zero at step 7 "
     r"\(t = 0.35\)$"),
])
def test_exception_names_callable_step_and_time(kw, call, msg, order):
    """Before: a bare 'ZeroDivisionError: division by zero'."""
    d = bptt.discretize(problem(**kw), N, order=order,
                        jacobian="analytic" if "dynamics_jacobian" in kw else "forward")
    with pytest.raises(ZeroDivisionError, match=msg) as info:
        getattr(d, call)(U)
    assert isinstance(info.value.__cause__, ZeroDivisionError)


def test_exception_at_a_finite_difference_point():
    d = bptt.discretize(problem(dynamics=dyn_div_perturbed), N)
    u = np.full((N, 1), 0.3 - 1e-9)          # u + h crosses 0.3: only the gradient fails
    assert np.isfinite(d.cost(u))
    with pytest.raises(ZeroDivisionError, match=r"^dynamics raised ZeroDivisionError: "
                                                r"division by zero at step 19 \(t = 0.95\), at "
                                                r"the finite-difference point u\[0\] \+ h$"):
        d.gradient(u)


def test_exception_in_the_teaching_recursion():
    d = bptt.discretize(problem(dynamics_jacobian=jac_div), N, jacobian="analytic")
    with pytest.raises(ZeroDivisionError, match=r"^dynamics_jacobian raised .* at t = 0.35$"):
        d.gradient(U, method="paper")


# ------------------------------------------------------------------ 5. typing mistakes
@njit(cache=True)
def cost_returns_int(x, u, t, p):
    return 0


@njit(cache=True)
def dyn_float32(x, u, t, p):
    out = np.empty(1, dtype=np.float32)
    out[0] = -x[0]
    return out


@njit(cache=True)
def dyn_int64(x, u, t, p):
    return np.zeros(1, dtype=np.int64)


@njit("float64[:](float64[:], float64[:], float64, float64[:])", cache=True)
def dyn_explicit_A(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0]
    return out


@njit("float64[::1](float64[::1], float64[::1], float64, float64[::1])", cache=True)
def dyn_explicit_C(x, u, t, p):
    out = np.empty(1)
    out[0] = -x[0] + u[0]
    return out


@njit(cache=True)
def dyn_three_args(x, u, t):
    out = np.empty(1)
    out[0] = -x[0]
    return out


@njit(cache=True)
def final_2d(x, p):
    return np.zeros((1, 1))


@njit(cache=True)
def terminal_untypable(x, p):
    return x.no_such_attribute


@pytest.mark.parametrize("kw, msg", [
    (dict(running_cost=cost_returns_int),
     r"^running_cost must be a numba function F0\(x, u, t, p\) -> float64 \(x, u, p "
     r"C-contiguous float64 arrays and t a float64\), but it returns Literal\[int\]\(0\) "
     r"\(return a float, e.g. 0.0 rather than 0\)$"),
    (dict(dynamics=dyn_float32), r"^dynamics must be a numba function phi\(x, u, t, p\) -> "
                                 r"float64\[::1\] .*returns array\(float32, 1d, C\)"),
    (dict(dynamics=dyn_int64), r"returns array\(int64, 1d, C\) \(an array of int64"),
    (dict(dynamics=dyn_explicit_A), r"^dynamics must be .*but its explicit signature .* does "
                                    r"not take them: write float64\[::1\] instead of "
                                    r"float64\[:\]"),
    (dict(dynamics=dyn_three_args), r"^dynamics must be .*but it takes 3 arguments "
                                    r"\(x, u, t\)$"),
    (dict(final=final_2d), r"^final must be a numba function b\(x, p\) -> float64\[::1\] "
                           r"\(x, p C-contiguous float64 arrays\), but it returns "
                           r"array\(float64, 2d, C\)"),
    (dict(terminal_cost=terminal_untypable), r"^terminal_cost must be .*numba cannot compile "
                                             r"it for these argument types: Unknown "
                                             r"attribute 'no_such_attribute'"),
])
def test_typing_mistake_named_when_built(kw, msg):
    """Before: numba's internal messages at the first cost() ('mismatch of return type:
    Literal[int](0) vs float64', '... not available and compilation disabled')."""
    with pytest.raises(TypeError, match=msg):
        problem(**kw)


def test_explicit_c_contiguous_signature_accepted():
    d = bptt.discretize(problem(dynamics=dyn_explicit_C), N)
    assert d.cost(U) == bptt.discretize(problem(), N).cost(U)


# ------------------------------------------------------------------ 7. vehicle
def test_vehicle_ignored_controls_and_ranges():
    uc = np.full((100, 2), [1.0, 0.0])
    with pytest.raises(ValueError, match=r"controls are non-zero, but actuators='none' has "
                                         r"no actuator and would ignore them"):
        v.simulate(lambda t: 0.0, tf=0.3, controls=uc)
    with pytest.raises(ValueError, match=r"mu must be in \(0, 1.5\]"):
        v.simulate(lambda t: 0.0, tf=0.3, mu=2.0)
    with pytest.raises(ValueError, match=r"U0 must be in \(0, 70\] m/s"):
        v.simulate(lambda t: 0.0, tf=0.3, U0=80.0)
    with pytest.raises(ValueError, match=r"m_s must be in \[300, 4000\] kg"):
        v.VehicleParams().replace(m_s=10.0)      # before: accepted, then division by zero


def _chatter(r):
    """Largest second difference of the front-left wheel speed over dt^2 (rad/s^3): a
    period-2 oscillation, the signature of an explicit step beyond its stability limit,
    makes it 100 times the physical value."""
    dt = r.t[1] - r.t[0]
    return np.abs(np.diff(r.omega[:, 0], 2)).max() / dt ** 2


def test_vehicle_adams_step_warning_matches_a_run():
    """Chapter 5: AB2 at 3 ms is unstable on this car at 15 m/s. The warning's threshold
    comes from the linearised car (2.26 ms at the start, 1.97 ms at the worst point of
    this run); runs on either side confirm it (measured: chatter at 2.5 and 3 ms, none at
    1.5 and 2 ms; 2 ms is still warned: the check is a little conservative)."""
    steer = lambda t: np.radians(2.0) * np.sin(np.pi * t / 3.0)   # noqa: E731
    with pytest.warns(StepStabilityWarning, match=r"dt = 3 ms is beyond the stability limit "
                                                  r"of Adams-Bashforth order 2 .* largest "
                                                  r"stable step there is about 2.26 ms"):
        bad = v.simulate(steer, tf=3.0, dt=0.003, U0=15.0, order=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepStabilityWarning)
        good = v.simulate(steer, tf=3.0, dt=0.0015, U0=15.0, order=2)
        euler = v.simulate(steer, tf=3.0, dt=0.003, U0=15.0, order=1)
    assert _chatter(bad) > 50 * _chatter(good)
    assert _chatter(bad) > 50 * _chatter(euler)


def test_step_stability_agrees_with_euler_disc():
    """For Euler the AB recursion is x(i+1) = (1 + tau lambda) x(i): the check must say
    stable exactly when every decaying mode has |1 + tau lambda| <= 2^(1/N)."""
    from bptt.study.book import fd_jacobian
    x0 = v.initial_state(15.0)
    p = v.make_params(None, 3.0, 0.003)
    lam = np.linalg.eigvals(fd_jacobian(v.rhs10, x0, np.zeros(2), 0.0, p)[:, :18])
    lam = lam[lam.real < -1e-6]
    for dt in (0.003, 0.0046, 0.005):
        s = step_stability(x0[None], np.zeros((1, 2)), [0.0], p, dt, 1, steps=1000)
        assert s.zeta == pytest.approx(np.abs(1 + dt * lam).max(), rel=1e-9)
        assert s.stable == (np.abs(1 + dt * lam).max() <= 2 ** (1 / 1000))
    assert step_stability(x0[None], np.zeros((1, 2)), [0.0], p, 0.003, 1, steps=1000).stable
    assert not step_stability(x0[None], np.zeros((1, 2)), [0.0], p, 0.005, 1,
                              steps=1000).stable


def test_valid_vehicle_params_never_divide_by_zero():
    """Random cars inside the validated ranges, driven through a 5 deg slalom with the
    paper's integrator (Euler, 3 ms): before the derived bounds, 21 of 111 runs of such
    cars ended in ZeroDivisionError; now every run finishes (some with a step warning)."""
    from bptt.vehicle.params import PHYSICAL_RANGES
    rng = np.random.default_rng(7)
    vp0 = v.VehicleParams()
    steer = lambda t: np.radians(5.0) * np.sin(np.pi * t / 1.5)    # noqa: E731
    made = 0
    while made < 6:
        ch = {n: rng.choice([lo, hi, rng.uniform(lo, hi)])
              for n, (lo, hi, _) in PHYSICAL_RANGES.items()
              if n not in ("speed_hold_target", "g", "rho_air")}
        ch["a_s"] = ch["wheelbase"] * rng.uniform(0.2, 0.8)
        ab = ch["m_s"] * ch["a_s"] * (ch["wheelbase"] - ch["a_s"])
        track = 0.5 * (ch["track_front"] + ch["track_rear"])
        ch.update(Iyy=ab * rng.uniform(0.6, 1.4), Izz=ab * rng.uniform(0.6, 1.4), Ixz=0.0,
                  Ixx=ch["m_s"] * (track * rng.uniform(0.25, 0.6)) ** 2)
        try:
            vp = vp0.replace(**ch)
        except ValueError:
            continue
        made += 1
        for U0 in (10.0, 40.0):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", StepStabilityWarning)
                r = v.simulate(steer, tf=3.0, U0=U0, params=vp)
            assert np.all(np.isfinite(r.states))


# ------------------------------------------------------------------ 8. N too large
def test_N_too_large_fails_before_allocating():
    with pytest.raises(MemoryError, match=r"^N = 10000000000000 needs 5.22e\+05 GiB "
                                          r"\(560000000000040 bytes\) for the trajectory"):
        bptt.discretize(problem(), 10 ** 13)


def test_N_checked_against_available_memory(monkeypatch):
    monkeypatch.setattr(_checks.memory, "available_memory", lambda: 1_000_000)
    # 8 (N+1)(3 n_x + 2) + 16 N n_u = 56 N + 40 bytes: 10^6 holds N = 17_856, not 17_857
    assert bptt.discretize(problem(), 17_856).N == 17_856
    with pytest.raises(MemoryError, match=r"^N = 17857 needs .* \(1000032 bytes\) .* more "
                                          r"than the 0.000931 GiB of memory available"):
        bptt.discretize(problem(), 17_857)
