"""Layout of the flat float64 parameter array ``p`` used by the vehicle models.

The optimiser core accepts a single ``float64[::1]`` parameter array, so every
constant of the vehicle, the tyre coefficients, the road friction, the actuator
configuration, the control scalings and the samples of the front steering
signal are packed into it.  Each field is declared once, below, in a
:class:`bptt.layout.ParamLayout`: the declaration gives the index constant
(``P_*``, ``T_*``; module globals, which numba folds into compiled code as
literals), the name of the :class:`~bptt.vehicle.VehicleParams` attribute (or
packing value) it holds, and its meaning; ``VehicleParams.to_array`` packs
from the same list.  ``VEHICLE.table()`` prints the layout.

Layout
------
``p[0:N_CONST]``            vehicle, tyre and configuration constants (below)
``p[P_DF_N]``               number ``n`` of front-steer samples (0: no steering)
``p[P_DF_DT]``              spacing of the samples in s (sample k at t = k*dt)
``p[P_DF0 : P_DF0 + n]``    road-wheel angle samples delta_f in rad; linear
                            interpolation in between, held constant outside.
"""

from numba import njit

from ..layout import ParamLayout

VEHICLE = ParamLayout("vehicle")
# --- sprung body -----------------------------------------------------------
P_MS = VEHICLE.add("m_s", "sprung mass, kg")
P_MUF = VEHICLE.add("m_u_front", "unsprung mass per front corner, kg")
P_MUR = VEHICLE.add("m_u_rear", "unsprung mass per rear corner, kg")
P_IXX = VEHICLE.add("Ixx", "sprung roll inertia about the sprung CG, kg m^2")
P_IYY = VEHICLE.add("Iyy", "sprung pitch inertia, kg m^2")
P_IZZ = VEHICLE.add("Izz_total", "yaw inertia used in the yaw equation (sprung + unsprung), kg m^2")
P_IXZ = VEHICLE.add("Ixz", "product of inertia (tensor entry is -Ixz), kg m^2")
P_A = VEHICLE.add("a_s", "front axle ahead of the sprung CG, m")
P_B = VEHICLE.add("b_s", "rear axle behind the sprung CG, m")
P_TF = VEHICLE.add("track_front", "front track, m")
P_TR = VEHICLE.add("track_rear", "rear track, m")
P_HS = VEHICLE.add("h_s", "sprung CG height above ground (roll/pitch axes at ground), m")
P_HU = VEHICLE.add("h_u", "unsprung CG height (wheel centre), m")
P_KF = VEHICLE.add("k_spring_front", "front spring rate at the wheel, N/m")
P_KR = VEHICLE.add("k_spring_rear", "rear spring rate at the wheel, N/m")
P_CF = VEHICLE.add("c_damper_front", "front damper rate at the wheel, N s/m")
P_CR = VEHICLE.add("c_damper_rear", "rear damper rate at the wheel, N s/m")
P_KARBF = VEHICLE.add("k_arb_front", "front anti-roll bar, roll stiffness at the axle, N m/rad")
P_KARBR = VEHICLE.add("k_arb_rear", "rear anti-roll bar, N m/rad")
# --- wheels, driveline, resistances -----------------------------------------
P_IWF = VEHICLE.add("Iw_front", "front wheel spin inertia, kg m^2")
P_IWR = VEHICLE.add("Iw_rear", "rear wheel spin inertia incl. driveline share, kg m^2")
P_RW = VEHICLE.add("R_wheel", "effective rolling radius, m")
P_FRR = VEHICLE.add("f_roll", "rolling-resistance coefficient, -")
P_CDA = VEHICLE.add("CdA", "drag area Cd*A, m^2")
P_RHO = VEHICLE.add("rho_air", "air density, kg/m^3")
P_G = VEHICLE.add("g", "gravity, m/s^2")
P_TDRIVE = VEHICLE.add("drive_torque", "constant drive torque on the rear axle (open diff), N m")
P_WRR = VEHICLE.add("omega_rr_eps", "speed scale of the smooth sign in rolling resistance, rad/s")
P_VEPS = VEHICLE.add("v_eps", "slip-speed guard: |Vx| is replaced by sqrt(Vx^2 + veps^2), m/s")
P_FZEPS = VEHICLE.add("Fz_eps", "smoothing of the Fz >= 0 clamp, N")
# --- actuators --------------------------------------------------------------
P_TACT = VEHICLE.add("tau_actuator", "actuator lag time constant, s")
P_ARS = VEHICLE.add("ars", "1.0 if rear steering is active, else 0.0")
P_DIFF = VEHICLE.add("diff", "1.0 if a torque-transfer differential is active, else 0.0")
P_KDIFF = VEHICLE.add("k_diff", "speed-ratio limit: 1.25 (TVD) or 1.0 (ALSD)")
P_SDR = VEHICLE.add("scale_delta_r", "rad per unit of control u[0] (rear-steer command)")
P_SDT = VEHICLE.add("scale_dT", "N m per unit of control u[1] (torque-transfer command)")
P_OMEPS = VEHICLE.add("omega_gate_eps", "width of the C1 gate on the wheel-speed condition, rad/s")
P_TEPS = VEHICLE.add("dT_split_eps", "smoothing of the direction split of the transfer, N m")
# --- tyre --------------------------------------------------------------------
P_MU = VEHICLE.add("mu", "road friction: scales the friction coefficients (lambda_mu)")
P_LKYF = VEHICLE.add("lambda_ky_front", "cornering-stiffness scaling lambda_Kya, front tyres")
P_LKYR = VEHICLE.add("lambda_ky_rear", "cornering-stiffness scaling lambda_Kya, rear tyres")
P_MIRROR = VEHICLE.add("mirror_right_tyres", "1.0: right tyres are mirror images of the left ones")
P_KV = VEHICLE.add("speed_hold_gain", "speed-hold gain: drive torque += K_v (U_set - u), N m s/m (0 = off)")
P_VSET = VEHICLE.add("speed_hold_target", "speed-hold set point U_set, m/s")
#: MF 5.2 coefficients, stored at p[P_TYRE + T_*]; camber terms omitted (gamma = 0)
TYRE = ParamLayout("MF 5.2 tyre")
# nominal load
T_FNOMIN = TYRE.add("FNOMIN")
# longitudinal, pure slip
T_PCX1 = TYRE.add("PCX1")
T_PDX1 = TYRE.add("PDX1")
T_PDX2 = TYRE.add("PDX2")
T_PEX1 = TYRE.add("PEX1")
T_PEX2 = TYRE.add("PEX2")
T_PEX3 = TYRE.add("PEX3")
T_PEX4 = TYRE.add("PEX4")
T_PKX1 = TYRE.add("PKX1")
T_PKX2 = TYRE.add("PKX2")
T_PKX3 = TYRE.add("PKX3")
T_PHX1 = TYRE.add("PHX1")
T_PHX2 = TYRE.add("PHX2")
T_PVX1 = TYRE.add("PVX1")
T_PVX2 = TYRE.add("PVX2")
# lateral, pure slip
T_PCY1 = TYRE.add("PCY1")
T_PDY1 = TYRE.add("PDY1")
T_PDY2 = TYRE.add("PDY2")
T_PEY1 = TYRE.add("PEY1")
T_PEY2 = TYRE.add("PEY2")
T_PEY3 = TYRE.add("PEY3")
T_PKY1 = TYRE.add("PKY1")
T_PKY2 = TYRE.add("PKY2")
T_PKY4 = TYRE.add("PKY4")
T_PHY1 = TYRE.add("PHY1")
T_PHY2 = TYRE.add("PHY2")
T_PVY1 = TYRE.add("PVY1")
T_PVY2 = TYRE.add("PVY2")
# combined slip
T_RBX1 = TYRE.add("RBX1")
T_RBX2 = TYRE.add("RBX2")
T_RCX1 = TYRE.add("RCX1")
T_REX1 = TYRE.add("REX1")
T_REX2 = TYRE.add("REX2")
T_RHX1 = TYRE.add("RHX1")
T_RBY1 = TYRE.add("RBY1")
T_RBY2 = TYRE.add("RBY2")
T_RBY3 = TYRE.add("RBY3")
T_RCY1 = TYRE.add("RCY1")
T_REY1 = TYRE.add("REY1")
T_REY2 = TYRE.add("REY2")
T_RHY1 = TYRE.add("RHY1")
T_RHY2 = TYRE.add("RHY2")
T_RVY1 = TYRE.add("RVY1")
T_RVY2 = TYRE.add("RVY2")
T_RVY4 = TYRE.add("RVY4")
T_RVY5 = TYRE.add("RVY5")
T_RVY6 = TYRE.add("RVY6")
TYRE_COEFFS = TYRE.keys
N_TYRE = TYRE.size

P_TYRE = VEHICLE.add("tyre", "MF 5.2 coefficients (offsets T_* of TYRE)", size=N_TYRE)

# --- "ideal driver": the front road-wheel angle becomes control u[0] -----------
P_DRIVER = VEHICLE.add("driver", "1.0: delta_f = signal(t) + p[P_SDF] * u[0]")
P_SDF = VEHICLE.add("scale_delta_f", "rad per unit of control u[0] in the driver configuration")
# --- front-steer signal: count and spacing, then the samples ------------------
N_CONST = VEHICLE.size
P_DF_N = VEHICLE.add("n_delta_f", "number n of front-steer samples (0: no steering)")
P_DF_DT = VEHICLE.add("dt_delta_f", "spacing of the samples, s (sample k at t = k dt)")
P_DF0 = VEHICLE.size   # first sample; the samples end the vehicle part of p

#: the vehicle parameters whose derivatives d phi/dp the generated ``jac10_params`` and
#: ``jac7_params`` give exactly (column c for ``p[DESIGN_PARAMS[c]]``): masses,
#: inertias and geometry, suspension, friction and cornering stiffness, the actuator
#: lag and scales and the drive torque. Pass them as
#: ``Problem(dynamics_param_jacobian=jac10_params, param_derivative_columns=DESIGN_PARAMS)``;
#: the other entries of ``p`` (tyre coefficients, smoothing widths, flags, steering
#: samples) are differenced when a study selects them.
DESIGN_PARAMS = (P_MS, P_MUF, P_MUR, P_IXX, P_IYY, P_IZZ, P_IXZ, P_A, P_B, P_TF, P_TR, P_HS,
                 P_HU, P_KF, P_KR, P_CF, P_CR, P_KARBF, P_KARBR, P_CDA, P_TDRIVE, P_TACT,
                 P_SDR, P_SDT, P_MU, P_LKYF, P_LKYR)
N_DESIGN = len(DESIGN_PARAMS)


@njit(cache=True)
def params_end(p):
    """Index just past the vehicle part of ``p`` (constants and steer samples): where a
    problem may append a block of its own."""
    return P_DF0 + int(p[P_DF_N])

# --- states of the 10-DOF model ----------------------------------------------
STATE_NAMES = ("U", "V", "W", "p", "q", "r",
               "omega_fl", "omega_fr", "omega_rl", "omega_rr",
               "phi", "theta", "psi", "z", "X", "Y", "delta_r", "dT")
STATE_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s",
               "rad/s", "rad/s", "rad/s", "rad/s",
               "rad", "rad", "rad", "m", "m", "m", "rad", "N m")
IU, IV, IW, IP, IQ, IR = 0, 1, 2, 3, 4, 5
IOM_FL, IOM_FR, IOM_RL, IOM_RR = 6, 7, 8, 9
IPHI, ITHETA, IPSI, IZ, IX, IY = 10, 11, 12, 13, 14, 15
IDR, IDT = 16, 17
N_STATES = 18

# --- states of the 7-DOF model (plus heading, position and the actuators) ----
STATE_NAMES_7 = ("U", "V", "r", "omega_fl", "omega_fr", "omega_rl", "omega_rr",
                 "psi", "X", "Y", "delta_r", "dT")
J_U, J_V, J_R = 0, 1, 2
J_OM_FL, J_OM_FR, J_OM_RL, J_OM_RR = 3, 4, 5, 6
J_PSI, J_X, J_Y, J_DR, J_DT = 7, 8, 9, 10, 11
N_STATES_7 = 12

# --- derived outputs (see bptt.vehicle.outputs) -------------------------------
OUTPUT_NAMES = ("ax", "ay", "beta", "delta_f", "delta_r", "dT_eff", "u_ground", "v_ground",
                "yaw_rate_inertial",
                "Fz_fl", "Fz_fr", "Fz_rl", "Fz_rr",
                "Fx_fl", "Fx_fr", "Fx_rl", "Fx_rr",
                "Fy_fl", "Fy_fr", "Fy_rl", "Fy_rr",
                "kappa_fl", "kappa_fr", "kappa_rl", "kappa_rr",
                "alpha_fl", "alpha_fr", "alpha_rl", "alpha_rr",
                "Mz_tyres")
O_AX, O_AY, O_BETA, O_DF, O_DR, O_DTEFF, O_UG, O_VG, O_PSID = 0, 1, 2, 3, 4, 5, 6, 7, 8
O_FZ, O_FX, O_FY, O_KAPPA, O_ALPHA = 9, 13, 17, 21, 25
O_MZ = 29
N_OUTPUTS = len(OUTPUT_NAMES)
