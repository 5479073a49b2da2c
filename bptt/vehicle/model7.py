"""7-DOF variant (U, V, r and four wheel speeds) with quasi-static load transfer.

Same tyres, wheels, differential and actuators as the 10-DOF model; roll, pitch
and heave are not integrated.  The loads follow from a_x = 0 and a_y = r U
(steady-state kinematic lateral acceleration, which avoids the algebraic loop of
using the tyre forces being computed), with the sprung roll moment shared by the
front/rear roll stiffnesses (roll axis at the ground, as in the 10-DOF model).
States: U, V, r, omega_fl..rr, psi, X, Y, delta_r, dT (12); U, V are the
velocity of the ground point under the sprung CG in the yaw frame.

The exact Jacobian :mod:`bptt.vehicle.jacobian` is generated from this source by
``python -m bptt.vehicle._adgen``; run it after changing a model function (the
tests fail until then).  Keep to the generator's language (see that module).
"""

import numpy as np
from numba import njit

from . import layout as L
from .common import actuator_lags, four_corners, front_steer, put_corner_outputs, smooth_pos

__all__ = ["rhs7", "outputs7"]


@njit(cache=True, fastmath=False)
def eval7(x, u, t, p, xd, out, want):
    """Body of the 7-DOF model: writes dx/dt into ``xd`` and, if ``want``, the derived
    outputs into ``out``.  The single definition of the physics: :func:`rhs7`,
    :func:`outputs7` and the generated Jacobian :func:`bptt.vehicle.jacobian.jac7`
    all come from it."""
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
    df = front_steer(t, u, p)
    Fz = (Fz_fl, Fz_fr, Fz_rl, Fz_rr)
    Fx, Fy, kap, tan_a, dTe, Fa = four_corners(U, V, R, a, b, yf, yr, df, dr, dT, Fz,
                                               x, L.J_OM_FL, p, mu, xd)
    Fx_fl, Fx_fr, Fx_rl, Fx_rr = Fx
    Fy_fl, Fy_fr, Fy_rl, Fy_rr = Fy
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
    actuator_lags(x, u, p, L.J_DR, xd)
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
        put_corner_outputs(out, Fz, Fx, Fy, kap, tan_a)
        out[L.O_MZ] = Mz


@njit(cache=True, fastmath=False)
def rhs7(x, u, t, p):
    """dx/dt of the 7-DOF model (12 states), same signature as :func:`rhs10`."""
    xd = np.empty(L.N_STATES_7)
    eval7(x, u, t, p, xd, xd, False)
    return xd


@njit(cache=True, fastmath=False)
def outputs7(x, u, t, p):
    xd = np.empty(L.N_STATES_7)
    out = np.empty(L.N_OUTPUTS)
    eval7(x, u, t, p, xd, out, True)
    return out
