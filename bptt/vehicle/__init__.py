"""Vehicle model of Sec. V.A: 10-DOF sedan with Magic Formula tyres, rear steering
and active rear differentials (TVD, ALSD), plus a 7-DOF variant.

Public entry points
-------------------
rhs10(x, u, t, p), rhs7(x, u, t, p)
    numba right-hand sides for ``bptt.Problem(dynamics=...)``.
jac10(x, u, t, p), jac7(x, u, t, p)
    exact ``[dphi/dx, dphi/du]`` (generated from the model source by
    ``python -m bptt.vehicle._adgen``) for ``Problem(dynamics_jacobian=...)``.
outputs10(x, u, t, p), outputs7(x, u, t, p)
    derived outputs, see :data:`OUTPUT_NAMES`.
VehicleParams, TyreMF52, TYRE_SET_A, TYRE_SET_B
    parameters with sources; ``VehicleParams().to_array(mu, actuators, delta_f, dt)``
    builds the flat parameter array ``p``.
ground_velocity10(x, p)
    inertial ``(dX/dt, dY/dt)`` of the 10-DOF model (for final conditions).
params_end(p)
    index just past the vehicle part of ``p``, where a problem may append its own block.
initial_state(U0), initial_state7(U0), make_params(...), make_problem(..., order=1)
    (``order``: the Adams order it will be discretised with; the step is checked for it)
check_step_size(dt, order, U0=, mu=, actuators=, params=, model=, delta_f=)
    the step-stability check of make_problem, for studies that build their own problem.
configuration(actuators) -> Configuration, CHANNELS
    the actuator channels declared once (:mod:`bptt.vehicle.actuators`): name, unit, bound,
    lag, state and where each enters the model; per configuration ``.name``,
    ``.channels``, ``.n_u``, ``.control_names``, ``.columns``, ``.pack``/``.unpack``.
simulate(delta_f, tf=6.0, dt=0.003, mu=1.0, U0=22.0, actuators="none", controls=None,
         params=None)
"""

from . import actuators, layout
from .actuators import CHANNELS, CONFIGURATIONS, Channel, Configuration, configuration
from .common import delta_f_at, diff_transfer
from .layout import (IDR, IDT, IOM_FL, IOM_FR, IOM_RL, IOM_RR, IP, IPHI, IPSI, IQ, IR, ITHETA,
                     IU, IV, IW, IX, IY, IZ, N_OUTPUTS, N_STATES, N_STATES_7, OUTPUT_NAMES,
                     STATE_NAMES, STATE_NAMES_7, STATE_UNITS, DESIGN_PARAMS, N_DESIGN,
                     params_end)
from .jacobian import jac10, jac7, jac10_params, jac7_params
from .linear import axle_cornering_stiffness, steady_gains, understeer_gradient
from .model7 import outputs7, rhs7
from .model10 import ground_velocity10, outputs10, rhs10
from .params import (ACTUATOR_CONFIGS, TYRE_SET_A, TYRE_SET_B, TyreMF52, VehicleParams,
                     actuator_flags)
from .sim import (StepStabilityWarning, check_step_size, delta_f_samples, initial_state,
                  initial_state7, make_params, make_problem, simulate, step_stability,
                  trajectory_outputs)
from .tyre import cornering_stiffness, mf52, tyre_forces

#: labels of the two columns of the control array (:data:`actuators.WIDTH`) in the rear
#: actuator configurations; the driver's column 0 is ``delta_f_cmd``
CONTROL_NAMES = ("delta_r_cmd", "dT_cmd")

__all__ = [
    "rhs10", "rhs7", "jac10", "jac7", "jac10_params", "jac7_params", "DESIGN_PARAMS",
    "N_DESIGN", "outputs10", "outputs7", "ground_velocity10", "params_end", "VehicleParams", "TyreMF52", "TYRE_SET_A",
    "TYRE_SET_B", "ACTUATOR_CONFIGS", "actuator_flags", "initial_state", "initial_state7",
    "make_params", "make_problem", "simulate", "step_stability", "check_step_size", "StepStabilityWarning", "trajectory_outputs", "delta_f_samples",
    "configuration", "Configuration", "Channel", "CHANNELS", "CONFIGURATIONS", "actuators",
    "tyre_forces", "mf52", "cornering_stiffness", "axle_cornering_stiffness",
    "understeer_gradient", "steady_gains", "delta_f_at", "diff_transfer", "layout",
    "STATE_NAMES", "STATE_UNITS", "STATE_NAMES_7", "OUTPUT_NAMES", "CONTROL_NAMES",
    "N_STATES", "N_STATES_7", "N_OUTPUTS",
    "IU", "IV", "IW", "IP", "IQ", "IR", "IOM_FL", "IOM_FR", "IOM_RL", "IOM_RR", "IPHI",
    "ITHETA", "IPSI", "IZ", "IX", "IY", "IDR", "IDT",
]
