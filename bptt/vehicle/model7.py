"""7-DOF variant (U, V, r and four wheel speeds) with quasi-static load transfer.

Same tyres, wheels, differential and actuators as the 10-DOF model; roll, pitch
and heave are not integrated.  The loads follow from a_x = 0 and a_y = r U
(steady-state kinematic lateral acceleration, which avoids the algebraic loop of
using the tyre forces being computed), with the sprung roll moment shared by the
front/rear roll stiffnesses (roll axis at the ground, as in the 10-DOF model).
States: U, V, r, omega_fl..rr, psi, X, Y, delta_r, dT (12); U, V are the
velocity of the ground point under the sprung CG in the yaw frame.
"""

import numpy as np
from numba import njit

from . import layout as L
from .common import corner, delta_f_at, diff_transfer, put4, smooth_pos, wheel_accel

__all__ = ["rhs7", "outputs7"]


@njit(cache=True, fastmath=False)
def _eval7(x, u, t, p, xd, out, want):
    U = x[L.J_U]
    V = x[L.J_V]
    R = x[L.J_R]
    psi = x[L.J_PSI]
    dr = x[L.J_DR]
    dT = x[L.J_DT]
    ms = p[L.P_MS]
    muf = p[L.P_MUF]
    mur = p[L.P_MUR]
    a = p[L.P_A]
    b = p[L.P_B]
    yf = 0.5 * p[L.P_TF]
    yr = 0.5 * p[L.P_TR]
    hs = p[L.P_HS]
    hu = p[L.P_HU]
    g = p[L.P_G]
    mu = p[L.P_MU]
    M = ms + 2.0 * (muf + mur)
    L_ = a + b
    # quasi-static loads
    ayq = R * U
    kphf = p[L.P_KF] * 2.0 * yf * yf + p[L.P_KARBF]
    kphr = p[L.P_KR] * 2.0 * yr * yr + p[L.P_KARBR]
    kph = kphf + kphr
    phi = ms * hs * ayq / (kph - ms * g * hs)        # steady roll angle
    dff = (kphf * phi / (2.0 * yf) + 2.0 * muf * hu * ayq / (2.0 * yf))
    dfr = (kphr * phi / (2.0 * yr) + 2.0 * mur * hu * ayq / (2.0 * yr))
    f0f = 0.5 * ms * g * b / L_ + muf * g
    f0r = 0.5 * ms * g * a / L_ + mur * g
    fze = p[L.P_FZEPS]
    Fz_fl = smooth_pos(f0f - dff, fze)
    Fz_fr = smooth_pos(f0f + dff, fze)
    Fz_rl = smooth_pos(f0r - dfr, fze)
    Fz_rr = smooth_pos(f0r + dfr, fze)
    df = delta_f_at(t, p) + p[L.P_DRIVER] * p[L.P_SDF] * u[0]  # driver: u[0] steers
    lkf = p[L.P_LKYF]
    lkr = p[L.P_LKYR]
    om_fl = x[L.J_OM_FL]
    om_fr = x[L.J_OM_FR]
    om_rl = x[L.J_OM_RL]
    om_rr = x[L.J_OM_RR]
    Fx_fl, Fy_fl, fw_fl, k_fl, ta_fl = corner(U - R * yf, V + R * a, df, om_fl, Fz_fl, p,
                                              lkf, mu, False)
    Fx_fr, Fy_fr, fw_fr, k_fr, ta_fr = corner(U + R * yf, V + R * a, df, om_fr, Fz_fr, p,
                                              lkf, mu, True)
    Fx_rl, Fy_rl, fw_rl, k_rl, ta_rl = corner(U - R * yr, V - R * b, dr, om_rl, Fz_rl, p,
                                              lkr, mu, False)
    Fx_rr, Fy_rr, fw_rr, k_rr, ta_rr = corner(U + R * yr, V - R * b, dr, om_rr, Fz_rr, p,
                                              lkr, mu, True)
    dTe = diff_transfer(dT, om_rl, om_rr, p)
    Td = 0.5 * (p[L.P_TDRIVE] + p[L.P_KV] * (p[L.P_VSET] - U))
    iwf = p[L.P_IWF]
    iwr = p[L.P_IWR]
    xd[L.J_OM_FL] = wheel_accel(0.0, fw_fl, Fz_fl, om_fl, iwf, p)
    xd[L.J_OM_FR] = wheel_accel(0.0, fw_fr, Fz_fr, om_fr, iwf, p)
    xd[L.J_OM_RL] = wheel_accel(Td - 0.5 * dTe, fw_rl, Fz_rl, om_rl, iwr, p)
    xd[L.J_OM_RR] = wheel_accel(Td + 0.5 * dTe, fw_rr, Fz_rr, om_rr, iwr, p)
    Fa = -0.5 * p[L.P_RHO] * p[L.P_CDA] * U * abs(U)
    FX = (Fx_fl + Fx_fr) + (Fx_rl + Fx_rr) + Fa
    FY = (Fy_fl + Fy_fr) + (Fy_rl + Fy_rr)
    Mz = (a * (Fy_fl + Fy_fr) - b * (Fy_rl + Fy_rr)) \
        - ((yf * Fx_fl - yf * Fx_fr) + (yr * Fx_rl - yr * Fx_rr))
    xd[L.J_U] = FX / M + R * V
    xd[L.J_V] = FY / M - R * U
    xd[L.J_R] = Mz / p[L.P_IZZ]
    cps = np.cos(psi)
    sps = np.sin(psi)
    xd[L.J_PSI] = R
    xd[L.J_X] = cps * U - sps * V
    xd[L.J_Y] = sps * U + cps * V
    ta = p[L.P_TACT]
    xd[L.J_DR] = (p[L.P_ARS] * p[L.P_SDR] * u[0] - dr) / ta
    xd[L.J_DT] = (p[L.P_DIFF] * p[L.P_SDT] * u[1] - dT) / ta
    if want:
        out[L.O_AX] = FX / M
        out[L.O_AY] = FY / M
        out[L.O_BETA] = np.arctan2(V, U)
        out[L.O_DF] = df
        out[L.O_DR] = dr
        out[L.O_DTEFF] = dTe
        out[L.O_UG] = U
        out[L.O_VG] = V
        out[L.O_PSID] = R
        put4(out, L.O_FZ, Fz_fl, Fz_fr, Fz_rl, Fz_rr)
        put4(out, L.O_FX, Fx_fl, Fx_fr, Fx_rl, Fx_rr)
        put4(out, L.O_FY, Fy_fl, Fy_fr, Fy_rl, Fy_rr)
        put4(out, L.O_KAPPA, k_fl, k_fr, k_rl, k_rr)
        put4(out, L.O_ALPHA, np.arctan(ta_fl), np.arctan(ta_fr), np.arctan(ta_rl),
             np.arctan(ta_rr))
        out[L.O_MZ] = Mz


@njit(cache=True, fastmath=False)
def rhs7(x, u, t, p):
    """dx/dt of the 7-DOF model (12 states), same signature as :func:`rhs10`."""
    xd = np.empty(L.N_STATES_7)
    _eval7(x, u, t, p, xd, xd, False)
    return xd


@njit(cache=True, fastmath=False)
def outputs7(x, u, t, p):
    xd = np.empty(L.N_STATES_7)
    out = np.empty(L.N_OUTPUTS)
    _eval7(x, u, t, p, xd, out, True)
    return out
