"""Manoeuvre definitions of Sec. V.B and the paper runner's bookkeeping."""

from dataclasses import dataclass

import numpy as np
import pytest
from numba import njit

import bptt
from bptt import vehicle
from bptt.study.manoeuvres import Manoeuvre
from bptt.study.manoeuvres import lane_change as M
from bptt.study.paper import claims
from bptt.vehicle import IR, params_end
from bptt.vehicle import layout as L

TF, TAU = 1.5, 0.003
N = int(round(TF / TAU))


@pytest.fixture(scope="module")
def man():
    return M.DoubleLaneChange()


def _params(man, t_ref, X_ref, Y_ref, actuators="TVD", mu=1.0):
    vp = vehicle.make_params(np.zeros(N + 1), TF, TAU, mu, actuators)
    return np.concatenate([vp, M.manoeuvre_block(man, t_ref, X_ref, Y_ref)])


def test_reference_matches_eq42(man):
    t = np.linspace(0, 6, 2001)
    XR, YR = man.reference(t)
    assert np.allclose(XR, man.U0 * t)
    p = _params(man, t, XR, YR)
    for X in (0.0, 30.0, man.X0, 80.0, 140.0):
        expected = man.Y_max * np.exp(-(abs(X - man.X0) / man.sigma) ** man.epsilon)
        assert M.reference_Y(X, p) == pytest.approx(expected, rel=1e-12, abs=1e-300)
    assert YR.max() == pytest.approx(man.Y_max, rel=1e-3)
    # symmetric about X0
    assert man.Y_R(man.X0 - 17.0) == pytest.approx(man.Y_R(man.X0 + 17.0), rel=1e-12)


def test_tracking_and_roll_costs_against_direct_formulas(man):
    t = np.linspace(0, TF, 301)
    Xr, Yr = 21.0 * t, 0.3 * np.sin(t)
    p = _params(man, t, Xr, Yr)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = vehicle.initial_state(22.0)
        x[L.IX], x[L.IY], x[L.IPHI] = rng.uniform(0, 30), rng.uniform(-1, 1), rng.uniform(-.1, .1)
        u = rng.standard_normal(2)
        tt = rng.uniform(0, TF)
        ex = x[L.IX] - np.interp(tt, t, Xr)
        ey = x[L.IY] - np.interp(tt, t, Yr)
        eff = man.R_u0 * u[0] ** 2 + man.R_u1 * u[1] ** 2
        assert M.tracking_cost(x, u, tt, p) == pytest.approx(
            man.K_x * ex ** 2 + man.K_y * ey ** 2 + eff, rel=1e-10)
        assert M.roll_cost(x, u, tt, p) == pytest.approx(man.K_phi * x[L.IPHI] ** 2 + eff,
                                                         rel=1e-12)


def test_corridor_signs_and_exit_conditions(man):
    t = np.linspace(0, TF, 11)
    p = _params(man, t, t, 0 * t)
    x = vehicle.initial_state(22.0)
    x[L.IX] = man.X0
    x[L.IY] = man.Y_max                    # on the reference: inside
    g = M.corridor_and_bounds(x, np.zeros(2), 0.0, p)
    assert np.all(g[:2] < 0) and np.all(g[2:] < 0)
    x[L.IY] = man.Y_max + 1.5 * man.Y_offset  # above the upper bound
    g = M.corridor_and_bounds(x, np.array([man.u0_max + 1, 0.0]), 0.0, p)
    assert g[0] == pytest.approx(0.5 * man.Y_offset) and g[1] < 0 and g[2] == pytest.approx(1)
    x = vehicle.initial_state(22.0)
    assert np.allclose(M.exit_conditions(x, p), 0.0)
    x[L.IPSI] = 0.1
    assert M.exit_conditions(x, p)[1] == pytest.approx(22.0 * np.sin(0.1))


def test_bad_inputs(man):
    with pytest.raises(ValueError, match="sigma"):
        M.DoubleLaneChange(sigma=-1.0)
    with pytest.raises(ValueError, match="task"):
        M.vehicle_problem(vehicle.rhs10, vehicle.initial_state(22.0), TF,
                          vehicle.make_params(None, TF, TAU), man, task="drift")
    with pytest.raises(ValueError, match="t_ref"):
        M.manoeuvre_block(man, [0.0, 0.1, 0.3], [0, 1, 2], [0, 0, 0])


@pytest.mark.parametrize("task", ["tracking", "roll"])
def test_vehicle_gradient_matches_central_differences(man, task):
    t = np.arange(N + 1) * TAU
    df = np.radians(2.0) * np.sin(np.pi * t / TF)
    vp = vehicle.make_params(df, TF, TAU, 1.0, "ARS+TVD")
    x0 = vehicle.initial_state(22.0)
    prob = M.vehicle_problem(vehicle.rhs10, x0, TF, vp, man.replace(Y_offset=0.3, X0=20.0,
                                                                     sigma=8.0), task)
    d = bptt.discretize(prob, N, order=1, jacobian="central")
    rng = np.random.default_rng(7)
    u = 0.5 * rng.standard_normal((N, 2))
    G = d.gradient(u)
    idx = [(int(i), int(j)) for i, j in zip(rng.integers(0, N, 12), rng.integers(0, 2, 12))]
    for i, j in idx:
        h = 1e-5
        up, um = u.copy(), u.copy()
        up[i, j] += h
        um[i, j] -= h
        fd = (d.cost(up) - d.cost(um)) / (2 * h)
        assert abs(G[i, j] - fd) <= 1e-5 * np.abs(G).max() + 1e-9, (i, j, G[i, j], fd)


def test_metrics_against_hand_computation():
    t = np.linspace(0, 2, 201)
    rec = {"t": t, "X": 20 * t, "Y": 0.1 * np.ones_like(t), "U": 20 + 0 * t,
           "beta": np.radians(2) * np.sin(t), "ay": 9.81 * 0.5 * np.cos(t),
           "phi": np.radians(-3) * t / 2, "dT": 1000 * np.ones_like(t), "delta_r": 0 * t}
    ref = {"t": t, "X": 20 * t, "Y": 0 * t}
    m = claims.metrics(rec, ref)
    assert m["rms_ey_m"] == pytest.approx(0.1)
    assert m["peak_ey_m"] == pytest.approx(0.1)
    assert m["peak_ay_g"] == pytest.approx(0.5)
    assert m["peak_roll_deg"] == pytest.approx(3.0)
    assert m["int_dT2_kNm2s"] == pytest.approx(2.0)
    assert m["peak_beta_deg"] == pytest.approx(2.0, rel=1e-5)  # sin t peaks at pi/2 < 2


def test_driver_configuration_steers_with_u0():
    """'driver': u[0] adds to the front road-wheel angle (1 unit = 1 deg); u[1] does nothing."""
    n = 200
    u = np.zeros((n, 2))
    u[:, 0] = 1.5
    u[:, 1] = 3.0
    drv = vehicle.simulate(np.zeros(n + 1), tf=0.6, dt=0.003, actuators="driver", controls=u)
    ref = vehicle.simulate(np.full(n + 1, np.radians(1.5)), tf=0.6, dt=0.003)
    assert np.allclose(drv.states, ref.states, rtol=1e-12, atol=1e-12)
    assert drv.r[-1] > 0.05  # a left turn


def test_exit_condition_uses_the_models_lateral_velocity():
    """b[1] of eq. (45) is the dY/dt the model integrates, roll and pitch terms included."""
    t = np.linspace(0, TF, 11)
    man = M.DoubleLaneChange()
    sim = vehicle.simulate(lambda tt: np.radians(3.0) * np.sin(2.0 * tt), tf=TF, dt=TAU)
    p = np.concatenate([sim.p, M.manoeuvre_block(man, t, t, 0 * t)])
    for i in (100, 250, N):
        x = np.ascontiguousarray(sim.states[i])
        assert abs(x[L.IP]) + abs(x[L.IPHI]) > 1e-4          # the body rolls here
        ydot = vehicle.rhs10(x, np.zeros(2), sim.t[i], sim.p)[L.IY]
        assert M.exit_conditions(x, p)[1] == pytest.approx(ydot, rel=1e-12, abs=1e-15)
        assert M.exit_conditions(x, p)[0] == x[L.IY]


def test_corridor_contacts_merge_short_gaps(man):
    t = np.arange(0, 6.0001, 0.003)
    X = 22.0 * t
    on = np.zeros_like(t)
    on[(t > 1.0) & (t < 1.5)] = 1.0      # upper bound, then a 0.1 s lift-off
    on[(t > 1.6) & (t < 2.0)] = 1.0
    on[(t > 3.0) & (t < 3.5)] = -1.0     # lower bound
    on[(t > 4.5) & (t < 5.0)] = 1.0      # upper bound again, 2.5 s later
    rec = {"t": t, "X": X, "Y": man.Y_R(X) + man.Y_offset * on, "vY": 0 * t}
    m = claims.corridor_metrics(rec, man)
    assert m["corridor_contacts_raw"] == 4
    assert m["corridor_contacts"] == 3
    assert m["max_corridor_violation_m"] == pytest.approx(0.0, abs=1e-12)


def _driver_params(man):
    t = np.linspace(0, TF, 301)
    vp = vehicle.make_params(np.zeros(N + 1), TF, TAU, 1.0, "driver")
    return np.concatenate([vp, M.manoeuvre_block(man, t, 21.0 * t, 0.3 * np.sin(t))])


def test_driver_lag_is_the_car_steered_by_the_lag_state(man):
    """driver_rhs: the car's 18 rates are rhs10 with u[0] replaced by the lag state s
    (bitwise), and ds/dt = (u[0] - s) / T_steer; driver_jac against central differences."""
    p = _driver_params(man)
    rng = np.random.default_rng(11)
    for _ in range(4):
        x = np.concatenate([vehicle.initial_state(22.0), [rng.uniform(-3, 3)]])
        x[L.IV], x[L.IR], x[L.IPHI] = rng.uniform(-.5, .5), rng.uniform(-.3, .3), rng.uniform(-.03, .03)
        u = rng.uniform(-4, 4, 2)
        tt = rng.uniform(0, TF)
        xd = M.driver_rhs(x, u, tt, p)
        ref = vehicle.rhs10(x[:M.IS].copy(), np.array([x[M.IS], u[1]]), tt, p)
        assert np.array_equal(xd[:M.IS], ref)
        assert xd[M.IS] == pytest.approx((u[0] - x[M.IS]) / man.T_steer, rel=1e-14)
        J = M.driver_jac(x, u, tt, p)
        z = np.concatenate([x, u])
        Jn = np.empty_like(J)
        for j in range(z.size):
            h = 1e-6 * max(1.0, abs(z[j]))
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            Jn[:, j] = (M.driver_rhs(zp[:M.IS + 1], zp[M.IS + 1:], tt, p)
                        - M.driver_rhs(zm[:M.IS + 1], zm[M.IS + 1:], tt, p)) / (2 * h)
        assert np.max(np.abs(J - Jn)) <= 1e-6 * np.max(np.abs(Jn))
        assert np.all(J[:, M.IS + 1] == np.eye(M.IS + 1)[M.IS] / man.T_steer)


def test_driver_costs_add_the_steering_rate(man):
    p = _driver_params(man)
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = np.concatenate([vehicle.initial_state(22.0), [rng.uniform(-3, 3)]])
        x[L.IY], x[L.IPHI] = rng.uniform(-1, 1), rng.uniform(-.1, .1)
        u = rng.standard_normal(2)
        tt = rng.uniform(0, TF)
        rate = man.R_rate * ((u[0] - x[M.IS]) / man.T_steer) ** 2
        assert M.driver_tracking_cost(x, u, tt, p) == pytest.approx(
            M.tracking_cost(x, u, tt, p) + rate, rel=1e-12)
        assert M.driver_roll_cost(x, u, tt, p) == pytest.approx(
            M.roll_cost(x, u, tt, p) + rate, rel=1e-12)


def test_driver_lag_step_response_and_gradient(man):
    """A held command c: Euler gives s(i) = c (1 - (1 - tau/T)^i) exactly; the exact-Jacobian
    gradient of the lagged driver problem matches central differences of the cost."""
    vp = vehicle.make_params(None, TF, TAU, 1.0, "driver")
    m = man.replace(X0=15.0, sigma=6.0, R_rate=1e-3)
    prob = M.vehicle_problem(M.driver_rhs, vehicle.initial_state(22.0), TF, vp, m)
    assert prob.n_x == M.IS + 1 and prob.dynamics_jacobian is M.driver_jac
    d = bptt.discretize(prob, N, order=1, jacobian="analytic")
    u = np.zeros((N, 2))
    u[:, 0] = 2.0
    s = d.trajectory(u).x[:, M.IS]
    i = np.arange(N + 1)
    assert np.allclose(s, 2.0 * (1 - (1 - TAU / m.T_steer) ** i), rtol=1e-12, atol=1e-14)
    rng = np.random.default_rng(2)
    u = u + 0.3 * rng.standard_normal((N, 2))
    G = d.gradient(u)
    for k, j in zip(rng.integers(0, N, 8), rng.integers(0, 2, 8)):
        h = 1e-5
        up, um = u.copy(), u.copy()
        up[k, j] += h
        um[k, j] -= h
        fd = (d.cost(up) - d.cost(um)) / (2 * h)
        assert abs(G[k, j] - fd) <= 1e-5 * np.abs(G).max() + 1e-9, (k, j, G[k, j], fd)


def test_steer_signals_give_the_car_its_lagged_command():
    x = np.arange(4 * (M.IS + 1), dtype=float).reshape(4, M.IS + 1)
    u = np.ones((3, 2))
    xc, uc = M.steer_signals(x, u)
    assert xc.shape == (4, M.IS) and np.array_equal(uc[:, 0], x[:3, M.IS])
    assert np.array_equal(uc[:, 1], u[:, 1]) and np.all(u == 1.0)


def test_stalled_window_and_last_drop():
    from bptt.study.paper.runner import last_drop
    from bptt.result import Record
    costs = [10.0, 5.0, 4.0, 3.99, 3.985, 3.984]
    rec = Record(np.zeros(1), costs[0], 1.0)
    said = [rec.stalled(0.01, 2)]
    for J in costs[1:]:
        rec.add(J, 1.0, np.nan, np.nan, True)
        said.append(rec.stalled(0.01, 2))
    # best 4.0 -> 3.985 over two steps is 0.38 % <= 1 %: first True at index 4
    assert said == [False, False, False, False, True, True]
    assert last_drop([4.0, 2.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.9], frac=0.2) == \
        pytest.approx(0.1 / 0.9)


def test_setting_without_driver_lag_is_the_papers_driver():
    """Setting(driver_lag=False): the 18-state car whose front angle is u[0] at once (1 unit =
    1 deg) and cost (40) without the rate term; the default lags it, s(i) = c (1 - (1 - tau/T)^i)."""
    from bptt.study.case import N as NC, TAU as TC, Setting, build, record
    man = M.DoubleLaneChange()
    u = np.zeros((NC, 2))
    u[:, 0] = 2.0
    df = {}
    for lag in (False, True):
        d = build(Setting(driver_lag=lag), "driver", 1.0, "tracking", None, None)
        assert d.problem.n_x == M.IS + lag
        assert d.problem.running_cost is (M.driver_tracking_cost if lag else M.tracking_cost)
        tr = d.trajectory(u)
        df[lag] = np.degrees(record(tr.x, u, d.t, d.problem.params, "driver")["delta_f"][:NC])
    assert np.allclose(df[False], 2.0, rtol=1e-12)
    i = np.arange(NC)
    assert np.allclose(df[True], 2.0 * (1 - (1 - TC / man.T_steer) ** i), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("actuators, task", [("ARS+TVD", "tracking"), ("driver", "roll")])
def test_limits_as_bounds_pose_the_same_cost_inside_them(actuators, task):
    """Setting(limits="box"): the actuator limits become u_bounds (|u0| <= 5 deg, 10 deg for
    the driver; |u1| <= 1.5 kN m), the limit penalties go (the corridor of the roll task
    stays), and inside the limits the cost is the penalty problem's to round-off; the
    paper's methods refuse the bounded problem, the bounded ones keep every iterate inside."""
    from bptt.study.case import N as NC, Setting, build
    s = Setting()
    t = s.t
    df = None if actuators == "driver" else np.radians(2.0) * np.sin(2 * np.pi * t[:-1] / 6.0)
    XR, YR = s.manoeuvre.reference(t)
    ref = None if task == "roll" else {"t": t, "X": XR, "Y": YR}
    pen = build(Setting(), actuators, 1.0, task, df, ref)
    box = build(Setting(limits="box"), actuators, 1.0, task, df, ref)
    lim = 10.0 if actuators == "driver" else 5.0
    np.testing.assert_array_equal(box.u_lower[0], [-lim, -1.5])
    np.testing.assert_array_equal(box.u_upper[-1], [lim, 1.5])
    assert pen.u_lower is None
    assert box.problem.n_g == (2 if task == "roll" else 0)
    assert pen.problem.n_g == box.problem.n_g + 4
    r = np.random.default_rng(4)
    inside = np.clip(r.standard_normal((NC, 2)) * [3.0, 1.0], box.u_lower, box.u_upper)
    assert abs(box.cost(inside) - pen.cost(inside)) <= 1e-14 * abs(pen.cost(inside))
    outside = inside.copy()
    outside[100] = [lim + 1.0, 0.0]
    assert pen.cost(outside) > box.cost(outside)      # the penalty sees it, the box does not
    with pytest.raises(ValueError, match="does not honour the problem's u_bounds"):
        bptt.minimize(box, inside, method="dai-yuan", max_iter=1)
    res = bptt.minimize(box, outside, method="ilqr", max_iter=3)
    assert np.all(res.u >= box.u_lower) and np.all(res.u <= box.u_upper)
    with pytest.raises(ValueError, match="limits must be one of"):
        Setting(limits="hard")


# -- the manoeuvre protocol, proved on a manoeuvre that is not the paper's: a steady turn.
#    Everything a new manoeuvre needs is in this block (in the package it would be one
#    module of bptt/study/manoeuvres/ and one row of bptt.study.case.CASES).
@njit(cache=True)
def _turn_cost(x, u, t, p):
    o = params_end(p)
    e = x[IR] - p[o]
    return p[o + 1] * e * e + p[o + 2] * (u[0] * u[0] + u[1] * u[1])


@njit(cache=True)
def _turn_cost_gradient(x, u, t, p):
    o = params_end(p)
    d = np.zeros(x.size + 2)
    d[IR] = 2.0 * p[o + 1] * (x[IR] - p[o])
    d[x.size] = 2.0 * p[o + 2] * u[0]
    d[x.size + 1] = 2.0 * p[o + 2] * u[1]
    return d


@dataclass(frozen=True)
class SteadyTurn(Manoeuvre):
    """Hold the yaw rate U0 / radius (a constant-radius turn) with little effort."""
    U0: float = 22.0
    radius: float = 80.0
    K_r: float = 10.0
    R_u: float = 1e-4

    @property
    def tasks(self):
        return ("turn",)

    def reference(self, t):
        t = np.asarray(t, float)
        a = self.U0 * t / self.radius
        return self.radius * np.sin(a), self.radius * (1.0 - np.cos(a))

    def block(self, tf, t_ref=None, X_ref=None, Y_ref=None):
        return np.array([self.U0 / self.radius, self.K_r, self.R_u])

    def running_cost(self, task, lag=False):
        self.check_task(task)
        return _turn_cost, _turn_cost_gradient


def test_a_new_manoeuvre_through_the_protocol_and_a_case_row():
    from bptt.study.case import Case, Setting
    case = Case("turn", "steady turn", "driver", 1.0, "turn", manoeuvre=SteadyTurn(),
                description="ideal driver holds r = U0 / R")
    s = Setting(driver_lag=False)                # the turn poses no steering lag
    with pytest.raises(ValueError, match="driver_lag"):
        case.build(Setting())
    with pytest.raises(ValueError, match="task"):
        Case("bad", "x", "driver", 1.0, "tracking", manoeuvre=SteadyTurn())
    d = case.build(s)
    assert d.problem.running_cost is _turn_cost and d.problem.inequality is None
    # the exact gradient (BPTT over the protocol's pieces) against central differences
    rng = np.random.default_rng(3)
    u = 0.3 * rng.standard_normal((d.N, 2))
    G = d.gradient(u)
    h = 1e-6
    # the largest entries of each control, and one early and one late
    picks = [tuple(np.unravel_index(np.argmax(np.abs(G[:, j])), (d.N,))) + (j,) for j in (0, 1)]
    for (i, j) in picks + [(5, 0), (1500, 1)]:
        up, um = u.copy(), u.copy()
        up[i, j] += h
        um[i, j] -= h
        fd = (d.cost(up) - d.cost(um)) / (2 * h)
        # central differences of a cost of order 1 carry ~1e-10 / h of rounding noise
        assert abs(G[i, j] - fd) <= 1e-5 * abs(fd) + 1e-3 * np.abs(G).max(), (i, j, G[i, j], fd)
    res = bptt.minimize(d, np.zeros((d.N, 2)), method="l-bfgs-b", max_iter=40)
    assert res.cost < 0.05 * res.history["cost"][0]
    r = res.states[:, IR]
    assert abs(np.mean(r[d.N // 2:]) - 22.0 / 80.0) < 0.02 * 22.0 / 80.0
