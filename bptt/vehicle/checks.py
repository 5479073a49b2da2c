"""Checks of the vehicle model shared by chapter 5 and the tests, defined once.

- :func:`mirror_states`: the left-right mirror image of a run (a symmetric car
  steered by ``-delta_f`` with negated controls must produce it exactly);
- :func:`ramp_gradients`: the figures of a slow ramp-steer test (understeer
  gradient, roll gradient, peak lateral acceleration).
"""

from __future__ import annotations

import numpy as np

from . import layout as L

__all__ = ["mirror_states", "ramp_gradients"]

_G = 9.81
_LATERAL = {"10dof": ([L.IV, L.IP, L.IR, L.IPHI, L.IPSI, L.IY, L.IDR, L.IDT],
                      (L.IOM_FL, L.IOM_FR, L.IOM_RL, L.IOM_RR)),
            "7dof": ([L.J_V, L.J_R, L.J_PSI, L.J_Y, L.J_DR, L.J_DT],
                     (L.J_OM_FL, L.J_OM_FR, L.J_OM_RL, L.J_OM_RR))}


def mirror_states(x, model: str = "10dof") -> np.ndarray:
    """States ``(N+1, n_x)`` mirrored about the car's x-z plane: lateral velocity, roll
    and yaw rates and angles, Y and the actuator states negated, left and right wheels
    swapped."""
    if model not in _LATERAL:
        raise ValueError(f"model must be '10dof' or '7dof', got {model!r}")
    lat, (fl, fr, rl, rr) = _LATERAL[model]
    x = np.asarray(x, dtype=float)
    y = x.copy()
    y[:, lat] *= -1.0
    y[:, [fl, fr, rl, rr]] = x[:, [fr, fl, rr, rl]]
    return y


def ramp_gradients(run, wheelbase: float) -> dict:
    """Understeer gradient ``K`` (deg/g, fitted for 0.02 g < a_y < 0.2 g), roll gradient
    (deg/g, 0.05 g < a_y < 0.4 g) and peak ``|a_y|`` (g) of a ramp-steer run of
    :func:`bptt.vehicle.simulate` (steer angle minus the kinematic ``L r / U``)."""
    ay = np.asarray(run.ay) / _G
    us = np.degrees(run.delta_f - wheelbase * run.r / run.U)
    sel = (ay > 0.02) & (ay < 0.2)
    K = float(np.polyfit(ay[sel], us[sel], 1)[0])
    sel = (ay > 0.05) & (ay < 0.4)
    roll = float(np.polyfit(ay[sel], np.degrees(run.phi[sel]), 1)[0])
    return {"K": K, "roll": roll, "peak": float(np.abs(ay).max()), "understeer_deg": us}
