"""The minimum-time study of chapter 9 (``bptt.study.future``): its callables against central
differences, its corridor metrics against a straight run whose margins are known, the
gradient in ``T`` against the fixed-horizon cost, the method against the fixed-T bisection
on a coarse grid, and the CLI's refusals."""
import numpy as np
import pytest

import bptt
from bptt.study.future import __main__ as cli
from bptt.study.future import minimum_time as mt
from bptt.vehicle import IX, IY


@pytest.fixture(scope="module")
def course():
    return mt.Course()


def test_unit_cost_gradient_and_reach_end(course):
    pr = mt.course_problem(course, "driver")
    p = pr.params
    rng = np.random.default_rng(0)
    x, u = pr.x0 + 0.1 * rng.standard_normal(pr.x0.size), rng.standard_normal(2)
    d = mt.unit_cost_gradient(x, u, 0.3, p)
    h = 1e-6
    for j in range(x.size + 2):
        e = np.zeros(x.size + 2)
        e[j] = h
        fp = mt.unit_cost(x + e[:x.size], u + e[x.size:], 0.3, p)
        fm = mt.unit_cost(x - e[:x.size], u - e[x.size:], 0.3, p)
        assert abs((fp - fm) / (2 * h) - d[j]) <= 1e-7 * (1 + abs(d[j]))
    assert mt.unit_cost(x, np.zeros(2), 0.0, p) == 1.0
    xe = x.copy()
    xe[IX] = course.X_end + 0.5
    assert mt.reach_end(xe, p)[0] == 0.0           # beyond the end: no penalty
    xe[IX] = course.X_end - 0.5
    assert mt.reach_end(xe, p)[0] == -0.5


def test_limits_of_a_straight_run(course):
    """Driving straight (Y = 0) the corridor margins are known from (42) and (44): the upper
    edge is closest at the start, 1.25 m away; the lower edge Y_R - 1.25 is violated by
    Y_max - 1.25 at the centre X0."""
    pr = mt.course_problem(course, "driver")
    N, T = 400, 4.0          # ends before X_end
    disc = bptt.discretize(pr.replace(tf=T), N)
    u = np.zeros((N, 2))
    x = disc.simulate(u)
    assert np.max(np.abs(x[:, IY])) < 1e-9
    lim = mt.limits(course, "driver", x, u, disc.t, pr.params)
    m = course.manoeuvre
    assert abs(lim["margin_upper"] - m.Y_offset) < 1e-6
    X = x[:, IX]
    i = int(np.argmin(np.abs(X - m.X0)))
    expect = -(m.Y_R(X[i]) - m.Y_offset)
    assert abs(lim["margin_lower"] - expect) < 1e-9
    assert abs(lim["X_lower"] - m.X0) <= np.max(np.diff(X))
    assert lim["ay_peak_g"] < 1e-6 and lim["beta_peak_deg"] < 1e-6
    assert X[-1] < course.X_end


def test_the_corridor_ends_at_X_end(course):
    """Past X_end + FADE the corridor entries are zero (and their Jacobian rows); the control
    bounds still apply; before X_end they are those of the lane change; in between the
    Jacobian is that of central differences (the gate is C1)."""
    from bptt.study.manoeuvres import corridor_and_bounds
    pr = mt.course_problem(course, "driver")
    p = pr.params
    x, u = pr.x0.copy(), np.array([20.0, 0.0])
    x[IY] = 3.0
    for X, inside in ((course.X_end - 1.0, True), (course.X_end + mt.FADE + 1.0, False)):
        x[IX] = X
        g, J = mt.course_constraints(x, u, 0.0, p), mt.course_constraints_jacobian(x, u, 0.0, p)
        ref = corridor_and_bounds(x, u, 0.0, p)
        assert np.array_equal(g[2:], ref[2:]) and g[2] > 0       # |u0| = 20 > 10 deg
        if inside:
            assert np.array_equal(g, ref) and g[0] > 0           # 3 m above the centre line
        else:
            assert np.all(g[:2] == 0.0) and np.all(J[:2] == 0.0)
    x[IX] = course.X_end + 0.3 * mt.FADE
    J, h = mt.course_constraints_jacobian(x, u, 0.0, p), 1e-6
    for j in (IX, IY):
        e = np.zeros(x.size)
        e[j] = h
        fd = (mt.course_constraints(x + e, u, 0.0, p) - mt.course_constraints(x - e, u, 0.0, p)) / (2 * h)
        assert np.max(np.abs(fd - J[:, j])) <= 1e-7 * (1 + np.max(np.abs(J[:, j])))


def test_course_problem_refuses_a_missing_or_spurious_steering(course):
    with pytest.raises(ValueError, match="delta_f must be None for the driver"):
        mt.course_problem(course, "driver", delta_f=np.zeros(3), dt_f=0.1)
    with pytest.raises(ValueError, match="delta_f must be None for the driver"):
        mt.course_problem(course, "ARS")
    with pytest.raises(ValueError, match="X_end must be"):
        mt.Course(X_end=-1.0)


def test_dJdT_is_the_derivative_of_the_fixed_horizon_cost(course):
    """The time-scaled problem at T is the course on [0, T] (same controls per step), so
    dJ/dT from param_gradient is the central difference of the fixed-T cost in T."""
    pr = mt.course_problem(course, "ARS", delta_f=np.radians(np.linspace(0, 2, 51)), dt_f=0.1)
    N, T = 300, 4.9
    rng = np.random.default_rng(1)
    u = 0.5 * rng.standard_normal((N, 2))
    ft = bptt.free_final_time(pr, (4.0, 6.0), T)
    J, _, dp = bptt.discretize(ft, N, jacobian="analytic").param_gradient(u, [pr.params.size])
    J0 = bptt.discretize(pr.replace(tf=T), N, jacobian="analytic").cost(u)
    assert abs(J - J0) <= 1e-10 * abs(J0)
    h = 1e-4
    ref = (bptt.discretize(pr.replace(tf=T + h), N).cost(u)
           - bptt.discretize(pr.replace(tf=T - h), N).cost(u)) / (2 * h)
    assert abs(dp[0] - ref) <= 1e-5 * abs(ref), (dp, ref)


def test_minimum_time_agrees_with_the_fixed_T_bisection(course):
    """On a coarse grid: T* of the joint solve lies within 1 % of the smallest fixed T whose
    fixed-horizon solve meets the corridor and reaches X_end (the bracket is checked: the
    solve at 1.01 T* is feasible, the one at 0.99 T* is not)."""
    N = 250
    r = mt.solve_minimum_time(course, "driver", N, max_iter=80)
    assert 4.3 < r["T"] < 5.4
    lim = r["limits"]
    assert min(lim["margin_upper"], lim["margin_lower"]) > -0.01     # in the corridor
    assert lim["X_margin"] > -0.01                                  # at the end
    b = mt.bisect_fixed_T(r["problem"], r["T"], N, r["u"], rel=0.01, steps=1, max_iter=80)
    assert b["bracketed"], b["visits"]
    assert abs(b["T_sweep"] - r["T"]) <= 0.01 * r["T"]


def test_cli_checks_out_before_work(tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_text("x")
    with pytest.raises(SystemExit):
        cli.main(["--out", str(f)])
    assert "--out" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["--out", str(tmp_path / "new"), "--configurations", "ARS"])
    assert "driver must be included" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
