"""Layout of the flat float64 parameter array ``p`` used by the vehicle models.

The optimiser core accepts a single ``float64[::1]`` parameter array, so every
constant of the vehicle, the tyre coefficients, the road friction, the actuator
configuration, the control scalings and the samples of the front steering
signal are packed into it.  The integer constants below are module globals,
which numba folds into the compiled code as literals.

Build ``p`` with :meth:`bptt.vehicle.VehicleParams.to_array`; never by hand.

Layout
------
``p[0:N_CONST]``            vehicle, tyre and configuration constants (below)
``p[P_DF_N]``               number ``n`` of front-steer samples (0: no steering)
``p[P_DF_DT]``              spacing of the samples in s (sample k at t = k*dt)
``p[P_DF0 : P_DF0 + n]``    road-wheel angle samples delta_f in rad; linear
                            interpolation in between, held constant outside.
"""

# --- sprung body -----------------------------------------------------------
P_MS = 0          # sprung mass, kg
P_MUF = 1         # unsprung mass per front corner, kg
P_MUR = 2         # unsprung mass per rear corner, kg
P_IXX = 3         # sprung roll inertia about the sprung CG, kg m^2
P_IYY = 4         # sprung pitch inertia, kg m^2
P_IZZ = 5         # yaw inertia used in the yaw equation (sprung + unsprung), kg m^2
P_IXZ = 6         # product of inertia (tensor entry is -Ixz), kg m^2
P_A = 7           # front axle ahead of the sprung CG, m
P_B = 8           # rear axle behind the sprung CG, m
P_TF = 9          # front track, m
P_TR = 10         # rear track, m
P_HS = 11         # sprung CG height above ground (roll/pitch axes at ground), m
P_HU = 12         # unsprung CG height (wheel centre), m
P_KF = 13         # front spring rate at the wheel, N/m
P_KR = 14         # rear spring rate at the wheel, N/m
P_CF = 15         # front damper rate at the wheel, N s/m
P_CR = 16         # rear damper rate at the wheel, N s/m
P_KARBF = 17      # front anti-roll bar, roll stiffness at the axle, N m/rad
P_KARBR = 18      # rear anti-roll bar, N m/rad
# --- wheels, driveline, resistances -----------------------------------------
P_IWF = 19        # front wheel spin inertia, kg m^2
P_IWR = 20        # rear wheel spin inertia incl. driveline share, kg m^2
P_RW = 21         # effective rolling radius, m
P_FRR = 22        # rolling-resistance coefficient, -
P_CDA = 23        # drag area Cd*A, m^2
P_RHO = 24        # air density, kg/m^3
P_G = 25          # gravity, m/s^2
P_TDRIVE = 26     # constant drive torque on the rear axle (open diff), N m
P_WRR = 27        # speed scale of the smooth sign in rolling resistance, rad/s
P_VEPS = 28       # slip-speed guard: |Vx| is replaced by sqrt(Vx^2 + veps^2), m/s
P_FZEPS = 29      # smoothing of the Fz >= 0 clamp, N
# --- actuators --------------------------------------------------------------
P_TACT = 30       # actuator lag time constant, s
P_ARS = 31        # 1.0 if rear steering is active, else 0.0
P_DIFF = 32       # 1.0 if a torque-transfer differential is active, else 0.0
P_KDIFF = 33      # speed-ratio limit: 1.25 (TVD) or 1.0 (ALSD)
P_SDR = 34        # rad per unit of control u[0] (rear-steer command)
P_SDT = 35        # N m per unit of control u[1] (torque-transfer command)
P_OMEPS = 36      # width of the C1 gate on the wheel-speed condition, rad/s
P_TEPS = 37       # smoothing of the direction split of the transfer, N m
# --- tyre --------------------------------------------------------------------
P_MU = 38         # road friction: scales the friction coefficients (lambda_mu)
P_LKYF = 39       # cornering-stiffness scaling lambda_Kya, front tyres
P_LKYR = 40       # cornering-stiffness scaling lambda_Kya, rear tyres
P_MIRROR = 41     # 1.0: right tyres are mirror images of the left ones
P_KV = 42         # speed-hold gain: drive torque += K_v (U_set - u), N m s/m (0 = off)
P_VSET = 43       # speed-hold set point U_set, m/s
P_TYRE = 44       # first MF coefficient (offsets T_* below)

#: MF 5.2 coefficients stored in p[P_TYRE + T_*], camber terms omitted (gamma = 0)
TYRE_COEFFS = (
    "FNOMIN",
    "PCX1", "PDX1", "PDX2", "PEX1", "PEX2", "PEX3", "PEX4",
    "PKX1", "PKX2", "PKX3", "PHX1", "PHX2", "PVX1", "PVX2",
    "PCY1", "PDY1", "PDY2", "PEY1", "PEY2", "PEY3",
    "PKY1", "PKY2", "PKY4", "PHY1", "PHY2", "PVY1", "PVY2",
    "RBX1", "RBX2", "RCX1", "REX1", "REX2", "RHX1",
    "RBY1", "RBY2", "RBY3", "RCY1", "REY1", "REY2", "RHY1", "RHY2",
    "RVY1", "RVY2", "RVY4", "RVY5", "RVY6",
)
T_FNOMIN = 0
T_PCX1 = 1
T_PDX1 = 2
T_PDX2 = 3
T_PEX1 = 4
T_PEX2 = 5
T_PEX3 = 6
T_PEX4 = 7
T_PKX1 = 8
T_PKX2 = 9
T_PKX3 = 10
T_PHX1 = 11
T_PHX2 = 12
T_PVX1 = 13
T_PVX2 = 14
T_PCY1 = 15
T_PDY1 = 16
T_PDY2 = 17
T_PEY1 = 18
T_PEY2 = 19
T_PEY3 = 20
T_PKY1 = 21
T_PKY2 = 22
T_PKY4 = 23
T_PHY1 = 24
T_PHY2 = 25
T_PVY1 = 26
T_PVY2 = 27
T_RBX1 = 28
T_RBX2 = 29
T_RCX1 = 30
T_REX1 = 31
T_REX2 = 32
T_RHX1 = 33
T_RBY1 = 34
T_RBY2 = 35
T_RBY3 = 36
T_RCY1 = 37
T_REY1 = 38
T_REY2 = 39
T_RHY1 = 40
T_RHY2 = 41
T_RVY1 = 42
T_RVY2 = 43
T_RVY4 = 44
T_RVY5 = 45
T_RVY6 = 46
N_TYRE = len(TYRE_COEFFS)

# --- "ideal driver": the front road-wheel angle becomes control u[0] -----------
P_DRIVER = P_TYRE + N_TYRE   # 1.0: delta_f = signal(t) + p[P_SDF] * u[0]
P_SDF = P_DRIVER + 1         # rad per unit of control u[0] in the driver configuration

P_DF_N = P_SDF + 1
P_DF_DT = P_DF_N + 1
P_DF0 = P_DF_DT + 1
N_CONST = P_DF_N

assert all(globals()["T_" + n] == i for i, n in enumerate(TYRE_COEFFS))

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
