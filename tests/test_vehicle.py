"""Tests of the vehicle model (bptt.vehicle) against independent references."""

import numpy as np
import pytest

import bptt
from bptt import vehicle as v
from bptt.vehicle import layout as L
from bptt.vehicle.checks import mirror_states, ramp_gradients
from bptt.vehicle.sim import StepStabilityWarning

G = 9.81
VP = v.VehicleParams()
HOLD = VP.replace(speed_hold_gain=3000.0)     # "driver" holding 22 m/s


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize("name,value,msg", [
    ("m_s", -3.0, "m_s must be > 0, got -3"),
    ("Izz", 0.0, "Izz must be > 0"),
    ("k_arb_front", -1.0, "k_arb_front must be >= 0"),
    ("a_s", 3.0, "a_s must be < wheelbase"),
    ("Ixz", 1500.0, "Ixz must satisfy"),
    ("R_wheel", float("nan"), "R_wheel must be a finite number"),
    # physically meaningful bounds (issue 8): a 10 kg body passed "> 0" and blew up
    ("m_s", 10.0, r"m_s must be in \[300, 4000\] kg for a passenger car, got 10"),
    ("g", 1.62, r"g must be in \[9.7, 10\]"),
    ("Iyy", 200.0, r"pitch_index = 0.073 is outside \[0.6, 1.4\]"),
    ("c_damper_front", 300.0, r"ride_damping = 0.0457 is outside \[0.15, 1.2\]"),
    ("m_u_front", 120.0, r"unsprung_share = 0.331 is outside \[0, 0.3\]"),
    ("h_s", 1.2, r"stability_factor = 0.625 is outside \[1, 3\]"),
])
def test_params_validation(name, value, msg):
    with pytest.raises(ValueError, match=msg):
        VP.replace(**{name: value})


def test_to_array_validation():
    for mu in (0.0, -0.5, 1.6, float("nan")):
        with pytest.raises(ValueError, match=r"mu must be in \(0, 1.5\]"):
            VP.to_array(mu=mu)
    with pytest.raises(ValueError, match="actuators must be one of"):
        VP.to_array(actuators="AWD")
    with pytest.raises(ValueError, match="dt"):
        VP.to_array(delta_f=np.zeros(3))
    p = VP.to_array(mu=0.6, actuators="ALSD", delta_f=[0.0, 0.1], dt=0.5)
    assert p[L.P_MU] == 0.6 and p[L.P_DIFF] == 1.0 and p[L.P_KDIFF] == 1.0
    assert p[L.P_ARS] == 0.0
    # delta_f read back by linear interpolation
    assert v.delta_f_at(0.25, p) == pytest.approx(0.05)
    assert v.delta_f_at(9.0, p) == pytest.approx(0.1)


def test_understeer_gradient_in_range():
    K = np.degrees(v.understeer_gradient(VP) * G)
    assert 0.5 <= K <= 3.0


# ------------------------------------------------------------------ tyre
def test_tyre_cornering_stiffness_and_mirror():
    Fz = 4000.0
    a = 1e-5
    _, fy_p = v.tyre_forces(0.0, a, Fz)
    _, fy_m = v.tyre_forces(0.0, -a, Fz)
    C_fd = -(fy_p - fy_m) / (2 * a)
    # analytic C_alpha; the small shift PHY1 lowers the slope by < 1 %
    assert C_fd == pytest.approx(v.cornering_stiffness(Fz), rel=1e-2)
    k = np.linspace(-0.3, 0.3, 7)
    al = np.linspace(-0.2, 0.2, 7)
    fxl, fyl = v.tyre_forces(k[:, None], al[None, :], 3500.0, side="left")
    fxr, fyr = v.tyre_forces(k[:, None], -al[None, :], 3500.0, side="right")
    np.testing.assert_allclose(fxr, fxl, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fyr, -fyl, rtol=0, atol=1e-9)


def test_tyre_friction_scales_with_mu():
    a = np.radians(np.linspace(-30, 30, 601))
    k = np.linspace(-0.5, 0.5, 601)
    for mu in (1.0, 0.6):
        _, fy = v.tyre_forces(0.0, a, 4000.0, mu=mu)
        fx, _ = v.tyre_forces(k, 0.0, 4000.0, mu=mu)
        # peak = D (+ vertical shift) of the sheet: mu_y ~ 0.99, mu_x = 1.21 at Fz0
        assert np.abs(fy).max() / 4000.0 == pytest.approx(1.035 * mu, rel=0.03)
        assert np.abs(fx).max() / 4000.0 == pytest.approx(1.21 * mu, rel=0.02)
    # combined slip reduces the lateral force
    _, fy0 = v.tyre_forces(0.0, 0.05, 4000.0)
    _, fyc = v.tyre_forces(0.1, 0.05, 4000.0)
    assert abs(fyc) < 0.8 * abs(fy0)


# ------------------------------------------------------------------ symmetry
@pytest.mark.parametrize("model", ["10dof", "7dof"])
def test_mirror_symmetry(model):
    N = 1000
    df = np.radians(4.0) * np.sin(np.linspace(0, 2 * np.pi, N + 1))
    uc = np.column_stack([0.5 * np.sin(np.linspace(0, 9, N)), 1.5 * np.cos(np.linspace(0, 7, N))])
    a = v.simulate(df, tf=3.0, dt=0.003, actuators="ARS+TVD", controls=uc, model=model)
    b = v.simulate(-df, tf=3.0, dt=0.003, actuators="ARS+TVD", controls=-uc, model=model)
    m = mirror_states(b.states, model)
    scale = np.abs(a.states).max(axis=0)
    scale[scale == 0] = 1.0
    rel = np.abs(a.states - m).max(axis=0) / scale
    assert rel.max() <= 1e-9
    assert np.abs(a.Y).max() > 1.0 and np.abs(a.dT).max() > 100.0   # not trivially zero


def test_straight_coasting():
    r = v.simulate(lambda t: 0.0, tf=6.0, actuators="TVD")
    for s in (r.V, r.r, r.phi, r.Y):
        assert np.abs(s).max() == 0.0
    assert np.all(np.diff(r.U) < 0) and r.U[-1] < 21.5
    # no initial bounce: heave and pitch stay small (only the resistances pitch the body)
    assert np.abs(r.states[:, L.IZ]).max() < 1e-3 and np.abs(r.theta).max() < np.radians(0.1)


# ------------------------------------------------------------------ linear range
def test_linear_gains_match_single_track():
    delta = np.radians(0.6)
    r = v.simulate(lambda t: delta * min(t / 0.3, 1.0), tf=6.0, params=HOLD)
    assert np.abs(r.ay).max() <= 0.2 * G
    sl = slice(-300, None)                 # last 0.9 s: steady
    U = r.U[sl].mean()
    gr, ga = v.steady_gains(U, VP)
    assert r.r[sl].mean() / delta == pytest.approx(gr, rel=0.05)
    assert r.ay[sl].mean() / delta == pytest.approx(ga, rel=0.05)


# ------------------------------------------------------------------ ramp steer
def _ramp(mu):
    return v.simulate(lambda t: np.radians(1.0) * t, tf=15.0, mu=mu, params=HOLD)


def test_ramp_steer_limits_and_roll_gradient():
    r1, r6 = _ramp(1.0), _ramp(0.6)
    peak1 = np.abs(r1.ay).max() / G
    peak6 = np.abs(r6.ay).max() / G
    assert 0.85 <= peak1 <= 1.05
    assert peak6 / peak1 == pytest.approx(0.6, rel=0.12)
    fit = ramp_gradients(r1, VP.wheelbase)
    assert fit["peak"] == pytest.approx(peak1, rel=1e-12)
    roll_grad, K = fit["roll"], fit["K"]
    assert 2.0 <= roll_grad <= 7.0
    assert 0.5 <= K <= 3.0


# ------------------------------------------------------------------ differentials
def _p(actuators):
    return VP.to_array(actuators=actuators)


def test_diff_transfer_logic():
    pt, pa, pn = _p("TVD"), _p("ALSD"), _p("none")
    rng = np.random.default_rng(1)
    for _ in range(400):
        om_l, om_r = rng.uniform(20, 90, 2)
        dT = rng.uniform(-3000, 3000)
        assert v.diff_transfer(dT, om_l, om_r, pn) == 0.0
        ta = v.diff_transfer(dT, om_l, om_r, pa)
        # ALSD: only towards the slower wheel (positive = towards the right wheel)
        if om_r >= om_l:
            assert ta <= 0.0
        if om_l >= om_r:
            assert ta >= 0.0
        assert ta * dT >= 0.0                 # never against the command
        tt = v.diff_transfer(dT, om_l, om_r, pt)
        if om_r >= 1.25 * om_l:
            assert tt <= 0.0
        if om_l >= 1.25 * om_r:
            assert tt >= 0.0
    # the C1 direction blend leaks at most c/10 towards a forbidden wheel, only for |dT| < c
    c = pa[L.P_TEPS]
    for dT in np.linspace(-c, c, 201):
        assert v.diff_transfer(dT, 60.0, 70.0, pa) <= c / 10   # right faster: dT_eff <= 0
        assert v.diff_transfer(dT, 70.0, 60.0, pa) >= -c / 10
    assert v.diff_transfer(c, 60.0, 70.0, pa) == 0.0
    # slope at dT = 0 is (g_r + g_l) / 2: no stationary point of the optimiser at u = 0
    h = 1e-6
    assert (v.diff_transfer(h, 60.0, 70.0, pa) - v.diff_transfer(-h, 60.0, 70.0, pa)) / (2 * h) \
        == pytest.approx(0.5, rel=1e-6)
    # inside the ratio limit (by more than the gate width) the TVD passes the command
    assert v.diff_transfer(800.0, 60.0, 70.0, pt) == pytest.approx(800.0, abs=3.0)
    assert v.diff_transfer(800.0, 70.0, 60.0, pa) == pytest.approx(800.0, abs=3.0)
    assert v.diff_transfer(-800.0, 60.0, 70.0, pt) == pytest.approx(-800.0, abs=3.0)


def test_positive_dT_gives_positive_yaw_moment():
    x = v.initial_state(22.0)
    x[L.IDT] = 800.0
    p = _p("TVD")
    xd = v.rhs10(x, np.zeros(2), 0.0, p)
    # torque to the right rear wheel: it spins up, the left one down
    assert xd[L.IOM_RR] > 0 > xd[L.IOM_RL]
    r = v.simulate(lambda t: 0.0, tf=1.5, actuators="TVD",
                   controls=np.full((500, 2), [0.0, 0.8]))
    # the yaw moment builds up first (before the tyres' side forces answer) ...
    assert r.out[30, L.O_MZ] > 100.0
    # ... and the car turns left (ISO +z), an oversteering moment
    assert r.r[-1] > 0.02 and np.all(r.r[5:] > 0)


def test_tvd_ratio_limit_and_alsd_direction():
    N = 1000
    # large transfer on a wet road: the receiving wheel spins up to the limit
    up = np.full((N, 2), [0.0, 1.5])
    # at the limit the gate makes the receiving wheel's spin mode stiff: Euler at 3 ms is
    # beyond its stability limit there (a bounded chatter, measured below the limit)
    with pytest.warns(StepStabilityWarning, match="order 1"):
        r = v.simulate(lambda t: 0.0, tf=3.0, mu=0.6, actuators="TVD", controls=up)
    om = r.omega[:, 2:]
    ratio = om.max(axis=1) / om.min(axis=1)
    assert ratio.max() > 1.1                       # the limit is actually reached
    assert ratio.max() <= 1.25 * (1 + 1e-3)
    # ALSD in a left turn: the right (outer) wheel is faster -> only negative transfer
    a = v.simulate(lambda t: np.radians(3.0) * min(t, 1.0), tf=3.0, actuators="ALSD",
                   controls=np.full((N, 2), [0.0, 1.0]))
    faster_right = a.omega[:, 3] > a.omega[:, 2]
    assert faster_right[200:].all()
    assert np.all(a.dT_eff[faster_right] <= a.p[L.P_TEPS] / 10)   # blend leak bound


def test_controls_without_actuators_raise():
    """Non-zero controls with actuators="none" used to be silently ignored."""
    uc = np.full((500, 2), [2.0, 2.0])
    for u in (uc, uc * [1.0, 0.0], uc * [0.0, 1.0]):
        with pytest.raises(ValueError, match=r"controls are non-zero, but actuators='none' "
                                             r"has no actuator and would ignore them"):
            v.simulate(lambda t: 0.02, tf=1.5, controls=u)
    # zeros are accepted and equal no controls; an actuator follows its own channel
    a = v.simulate(lambda t: 0.02, tf=1.5, controls=np.zeros((500, 2)))
    b = v.simulate(lambda t: 0.02, tf=1.5)
    np.testing.assert_array_equal(a.states, b.states)
    c = v.simulate(lambda t: 0.02, tf=1.5, actuators="ARS", controls=uc)
    assert c.delta_r[-1] == pytest.approx(np.radians(2.0), rel=1e-3)   # 25 ms lag settled
    assert np.all(c.dT == 0)


@pytest.mark.parametrize("U0", [0.0, -3.0, 70.5, float("inf")])
def test_initial_speed_out_of_range(U0):
    with pytest.raises(ValueError, match=r"U0 must be in \(0, 70\] m/s"):
        v.simulate(lambda t: 0.0, tf=0.3, U0=U0)


@pytest.mark.parametrize("mu", [0.0, 1.51, -1.0])
def test_friction_out_of_range(mu):
    with pytest.raises(ValueError, match=r"mu must be in \(0, 1.5\]"):
        v.simulate(lambda t: 0.0, tf=0.3, mu=mu)


# ------------------------------------------------------------------ Euler stability
def _fd_jac(f, x, u, p):
    n = x.size
    J = np.empty((n, n))
    for j in range(n):
        h = 1e-6 * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        J[:, j] = (f(xp, u, 0.0, p) - f(xm, u, 0.0, p)) / (2 * h)
    return J


@pytest.mark.parametrize("U0", [15.0, 20.0, 25.0])
def test_euler_stability_at_3ms(U0):
    # linearise about a steady turn (~0.4 g) and straight running
    for delta in (0.0, np.radians(1.5)):
        p = VP.to_array(delta_f=[delta], dt=1.0)
        r = v.simulate(lambda t: delta, tf=3.0, U0=U0)
        x = r.states[-1]
        lam = np.linalg.eigvals(_fd_jac(v.rhs10, x, np.zeros(2), p))
        assert np.abs(1 + 0.003 * lam).max() < 1.0 + 1e-6


# ------------------------------------------------------------------ 7-DOF vs 10-DOF
def test_7dof_close_to_10dof():
    df = lambda t: np.radians(2.0) * min(t / 0.5, 1.0)   # noqa: E731
    a = v.simulate(df, tf=3.0, model="10dof")
    b = v.simulate(df, tf=3.0, model="7dof")
    assert b.r[-1] == pytest.approx(a.r[-1], rel=0.08)
    assert b.ay[-1] == pytest.approx(a.ay[-1], rel=0.08)


# ------------------------------------------------------------------ with the core
from numba import njit  # noqa: E402


@njit(cache=True)
def _track_cost(x, u, t, p):
    # reference lane offset Y_R(t) (a smooth 1 m step) and X_R = 22 t
    yr = 0.5 * (1.0 - np.cos(np.pi * min(t / 1.2, 1.0)))
    ex = x[L.IX] - 22.0 * t
    ey = x[L.IY] - yr
    return 1.0 * ex * ex + 10.0 * ey * ey


def _tracking_disc(N=300, tf=0.9, jacobian="forward"):
    prob = v.make_problem(lambda t: np.radians(1.0) * min(t / 0.3, 1.0), tf=tf, dt=tf / N,
                          actuators="ARS+TVD", running_cost=_track_cost)
    return bptt.discretize(prob, N, order=1, jacobian=jacobian)


@pytest.mark.parametrize("jacobian,tol", [("central", 1e-5), ("forward", 1e-4)])
def test_gradient_matches_central_differences(jacobian, tol):
    disc = _tracking_disc(jacobian=jacobian)
    rng = np.random.default_rng(0)
    u = 0.3 * rng.standard_normal((disc.N, 2))
    g = disc.gradient(u)
    d = rng.standard_normal(u.shape)
    h = 1e-5      # the FD truncation error of the cost itself is ~1e-5 at h = 1e-4
    fd = (disc.cost(u + h * d) - disc.cost(u - h * d)) / (2 * h)
    assert abs(fd) > 1e-3 * np.abs(g).sum()        # a direction the cost really moves along
    assert np.sum(g * d) == pytest.approx(fd, rel=tol)
    # a few single entries as well
    for (i, j) in [(10, 0), (150, 1), (280, 0)]:
        e = np.zeros_like(u)
        e[i, j] = 1.0
        fd = (disc.cost(u + h * e) - disc.cost(u - h * e)) / (2 * h)
        assert g[i, j] == pytest.approx(fd, rel=tol, abs=1e-9 * abs(g).max())


def test_dai_yuan_reduces_tracking_cost():
    disc = _tracking_disc()
    u0 = np.zeros((300, 2))
    res = bptt.minimize(disc, u0, method="dai-yuan", step="supersab", max_iter=20)
    assert res.cost == pytest.approx(disc.cost(res.u), rel=1e-12)   # reported = recomputed
    assert res.cost < 0.5 * disc.cost(u0)


# ------------------------------------------------------------------ input checks
def _numeric_fields():
    from dataclasses import fields
    return [f.name for f in fields(v.VehicleParams)
            if f.name not in ("tyre", "mirror_right_tyres")]


def test_every_parameter_has_a_range_and_it_is_enforced():
    """No parameter is accepted on a sign check alone: each numeric field has a declared
    range, the defaults lie inside it, and a value just outside either end is refused by
    an error that names the field."""
    from bptt.vehicle.params import NUMERICAL_RANGES, PHYSICAL_RANGES
    ranges = {**PHYSICAL_RANGES, **NUMERICAL_RANGES}
    assert sorted(ranges) == sorted(_numeric_fields())
    for name, (lo, hi, _) in ranges.items():
        assert lo <= getattr(VP, name) <= hi, name
        for bad in (lo - 0.01 * (hi - lo), hi + 0.01 * (hi - lo)):
            with pytest.raises(ValueError, match=rf"^{name} (must|=)"):
                VP.replace(**{name: bad})


def test_drive_torque_bounded_by_traction_and_not_negative():
    """drive_torque = 1e5 N m used to be accepted (the car ended at -18 m/s)."""
    R, Fz_rear = VP.R_wheel, 2.0 * VP.static_loads()[1]
    limit = 1.5 * Fz_rear * R                                 # mu_max x rear load x radius
    with pytest.raises(ValueError, match=r"drive_torque must be in \[0, 20000\] N m"):
        VP.replace(drive_torque=1e5)
    with pytest.raises(ValueError, match=rf"drive_torque must be <= {limit:.4g} N m, the most "
                                         r"the rear tyres pass to the road"):
        VP.replace(drive_torque=1.01 * limit)
    with pytest.raises(ValueError, match=r"drive_torque must be in \[0, .*no brakes.*got -10"):
        VP.replace(drive_torque=-10.0)
    assert VP.replace(drive_torque=0.99 * limit).drive_torque == 0.99 * limit


@pytest.mark.parametrize("coeffs,name,valid", [
    (dict(PEY1=5.0), "PEY1", r"<= 0.9234"),            # 1 / (1 + |PEY3|), PEY3 = -0.083
    (dict(PEX1=0.9, PEX4=0.5), "PEX1", r"<= 0.6667"),  # 1 / (1 + PEX4)
    (dict(PEX1=-1.0, PEX4=3.0), "PEX1", r"in \[-0.5, 0.25\]"),   # 1/(1-3) .. 1/(1+3)
    (dict(REY1=1.5), "REY1", r"<= 1"),
])
def test_tyre_curvature_above_one_is_refused_not_clamped(coeffs, name, valid):
    """The tyre clamps E <= 1 (the MF 5.2 rule); a coefficient that puts E above 1 at the
    nominal load used to be clamped silently (PEY1 = 5 behaved as PEY1 = 1)."""
    with pytest.raises(ValueError, match=rf"^tyre coefficient {name} = .* curvature factor "
                                         rf"E = .* > 1 at the nominal load .*must be {valid}"):
        v.TyreMF52(**coeffs)
    v.TyreMF52(**{**coeffs, name: 0.99 * (1.0 / (1.0 + abs(coeffs.get("PEY3", 0.083)))
                                          if name == "PEY1" else 0.2)})
    for tyre in (v.TYRE_SET_A, v.TYRE_SET_B):
        assert VP.replace(tyre=tyre).tyre is tyre


def _wheel_chatter(x, dt):
    return np.abs(np.diff(x[:, L.IOM_FL:L.IOM_RR + 1], 2, axis=0)).max() / dt ** 2


def test_step_warning_on_the_optimiser_path():
    """make_problem(dt = 3 ms) discretised with AB2 gave no warning (only simulate warned)
    while the wheel speeds chatter ~100x more than with Euler. make_problem checks the step
    for the order it will be discretised with; the runs confirm the verdicts (measured:
    chatter ratio 103 to Euler at 3 ms, AB2 at 1.5 ms below Euler)."""
    steer = lambda t: np.radians(2.0) * np.sin(np.pi * t / 3.0)   # noqa: E731
    with pytest.warns(StepStabilityWarning, match=r"dt = 3 ms is beyond the stability limit "
                                                  r"of Adams-Bashforth order 2"):
        prob = v.make_problem(steer, tf=6.0, dt=0.003, order=2)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepStabilityWarning)
        v.make_problem(steer, tf=6.0, dt=0.003, order=1)
        fine = v.make_problem(steer, tf=6.0, dt=0.0015, order=2)
    u = np.zeros((2000, 2))
    ab2 = _wheel_chatter(bptt.discretize(prob, 2000, order=2).simulate(u), 0.003)
    euler = _wheel_chatter(bptt.discretize(prob, 2000, order=1).simulate(u), 0.003)
    small = _wheel_chatter(bptt.discretize(fine, 4000, order=2).simulate(np.zeros((4000, 2))),
                           0.0015)
    assert ab2 > 50 * euler and ab2 > 50 * small
    # the same check for a study that builds its own problem
    s = v.check_step_size(0.003, 2, delta_f=steer, warn=False)
    assert not s.stable and 0.002 < s.dt_max < 0.003
    assert v.check_step_size(0.003, 1, delta_f=steer, warn=False).stable


def test_discretize_repeats_the_step_check_for_its_own_step_and_order():
    """A problem made for Euler and then discretised with AB2 (or on another grid) is
    checked again by discretize, through Problem(step_check=...), for what is used."""
    import warnings
    steer = lambda t: np.radians(2.0) * np.sin(np.pi * t / 3.0)   # noqa: E731
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepStabilityWarning)
        prob = v.make_problem(steer, tf=6.0, dt=0.003, order=1)
        bptt.discretize(prob, 2000, order=1)            # judged once, when made
        bptt.discretize(prob, 4000, order=2)            # 1.5 ms: stable for AB2
    with pytest.warns(StepStabilityWarning, match="Adams-Bashforth order 2"):
        bptt.discretize(prob, 2000, order=2)
    with pytest.raises(TypeError, match="step_check must be a callable"):
        prob.replace(step_check="yes")
    with pytest.raises(TypeError, match="sets the Problem's step_check itself"):
        v.make_problem(steer, step_check=print)


def test_simulate_refuses_an_oversized_run_before_any_work(monkeypatch):
    """simulate(steer, tf=1e6) used to call the steering function 3.3e8 times in Python
    (about 30 min) before any memory check."""
    from bptt.vehicle import sim
    calls = []

    def steer(t):
        calls.append(t)
        return 0.0
    monkeypatch.setattr(sim, "available_memory", lambda: 2 ** 30)
    N = 333_333_333
    with pytest.raises(MemoryError, match=rf"^tf = 1e\+06 s at dt = 0.003 s is N = {N} steps, "
                                          r"which need .* GiB \(\d+ bytes\) for the run, more "
                                          r"than the 1 GiB of memory available"):
        v.simulate(steer, tf=1e6)
    with pytest.raises(MemoryError, match=rf"N = {N} steps"):
        v.make_problem(steer, tf=1e6)
    with pytest.raises(MemoryError, match=rf"N = {N} steps"):
        v.make_params(steer, tf=1e6)
    assert calls == []


# ------------------------------------------------------------------ actuator channels
from bptt.vehicle import actuators as A  # noqa: E402

#: configuration -> channels, as Sec. V.A describes them (independent of the module)
PAPER_CONFIGS = {"none": (), "driver": ("delta_f_cmd",), "ARS": ("delta_r_cmd",),
                 "TVD": ("dT_cmd",), "ALSD": ("dT_cmd",), "ARS+TVD": ("delta_r_cmd", "dT_cmd")}


def test_configurations_declare_their_channels():
    assert set(A.CONFIGURATIONS) == set(PAPER_CONFIGS)
    assert {ch.name for ch in v.CHANNELS} == {"delta_f_cmd", "delta_r_cmd", "dT_cmd"}
    for name, names in PAPER_CONFIGS.items():
        for spelling in (name, name.lower(), name.replace("+", " + ")):
            c = v.configuration(spelling)
            assert c.name == name
        assert c.control_names == names and c.n_u == len(names) and c.width == 2
        u = c.pack(np.arange(6.0).reshape(3, 2)[:, :c.n_u])
        assert u.shape == (3, 2) and np.array_equal(c.unpack(u), u[:, list(c.columns)])
        assert np.all(np.delete(u, list(c.columns), axis=1) == 0)
    for bad in ("AWD", "", None, 2):
        with pytest.raises(ValueError, match=r"^actuators must be one of \['none', 'driver', "):
            v.configuration(bad)
    # the flags packed into p are those of the channels, read through one normaliser
    for name in PAPER_CONFIGS:
        p = VP.to_array(actuators=name.lower())
        assert (p[L.P_ARS], p[L.P_DIFF], p[L.P_DRIVER]) == tuple(
            float(n in PAPER_CONFIGS[name]) for n in ("delta_r_cmd", "dT_cmd", "delta_f_cmd"))
    assert VP.replace(k_tvd=1.4).to_array(actuators="tvd")[L.P_KDIFF] == 1.4
    assert VP.replace(k_tvd=1.4).to_array(actuators="ALSD")[L.P_KDIFF] == 1.0


@pytest.mark.parametrize("model", ["10dof", "7dof"])
@pytest.mark.parametrize("name", list(PAPER_CONFIGS))
def test_channels_enter_the_model_as_declared(model, name):
    """Each channel of a configuration drives its state through a first-order lag of
    tau_actuator (d state/dt = scale * u / tau from rest) or adds to the front steer; the
    channels it does not have leave the model unchanged."""
    c = v.configuration(name)
    rhs, out_fn, x0 = ((v.rhs10, v.outputs10, v.initial_state(20.0)) if model == "10dof"
                       else (v.rhs7, v.outputs7, v.initial_state7(20.0)))
    names = L.STATE_NAMES if model == "10dof" else L.STATE_NAMES_7
    p = VP.to_array(actuators=name, delta_f=[0.01], dt=1.0)
    base = rhs(x0, np.zeros(2), 0.0, p)
    for col in (0, 1):
        u = np.zeros(2)
        u[col] = 1.0
        d = rhs(x0, u, 0.0, p) - base
        used = [ch for ch in c.channels if ch.column == col]
        if not used:
            assert np.all(d == 0.0), (name, col)
            continue
        ch, = used
        scale = getattr(VP, ch.scale)
        if ch.state is None:                           # the driver's front steer
            df = out_fn(x0, u, 0.0, p)[L.O_DF]
            assert df == pytest.approx(0.01 + scale, rel=1e-15)
        else:
            i = names.index(ch.state)
            assert d[i] == pytest.approx(scale / getattr(VP, ch.lag), rel=1e-14)
            assert np.count_nonzero(d) == 1           # only through its lag state
    assert A.REAR_STEER.lag == A.TORQUE_TRANSFER.lag == "tau_actuator"
    assert VP.tau_actuator == 0.025                   # the paper's 25 ms


def test_simulate_refuses_commands_beyond_the_actuator_bounds():
    """A 1e4 deg rear-steer command used to be accepted."""
    N = 100
    u = np.zeros((N, 2))
    u[40, 0] = 1e4
    with pytest.raises(ValueError, match=r"^controls\[40, 0\] = 10000 \(delta_r_cmd of 'ARS'\) "
                                         r"is beyond the actuator's bound \|delta_r\| <= 10 deg"):
        v.simulate(lambda t: 0.0, tf=0.3, actuators="ARS", controls=u)
    u = np.zeros((N, 2))
    u[7, 1] = -3.5
    with pytest.raises(ValueError, match=r"^controls\[7, 1\] = -3.5 \(dT_cmd of 'TVD'\) .*"
                                         r"<= 3000 N m \(3 control units\)"):
        v.simulate(lambda t: 0.0, tf=0.3, actuators="TVD", controls=u)
    u[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"^controls must be finite"):
        v.simulate(lambda t: 0.0, tf=0.3, actuators="TVD", controls=u)
    # at the bound: accepted (and a column the configuration does not read is left alone)
    u = np.zeros((N, 2))
    u[:, 0], u[:, 1] = 10.0, 50.0
    r = v.simulate(lambda t: 0.0, tf=0.3, actuators="ARS", controls=u)
    assert r.delta_r[-1] == pytest.approx(np.radians(10.0), rel=1e-3)
