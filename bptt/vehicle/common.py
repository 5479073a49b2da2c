"""Shared numba pieces of the 10-DOF and 7-DOF models: steering signal, corner
kinematics and tyre, wheel spin, differential logic and actuators."""

import numpy as np
from numba import njit

from . import layout as L
from .tyre import tyre_side

__all__ = ["delta_f_at", "corner", "wheel_accel", "diff_transfer", "smooth_pos", "put4",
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
