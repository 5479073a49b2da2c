"""Linear single-track (bicycle) reference built from the same parameters."""

from __future__ import annotations

import numpy as np

from .params import VehicleParams
from .tyre import cornering_stiffness

__all__ = ["axle_cornering_stiffness", "understeer_gradient", "steady_gains"]


def axle_cornering_stiffness(params: VehicleParams | None = None):
    """(C_f, C_r) in N/rad: two tyres per axle at their static load."""
    vp = VehicleParams() if params is None else params
    ff, fr = vp.static_loads()
    return (2 * cornering_stiffness(ff, vp, "front"), 2 * cornering_stiffness(fr, vp, "rear"))


def understeer_gradient(params: VehicleParams | None = None) -> float:
    """Linear understeer gradient K = W_f/C_f - W_r/C_r in rad per (m/s^2)."""
    vp = VehicleParams() if params is None else params
    Cf, Cr = axle_cornering_stiffness(vp)
    ff, fr = vp.static_loads()
    return (2 * ff / Cf - 2 * fr / Cr) / vp.g


def steady_gains(U, params: VehicleParams | None = None):
    """Steady-state yaw-rate gain r/delta_f (1/s) and lateral-acceleration gain
    a_y/delta_f (m/s^2 per rad) of the linear single-track model at speed U."""
    vp = VehicleParams() if params is None else params
    K = understeer_gradient(vp)
    U = np.asarray(U, float)
    gr = U / (vp.wheelbase + K * U ** 2)
    return gr, gr * U
