"""Magic Formula 5.2 (PAC2002 form) at zero camber: pure and combined slip.

ISO-W signs: x forward, y left, z up, Fz > 0.  kappa > 0 when driving,
``tana = tan(alpha) = Vcy/|Vcx|``; alpha > 0 gives Fy < 0.  Road friction mu
scales the friction coefficients (lambda_mux = lambda_muy = mu) and the vertical
shifts that are proportional to them; the cornering stiffness is scaled by
``lam_ky`` (lambda_Kya) only.

The exact Jacobian :mod:`bptt.vehicle.jacobian` is generated from this source by
``python -m bptt.vehicle._adgen``; run it after changing a model function (the
tests fail until then).  Keep to the generator's language (see that module).
"""

import numpy as np
from numba import njit

from . import layout as L

__all__ = ["mf52", "tyre_forces", "cornering_stiffness"]


@njit(cache=True, fastmath=False)
def _sgn(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, fastmath=False)
def mf52(kappa, tana, Fz, p, lam_ky, mu):
    """Combined-slip tyre forces ``(Fx, Fy)`` in N (wheel axes, left-tyre convention)."""
    o = L.P_TYRE
    Fz0 = p[o + L.T_FNOMIN]
    dfz = (Fz - Fz0) / Fz0
    # --- pure longitudinal slip
    kx = kappa + p[o + L.T_PHX1] + p[o + L.T_PHX2] * dfz
    Cx = p[o + L.T_PCX1]
    Dx = (p[o + L.T_PDX1] + p[o + L.T_PDX2] * dfz) * mu * Fz
    Ex = (p[o + L.T_PEX1] + p[o + L.T_PEX2] * dfz + p[o + L.T_PEX3] * dfz * dfz) \
        * (1.0 - p[o + L.T_PEX4] * _sgn(kx))
    if Ex > 1.0:
        Ex = 1.0
    Kx = Fz * (p[o + L.T_PKX1] + p[o + L.T_PKX2] * dfz) * np.exp(p[o + L.T_PKX3] * dfz)
    Bx = Kx / (Cx * Dx)
    bx = Bx * kx
    Fx0 = Dx * np.sin(Cx * np.arctan(bx - Ex * (bx - np.arctan(bx)))) \
        + Fz * (p[o + L.T_PVX1] + p[o + L.T_PVX2] * dfz) * mu
    # --- pure lateral slip
    ay = tana + p[o + L.T_PHY1] + p[o + L.T_PHY2] * dfz
    Cy = p[o + L.T_PCY1]
    muy = (p[o + L.T_PDY1] + p[o + L.T_PDY2] * dfz) * mu
    Dy = muy * Fz
    Ey = (p[o + L.T_PEY1] + p[o + L.T_PEY2] * dfz) * (1.0 - p[o + L.T_PEY3] * _sgn(ay))
    if Ey > 1.0:
        Ey = 1.0
    yk = Fz / (p[o + L.T_PKY2] * Fz0)
    if p[o + L.T_PKY4] == 2.0:          # sin(2 atan y) = 2y / (1 + y^2), the MF 5.2 case
        Ky = p[o + L.T_PKY1] * Fz0 * (2.0 * yk / (1.0 + yk * yk)) * lam_ky
    else:
        Ky = p[o + L.T_PKY1] * Fz0 * np.sin(p[o + L.T_PKY4] * np.arctan(yk)) * lam_ky
    By = Ky / (Cy * Dy)
    by = By * ay
    Fy0 = Dy * np.sin(Cy * np.arctan(by - Ey * (by - np.arctan(by)))) \
        + Fz * (p[o + L.T_PVY1] + p[o + L.T_PVY2] * dfz) * mu
    # --- combined slip: weighting functions G
    r = p[o + L.T_RBX2] * kappa
    Bxa = p[o + L.T_RBX1] / np.sqrt(1.0 + r * r)          # RBX1 cos(atan(RBX2 kappa))
    Cxa = p[o + L.T_RCX1]
    Exa = p[o + L.T_REX1] + p[o + L.T_REX2] * dfz
    if Exa > 1.0:
        Exa = 1.0
    S = p[o + L.T_RHX1]
    bs = Bxa * (tana + S)
    b0 = Bxa * S
    if Exa == 0.0:                      # skip the curvature term when it vanishes
        Gx = np.cos(Cxa * np.arctan(bs)) / np.cos(Cxa * np.arctan(b0))
    else:
        Gx = np.cos(Cxa * np.arctan(bs - Exa * (bs - np.arctan(bs)))) \
            / np.cos(Cxa * np.arctan(b0 - Exa * (b0 - np.arctan(b0))))
    r = p[o + L.T_RBY2] * (tana - p[o + L.T_RBY3])
    Byk = p[o + L.T_RBY1] / np.sqrt(1.0 + r * r)
    Cyk = p[o + L.T_RCY1]
    Eyk = p[o + L.T_REY1] + p[o + L.T_REY2] * dfz
    if Eyk > 1.0:
        Eyk = 1.0
    S = p[o + L.T_RHY1] + p[o + L.T_RHY2] * dfz
    bs = Byk * (kappa + S)
    b0 = Byk * S
    if Eyk == 0.0:
        Gy = np.cos(Cyk * np.arctan(bs)) / np.cos(Cyk * np.arctan(b0))
    else:
        Gy = np.cos(Cyk * np.arctan(bs - Eyk * (bs - np.arctan(bs)))) \
            / np.cos(Cyk * np.arctan(b0 - Eyk * (b0 - np.arctan(b0))))
    if p[o + L.T_RVY1] == 0.0 and p[o + L.T_RVY2] == 0.0:
        return Gx * Fx0, Gy * Fy0
    r = p[o + L.T_RVY4] * tana
    SVyk = muy * Fz * (p[o + L.T_RVY1] + p[o + L.T_RVY2] * dfz) / np.sqrt(1.0 + r * r) \
        * np.sin(p[o + L.T_RVY5] * np.arctan(p[o + L.T_RVY6] * kappa))
    return Gx * Fx0, Gy * Fy0 + SVyk


@njit(cache=True, fastmath=False)
def tyre_side(kappa, tana, Fz, p, lam_ky, mu, right):
    """Forces of a left tyre, or of the mirror-image right tyre when ``right``."""
    if right and p[L.P_MIRROR] != 0.0:
        fx, fy = mf52(kappa, -tana, Fz, p, lam_ky, mu)
        return fx, -fy
    return mf52(kappa, tana, Fz, p, lam_ky, mu)


@njit(cache=True)
def _curves(kappa, tana, Fz, p, lam_ky, mu, right):
    n = kappa.size
    out = np.empty((2, n))
    for i in range(n):
        out[0, i], out[1, i] = tyre_side(kappa[i], tana[i], Fz[i], p, lam_ky, mu, right)
    return out


def tyre_forces(kappa, alpha, Fz, params=None, mu=1.0, axle="front", side="left"):
    """Vectorised tyre forces for plotting: returns ``(Fx, Fy)`` in N.

    ``alpha`` is the slip angle in rad (ISO), ``kappa`` the longitudinal slip;
    arrays broadcast together.
    """
    from .params import VehicleParams
    vp = VehicleParams() if params is None else params
    p = vp.to_array(mu=mu)
    k, a, f = np.broadcast_arrays(np.asarray(kappa, float), np.asarray(alpha, float),
                                  np.asarray(Fz, float))
    shape = k.shape
    lam = vp.lambda_ky_front if axle == "front" else vp.lambda_ky_rear
    out = _curves(np.ascontiguousarray(k).ravel(), np.tan(np.ascontiguousarray(a).ravel()),
                  np.ascontiguousarray(f).ravel(), p, lam, float(mu), side == "right")
    return out[0].reshape(shape), out[1].reshape(shape)


def cornering_stiffness(Fz, params=None, axle="front"):
    """Analytic MF cornering stiffness -dFy/dalpha at alpha = 0 (N/rad), from the
    coefficients only (independent of :func:`mf52`)."""
    from .params import VehicleParams
    vp = VehicleParams() if params is None else params
    t = vp.tyre
    lam = vp.lambda_ky_front if axle == "front" else vp.lambda_ky_rear
    return -t.PKY1 * t.FNOMIN * np.sin(t.PKY4 * np.arctan(Fz / (t.PKY2 * t.FNOMIN))) * lam
