"""Exact Jacobians of the vehicle models (bptt.vehicle.jac10 / jac7).

References: central differences of the right-hand sides on random states in
every actuator configuration, both friction levels and both tyre sets (with
points placed in the differential's gate and direction-blending regions and in
the tyres' combined-slip region); the BPTT gradient with central-difference
Jacobians; and right-hand-side values recorded from the model before the
Jacobians were added (tests/data/vehicle_rhs_fixture.npz).
"""

import os

import numpy as np
import pytest
from numba import njit

from bptt.vehicle import layout as L
from bptt.vehicle.params import TYRE_SET_A, TYRE_SET_B, VehicleParams

CONFIGS = ("none", "ARS", "TVD", "ALSD", "ARS+TVD", "driver")
#: (actuators, mu, tyre set, variant); variant "hold" = speed hold on, "nomirror" =
#: right tyres not mirrored
CASES = tuple((c, mu, "A", "base") for c in CONFIGS for mu in (1.0, 0.6)) + (
    ("ARS+TVD", 1.0, "B", "base"), ("ALSD", 0.6, "B", "base"), ("driver", 1.0, "B", "hold"),
    ("TVD", 1.0, "A", "nomirror"), ("none", 0.6, "B", "nomirror"), ("ARS", 1.0, "A", "hold"))
REGIMES = ("general", "gate", "split", "combined", "lowspeed", "lowload")
TF, DT = 6.0, 0.003


def case_vp(c):
    _, _, tyre, variant = CASES[c]
    vp = VehicleParams(tyre=TYRE_SET_A if tyre == "A" else TYRE_SET_B)
    if variant == "hold":
        vp = vp.replace(speed_hold_gain=3000.0, drive_torque=50.0)
    elif variant == "nomirror":
        vp = vp.replace(mirror_right_tyres=False)
    return vp


def case_params(c):
    act, mu, _, _ = CASES[c]
    t = np.arange(round(TF / DT) + 1) * DT
    df = np.radians(3.0) * np.sin(np.pi * t / 2.0)
    return case_vp(c).to_array(mu=mu, actuators=act, delta_f=df, dt=DT)


def sample_points(rng, n, p):
    """n points per regime of :data:`REGIMES`: 10-DOF states, matching 7-DOF states,
    controls and times."""
    X10, U, T = [], [], []
    rw = p[L.P_RW]
    for reg in REGIMES:
        x = np.zeros((n, L.N_STATES))
        Uf = rng.uniform(5.0, 35.0, n)
        V = rng.uniform(-2.0, 2.0, n)
        R = rng.uniform(-0.8, 0.8, n)
        kap = rng.uniform(-0.15, 0.15, (n, 4))
        phi = rng.uniform(-0.08, 0.08, n)
        z = rng.uniform(-0.04, 0.04, n)
        dT = rng.uniform(-1500.0, 1500.0, n)
        if reg == "combined":
            Uf = rng.uniform(5.0, 25.0, n)
            V = rng.uniform(-6.0, 6.0, n)
            R = rng.uniform(-1.5, 1.5, n)
            kap = rng.uniform(-0.6, 0.6, (n, 4))
        elif reg == "lowspeed":
            Uf = rng.uniform(0.2, 3.0, n)
        elif reg == "lowload":
            phi = rng.uniform(-0.25, 0.25, n)
            z = rng.uniform(-0.15, 0.15, n)
        elif reg == "split":
            c = p[L.P_TEPS]
            dT = rng.uniform(-2.0 * c, 2.0 * c, n)
        om = (Uf / rw)[:, None] * (1.0 + kap)
        if reg == "lowspeed":
            om = rng.uniform(-2.0, 10.0, (n, 4))
        elif reg == "gate":
            # put (k om_l - om_r) / eps (or its mirror) inside [-0.3, 1.3]
            k, e = p[L.P_KDIFF], p[L.P_OMEPS]
            s = rng.uniform(-0.3, 1.3, n)
            left = rng.random(n) < 0.5
            om[:, 3] = np.where(left, k * om[:, 2] - e * s, om[:, 3])
            om[:, 2] = np.where(left, om[:, 2], k * om[:, 3] - e * s)
        x[:, L.IU] = Uf
        x[:, L.IV] = V
        x[:, L.IW] = rng.uniform(-0.3, 0.3, n)
        x[:, L.IP] = rng.uniform(-0.5, 0.5, n)
        x[:, L.IQ] = rng.uniform(-0.3, 0.3, n)
        x[:, L.IR] = R
        x[:, L.IOM_FL:L.IOM_RR + 1] = om
        x[:, L.IPHI] = phi
        x[:, L.ITHETA] = rng.uniform(-0.04, 0.04, n)
        x[:, L.IPSI] = rng.uniform(-np.pi, np.pi, n)
        x[:, L.IZ] = z
        x[:, L.IX] = rng.uniform(-100.0, 100.0, n)
        x[:, L.IY] = rng.uniform(-100.0, 100.0, n)
        x[:, L.IDR] = rng.uniform(-0.05, 0.05, n)
        x[:, L.IDT] = dT
        X10.append(x)
        U.append(rng.uniform(-3.0, 3.0, (n, 2)))
        T.append(rng.uniform(-0.2, TF + 0.3, n))
    X10 = np.concatenate(X10)
    return X10, to_7dof(X10), np.concatenate(U), np.concatenate(T)


def to_7dof(X10):
    """7-DOF states with the planar entries of 10-DOF states (rows)."""
    X7 = np.empty((X10.shape[0], L.N_STATES_7))
    for j7, j10 in ((L.J_U, L.IU), (L.J_V, L.IV), (L.J_R, L.IR), (L.J_PSI, L.IPSI),
                    (L.J_X, L.IX), (L.J_Y, L.IY), (L.J_DR, L.IDR), (L.J_DT, L.IDT)):
        X7[:, j7] = X10[:, j10]
    X7[:, L.J_OM_FL:L.J_OM_RR + 1] = X10[:, L.IOM_FL:L.IOM_RR + 1]
    return X7


FIXTURE = os.path.join(os.path.dirname(__file__), "data", "vehicle_rhs_fixture.npz")


# The fixture was recorded on another machine: libm's sin/cos/exp round differently between CPUs
# and glibc versions (glibc without its FMA variants: 6 of 9720 entries differ here, by at most
# 4.9e-15 relative). A change of the model is many orders of magnitude larger.
RHS_RTOL = 1e-13


def test_rhs_unchanged_to_rounding():
    """rhs10/rhs7 reproduce, to rounding, the values recorded from the model before
    the Jacobians (tests/data/make_vehicle_rhs_fixture.py), so stored results stay
    comparable."""
    from bptt.vehicle import rhs7, rhs10
    d = np.load(FIXTURE)
    X7 = to_7dof(d["x10"])
    params = [case_params(c) for c in range(len(CASES))]
    for i in range(d["t"].size):
        p = params[d["case"][i]]
        for f, ref in ((rhs10(d["x10"][i], d["u"][i], d["t"][i], p), d["f10"][i]),
                       (rhs7(X7[i], d["u"][i], d["t"][i], p), d["f7"][i])):
            np.testing.assert_allclose(f, ref, rtol=RHS_RTOL, atol=RHS_RTOL * np.abs(ref).max(),
                                       err_msg=f"point {i}")
    assert d["t"].size == 18 * 6 * 3


# ------------------------------------------------------------------ exact Jacobians
STEPS = (1e-3, 1e-4, 1e-5, 1e-6)


def central_columns(f, x, u, t, p):
    """Central differences of f, Richardson-extrapolated (error O(h^4)), for every column
    of [d f/dx, d f/du] and every relative step s of :data:`STEPS` (h = s max(1, |v_j|)).
    Returns an array (len(STEPS), n, n + m)."""
    n, m = x.size, u.size
    out = np.empty((len(STEPS), n, n + m))
    for j in range(n + m):
        v = x[j] if j < n else u[j - n]
        for i, s in enumerate(STEPS):
            h = s * max(1.0, abs(v))
            c1 = (_shifted(f, x, u, t, p, j, h) - _shifted(f, x, u, t, p, j, -h)) / (2.0 * h)
            c2 = (_shifted(f, x, u, t, p, j, 0.5 * h)
                  - _shifted(f, x, u, t, p, j, -0.5 * h)) / h
            out[i, :, j] = (4.0 * c2 - c1) / 3.0
    return out


def _shifted(f, x, u, t, p, j, d):
    """f with entry j of [x; u] moved by d."""
    xx, uu = x.copy(), u.copy()
    if j < x.size:
        xx[j] += d
    else:
        uu[j - x.size] += d
    return f(xx, uu, t, p)


def jacobian_error(J, C):
    """Error of J against the central differences C (from :func:`central_columns`): per
    entry |J - C| / max(1, |C|) (relative for entries >= 1, absolute below), maximised
    over each column, for the step that fits that column best."""
    e = np.abs(J[None] - C) / np.maximum(1.0, np.abs(C))
    return e.max(axis=1).min(axis=0)


def _models():
    from bptt.vehicle import rhs7, rhs10
    from bptt.vehicle.jacobian import jac7, jac10
    return ((rhs10, jac10, 0), (rhs7, jac7, 1))


@pytest.mark.parametrize("c", range(len(CASES)), ids=["-".join(map(str, k)) for k in CASES])
def test_jacobian_matches_central_differences(c):
    p = case_params(c)
    X10, X7, U, T = sample_points(np.random.default_rng(100 + c), 6, p)
    for f, jac, which in _models():
        X = (X10, X7)[which]
        worst = 0.0
        for i in range(T.size):
            J = jac(X[i], U[i], T[i], p)
            assert J.shape == (X.shape[1], X.shape[1] + 2) and J.flags.c_contiguous
            worst = max(worst, jacobian_error(J, central_columns(f, X[i], U[i], T[i], p)).max())
        assert worst <= 1e-6, (CASES[c], ("10-DOF", "7-DOF")[which], worst)


def param_columns(f, x, u, t, p, cols):
    """As :func:`central_columns`, for the columns ``d f/d p[c]``, ``c`` in ``cols``
    (h = s max(1, |p_c|)). Returns an array (len(STEPS), n, len(cols))."""
    out = np.empty((len(STEPS), x.size, len(cols)))

    def at(c, d):
        pp = p.copy()
        pp[c] += d
        return f(x, u, t, pp)

    for k, c in enumerate(cols):
        for i, s in enumerate(STEPS):
            h = s * max(1.0, abs(p[c]))
            c1 = (at(c, h) - at(c, -h)) / (2.0 * h)
            c2 = (at(c, 0.5 * h) - at(c, -0.5 * h)) / h
            out[i, :, k] = (4.0 * c2 - c1) / 3.0
    return out


@pytest.mark.parametrize("c", range(len(CASES)), ids=["-".join(map(str, k)) for k in CASES])
def test_parameter_jacobian_matches_central_differences(c):
    """jac10_params / jac7_params: every column of ``L.DESIGN_PARAMS`` against
    Richardson-extrapolated central differences in that parameter, at the same sample
    points as the state/control columns (every configuration, mu 1 and 0.6, both tyre
    sets, speed hold and unmirrored tyres)."""
    from bptt.vehicle import rhs7, rhs10
    from bptt.vehicle.jacobian import jac7_params, jac10_params
    p = case_params(c)
    X10, X7, U, T = sample_points(np.random.default_rng(200 + c), 3, p)
    for f, jac, X, name in ((rhs10, jac10_params, X10, "10-DOF"), (rhs7, jac7_params, X7, "7-DOF")):
        worst = 0.0
        for i in range(T.size):
            J = jac(X[i], U[i], T[i], p)
            assert J.shape == (X.shape[1], L.N_DESIGN) and J.flags.c_contiguous
            C = param_columns(f, X[i], U[i], T[i], p, L.DESIGN_PARAMS)
            worst = max(worst, jacobian_error(J, C).max())
        assert worst <= 1e-6, (CASES[c], name, worst)


def test_parameter_jacobian_refuses_a_parameter_read_inside_a_whole_call():
    """A selected parameter that a function called as a whole reads (the differential's
    speed-ratio limit, read inside ``diff_transfer``) would get a silently zero column:
    the generator refuses it instead."""
    from bptt.vehicle import _adgen, model10
    gen = _adgen.Gen()
    b = {"t": _adgen.Val("t"), "xd": _adgen.ArrOut(), "out": _adgen.ArrOut(),
         "want": _adgen.Const(False, "False"), "x": _adgen.ArrIn("x", 0, "0", active=False),
         "u": _adgen.ArrIn("u", 0, "0", active=False),
         "p": _adgen.ParIn("p", {L.P_KDIFF: 0})}
    with pytest.raises(NotImplementedError, match="diff_transfer reads the active parameter"):
        _adgen._top(gen, model10.eval10, "j", "L.N_STATES", "1", b, "")


def test_samples_cover_the_switches_and_combined_slip():
    """The points of the test above do reach the differential's gate and direction blend
    (strictly inside the smoothstep ramps) and the tyres' combined-slip region."""
    from bptt.vehicle import outputs10
    n_gate = n_split = n_comb = 0
    for c in range(len(CASES)):
        p = case_params(c)
        X10, _, U, T = sample_points(np.random.default_rng(100 + c), 6, p)
        om_l, om_r = X10[:, L.IOM_RL], X10[:, L.IOM_RR]
        k, e = p[L.P_KDIFF], p[L.P_OMEPS]
        if p[L.P_DIFF]:
            s = np.concatenate([(k * om_l - om_r) / e, (k * om_r - om_l) / e])
            n_gate += int(np.sum((s > 0.0) & (s < 1.0)))
            n_split += int(np.sum(np.abs(X10[:, L.IDT]) < p[L.P_TEPS]))
        for i in range(T.size):
            o = outputs10(X10[i], U[i], T[i], p)
            kap = np.abs(o[L.O_KAPPA:L.O_KAPPA + 4])
            alp = np.abs(o[L.O_ALPHA:L.O_ALPHA + 4])
            n_comb += int(np.any((kap > 0.1) & (alp > 0.1)))
    assert n_gate >= 40 and n_split >= 10 and n_comb >= 20, (n_gate, n_split, n_comb)


def test_jacobian_structure():
    """Positions do not act on the dynamics; the yaw angle only rotates (dX/dt, dY/dt):
    d(dX/dt)/dpsi = -dY/dt and d(dY/dt)/dpsi = dX/dt."""
    from bptt.vehicle import rhs10
    from bptt.vehicle.jacobian import jac10
    p = case_params(CASES.index(("ARS+TVD", 1.0, "A", "base")))
    X10, _, U, T = sample_points(np.random.default_rng(5), 2, p)
    for i in range(T.size):
        J = jac10(X10[i], U[i], T[i], p)
        f = rhs10(X10[i], U[i], T[i], p)
        assert not J[:, [L.IX, L.IY]].any()
        assert set(np.flatnonzero(J[:, L.IPSI])) == {L.IX, L.IY}
        assert J[L.IX, L.IPSI] == pytest.approx(-f[L.IY], rel=1e-12, abs=1e-12)
        assert J[L.IY, L.IPSI] == pytest.approx(f[L.IX], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("name", CONFIGS)
def test_jacobian_control_columns_follow_the_channel_declaration(name):
    """Per configuration (bptt.vehicle.actuators): a control column the configuration
    does not read is exactly zero in the exact Jacobian; a lagged channel's row is
    -1/tau on its state and flag * scale / tau on its column; every control column
    agrees with central differences."""
    from bptt.vehicle import actuators as A
    from bptt.vehicle import configuration
    c = configuration(name)
    p = VehicleParams().to_array(mu=0.8, actuators=name, delta_f=[0.0, 0.05], dt=3.0)
    X10, X7, U, T = sample_points(np.random.default_rng(7), 3, p)
    for (f, jac, which), names in zip(_models(), (L.STATE_NAMES, L.STATE_NAMES_7)):
        X = (X10, X7)[which]
        n = X.shape[1]
        for i in range(T.size):
            J = jac(X[i], U[i], T[i], p)
            for col in range(A.WIDTH):
                if col not in c.columns:
                    assert not J[:, n + col].any(), (name, col)
            for ch in c.channels:
                if ch.state is not None:
                    k, tau = names.index(ch.state), p[L.VEHICLE.index(ch.lag)]
                    assert J[k, k] == -1.0 / tau
                    assert J[k, n + ch.column] == pytest.approx(
                        p[L.VEHICLE.index(ch.scale)] / tau, rel=1e-15)
            fd = central_columns(f, X[i], U[i], T[i], p)
            assert jacobian_error(J, fd)[n:].max() <= 1e-6, (name, which, i)


# ------------------------------------------------------------------ inside the optimisation
def _vehicle_problem(actuators, mu, task, jacobian):
    """A Sec. V.B problem (t_f = 6 s, tau = 3 ms, N = 2000) with the exact Jacobian."""
    from bptt import Problem
    from bptt.vehicle import initial_state, make_params, rhs10
    from bptt.vehicle.jacobian import jac10
    try:
        from bptt.study.manoeuvres import DoubleLaneChange, vehicle_problem
    except ImportError:                                   # pragma: no cover
        from bptt.manoeuvres import DoubleLaneChange, vehicle_problem
    man = DoubleLaneChange()
    df = np.radians(2.0) * np.sin(np.pi * np.arange(2001) * DT / 3.0)
    p = make_params(df, TF, DT, mu, actuators)
    pr = vehicle_problem(rhs10, initial_state(man.U0), TF, p, man, task)
    return Problem(pr.dynamics, pr.x0, pr.tf, pr.n_u, pr.running_cost, pr.terminal_cost,
                   pr.inequality, pr.equality, pr.final, pr.inequality_weight,
                   pr.equality_weight, pr.final_weight, pr.params,
                   jac10 if jacobian else None)


@pytest.mark.parametrize("actuators,mu,task", [("ARS+TVD", 0.6, "tracking"),
                                               ("driver", 1.0, "tracking"),
                                               ("TVD", 1.0, "roll")])
def test_gradient_with_exact_jacobian_matches_central(actuators, mu, task):
    """BPTT gradient of the Fig. 1, 2 and 7 problems with jacobian="analytic" against
    the same gradient with central-difference Jacobians, at smooth random controls."""
    import bptt
    prob = _vehicle_problem(actuators, mu, task, True)
    t = np.arange(2000) * DT
    u = np.column_stack([0.5 * np.sin(np.pi * t / 3.0), 0.8 * np.sin(np.pi * t / 2.0)])
    u += 0.02 * np.random.default_rng(3).normal(size=u.shape)
    ca, ga = bptt.discretize(prob, 2000, jacobian="analytic").value_and_gradient(u)
    cc, gc = bptt.discretize(prob, 2000, jacobian="central").value_and_gradient(u)
    assert ca == cc and np.isfinite(ca)
    assert np.linalg.norm(ga - gc) <= 1e-6 * np.linalg.norm(gc)
    assert np.max(np.abs(ga - gc)) <= 1e-6 * np.max(np.abs(gc))


# ------------------------------------------------------------------ the generator
def test_generated_module_is_current():
    """jacobian.py is what bptt/vehicle/_adgen.py makes of the current model source."""
    from bptt.vehicle import _adgen, jacobian
    with open(jacobian.__file__) as fh:
        committed = fh.read()
    assert committed == _adgen.generate(), "run `python -m bptt.vehicle._adgen`"


def test_stale_module_warns(monkeypatch):
    from bptt.vehicle import jacobian
    monkeypatch.setattr(jacobian, "SOURCE_DIGEST", "0" * 16)
    with pytest.warns(RuntimeWarning, match="stale"):
        jacobian._check_current()


@njit(cache=False)
def _toy(x, y, c):
    if x > c:
        z = np.sin(x) * y
    else:
        z = x / y
    return z, np.sqrt(z * z + 1.0) - np.arctan(c * y) + abs(y) * np.exp(-x)


@njit(cache=False)
def _toy_pow(x):
    return x ** 2


def test_translation_of_a_small_function():
    """Branch merge, products, quotients and intrinsics against hand derivatives."""
    from bptt.vehicle import _adgen
    src, name = _adgen.translate(_toy, (True, True, False))
    ns = {"np": np, "njit": lambda **kw: (lambda f: f), "L": L}   # run as Python
    exec(src, ns)  # noqa: S102 - the generator's own output
    for x, y, c in ((0.7, -1.3, 0.2), (-0.4, 2.1, 0.2)):
        z, w, zx, zy, wx, wy = ns[name](x, y, c)
        if x > c:
            dzx, dzy = np.cos(x) * y, np.sin(x)
        else:
            dzx, dzy = 1.0 / y, -x / y ** 2
        r = z / np.sqrt(z * z + 1.0)
        assert (z, w) == _toy.py_func(x, y, c)
        np.testing.assert_allclose(
            [zx, zy, wx, wy],
            [dzx, dzy, r * dzx - abs(y) * np.exp(-x),
             r * dzy - c / (1.0 + (c * y) ** 2) + np.sign(y) * np.exp(-x)], rtol=1e-14)
    with pytest.raises(NotImplementedError, match="operator"):
        _adgen.translate(_toy_pow, (True,))
