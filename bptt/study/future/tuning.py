"""Feedback tuning over scenarios on the car (beyond the paper: its stated future work,
"feedback controller parameter optimisation for an optimal or robust formulation").

The driver steers one sine period (a lane change) asking for a fixed lateral
acceleration ``AY_DEMAND`` of the linear car; the road friction ``mu`` and the entry
speed ``U0`` make the scenario. The cost of every method is

    J = s int_0^T ( w_r (r - r_ref)^2 + w_b beta^2 + R |u|^2 ) dt,

with ``r_ref = r_max tanh(G(U) delta_f / r_max)``: the steady-state yaw gain
``G(U) = U / (L + K U^2)`` of the linear single-track model (:func:`bptt.vehicle.steady_gains`)
times the driver's steering, saturated smoothly at ``r_max = AY_FRAC mu g / U`` (the yaw rate
the road can carry at speed ``U``); ``beta = V / U`` the side-slip; ``s`` a per-scenario
scale, ``1 / J_passive`` (so the passive car has ``J = 1`` on every scenario and the
aggregates weigh the scenarios alike).

The feedback law (:func:`law`), for ARS (rear steer, deg) or TVD (torque transfer,
1000 N m), is

    u = b tanh( (K_r (r_ref - r) - K_b beta) / b ),

the actuator's range ``b`` kept by the ``tanh`` (it saturates rather than being bounded).
The gains ``theta = (K_r, K_b)`` are the parameters of the closed loop
(:func:`bptt.feedback.closed_loop`); their gradient is the parameter adjoint of
Sec. III's backward sweep through the Adams steps of eq. (15) (the running cost entering as
the extra state of eq. (13); :meth:`bptt.Discretization.param_gradient`), summed over the scenarios
of :class:`bptt.feedback.Scenarios` (mean or smooth maximum of the scaled costs).
Compared with: the open-loop optimum of each scenario (``bptt.minimize`` over ``u(t)``
with the actuator range as bounds, the upper bound of what a law can do), the classical
design of :func:`classical_gains` (the linear-quadratic regulator of the linear
single-track model with the same weights) and
the passive car (``u = 0``).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from ... import vehicle
from ...discrete import discretize
from ...feedback import Scenarios, closed_loop, gains_index
from ...optimize import minimize
from ...problem import Problem
from ...vehicle import IR, IU, IV, jac10, params_end, rhs10
from ...vehicle.linear import axle_cornering_stiffness, understeer_gradient

__all__ = ["Setting", "actuator_bound", "closed_disc", "law", "tuning_cost",
           "tuning_cost_gradient", "steer", "yaw_reference",
           "bicycle_matrices", "classical_gains", "scenario_problem", "closed_problem",
           "passive_costs", "tune", "open_loop", "tuning_study", "ACTUATORS", "N_GAINS",
           "TRAINING", "HELD_OUT"]

#: the actuator configurations of the study and the column of ``u`` each drives
ACTUATORS = {"ARS": 0, "TVD": 1}
#: tuned gains of :func:`law`: K_r, K_b
N_GAINS = 2
#: training scenarios (mu, U0 m/s) and held-out ones
TRAINING = tuple((mu, U) for mu in (0.3, 0.65, 1.0) for U in (15.0, 22.5, 30.0))
HELD_OUT = tuple((mu, U) for mu in (0.45, 0.8) for U in (18.0, 27.0))

# the cost block appended to the vehicle parameters (offset params_end(p))
C_WR, C_WB, C_R, C_S, C_L, C_K, C_AY, C_A, C_T0, C_TS = range(10)
# the law's theta: gains, then constants (column of u, range b, reference, steering)
G_KR, G_KB, G_COL, G_B, G_L, G_K, G_AY, G_A, G_T0, G_TS = range(10)


class Setting:
    """The manoeuvre and the cost: horizon ``tf`` (s), steps ``N``, the steering sine
    (start ``t0``, period ``Ts``), the lateral acceleration the driver asks of the linear
    car ``ay_demand`` (m/s^2), the reference's saturation ``ay_frac mu g``, the weights
    ``w_r`` ((rad/s)^-2), ``w_b`` (rad^-2), ``R`` (per control unit^2)."""

    def __init__(self, tf=4.0, N=800, t0=0.25, Ts=2.5, ay_demand=4.0, ay_frac=0.85,
                 w_r=1.0, w_b=10.0, R=1e-4, vehicle_params=None):
        self.tf, self.N, self.t0, self.Ts = float(tf), int(N), float(t0), float(Ts)
        self.ay_demand, self.ay_frac = float(ay_demand), float(ay_frac)
        self.w_r, self.w_b, self.R = float(w_r), float(w_b), float(R)
        self.vp = vehicle_params or vehicle.VehicleParams()
        if not (self.N >= 10 and self.tf > 0 and self.t0 >= 0 and self.t0 + self.Ts <= self.tf):
            raise ValueError(f"Setting needs N >= 10 and 0 <= t0 < t0 + Ts <= tf, got N={N}, "
                             f"t0={t0}, Ts={Ts}, tf={tf}")

    def as_dict(self):
        return {k: getattr(self, k) for k in ("tf", "N", "t0", "Ts", "ay_demand", "ay_frac",
                                              "w_r", "w_b", "R")}

    def reference_constants(self, mu, U0):
        """(L, K, ay_max, A): wheelbase, understeer gradient (rad s^2/m), the saturation
        lateral acceleration and the steering amplitude (rad) for the demand at ``U0``."""
        L, K = self.vp.wheelbase, understeer_gradient(self.vp)
        G = U0 / (L + K * U0 * U0)
        return L, K, self.ay_frac * mu * self.vp.g, self.ay_demand / (U0 * G)


@njit(cache=True)
def steer(t, A, t0, Ts):
    """The driver's front road-wheel angle (rad): one sine period from ``t0``."""
    if t <= t0 or t >= t0 + Ts:
        return 0.0
    return A * np.sin(2.0 * np.pi * (t - t0) / Ts)


@njit(cache=True)
def yaw_reference(U, d, L, K, ay_max):
    """``(r_ref, dr_ref/dU)``: the linear car's steady-state yaw rate ``G(U) d``
    (``G = U / (L + K U^2)``) saturated smoothly at ``r_max = ay_max / U``."""
    D = L + K * U * U
    G = U / D
    dG = (L - K * U * U) / (D * D)
    rm = ay_max / U
    drm = -ay_max / (U * U)
    z = G * d / rm
    th = np.tanh(z)
    dz = (dG * d * rm - G * d * drm) / (rm * rm)
    return rm * th, drm * th + rm * (1.0 - th * th) * dz


@njit(cache=True)
def law(x, t, theta):
    """``u[col] = b tanh((K_r (r_ref - r) - K_b beta) / b)``, the other column 0."""
    U = x[IU]
    d = steer(t, theta[G_A], theta[G_T0], theta[G_TS])
    rr = yaw_reference(U, d, theta[G_L], theta[G_K], theta[G_AY])[0]
    raw = theta[G_KR] * (rr - x[IR]) - theta[G_KB] * (x[IV] / U)
    b = theta[G_B]
    u = np.zeros(2)
    u[int(theta[G_COL])] = b * np.tanh(raw / b)
    return u


@njit(cache=True)
def tuning_cost(x, u, t, p):
    """``s (w_r (r - r_ref)^2 + w_b beta^2 + R |u|^2)`` (the block at ``params_end(p)``)."""
    o = params_end(p)
    U = x[IU]
    d = steer(t, p[o + C_A], p[o + C_T0], p[o + C_TS])
    rr = yaw_reference(U, d, p[o + C_L], p[o + C_K], p[o + C_AY])[0]
    e = x[IR] - rr
    beta = x[IV] / U
    return p[o + C_S] * (p[o + C_WR] * e * e + p[o + C_WB] * beta * beta
                         + p[o + C_R] * (u[0] * u[0] + u[1] * u[1]))


@njit(cache=True)
def tuning_cost_gradient(x, u, t, p):
    """``[dF/dx, dF/du]`` of :func:`tuning_cost`."""
    o = params_end(p)
    U = x[IU]
    d = steer(t, p[o + C_A], p[o + C_T0], p[o + C_TS])
    rr, drr = yaw_reference(U, d, p[o + C_L], p[o + C_K], p[o + C_AY])
    e = x[IR] - rr
    beta = x[IV] / U
    s = p[o + C_S]
    g = np.zeros(x.size + 2)
    g[IR] = s * 2.0 * p[o + C_WR] * e
    g[IV] = s * 2.0 * p[o + C_WB] * beta / U
    g[IU] = s * (-2.0 * p[o + C_WR] * e * drr - 2.0 * p[o + C_WB] * beta * beta / U)
    g[x.size] = s * 2.0 * p[o + C_R] * u[0]
    g[x.size + 1] = s * 2.0 * p[o + C_R] * u[1]
    return g


def actuator_bound(actuators, vp):
    """The declared range ``b`` of the configuration's one channel, in its units (deg for
    ARS, 1000 N m for TVD): the law saturates at it (``b tanh(.../b)``)."""
    ch = vehicle.configuration(actuators).channels[0]
    return ch.bound_in_units(vp)


def scenario_problem(setting: Setting, actuators: str, mu: float, U0: float,
                     scale: float = 1.0) -> Problem:
    """The open-loop problem of one scenario: controls ``u(t)`` (width 2, the
    configuration's column read), the actuator's range as bounds, exact Jacobians."""
    if actuators not in ACTUATORS:
        raise ValueError(f"actuators must be one of {tuple(ACTUATORS)}, got {actuators!r}")
    st, vp = setting, setting.vp
    L, K, ay, A = st.reference_constants(mu, U0)
    dt = st.tf / st.N
    df = np.array([steer(k * dt, A, st.t0, st.Ts) for k in range(st.N + 1)])
    pv = vp.to_array(mu=mu, actuators=actuators, delta_f=df, dt=dt)
    block = np.array([st.w_r, st.w_b, st.R, scale, L, K, ay, A, st.t0, st.Ts])
    b = actuator_bound(actuators, vp)
    lo = np.full(2, -np.inf)
    hi = np.full(2, np.inf)
    lo[ACTUATORS[actuators]], hi[ACTUATORS[actuators]] = -b, b
    return Problem(rhs10, vehicle.initial_state(U0, vp), st.tf, 2,
                   running_cost=tuning_cost, running_cost_gradient=tuning_cost_gradient,
                   params=np.concatenate([pv, block]), dynamics_jacobian=jac10,
                   u_bounds=(lo, hi))


def theta_row(setting: Setting, actuators: str, mu: float, U0: float, gains) -> np.ndarray:
    """The law's ``theta`` for one scenario: the gains, then its constants."""
    L, K, ay, A = setting.reference_constants(mu, U0)
    kr, kb = (float(g) for g in gains)
    return np.array([kr, kb, ACTUATORS[actuators], actuator_bound(actuators, setting.vp), L, K,
                     ay, A, setting.t0, setting.Ts])


def closed_problem(setting: Setting, actuators: str, mu: float, U0: float, gains=(0.0, 0.0),
                   scale: float = 1.0) -> Problem:
    """The closed loop of :func:`law` around one scenario's car (no bounds: the law
    saturates)."""
    pr = scenario_problem(setting, actuators, mu, U0, scale).replace(u_bounds=None)
    return closed_loop(pr, law, theta_row(setting, actuators, mu, U0, gains))


def closed_disc(setting, actuators, mu, U0, gains=(0.0, 0.0), scale=1.0, threads=None):
    """:func:`closed_problem` discretised on the setting's grid (central-difference
    Jacobians of the closed loop; ``threads`` as in :func:`bptt.discretize`)."""
    kw = {} if threads is None else {"threads": threads}
    return discretize(closed_problem(setting, actuators, mu, U0, gains, scale), setting.N,
                      jacobian="central", **kw)


def passive_costs(setting: Setting, actuators: str, scenarios) -> np.ndarray:
    """Unscaled cost of the passive car (``u = 0``) on each scenario."""
    out = []
    for mu, U in scenarios:
        d = discretize(scenario_problem(setting, actuators, mu, U), setting.N,
                       jacobian="analytic")
        out.append(d.cost(np.zeros((setting.N, 2))))
    return np.array(out)


def scenario_set(setting: Setting, actuators: str, scenarios, scales, aggregate="mean",
                 sharpness=None, gain_bounds=None) -> Scenarios:
    """:class:`bptt.feedback.Scenarios` of the law over ``scenarios`` (each cost
    scaled by ``scales``)."""
    if len(scales) != len(scenarios):
        raise ValueError(f"scales must have one entry per scenario ({len(scenarios)}), got "
                         f"{len(scales)}")
    mu0, U0 = scenarios[0]
    disc = closed_disc(setting, actuators, mu0, U0, scale=scales[0])
    base = disc.problem
    n_p = base.params.size - theta_row(setting, actuators, mu0, U0, (0, 0)).size
    pairs = []
    for (mu, U), s in zip(scenarios, scales):
        # the plant's problem only (no new closed-loop callables to compile)
        pr = scenario_problem(setting, actuators, mu, U, s)
        p = np.concatenate([pr.params, theta_row(setting, actuators, mu, U, (0.0, 0.0))])
        if p.size != base.params.size:
            raise ValueError("every scenario must have the same parameter layout (grid)")
        pairs.append((pr.x0, p))
    return Scenarios(disc, list(range(n_p, n_p + N_GAINS)), pairs, aggregate=aggregate,
                     sharpness=sharpness, gain_bounds=gain_bounds)


def law_costs(setting: Setting, actuators: str, scenarios, scales, gains) -> np.ndarray:
    """Scaled cost of the law with ``gains`` on each scenario."""
    sc = scenario_set(setting, actuators, scenarios, scales)
    return sc.costs(np.asarray(gains, float)[None, :])


def tune(setting: Setting, actuators: str, scenarios, scales, aggregate="mean",
         sharpness=None, theta0=(0.0, 0.0), gain_bounds=None, max_iter=40) -> dict:
    """The gains minimising the aggregate of the scaled costs over ``scenarios``
    (L-BFGS-B on the summed parameter gradients)."""
    sc = scenario_set(setting, actuators, scenarios, scales, aggregate, sharpness, gain_bounds)
    t0 = time.perf_counter()
    res = minimize(sc, np.asarray(theta0, float)[None, :], method="l-bfgs-b",
                   max_iter=max_iter)
    gains = res.u[0].copy()
    return {"gains": gains, "aggregate": float(res.cost), "status": str(res.status),
            "iterations": int(res.n_iter), "costs": sc.costs(gains[None, :]),
            "wall_s": time.perf_counter() - t0}


def open_loop(setting: Setting, actuators: str, mu: float, U0: float, scale: float = 1.0,
              u0=None, max_iter=300) -> dict:
    """The open-loop optimum of one scenario: ``bptt.minimize`` over ``u(t)`` (L-BFGS-B
    with the actuator's range as bounds), the upper bound of any law on it."""
    disc = discretize(scenario_problem(setting, actuators, mu, U0, scale), setting.N,
                      jacobian="analytic")
    u0 = np.zeros((setting.N, 2)) if u0 is None else u0
    t0 = time.perf_counter()
    res = minimize(disc, u0, method="l-bfgs-b", max_iter=max_iter)
    return {"cost": float(res.cost), "status": str(res.status), "iterations": int(res.n_iter),
            "u": res.u, "x": res.states, "wall_s": time.perf_counter() - t0}


# --- the classical design --------------------------------------------------------------

def bicycle_matrices(setting: Setting, actuators: str, U: float):
    """Linear single-track model at speed ``U``, states ``(beta, r)``:
    ``d/dt [beta, r] = A [beta, r] + B_d delta_f + B_u u``, the actuator column ``B_u`` per
    control unit (ARS: rear steer ``scale_delta_r`` rad per unit, lateral force
    ``C_r delta_r`` at ``-b``; TVD: the transfer ``dT = scale_dT u`` between the rear wheels
    gives the yaw moment ``t_r dT / (2 R_w)``). Axle stiffnesses of
    :func:`bptt.vehicle.axle_cornering_stiffness`, mass and inertia of the whole car."""
    vp = setting.vp
    Cf, Cr = axle_cornering_stiffness(vp)
    m, Iz, a, b = vp.mass, vp.Izz_total, vp.a, vp.b
    A = np.array([[-(Cf + Cr) / (m * U), (b * Cr - a * Cf) / (m * U * U) - 1.0],
                  [(b * Cr - a * Cf) / Iz, -(a * a * Cf + b * b * Cr) / (Iz * U)]])
    Bd = np.array([Cf / (m * U), a * Cf / Iz])
    if actuators == "ARS":
        s = vp.scale_delta_r
        Bu = np.array([Cr * s / (m * U), -b * Cr * s / Iz])
    elif actuators == "TVD":
        Bu = np.array([0.0, vp.track_rear * vp.scale_dT / (2.0 * vp.R_wheel * Iz)])
    else:
        raise ValueError(f"actuators must be one of {tuple(ACTUATORS)}, got {actuators!r}")
    return A, Bd, Bu


def classical_gains(setting: Setting, actuators: str, U: float):
    """``(K_r, K_b, info)``: the linear-quadratic regulator of the linear single-track
    model at speed ``U`` with the study's weights, the classical design of the law's
    linear part ``u = -K_b beta - K_r r`` (``tanh`` and the 25 ms lag left out).

    For ``dx/dt = A x + B u``, ``x = (beta, r)``, and the cost
    ``int (x^T Q x + R u^2) dt`` with ``Q = diag(w_b, w_r)`` (the integrand of
    :func:`tuning_cost` without the reference), the optimal state feedback is
    ``u = -k x``, ``k = B^T P / R``, with ``P`` the stabilising solution of the algebraic
    Riccati equation ``A^T P + P A - P B B^T P / R + Q = 0``; ``k = (K_b, K_r)``.
    ``info``: the design speed, the closed-loop poles and the passive car's."""
    from scipy.linalg import solve_continuous_are
    A, _, B = bicycle_matrices(setting, actuators, U)
    Q = np.diag([setting.w_b, setting.w_r])
    P = solve_continuous_are(A, B[:, None], Q, np.array([[setting.R]]))
    kb, kr = B @ P / setting.R
    poles = np.linalg.eigvals(A - np.outer(B, [kb, kr]))
    return float(kr), float(kb), {"U_design": float(U), "poles": _pairs(poles),
                                  "poles_passive": _pairs(np.linalg.eigvals(A))}


def _pairs(z):
    """Complex numbers as sorted ``[re, im]`` pairs (JSON)."""
    return [[float(v.real), float(v.imag)] for v in sorted(np.asarray(z, complex),
                                                           key=lambda v: (v.real, v.imag))]


# --- the study -------------------------------------------------------------------------

def tuning_study(setting: Setting | None = None, actuators=tuple(ACTUATORS),
                 training=TRAINING, held_out=HELD_OUT, max_iter=40, open_loop_iter=400,
                 sharpness=20.0, log=print):
    """Per configuration: the passive costs, the classical gains, the law tuned by the
    mean and by the smooth maximum over ``training``, the open-loop optimum of each
    ``held_out`` scenario, and every method's scaled cost there. Returns ``(doc, arrays)``."""
    st = setting or Setting()
    doc = {"setting": st.as_dict(), "training": [list(s) for s in training],
           "held_out": [list(s) for s in held_out], "sharpness": sharpness,
           "max_iter": max_iter, "configurations": {}}
    arrays = {}
    U_design = 0.5 * (min(U for _, U in training) + max(U for _, U in training))
    for act in actuators:
        t0 = time.perf_counter()
        Jp_tr = passive_costs(st, act, training)
        Jp_ho = passive_costs(st, act, held_out)
        s_tr, s_ho = 1.0 / Jp_tr, 1.0 / Jp_ho
        kr, kb, info = classical_gains(st, act, U_design)
        classical = np.array([kr, kb])
        out = {"passive_training": Jp_tr.tolist(), "passive_held_out": Jp_ho.tolist(),
               "classical": {"gains": classical.tolist(), **info,
                             "training": law_costs(st, act, training, s_tr, classical).tolist(),
                             "held_out": law_costs(st, act, held_out, s_ho, classical).tolist()}}
        for agg in ("mean", "smooth-max"):
            r = tune(st, act, training, s_tr, agg, sharpness if agg == "smooth-max" else None,
                     max_iter=max_iter)
            out[agg] = {"gains": r["gains"].tolist(), "aggregate": r["aggregate"],
                        "status": r["status"], "iterations": r["iterations"],
                        "wall_s": r["wall_s"], "training": r["costs"].tolist(),
                        "held_out": law_costs(st, act, held_out, s_ho, r["gains"]).tolist()}
            log(f"{act} {agg}: gains {r['gains']}, {r['status']} ({r['iterations']} it, "
                f"{r['wall_s']:.0f} s)")
        ol = []
        for k, (mu, U) in enumerate(held_out):
            o = open_loop(st, act, mu, U, s_ho[k], max_iter=open_loop_iter)
            ol.append({"cost": o["cost"], "status": o["status"], "iterations": o["iterations"],
                       "wall_s": o["wall_s"]})
            arrays[f"{act}_open_loop_u_{k}"] = o["u"][:, ACTUATORS[act]]
            log(f"{act} open loop mu={mu} U={U}: J = {o['cost']:.4f} ({o['status']})")
        out["open_loop"] = ol
        Jo = np.array([o["cost"] for o in ol])
        for name in ("classical", "mean", "smooth-max"):
            J = np.array(out[name]["held_out"])
            out[name]["fraction_kept"] = ((1.0 - J) / (1.0 - Jo)).tolist()
        out["wall_s"] = time.perf_counter() - t0
        doc["configurations"][act] = out
    return doc, arrays
