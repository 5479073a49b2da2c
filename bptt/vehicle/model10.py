"""10-DOF vehicle model of Sec. V.A (18 states) as a numba right-hand side.

Frames (ISO, SI units): yaw frame x forward, y left, z up, not rolling or
pitching; body frame of the sprung mass obtained from it by roll phi (about x)
then pitch theta (about y, positive nose *down*).  Angles follow the ZYX Euler
sequence psi, theta, phi.  Positive r, delta_f, delta_r and a_y are to the left.

States (units in :data:`STATE_UNITS`):
  0 U, 1 V, 2 W     velocity of the sprung CG in body axes
  3 p, 4 q, 5 r     body angular rates
  6..9 omega_ij     wheel spin speeds fl, fr, rl, rr
  10 phi, 11 theta, 12 psi   roll, pitch, yaw (ZYX Euler angles)
  13 z              heave of the sprung CG (up, from static)
  14 X, 15 Y        inertial position of the ground point under the sprung CG
  16 delta_r        rear road-wheel angle (actuator state), rad, + = left
  17 dT             torque-transfer actuator state T_rr - T_rl, N m
Controls: u[0] rear-steer command, u[1] torque-transfer command, in the units of
the scale factors p[P_SDR] (rad/unit) and p[P_SDT] (N m/unit).

The exact Jacobian :mod:`bptt.vehicle.jacobian` is generated from this source by
``python -m bptt.vehicle._adgen``; run it after changing a model function (the
tests fail until then).  Keep to the generator's language (see that module).
"""

import numpy as np
from numba import njit

from . import layout as L
from .common import actuator_lags, four_corners, front_steer, put_corner_outputs, smooth_pos

__all__ = ["rhs10", "outputs10", "ground_velocity10"]


@njit(cache=True, fastmath=False)
def _kinematics(x, p):
    """Euler-angle rates, CG velocity in the yaw frame and ground-point velocity (ug, vg)."""
    U = x[L.IU]
    V = x[L.IV]
    W = x[L.IW]
    P = x[L.IP]
    Q = x[L.IQ]
    R = x[L.IR]
    phi = x[L.IPHI]
    th = x[L.ITHETA]
    hs = p[L.P_HS]
    sphi = np.sin(phi)
    cphi = np.cos(phi)
    sth = np.sin(th)
    cth = np.cos(th)
    # Euler-angle kinematics (ZYX)
    qr = Q * sphi + R * cphi
    phid = P + qr * sth / cth
    thd = Q * cphi - R * sphi
    psid = qr / cth
    # CG velocity in the yaw frame
    vb = sphi * V + cphi * W
    uc = cth * U + sth * vb
    vc = cphi * V - sphi * W
    wc = -sth * U + cth * vb
    # ground reference point O: the CG sits at d = (hs cphi sth, -hs sphi, hs + z) above it
    dx = hs * cphi * sth
    dy = -hs * sphi
    ddx = hs * (cphi * cth * thd - sphi * sth * phid)
    ddy = -hs * cphi * phid
    ug = uc - (ddx - psid * dy)
    vg = vc - (ddy + psid * dx)
    return sphi, cphi, sth, cth, phid, thd, psid, uc, vc, wc, dx, dy, ug, vg


@njit(cache=True, fastmath=False)
def ground_velocity10(x, p):
    """Inertial velocity ``(dX/dt, dY/dt)`` of the ground point of the 10-DOF model.

    The same kinematics as the right-hand side (roll and pitch terms included),
    for final conditions such as eq. (45).
    """
    res = _kinematics(x, p)
    ug, vg = res[12], res[13]
    psi = x[L.IPSI]
    return np.cos(psi) * ug - np.sin(psi) * vg, np.sin(psi) * ug + np.cos(psi) * vg


@njit(cache=True, fastmath=False)
def eval10(x, u, t, p, xd, out, want):
    """Body of the 10-DOF model: writes dx/dt into ``xd`` and, if ``want``, the derived
    outputs into ``out``.  The single definition of the physics: :func:`rhs10`,
    :func:`outputs10` and the generated Jacobian :func:`bptt.vehicle.jacobian.jac10`
    all come from it."""
    U = x[L.IU]
    V = x[L.IV]
    W = x[L.IW]
    P = x[L.IP]
    Q = x[L.IQ]
    R = x[L.IR]
    psi = x[L.IPSI]
    z = x[L.IZ]
    dr = x[L.IDR]
    dT = x[L.IDT]
    ms = p[L.P_MS]
    muf = p[L.P_MUF]
    mur = p[L.P_MUR]
    a = p[L.P_A]
    b = p[L.P_B]
    yf = 0.5 * p[L.P_TF]
    yr = 0.5 * p[L.P_TR]
    hs = p[L.P_HS]
    g = p[L.P_G]
    mu = p[L.P_MU]
    M = ms + 2.0 * (muf + mur)

    sphi, cphi, sth, cth, phid, thd, psid, _, _, wc, dx, dy, ug, vg = _kinematics(x, p)

    # --- suspension: compression s = -(vertical displacement of the body corner)
    hh = hs * (1.0 - cphi * cth)
    hhd = hs * (sphi * cth * phid + cphi * sth * thd)
    yz = cth * sphi                      # d(body point z)/d(y_i)
    yzd = -sth * thd * sphi + cth * cphi * phid
    xz = -sth
    xzd = -cth * thd
    s_fl = -(z + xz * a + yz * yf + hh)
    s_fr = -(z + xz * a - yz * yf + hh)
    s_rl = -(z - xz * b + yz * yr + hh)
    s_rr = -(z - xz * b - yz * yr + hh)
    sd_fl = -(wc + xzd * a + yzd * yf + hhd)
    sd_fr = -(wc + xzd * a - yzd * yf + hhd)
    sd_rl = -(wc - xzd * b + yzd * yr + hhd)
    sd_rr = -(wc - xzd * b - yzd * yr + hhd)
    L_ = a + b
    f0f = 0.5 * ms * g * b / L_
    f0r = 0.5 * ms * g * a / L_
    kf = p[L.P_KF]
    kr = p[L.P_KR]
    cf = p[L.P_CF]
    cr = p[L.P_CR]
    karbf = p[L.P_KARBF] / (4.0 * yf * yf)
    karbr = p[L.P_KARBR] / (4.0 * yr * yr)
    arbf = karbf * (s_fl - s_fr)
    arbr = karbr * (s_rl - s_rr)
    fs_fl = f0f + kf * s_fl + cf * sd_fl + arbf
    fs_fr = f0f + kf * s_fr + cf * sd_fr - arbf
    fs_rl = f0r + kr * s_rl + cr * sd_rl + arbr
    fs_rr = f0r + kr * s_rr + cr * sd_rr - arbr
    # unsprung masses: weight plus their own (quasi-static, a_y ~ psid*ug) transfer
    ayq = psid * ug
    hu = p[L.P_HU]
    duf = muf * hu * ayq / yf
    dur = mur * hu * ayq / yr
    fze = p[L.P_FZEPS]
    Fz_fl = smooth_pos(fs_fl + muf * g - duf, fze)
    Fz_fr = smooth_pos(fs_fr + muf * g + duf, fze)
    Fz_rl = smooth_pos(fs_rl + mur * g - dur, fze)
    Fz_rr = smooth_pos(fs_rr + mur * g + dur, fze)

    # --- tyres
    df = front_steer(t, u, p)
    Fz = (Fz_fl, Fz_fr, Fz_rl, Fz_rr)
    Fx, Fy, kap, tan_a, dTe, Fa = four_corners(ug, vg, psid, a, b, yf, yr, df, dr, dT, Fz,
                                               x, L.IOM_FL, p, mu, xd)
    Fx_fl, Fx_fr, Fx_rl, Fx_rr = Fx
    Fy_fl, Fy_fr, Fy_rl, Fy_rr = Fy

    # --- forces on the whole car (yaw frame), horizontal acceleration
    FX = (Fx_fl + Fx_fr) + (Fx_rl + Fx_rr) + Fa
    FY = (Fy_fl + Fy_fr) + (Fy_rl + Fy_rr)
    agx = FX / M
    agy = FY / M
    # forces passed to the sprung body at the contact points (yaw frame):
    # tyre force minus what accelerates the corner's unsprung mass
    fxf_l = Fx_fl - muf * agx
    fxf_r = Fx_fr - muf * agx
    fxr_l = Fx_rl - mur * agx
    fxr_r = Fx_rr - mur * agx
    fyf_l = Fy_fl - muf * agy
    fyf_r = Fy_fr - muf * agy
    fyr_l = Fy_rl - mur * agy
    fyr_r = Fy_rr - mur * agy
    Fsx = (fxf_l + fxf_r) + (fxr_l + fxr_r) + Fa
    Fsy = (fyf_l + fyf_r) + (fyr_l + fyr_r)
    Fsz = (fs_fl + fs_fr) + (fs_rl + fs_rr) - ms * g
    # moments about the sprung CG (yaw frame); lever r_i = P_i - d
    rz = -(hs + z)
    xa = a - dx
    xb = -b - dx
    yfl = yf - dy
    yfr = -yf - dy
    yrl = yr - dy
    yrr = -yr - dy
    Mx = (yfl * fs_fl + yfr * fs_fr) + (yrl * fs_rl + yrr * fs_rr) - rz * Fsy
    My = rz * (Fsx - Fa) - (xa * (fs_fl + fs_fr) + xb * (fs_rl + fs_rr))
    Mz = (xa * (fyf_l + fyf_r) + xb * (fyr_l + fyr_r)) \
        - ((yfl * fxf_l + yfr * fxf_r) + (yrl * fxr_l + yrr * fxr_r))
    # rotate forces and moments into body axes: v_b = Rx(phi)^T Ry(theta)^T v_yaw
    t1 = cth * Fsx - sth * Fsz
    t3 = sth * Fsx + cth * Fsz
    Fbx = t1
    Fby = cphi * Fsy + sphi * t3
    Fbz = -sphi * Fsy + cphi * t3
    t1 = cth * Mx - sth * Mz
    t3 = sth * Mx + cth * Mz
    Mbx = t1
    Mby = cphi * My + sphi * t3
    Mbz = -sphi * My + cphi * t3

    # --- Newton-Euler of the sprung mass
    xd[L.IU] = Fbx / ms - Q * W + R * V
    xd[L.IV] = Fby / ms - R * U + P * W
    xd[L.IW] = Fbz / ms - P * V + Q * U
    Ixx = p[L.P_IXX]
    Iyy = p[L.P_IYY]
    Izz = p[L.P_IZZ]
    Ixz = p[L.P_IXZ]
    hx = Ixx * P - Ixz * R
    hy = Iyy * Q
    hz = Izz * R - Ixz * P
    ex = Mbx - (Q * hz - R * hy)
    ey = Mby - (R * hx - P * hz)
    ez = Mbz - (P * hy - Q * hx)
    det = Ixx * Izz - Ixz * Ixz
    xd[L.IP] = (Izz * ex + Ixz * ez) / det
    xd[L.IQ] = ey / Iyy
    xd[L.IR] = (Ixz * ex + Ixx * ez) / det
    # --- kinematics
    xd[L.IPHI] = phid
    xd[L.ITHETA] = thd
    xd[L.IPSI] = psid
    xd[L.IZ] = wc
    cps = np.cos(psi)
    sps = np.sin(psi)
    xd[L.IX] = cps * ug - sps * vg
    xd[L.IY] = sps * ug + cps * vg
    # --- actuators (first-order lags)
    actuator_lags(x, u, p, L.IDR, xd)

    if want:
        out[L.O_AX] = agx
        out[L.O_AY] = agy
        out[L.O_BETA] = np.arctan2(vg, ug)
        out[L.O_DF] = df
        out[L.O_DR] = dr
        out[L.O_DTEFF] = dTe
        out[L.O_UG] = ug
        out[L.O_VG] = vg
        out[L.O_PSID] = psid
        put_corner_outputs(out, Fz, Fx, Fy, kap, tan_a)
        out[L.O_MZ] = Mz


@njit(cache=True, fastmath=False)
def rhs10(x, u, t, p):
    """dx/dt of the 10-DOF model; signature (float64[::1], float64[::1], float64,
    float64[::1]) -> float64[::1] as required by :class:`bptt.Problem`."""
    xd = np.empty(L.N_STATES)
    eval10(x, u, t, p, xd, xd, False)
    return xd


@njit(cache=True, fastmath=False)
def outputs10(x, u, t, p):
    """Derived outputs (see :data:`OUTPUT_NAMES`): a_x, a_y (yaw frame, m/s^2),
    beta (rad), steer angles, realised torque transfer, tyre loads/forces/slips."""
    xd = np.empty(L.N_STATES)
    out = np.empty(L.N_OUTPUTS)
    eval10(x, u, t, p, xd, out, True)
    return out
