"""Parameters of the public sedan (BMW E90 330i data) and of the Magic Formula tyre.

Every number carries its source in the field's ``metadata["source"]``; numbers
without a public source are marked *estimate*.  Source keys (chapter 5 lists
the sources in full):

[CH]  Project Chrono, ``src/chrono_models/vehicle/bmw/`` (BMW E90, which cites
      SAE 2007-01-0818); [OL] outlap tyre file / [DG] DagorEngine (Pacejka 2006
      Table A3.1, set A); [CH-S19] Chrono ``Sedan_Pac02Tire.cpp`` (set B).

The paper's car was a Jaguar with private 1994-Magic-Formula tyre data; this
public model is a stand-in, not a reproduction of that vehicle.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields

import numpy as np

from . import actuators as A
from . import layout as L

__all__ = ["TyreMF52", "VehicleParams", "TYRE_SET_A", "TYRE_SET_B", "ACTUATOR_CONFIGS",
           "actuator_flags", "check_mu", "check_U0", "PHYSICAL_RANGES", "NUMERICAL_RANGES",
           "DERIVED_RANGES"]


def _f(value, source):
    return field(default=value, metadata={"source": source})


@dataclass(frozen=True)
class TyreMF52:
    """MF 5.2 / PAC2002 coefficients at zero camber, ISO-W signs, all lambda = 1."""
    name: str = "Pacejka (2006) Table A3.1, 205/60R15 91V, 2.2 bar [OL, DG]"
    FNOMIN: float = 4000.0
    PCX1: float = 1.685
    PDX1: float = 1.210
    PDX2: float = -0.037
    PEX1: float = 0.344
    PEX2: float = 0.095
    PEX3: float = -0.020
    PEX4: float = 0.0
    PKX1: float = 21.51
    PKX2: float = -0.163
    PKX3: float = 0.245
    PHX1: float = -0.002
    PHX2: float = 0.002
    PVX1: float = 0.0
    PVX2: float = 0.0
    PCY1: float = 1.193
    PDY1: float = -0.990
    PDY2: float = 0.145
    PEY1: float = -1.003
    PEY2: float = -0.537
    PEY3: float = -0.083
    PKY1: float = -14.95
    PKY2: float = 2.130
    PKY4: float = 2.0
    PHY1: float = 0.003
    PHY2: float = -0.001
    PVY1: float = 0.045
    PVY2: float = -0.024
    RBX1: float = 12.35
    RBX2: float = -10.77
    RCX1: float = 1.092
    REX1: float = 0.0       # not in the transcriptions; 0 as suggested by the sheet
    REX2: float = 0.0
    RHX1: float = 0.007
    RBY1: float = 6.461
    RBY2: float = 4.196
    RBY3: float = -0.015
    RCY1: float = 1.081
    REY1: float = 0.0
    REY2: float = 0.0
    RHY1: float = 0.009
    RHY2: float = 0.0
    RVY1: float = 0.053
    RVY2: float = -0.073
    RVY4: float = 35.44
    RVY5: float = 1.9
    RVY6: float = -10.71

    def __post_init__(self):
        for n in ("FNOMIN", "PCX1", "PDX1", "PKX1", "PCY1", "PKY2", "RBX1", "RBY1",
                  "RCX1", "RCY1"):
            v = getattr(self, n)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"tyre coefficient {n} must be > 0, got {v}")
        if not (self.PDY1 < 0 and self.PKY1 < 0):
            raise ValueError(
                "tyre coefficients PDY1 and PKY1 must be < 0 (ISO-W signs: alpha > 0 gives "
                f"Fy < 0), got PDY1={self.PDY1}, PKY1={self.PKY1}")
        for n in L.TYRE_COEFFS:
            if not np.isfinite(getattr(self, n)):
                raise ValueError(f"tyre coefficient {n} must be finite, got {getattr(self, n)}")
        # MF 5.2 curvature factors must be <= 1; the model applies E = min(E, 1) as PAC2002
        # does, which is meant for loads far from nominal, not for the coefficient itself
        for n, sign_coeff in (("PEX1", "PEX4"), ("PEY1", "PEY3"), ("REX1", None),
                              ("REY1", None)):
            c = getattr(self, n)
            s = 0.0 if sign_coeff is None else getattr(self, sign_coeff)
            factors = (1.0 - s, 1.0 + s)          # E = c (1 -+ s) at Fz = FNOMIN
            E = max(c * f_ for f_ in factors)
            if E > 1.0:
                lo = max([1.0 / f_ for f_ in factors if f_ < 0.0], default=-np.inf)
                hi = min([1.0 / f_ for f_ in factors if f_ > 0.0], default=np.inf)
                given = f" with {sign_coeff} = {s:g}" if sign_coeff else ""
                valid = f"<= {hi:.4g}" if lo == -np.inf else f"in [{lo:.4g}, {hi:.4g}]"
                raise ValueError(
                    f"tyre coefficient {n} = {c:g}{given} gives a curvature factor E = "
                    f"{E:.4g} > 1 at the nominal load (MF 5.2 requires E <= 1; the model "
                    f"would clamp it to 1): {n} must be {valid}")

    def to_array(self) -> np.ndarray:
        return L.TYRE.pack({}, source=self)


#: Set A of the sheet (default): Pacejka 2006, Table A3.1.
TYRE_SET_A = TyreMF52()
#: Set B: Chrono PAC2002 sedan tyre (Adams/Tire help), with the RBY1 = 1 typo undone.
TYRE_SET_B = TyreMF52(
    name="Chrono Sedan_Pac02Tire 2019 (Adams/Tire 2017.1 help) [CH-S19]",
    FNOMIN=4700.0, PCX1=1.3178, PDX1=1.0455, PDX2=0.063954, PEX1=0.15798, PEX2=0.41141,
    PEX3=0.1487, PEX4=3.0004, PKX1=23.181, PKX2=-0.037391, PKX3=0.80348,
    PHX1=-0.00058264, PHX2=-0.0037992, PVX1=0.045118, PVX2=0.058244,
    PCY1=1.2676, PDY1=-0.90031, PDY2=0.16748, PEY1=-0.3442, PEY2=-0.10763, PEY3=0.11513,
    PKY1=-25.714, PKY2=3.2658, PKY4=2.0, PHY1=0.0031111, PHY2=2.1666e-5,
    PVY1=0.0064945, PVY2=-0.0052059,
    RBX1=13.276, RBX2=-13.778, RCX1=1.0, REX1=0.0, REX2=0.0, RHX1=0.0,
    RBY1=7.1433, RBY2=9.1916, RBY3=-0.027856, RCY1=1.0, REY1=0.0, REY2=0.0, RHY1=0.0,
    RHY2=0.0, RVY1=0.0, RVY2=0.0, RVY4=0.0, RVY5=1.9, RVY6=0.0)

#: actuator configuration -> (rear steering on, torque transfer on, speed-ratio limit),
#: from the declaration in :mod:`bptt.vehicle.actuators`
ACTUATOR_CONFIGS = {
    name: (float(c.has(A.REAR_STEER)), float(c.has(A.TORQUE_TRANSFER)),
           1.25 if c.k_diff is None else c.k_diff)
    for name, c in A.CONFIGURATIONS.items()}


def actuator_flags(actuators: str, k_tvd: float = 1.25):
    """(rear steering on, torque transfer on, speed-ratio limit) of a configuration."""
    c = A.configuration(actuators)
    return (float(c.has(A.REAR_STEER)), float(c.has(A.TORQUE_TRANSFER)),
            k_tvd if c.k_diff is None else c.k_diff)


#: Physically meaningful ranges for a passenger car (closed intervals, SI units): a
#: VehicleParams outside them is rejected, because the explicit integrators then meet
#: time constants far below the 3 ms step (a 10 kg body blew up into a division by
#: zero within 14 steps) or a vehicle the model does not describe.
PHYSICAL_RANGES = {
    "m_s": (300.0, 4000.0, "kg"),
    "m_u_front": (0.0, 150.0, "kg per wheel"),
    "m_u_rear": (0.0, 150.0, "kg per wheel"),
    "wheelbase": (1.8, 4.5, "m"),
    "track_front": (1.0, 2.2, "m"),
    "track_rear": (1.0, 2.2, "m"),
    "h_s": (0.2, 1.5, "m"),
    "h_u": (0.1, 0.8, "m"),
    "R_wheel": (0.2, 0.5, "m"),
    "Iw_front": (0.3, 10.0, "kg m^2"),
    "Iw_rear": (0.3, 10.0, "kg m^2"),
    "k_spring_front": (5e3, 3e5, "N/m"),
    "k_spring_rear": (5e3, 3e5, "N/m"),
    "c_damper_front": (300.0, 2e4, "N s/m"),
    "c_damper_rear": (300.0, 2e4, "N s/m"),
    "k_arb_front": (0.0, 3e5, "N m/rad"),
    "k_arb_rear": (0.0, 3e5, "N m/rad"),
    "f_roll": (0.0, 0.05, ""),
    "CdA": (0.0, 3.0, "m^2"),
    "rho_air": (0.9, 1.4, "kg/m^3"),
    "g": (9.7, 10.0, "m/s^2"),
    "tau_actuator": (5e-3, 0.5, "s"),
    "k_tvd": (1.0, 3.0, ""),
    "lambda_ky_front": (0.3, 3.0, ""),
    "lambda_ky_rear": (0.3, 3.0, ""),
    "speed_hold_target": (0.0, 70.0, "m/s"),
    "Ixx": (20.0, 1e4, "kg m^2"),
    "Iyy": (50.0, 3e4, "kg m^2"),
    "Izz": (50.0, 3e4, "kg m^2"),
    "Ixz": (-2e3, 2e3, "kg m^2"),
    "a_s": (0.36, 3.6, "m"),
    "drive_torque": (0.0, 2e4, "N m"),
    "speed_hold_gain": (0.0, 1e4, "N m s/m"),
}
#: why a range is what it is, where the bound alone does not say it
_RANGE_REASONS = {
    "drive_torque": " (a constant torque on the rear axle; a negative one would brake the "
                    "rear wheels only, and the model has no brakes: it would stop the car "
                    "and then drive it backwards)",
}
#: numerical choices (control scalings and smoothing widths of chapter 5), closed
#: intervals: outside them the model is either not smooth enough for the exact
#: Jacobian and the explicit integrators, or visibly different from the rule it smooths.
NUMERICAL_RANGES = {
    "scale_delta_r": (1e-4, 1.0, "rad per control unit"),
    "scale_dT": (1.0, 1e4, "N m per control unit"),
    "scale_delta_f": (1e-4, 1.0, "rad per control unit"),
    "v_eps": (0.01, 5.0, "m/s"),
    "omega_rr_eps": (0.01, 10.0, "rad/s"),
    "Fz_eps": (1.0, 1e3, "N"),
    "omega_gate_eps": (0.1, 20.0, "rad/s"),
    "dT_split_eps": (0.1, 100.0, "N m"),
}
#: largest road friction the models accept; it bounds the drive torque the rear tyres
#: can pass to the road (below)
MU_MAX = 1.5
#: derived quantities of a passenger car: name -> (lo, hi, meaning). Each bounds a mode
#: of the model: ride frequency and damping (heave/pitch), the dynamic indices
#: k^2 / (a b) of pitch and yaw (about 1 for cars), the roll radius of gyration per
#: track, the unsprung share of a corner, and the static stability factor (the model
#: has no wheel lift-off beyond the Fz smoothing: the car must slide before it rolls).
DERIVED_RANGES = {
    "ride_frequency": (0.7, 3.0, "Hz, sqrt(k_spring / sprung corner mass) / 2 pi, each axle"),
    "ride_damping": (0.15, 1.2, "c_damper / (2 sqrt(k_spring * sprung corner mass)), each axle"),
    "unsprung_share": (0.0, 0.3, "m_u / sprung corner mass, each axle"),
    "pitch_index": (0.6, 1.4, "Iyy / (m_s a_s b_s)"),
    "yaw_index": (0.6, 1.4, "Izz / (m_s a_s b_s)"),
    "roll_gyration": (0.25, 0.6, "sqrt(Ixx / m_s) / mean track"),
    "roll_frequency": (0.5, 5.0, "Hz, sqrt(roll stiffness net of m_s g h_s / Ixx) / 2 pi"),
    "roll_damping": (0.1, 1.5, "roll damping / (2 sqrt(net roll stiffness * Ixx))"),
    "stability_factor": (1.0, 3.0, "mean track / (2 h_s)"),
}
#: road friction coefficient accepted by the models (dry asphalt is about 1.0-1.2)
MU_RANGE = (0.0, MU_MAX)
#: initial speeds the tyre/aero model is meant for, m/s (0 excluded: slips are undefined)
U0_RANGE = (0.0, 70.0)


def check_mu(mu) -> float:
    """``mu`` as a float in (0, 1.5] (road friction), else ValueError saying why."""
    try:
        mu = float(mu)
    except (TypeError, ValueError):
        raise ValueError(f"mu must be a number in (0, {MU_RANGE[1]}], got {mu!r}") from None
    if not (np.isfinite(mu) and MU_RANGE[0] < mu <= MU_RANGE[1]):
        raise ValueError(f"mu must be in (0, {MU_RANGE[1]}] (road friction: about 1 dry, "
                         f"0.3-0.6 wet, 0.1 ice), got {mu}")
    return mu


def check_U0(U0) -> float:
    """``U0`` as a float in (0, 70] m/s, else ValueError saying why."""
    try:
        U0 = float(U0)
    except (TypeError, ValueError):
        raise ValueError(f"U0 must be a speed in (0, {U0_RANGE[1]:g}] m/s, got {U0!r}") from None
    if not (np.isfinite(U0) and U0_RANGE[0] < U0 <= U0_RANGE[1]):
        raise ValueError(f"U0 must be in (0, {U0_RANGE[1]:g}] m/s (a forward speed the tyre "
                         f"and drag model is meant for; 70 m/s = 252 km/h), got {U0}")
    return U0


@dataclass(frozen=True)
class VehicleParams:
    """Constants of the 10-DOF / 7-DOF sedan.  Validated on construction.

    Build the numba parameter array with :meth:`to_array`.
    """
    # sprung body
    m_s: float = _f(1442.1, "[CH] BMW_E90_Chassis.cpp:35 (test mass incl. driver)")
    m_u_front: float = _f(45.0, "estimate (sheet proposal; public range 35-45 kg)")
    m_u_rear: float = _f(45.0, "estimate (sheet proposal)")
    Ixx: float = _f(572.0, "[CH] Chassis.cpp:36")
    Iyy: float = _f(2487.0, "[CH] Chassis.cpp:36")
    Izz: float = _f(2768.0, "[CH] Chassis.cpp:36 (sprung)")
    Ixz: float = _f(42.0, "[CH] Chassis.cpp:37 (sign unverified; Chrono stores it as Iyz)")
    a_s: float = _f(1.371, "[CH] Chassis.cpp:38, front axle to sprung CG")
    wheelbase: float = _f(2.75717, "[CH] Vehicle.cpp:145")
    track_front: float = _f(1.5001, "[CH] 2 x 0.750062, MacPhersonStrut.cpp:52")
    track_rear: float = _f(1.4986, "[CH] 2 x 0.7493, DoubleWishbone.cpp:94")
    h_s: float = _f(0.513, "[CH] wheel-centre height 0.306 + Chassis.cpp:38 z 0.206")
    h_u: float = _f(0.306, "[CH] loaded wheel-centre height")
    # suspension (at the wheel)
    k_spring_front: float = _f(29770.0, "[CH] MacPhersonStrut.cpp:59, read as wheel rate")
    k_spring_rear: float = _f(37130.0, "[CH] DoubleWishbone.cpp:69, read as wheel rate")
    c_damper_front: float = _f(4352.5, "[CH] MacPhersonStrut.cpp:60 (linearised)")
    c_damper_rear: float = _f(5810.4, "[CH] DoubleWishbone.cpp:72")
    k_arb_front: float = _f(43633.0, "estimate: total 75,884 N m/rad fitted to 2.0 deg roll at "
                                    "0.6 g (SAE 2007-01-0817 via [CH] Vehicle.cpp:18, sheet); "
                                    "split 57.5/42.5 = midpoint of Chrono's 69/31 bar-torsion "
                                    "split and its 46/54 axle-converted split")
    k_arb_rear: float = _f(32251.0, "estimate, see k_arb_front")
    # wheels and driveline
    Iw_front: float = _f(1.3, "estimate: wheel 0.42 + tyre 0.68 [CH-S19] + brake disc 0.18")
    Iw_rear: float = _f(1.6, "estimate: 1.3 + 0.3 driveline share at the wheel "
                             "(diff carrier, engine excluded)")
    R_wheel: float = _f(0.314, "[CH] effective rolling radius R0 - delta/3")
    f_roll: float = _f(0.010, "[CH] TMsimpleTire*.cpp:55; tyre QSY1 = 0.01")
    CdA: float = _f(0.66, "estimate: Cd 0.30 x A 2.17 m^2 (bmw-tech wiki dimensions)")
    rho_air: float = _f(1.2, "standard air")
    g: float = _f(9.81, "standard gravity")
    drive_torque: float = _f(0.0, "choice: coasting, as the paper's car")
    speed_hold_gain: float = _f(0.0, "choice: 0 = off; > 0 adds K_v (U_set - u) to the rear "
                                     "drive torque (a 'driver' holding speed in test manoeuvres)")
    speed_hold_target: float = _f(22.0, "set point of the speed hold, m/s")
    # actuators
    tau_actuator: float = _f(0.025, "paper Sec. V.A: first-order lags of 25 ms")
    k_tvd: float = _f(1.25, "paper Sec. V.A: TVD speed-ratio limit")
    scale_delta_r: float = _f(np.pi / 180.0, "choice: u[0] = 1 means 1 deg rear steer")
    scale_dT: float = _f(1000.0, "choice: u[1] = 1 means 1000 N m transfer")
    scale_delta_f: float = _f(np.pi / 180.0,
                              "choice: driver configuration, u[0] = 1 means 1 deg front steer")
    # tyres
    tyre: TyreMF52 = _f(TYRE_SET_A, "set A of the sheet (Pacejka 2006 Table A3.1)")
    lambda_ky_front: float = _f(1.0, "MF scaling, front")
    lambda_ky_rear: float = _f(1.30, "choice: stands in for the E90's wider rear tyres "
                                     "(255 vs 225 mm) and the unmodelled compliance/roll "
                                     "steer; gives a linear understeer of about 1.2 deg/g")
    mirror_right_tyres: bool = _f(True, "right tyres are mirror images of the left ones")
    # numerical guards and smoothing (choices, see chapter 5)
    v_eps: float = _f(0.5, "choice: slip-speed guard sqrt(Vx^2 + v_eps^2), m/s")
    omega_rr_eps: float = _f(1.0, "choice: tanh width of the rolling-resistance sign, rad/s")
    Fz_eps: float = _f(50.0, "choice: smoothing of the Fz >= 0 clamp, N")
    omega_gate_eps: float = _f(2.0, "choice: C1 gate width of the differential logic, rad/s; "
                                      "narrower gates chatter at the TVD limit with Euler at "
                                      "3 ms for transfers above ~1.5 kN m")
    dT_split_eps: float = _f(5.0, "choice: smoothing of the transfer direction split, N m")

    def __post_init__(self):
        positive = ("m_s", "Ixx", "Iyy", "Izz", "a_s", "wheelbase", "track_front",
                    "track_rear", "h_s", "h_u", "k_spring_front", "k_spring_rear",
                    "c_damper_front", "c_damper_rear", "Iw_front", "Iw_rear", "R_wheel",
                    "rho_air", "g", "tau_actuator", "scale_delta_r", "scale_dT", "scale_delta_f",
                    "lambda_ky_front", "lambda_ky_rear", "v_eps", "omega_rr_eps", "Fz_eps",
                    "omega_gate_eps", "dT_split_eps")
        nonneg = ("speed_hold_gain", "speed_hold_target", "m_u_front", "m_u_rear", "k_arb_front", "k_arb_rear", "f_roll", "CdA")
        for f_ in fields(self):
            if f_.name in ("tyre", "mirror_right_tyres"):
                continue
            v = getattr(self, f_.name)
            if not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v):
                raise ValueError(f"{f_.name} must be a finite number, got {v!r}")
        for n in positive:
            v = getattr(self, n)
            if not v > 0:
                raise ValueError(f"{n} must be > 0, got {v}")
        for n in nonneg:
            v = getattr(self, n)
            if not v >= 0:
                raise ValueError(f"{n} must be >= 0, got {v}")
        if not self.a_s < self.wheelbase:
            raise ValueError(f"a_s must be < wheelbase ({self.wheelbase}), got {self.a_s}")
        if not self.k_tvd >= 1.0:
            raise ValueError(f"k_tvd must be >= 1, got {self.k_tvd}")
        for n, (lo, hi, unit) in PHYSICAL_RANGES.items():
            v = getattr(self, n)
            if not lo <= v <= hi:
                raise ValueError(f"{n} must be in [{lo:g}, {hi:g}]{' ' + unit if unit else ''} "
                                 f"for a passenger car{_RANGE_REASONS.get(n, '')}, got {v:g}")
        for n, (lo, hi, unit) in NUMERICAL_RANGES.items():
            v = getattr(self, n)
            if not lo <= v <= hi:
                raise ValueError(f"{n} must be in [{lo:g}, {hi:g}] {unit} (a numerical choice "
                                 f"of the model, chapter 5), got {v:g}")
        # beyond the torque the rear tyres can pass to the road the wheels spin up
        # without bound (a 1e5 N m torque drove the car backwards at 18 m/s)
        t_max = MU_MAX * 2.0 * self.static_loads()[1] * self.R_wheel
        if not self.drive_torque <= t_max:
            raise ValueError(f"drive_torque must be <= {t_max:.4g} N m, the most the rear "
                             f"tyres pass to the road (mu = {MU_MAX:g} x rear axle load "
                             f"{2.0 * self.static_loads()[1]:.4g} N x R_wheel "
                             f"{self.R_wheel:g} m), got {self.drive_torque:g}")
        if not 0.2 * self.wheelbase <= self.a_s <= 0.8 * self.wheelbase:
            raise ValueError(f"a_s must put the sprung CG between 20 % and 80 % of the "
                             f"wheelbase ({self.wheelbase:g} m), got {self.a_s:g}")
        if not isinstance(self.tyre, TyreMF52):
            raise ValueError(f"tyre must be a TyreMF52, got {type(self.tyre).__name__}")
        # Ixz must keep the roll-yaw block positive definite
        if not self.Ixz ** 2 < self.Ixx * self.Izz:
            raise ValueError(f"Ixz must satisfy Ixz^2 < Ixx*Izz, got Ixz={self.Ixz}")
        # the roll must be statically stable (springs + bars beat the gravity moment)
        if not self.roll_stiffness > self.m_s * self.g * self.h_s:
            raise ValueError("roll stiffness of springs and bars must exceed m_s*g*h_s, got "
                             f"{self.roll_stiffness:.0f} <= {self.m_s * self.g * self.h_s:.0f}")
        for n, values in self.derived().items():
            lo, hi, meaning = DERIVED_RANGES[n]
            for v in np.atleast_1d(values):
                if not lo <= v <= hi:
                    raise ValueError(f"{n} = {v:.3g} is outside [{lo:g}, {hi:g}] ({meaning}) "
                                     "for a passenger car: change the masses, inertias, "
                                     "springs or dampers together")

    # ---- derived quantities ------------------------------------------------
    def derived(self) -> dict:
        """The quantities bounded by :data:`DERIVED_RANGES` (front, rear pairs per axle)."""
        L_ = self.wheelbase
        m_c = np.array([self.m_s * self.b_s, self.m_s * self.a_s]) / (2.0 * L_)
        k = np.array([self.k_spring_front, self.k_spring_rear])
        c = np.array([self.c_damper_front, self.c_damper_rear])
        mu_ = np.array([self.m_u_front, self.m_u_rear])
        track = 0.5 * (self.track_front + self.track_rear)
        ab = self.m_s * self.a_s * self.b_s
        k_roll = max(self.roll_stiffness - self.m_s * self.g * self.h_s, 0.0)
        c_roll = 0.5 * (self.c_damper_front * self.track_front ** 2
                        + self.c_damper_rear * self.track_rear ** 2)
        return {"ride_frequency": np.sqrt(k / m_c) / (2.0 * np.pi),
                "ride_damping": c / (2.0 * np.sqrt(k * m_c)),
                "unsprung_share": mu_ / m_c,
                "pitch_index": self.Iyy / ab,
                "yaw_index": self.Izz / ab,
                "roll_gyration": np.sqrt(self.Ixx / self.m_s) / track,
                "roll_frequency": np.sqrt(k_roll / self.Ixx) / (2.0 * np.pi),
                "roll_damping": c_roll / (2.0 * np.sqrt(k_roll * self.Ixx)),
                "stability_factor": track / (2.0 * self.h_s)}

    def replace(self, **changes) -> "VehicleParams":
        return dataclasses.replace(self, **changes)

    @property
    def b_s(self) -> float:
        return self.wheelbase - self.a_s

    @property
    def mass(self) -> float:
        return self.m_s + 2.0 * (self.m_u_front + self.m_u_rear)

    @property
    def a(self) -> float:
        """Front axle to the CG of the whole car, m."""
        return (self.m_s * self.a_s + 2 * self.m_u_rear * self.wheelbase) / self.mass

    @property
    def b(self) -> float:
        return self.wheelbase - self.a

    @property
    def Izz_total(self) -> float:
        """Yaw inertia about the sprung CG including the unsprung masses as points."""
        yf, yr = self.track_front / 2, self.track_rear / 2
        return (self.Izz + 2 * self.m_u_front * (self.a_s ** 2 + yf ** 2)
                + 2 * self.m_u_rear * (self.b_s ** 2 + yr ** 2))

    @property
    def roll_stiffness_front(self) -> float:
        return self.k_spring_front * self.track_front ** 2 / 2 + self.k_arb_front

    @property
    def roll_stiffness_rear(self) -> float:
        return self.k_spring_rear * self.track_rear ** 2 / 2 + self.k_arb_rear

    @property
    def roll_stiffness(self) -> float:
        return self.roll_stiffness_front + self.roll_stiffness_rear

    def static_loads(self):
        """Static tyre loads (front, rear) per wheel, N."""
        L_ = self.wheelbase
        ff = self.m_s * self.g * self.b_s / (2 * L_) + self.m_u_front * self.g
        fr = self.m_s * self.g * self.a_s / (2 * L_) + self.m_u_rear * self.g
        return ff, fr

    def sources(self) -> dict:
        return {f_.name: f_.metadata.get("source", "") for f_ in fields(self)}

    # ---- packing -----------------------------------------------------------
    def to_array(self, mu: float = 1.0, actuators: str = "none", delta_f=None,
                 dt: float | None = None) -> np.ndarray:
        """Pack into the flat ``float64`` array ``p`` read by the numba models.

        Parameters
        ----------
        mu : road friction (> 0), scales the tyre friction coefficients.
        actuators : a configuration of :mod:`bptt.vehicle.actuators` ("none", "driver",
            "ARS", "TVD", "ALSD", "ARS+TVD"; case and blanks ignored).
        delta_f : None (no steering), or samples of the front road-wheel angle in rad
            at t = k*dt, k = 0..n-1 (linearly interpolated, held outside).
        dt : spacing of the delta_f samples in s (required with delta_f).
        """
        mu = check_mu(mu)
        config = A.configuration(actuators)
        k = self.k_tvd if config.k_diff is None else config.k_diff
        if delta_f is None:
            df = np.zeros(0)
            dt = 1.0 if dt is None else float(dt)
        else:
            df = np.ascontiguousarray(delta_f, dtype=np.float64).ravel()
            if not np.all(np.isfinite(df)):
                raise ValueError("delta_f must be finite")
            if dt is None:
                raise ValueError("dt (spacing of the delta_f samples) is required with delta_f")
            dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0, got {dt}")
        p = np.empty(L.P_DF0 + df.size)
        L.VEHICLE.pack({**config.flags(), "k_diff": k, "mu": mu,
                        "tyre": self.tyre.to_array(),
                        "n_delta_f": df.size, "dt_delta_f": dt}, source=self, out=p)
        p[L.P_DF0:] = df
        return p
