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
    t = np.arange(int(round(TF / DT)) + 1) * DT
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


def test_rhs_bitwise_unchanged():
    """rhs10/rhs7 reproduce, bit for bit, the values recorded from the model before
    the Jacobians (tests/data/make_vehicle_rhs_fixture.py), so stored results stay
    comparable."""
    from bptt.vehicle import rhs7, rhs10
    d = np.load(FIXTURE)
    X7 = to_7dof(d["x10"])
    params = [case_params(c) for c in range(len(CASES))]
    n_diff10 = n_diff7 = 0
    for i in range(d["t"].size):
        p = params[d["case"][i]]
        f10 = rhs10(d["x10"][i], d["u"][i], d["t"][i], p)
        f7 = rhs7(X7[i], d["u"][i], d["t"][i], p)
        n_diff10 += int(np.sum(f10.view(np.int64) != d["f10"][i].view(np.int64)))
        n_diff7 += int(np.sum(f7.view(np.int64) != d["f7"][i].view(np.int64)))
    assert d["t"].size == 18 * 6 * 3
    assert (n_diff10, n_diff7) == (0, 0)
