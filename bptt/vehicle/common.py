"""Shared numba pieces of the 10-DOF and 7-DOF models: steering signal, corner
kinematics and tyre, wheel spin, differential logic and actuators.

The exact Jacobian :mod:`bptt.vehicle.jacobian` is generated from this source by
``python -m bptt.vehicle._adgen``; run it after changing a model function (the
tests fail until then).  Keep to the generator's language (see that module).
"""

import numpy as np
from numba import njit

from . import actuators as A
from . import layout as L
from .tyre import tyre_side

__all__ = ["delta_f_at", "corner", "wheel_accel", "diff_transfer", "smooth_pos", "put4",
           "four_corners", "put_corner_outputs", "front_steer", "actuator_lags",
           "smoothstep"]


@njit(cache=True, fastmath=False)
def delta_f_at(t, p):
    """Front road-wheel angle at time t (rad): linear interpolation of the samples
    ``p[P_DF0 + k]`` at ``t = k * p[P_DF_DT]``; held constant outside."""
    n = int(p[L.P_DF_N])
    if n == 0:
        return 0.0
    if n == 1:
        return p[L.P_DF0]
    s = t / p[L.P_DF_DT]
    if s <= 0.0:
        return p[L.P_DF0]
    if s >= n - 1:
        return p[L.P_DF0 + n - 1]
    k = int(s)
    f = s - k
    return (1.0 - f) * p[L.P_DF0 + k] + f * p[L.P_DF0 + k + 1]


@njit(cache=True, fastmath=False)
def front_steer(t, u, p):
    """Front road-wheel angle (rad): the given signal :func:`delta_f_at` plus the
    commands of the channels that enter it directly (:mod:`bptt.vehicle.actuators`;
    the driver's ``u[0]``), each ``flag * scale * u[column]``."""
    df = delta_f_at(t, p)
    for k in range(A.N_STEER):
        df = df + p[A.STEER_FLAG[k]] * p[A.STEER_SCALE[k]] * u[A.STEER_COLUMN[k]]
    return df


@njit(cache=True, fastmath=False)
def actuator_lags(x, u, p, i0, xd):
    """First-order lags of the declared lagged channels (:mod:`bptt.vehicle.actuators`):
    ``d s_k/dt = (flag_k * scale_k * u[column_k] - s_k) / tau_k`` for the actuator states
    ``s_k = x[i0 + k]`` (rear steer angle, torque transfer), written into ``xd``."""
    for k in range(A.N_LAG):
        xd[i0 + k] = (p[A.LAG_FLAG[k]] * p[A.LAG_SCALE[k]] * u[A.LAG_COLUMN[k]]
                      - x[i0 + k]) / p[A.LAG_TAU[k]]


@njit(cache=True, fastmath=False)
def smooth_pos(x, c):
    """C-infinity stand-in for max(x, 0): 0.5 (x + sqrt(x^2 + c^2)) > 0."""
    return 0.5 * (x + np.sqrt(x * x + c * c))


@njit(cache=True, fastmath=False)
def smoothstep(x):
    """C1 step: 0 for x <= 0, 3x^2 - 2x^3 on [0, 1], 1 for x >= 1."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@njit(cache=True, fastmath=False)
def diff_transfer(dT, om_l, om_r, p):
    """Torque transfer ``T_rr - T_rl`` that the rear differential can realise for the
    actuator state ``dT`` (> 0: towards the right wheel).

    Torque may go to a wheel only while that wheel is slower than k times the other
    (k = 1.25 TVD, k = 1 ALSD: only to the slower wheel).  The condition is a C1
    smoothstep gate ``g`` of width ``omega_gate_eps`` *inside* the allowed region, so
    it is exactly zero whenever the receiving wheel is at or beyond the limit.

    The direction is blended, ``dT_eff = dT (w g_r + (1 - w) g_l)`` with
    ``w = smoothstep((dT + c) / 2c)``, ``c = dT_split_eps``: C1, never of the
    opposite sign to the command, and with slope ``(g_r + g_l) / 2 > 0`` at
    ``dT = 0``.  (A C1 positive part of ``dT`` would keep the direction rule
    exact but has zero slope at ``dT = 0``: ``u = 0`` would then be a stationary
    point of every optimisation.)  The price: for ``|dT| < c`` up to ``c / 10``
    N m may reach a wheel the rule forbids; for ``|dT| >= c`` the rule is exact."""
    if p[L.P_DIFF] == 0.0:
        return 0.0
    k = p[L.P_KDIFF]
    e = p[L.P_OMEPS]
    c = p[L.P_TEPS]
    g_r = smoothstep((k * om_l - om_r) / e)
    g_l = smoothstep((k * om_r - om_l) / e)
    w = smoothstep(0.5 * (dT + c) / c)
    return dT * (w * g_r + (1.0 - w) * g_l)


@njit(cache=True, fastmath=False)
def corner(ux, vy, delta, omega, Fz, p, lam_ky, mu, right):
    """Tyre at one corner.

    ux, vy : contact-point velocity in the (non-rolling) yaw frame, m/s.
    Returns (Fx, Fy) in the yaw frame, the longitudinal tyre force Fxw in wheel
    axes (for the spin equation), kappa and tan(alpha)."""
    cd = np.cos(delta)
    sd = np.sin(delta)
    vcx = ux * cd + vy * sd
    vcy = -ux * sd + vy * cd
    ve = p[L.P_VEPS]
    vxs = np.sqrt(vcx * vcx + ve * ve)       # guarded |Vcx|
    kappa = (omega * p[L.P_RW] - vcx) / vxs
    tana = vcy / vxs
    fxw, fyw = tyre_side(kappa, tana, Fz, p, lam_ky, mu, right)
    return fxw * cd - fyw * sd, fxw * sd + fyw * cd, fxw, kappa, tana


@njit(cache=True, fastmath=False)
def wheel_accel(torque, fxw, Fz, omega, iw, p):
    """Spin equation Iw domega/dt = T - R Fx - f_r R Fz tanh(omega/omega_eps)."""
    R = p[L.P_RW]
    return (torque - R * fxw - p[L.P_FRR] * R * Fz * np.tanh(omega / p[L.P_WRR])) / iw


@njit(cache=True, fastmath=False)
def put4(out, i, fl, fr, rl, rr):
    """Store one per-corner output block ``out[i:i+4] = (fl, fr, rl, rr)``."""
    out[i] = fl
    out[i + 1] = fr
    out[i + 2] = rl
    out[i + 3] = rr


@njit(cache=True, fastmath=False)
def four_corners(ug, vg, psid, a, b, yf, yr, df, dr, dT, Fz, x, i_om, p, mu, xd):
    """Tyres, rear differential and wheel spin at the four corners, shared by both models.

    ``ug, vg, psid``: ground-point velocity and yaw rate in the yaw frame; ``a, b``
    axle distances and ``yf, yr`` half-tracks; ``Fz`` the loads (fl, fr, rl, rr).
    The wheel speeds are ``x[i_om:i_om+4]``; their derivatives are written to
    ``xd[i_om:i_om+4]``. Returns ``(Fx, Fy, kappa, tan_alpha)`` as 4-tuples
    (fl, fr, rl, rr, yaw frame), the realised transfer ``dTe`` and the drag ``Fa``.
    """
    lkf = p[L.P_LKYF]
    lkr = p[L.P_LKYR]
    om_fl = x[i_om]
    om_fr = x[i_om + 1]
    om_rl = x[i_om + 2]
    om_rr = x[i_om + 3]
    Fz_fl, Fz_fr, Fz_rl, Fz_rr = Fz
    Fx_fl, Fy_fl, fw_fl, k_fl, ta_fl = corner(ug - psid * yf, vg + psid * a, df, om_fl,
                                              Fz_fl, p, lkf, mu, False)
    Fx_fr, Fy_fr, fw_fr, k_fr, ta_fr = corner(ug + psid * yf, vg + psid * a, df, om_fr,
                                              Fz_fr, p, lkf, mu, True)
    Fx_rl, Fy_rl, fw_rl, k_rl, ta_rl = corner(ug - psid * yr, vg - psid * b, dr, om_rl,
                                              Fz_rl, p, lkr, mu, False)
    Fx_rr, Fy_rr, fw_rr, k_rr, ta_rr = corner(ug + psid * yr, vg - psid * b, dr, om_rr,
                                              Fz_rr, p, lkr, mu, True)
    dTe = diff_transfer(dT, om_rl, om_rr, p)
    Td = 0.5 * (p[L.P_TDRIVE] + p[L.P_KV] * (p[L.P_VSET] - ug))
    iwf = p[L.P_IWF]
    iwr = p[L.P_IWR]
    xd[i_om] = wheel_accel(0.0, fw_fl, Fz_fl, om_fl, iwf, p)
    xd[i_om + 1] = wheel_accel(0.0, fw_fr, Fz_fr, om_fr, iwf, p)
    xd[i_om + 2] = wheel_accel(Td - 0.5 * dTe, fw_rl, Fz_rl, om_rl, iwr, p)
    xd[i_om + 3] = wheel_accel(Td + 0.5 * dTe, fw_rr, Fz_rr, om_rr, iwr, p)
    Fa = -0.5 * p[L.P_RHO] * p[L.P_CDA] * ug * abs(ug)
    return ((Fx_fl, Fx_fr, Fx_rl, Fx_rr), (Fy_fl, Fy_fr, Fy_rl, Fy_rr),
            (k_fl, k_fr, k_rl, k_rr), (ta_fl, ta_fr, ta_rl, ta_rr), dTe, Fa)


@njit(cache=True, fastmath=False)
def put_corner_outputs(out, Fz, Fx, Fy, kappa, ta):
    """The per-corner blocks of the derived outputs (loads, forces, slips, slip angles)."""
    put4(out, L.O_FZ, Fz[0], Fz[1], Fz[2], Fz[3])
    put4(out, L.O_FX, Fx[0], Fx[1], Fx[2], Fx[3])
    put4(out, L.O_FY, Fy[0], Fy[1], Fy[2], Fy[3])
    put4(out, L.O_KAPPA, kappa[0], kappa[1], kappa[2], kappa[3])
    put4(out, L.O_ALPHA, np.arctan(ta[0]), np.arctan(ta[1]), np.arctan(ta[2]),
         np.arctan(ta[3]))
