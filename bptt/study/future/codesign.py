"""Co-design on the car: the anti-roll bars and the controls together (beyond the paper:
its stated future work, "combined parameter and control optimisation").

The task is that of Fig. 2: the car with rear steering and a torque-vectoring differential
(``"ARS+TVD"``) on ``mu = 0.6`` replays the ideal driver's front steering of Fig. 1 open
loop and tracks the path that driver reached, cost (40) with the control bounds. The
design ``theta`` is the pair of anti-roll-bar rates ``(k_arb_front, k_arb_rear)`` (N m/rad
at the axle; entries ``P_KARBF``, ``P_KARBR`` of the parameter array): together with the
springs they set the roll stiffness of each axle, hence how the lateral load transfer is
shared between the axles, and with the degressive tyre (its force grows less than
linearly with the load) the grip of each axle near the limit.

Three ways to choose ``theta``:

- *nominal*: the car's own bars, optimal control only;
- *sequential*: the best bars for the passive car (controls 0: the replayed steering alone,
  the design's gradient ``dJ/dtheta`` from :meth:`bptt.Discretization.param_gradient`
  with ``u = 0``), then optimal control with those bars fixed;
- *joint*: controls and bars together, one L-BFGS-B run on ``[u; theta]`` whose gradient is
  the control adjoint of Sec. III and the parameter adjoint ``dJ/dp = sum_l mu(l)^T
  df/dp + dPhi/dp`` (``mu(l)`` with the Adams weights of eq. (15)).

The design is optimised in units of the nominal bars (``theta / theta_nom``,
:class:`HeldDesign`): a bar rate of 4e4 N m/rad next to controls of order 1 would leave
the quasi-Newton method's first steps blind in the design. :func:`outer` is the
independent check of the joint optimum: a bounded minimisation over ``theta`` alone whose
every evaluation is a tight optimal-control solve (warm-started).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ... import vehicle
from ...controls import HeldControls
from ...discrete import control_array, discretize
from ...optimize import minimize
from ...vehicle import layout as L
from ..manoeuvres import DoubleLaneChange

__all__ = ["DESIGN", "NAMES", "UNITS", "Task", "task_from_store", "HeldDesign",
           "with_design", "solve_controls", "solve_joint", "passive_design", "outer",
           "sensitivities", "study"]

#: the design entries of the parameter array, their names and units
DESIGN = np.array([L.P_KARBF, L.P_KARBR], dtype=np.int64)
NAMES = ("k_arb_front", "k_arb_rear")
UNITS = "N m/rad"


@dataclasses.dataclass
class Task:
    """The Fig. 2 task on a grid of ``N`` steps over ``tf``: ``delta_f`` front road-wheel
    angle samples (rad) every ``dt_f`` s, the tracked path ``ref = (t, X, Y)``, the road
    ``mu``, the actuators and the design bounds in units of the nominal bars."""
    delta_f: np.ndarray
    dt_f: float
    ref: tuple
    N: int = 1250
    tf: float = 6.0
    mu: float = 0.6
    actuators: str = "ARS+TVD"
    hold: int = 25
    bounds: tuple = (0.0, 3.0)
    vp: vehicle.VehicleParams = dataclasses.field(default_factory=vehicle.VehicleParams)

    def __post_init__(self):
        if not (isinstance(self.N, (int, np.integer)) and self.N >= 10):
            raise ValueError(f"N must be an integer >= 10, got {self.N!r}")
        if not (isinstance(self.hold, (int, np.integer)) and 1 <= self.hold <= self.N):
            raise ValueError(f"hold must be an integer from 1 to N = {self.N}, got "
                             f"{self.hold!r}")
        lo, hi = (float(b) for b in self.bounds)
        if not (0.0 <= lo < hi and np.isfinite(hi)):
            raise ValueError(f"bounds must be (lo, hi) with 0 <= lo < hi finite (multiples "
                             f"of the nominal bars), got {self.bounds!r}")
        self.bounds = (lo, hi)

    @property
    def nominal(self) -> np.ndarray:
        """The nominal bars ``theta_nom`` (N m/rad)."""
        return np.array([getattr(self.vp, n) for n in NAMES])

    def problem(self):
        man = DoubleLaneChange().for_actuators(self.actuators)
        p = self.vp.to_array(mu=self.mu, actuators=self.actuators,
                             delta_f=np.ascontiguousarray(self.delta_f, float), dt=self.dt_f)
        t, X, Y = self.ref
        return man.problem(vehicle.rhs10, vehicle.initial_state(man.U0, self.vp), self.tf, p,
                           "tracking", t, X, Y, exit=True)

    def disc(self):
        """The discretised problem (first-order Adams, exact Jacobians)."""
        return discretize(self.problem(), self.N, jacobian="analytic")

    def joint(self, disc) -> "HeldDesign":
        """The joint decision of controls (held over ``hold`` steps) and bars (in units of
        the nominal bars, within ``bounds``)."""
        return HeldDesign(disc, self.hold, DESIGN, self.nominal, self.bounds)

    def step_checks(self) -> dict:
        """The vehicle's step check (:func:`bptt.vehicle.check_step_size`) at the nominal
        bars and at both corners of the design box where the bars are stiffest or softest."""
        tau = self.tf / self.N
        out = {}
        for key, s in (("nominal", (1.0, 1.0)), ("stiff", (self.bounds[1],) * 2),
                       ("soft", (self.bounds[0],) * 2)):
            vp = dataclasses.replace(self.vp, **{n: v * f for n, v, f in
                                                 zip(NAMES, self.nominal, s)})
            # the probe run with this car's bars and the replayed steering
            p = vp.to_array(mu=self.mu, actuators=self.actuators,
                            delta_f=np.ascontiguousarray(self.delta_f, float), dt=self.dt_f)
            c = vehicle.check_step_size(tau, 1, U0=DoubleLaneChange().U0, mu=self.mu,
                                        actuators=self.actuators, params=vp, delta_f=p,
                                        steps=self.N, warn=False)
            out[key] = {"stable": bool(c.stable), "dt_max": float(c.dt_max)}
        return out


def task_from_store(st, **kw) -> Task:
    """The Fig. 2 task from the stored Sec. V runs (``trajectories.npz`` of the store
    ``st``): Fig. 1's front steering and reached path."""
    z = st.read_npz("trajectories.npz")
    t = np.asarray(z["fig1/t"], float)
    return Task(delta_f=np.asarray(z["fig1/delta_f"], float), dt_f=float(t[1] - t[0]),
                ref=(np.asarray(z["fig1_reached/t"], float), np.asarray(z["fig1_reached/X"],
                     float), np.asarray(z["fig1_reached/Y"], float)), **kw)


class HeldDesign:
    """Controls held over blocks of ``hold`` steps (:class:`bptt.controls.HeldControls`)
    and the design ``p[design]`` in units of ``scale``, as one decision row ``w = [blocks,
    theta / scale]`` for :func:`bptt.minimize` (the interface of
    :class:`bptt.design.JointDesign`: ``N = 1``, ``n_u`` unknowns, ``u_lower``/``u_upper``
    the design bounds). Its gradient ``[P^T dJ/du, scale dJ/dtheta]`` is exact: the
    control adjoint summed over each block and the parameter adjoint, from one
    :meth:`~bptt.Discretization.param_gradient` sweep."""

    def __init__(self, disc, hold, design, scale, design_bounds):
        self.held = HeldControls(disc, hold)
        self.base, self.design = disc, disc.check_select(design, "design")
        self.scale = np.asarray(scale, dtype=np.float64)
        if self.scale.shape != (self.design.size,) or not np.all(self.scale > 0):
            raise ValueError(f"scale must be {self.design.size} floats > 0, got {scale!r}")
        lo, hi = (np.broadcast_to(np.asarray(b, float), self.scale.shape) for b in design_bounds)
        self._n = self.held.N * disc.n_u
        self.N, self.n_x, self.n_u = 1, disc.n_x, self._n + self.design.size
        self.u_lower = np.concatenate([np.full(self._n, -np.inf), lo])[None, :]
        self.u_upper = np.concatenate([np.full(self._n, np.inf), hi])[None, :]

    def check_u(self, w) -> np.ndarray:
        return control_array(w, 1, self.n_u, name="w", what="1")

    def join(self, blocks, theta) -> np.ndarray:
        """The row ``[blocks.ravel(), theta / scale]`` (``theta`` in N m/rad)."""
        blocks = self.held.check_u(blocks)
        return np.concatenate([blocks.ravel(), np.asarray(theta, float) / self.scale])[None, :]

    def split(self, w):
        """``(blocks, theta)``: the block values and the design in its own units."""
        w = self.check_u(w)[0]
        return (w[:self._n].reshape(self.held.N, self.base.n_u).copy(),
                w[self._n:] * self.scale)

    def _at(self, w):
        blocks, theta = self.split(w)
        return with_design(self.base, theta, self.design), self.held.expand(blocks)

    def cost(self, w) -> float:
        d, u = self._at(w)
        return d.cost(u)

    def value_and_gradient(self, w):
        d, u = self._at(w)
        J, G, dp = d.param_gradient(u, self.design)
        Gb = np.add.reduceat(G, self.held._starts, axis=0)
        return J, np.concatenate([Gb.ravel(), dp * self.scale])[None, :]

    def simulate(self, w, include_cost: bool = False) -> np.ndarray:
        d, u = self._at(w)
        return d.simulate(u, include_cost)


def with_design(disc, theta, design=DESIGN):
    """``disc`` with the design entries ``p[design]`` set to ``theta`` (own units)."""
    p = disc.params
    p[design] = theta
    return disc.with_params(p)


#: the stalled-best-cost test of every solve here: converged when the best cost fell by
#: less than FTOL (relative) over the last WINDOW iterations
FTOL, WINDOW = 1e-9, 100


def _restarted(obj, w0, max_iter, gtol, restarts):
    """L-BFGS-B restarted from its best point while it stops short of convergence and
    still improves (its memory then holds stale curvature); ``(result, iterations)``."""
    kw = {"method": "l-bfgs-b", "max_iter": max_iter, "gtol": gtol, "ftol": FTOL,
          "window": WINDOW}
    res = minimize(obj, w0, **kw)
    it = res.n_iter
    for _ in range(restarts):
        if res.status == "converged":
            break
        nxt = minimize(obj, res.u, **kw)
        it += nxt.n_iter
        if nxt.cost >= res.cost * (1 - 1e-13):
            break
        res = nxt
    return res, int(it)


def solve_controls(disc, task, theta, w0, max_iter=400, gtol=1e-8, restarts=1):
    """Optimal control with the bars ``theta`` fixed: L-BFGS-B on the block values (held
    over ``task.hold`` steps); returns ``(blocks, J, status, iterations)``."""
    held = HeldControls(with_design(disc, theta), task.hold)
    res, it = _restarted(held, w0, max_iter, gtol, restarts)
    return res.u, float(res.cost), str(res.status), it


def solve_joint(disc, task, w0, theta0=None, max_iter=800, gtol=1e-8, restarts=1):
    """Controls and bars together: :func:`bptt.minimize` (L-BFGS-B with the design bounds)
    on :class:`HeldDesign`; returns ``(blocks, theta, J, status, iterations)``."""
    jd = task.joint(disc)
    res, it = _restarted(jd, jd.join(w0, task.nominal if theta0 is None else theta0),
                         max_iter, gtol, restarts)
    blocks, theta = jd.split(res.u)
    return blocks, theta, float(res.cost), str(res.status), it


def sensitivities(disc, task, theta, blocks) -> np.ndarray:
    """``dJ/dtheta`` (per N m/rad) at the bars ``theta`` and the block values ``blocks``:
    the parameter adjoint (:meth:`bptt.Discretization.param_gradient`)."""
    d = with_design(disc, theta)
    u = HeldControls(d, task.hold).expand(blocks)
    return np.asarray(d.param_gradient(u, DESIGN)[2], float)


def _bounded(task, fun, x0, tol, max_eval):
    from scipy.optimize import minimize as sp_minimize
    b = [task.bounds] * len(DESIGN)
    return sp_minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=b,
                       options={"maxiter": max_eval, "maxfun": max_eval, "ftol": 0.0,
                                "gtol": tol})


def passive_design(disc, task, tol=1e-9, max_eval=60):
    """The best bars for the passive car (controls 0): scipy's bounded L-BFGS-B over
    ``theta / theta_nom`` with the exact ``dJ/dtheta``; ``(theta, J, evaluations)``."""
    s = task.nominal
    u0 = np.zeros((disc.N, disc.n_u))

    def fun(z):
        J, _, dp = with_design(disc, z * s).param_gradient(u0, DESIGN)
        return J, dp * s

    r = _bounded(task, fun, np.ones(len(DESIGN)), tol, max_eval)
    return r.x * s, float(r.fun), int(r.nfev)


def outer(disc, task, theta0, w0, tol=1e-7, max_eval=40, inner_iter=400, inner_gtol=1e-9,
          log=None):
    """The check of the joint optimum: minimise ``J*(theta) = min_u J(u, theta)`` over the
    bars alone (scipy's bounded L-BFGS-B in ``theta / theta_nom``), every evaluation a tight
    optimal-control solve (:func:`solve_controls`) warm-started from the last one; its
    gradient is ``dJ/dtheta`` at the inner optimum (the envelope theorem: ``dJ/du = 0``
    there). Returns a dict with ``theta``, ``J`` (the best evaluation), the evaluations and
    the inner iterations."""
    s = task.nominal
    warm = {"w": np.array(w0, float)}
    trace = []

    def fun(z):
        blocks, J, status, it = solve_controls(disc, task, z * s, warm["w"],
                                               max_iter=inner_iter, gtol=inner_gtol)
        warm["w"] = blocks
        dp = sensitivities(disc, task, z * s, blocks)
        trace.append({"theta": (z * s).tolist(), "J": J, "status": status,
                      "iterations": it, "blocks": blocks})
        if log is not None:
            log(f"  outer: theta / theta_nom = {np.round(z, 6)}, J = {J:.10g} ({status}, "
                f"{it} it)")
        return J, dp * s

    r = _bounded(task, fun, np.asarray(theta0, float) / s, tol, max_eval)
    best = min(trace, key=lambda e: e["J"])
    return {"theta": best["theta"], "J": best["J"], "status": best["status"],
            "evaluations": len(trace), "scipy_theta": (r.x * s).tolist(),
            "scipy_message": str(r.message),
            "inner_iterations": int(sum(e["iterations"] for e in trace)),
            "trace": [{k: v for k, v in e.items() if k != "blocks"} for e in trace],
            "blocks": best["blocks"]}


def _at_bound(theta, task):
    lo, hi = task.bounds[0] * task.nominal, task.bounds[1] * task.nominal
    return ["lower" if abs(t - a) <= 1e-9 * n else "upper" if abs(t - b) <= 1e-9 * n
            else "interior" for t, a, b, n in zip(theta, lo, hi, task.nominal)]


def study(task: Task, max_iter=800, outer_eval=40, outer_iter=None, log=print) -> tuple:
    """Nominal, sequential and joint designs, the sensitivities at each and the outer
    check of the joint optimum (``outer_iter`` iterations per inner solve, default
    ``max_iter // 2``: each starts from the last); ``(doc, arrays)`` for the store."""
    disc = task.disc()
    outer_iter = max_iter // 2 if outer_iter is None else outer_iter
    nom = task.nominal
    w0 = np.zeros((HeldControls(disc, task.hold).N, disc.n_u))
    out = {"task": {"N": task.N, "hold": task.hold, "tf": task.tf, "mu": task.mu,
                    "actuators": task.actuators, "bounds": list(task.bounds),
                    "design": list(NAMES), "units": UNITS, "nominal": nom.tolist()},
           "step_checks": task.step_checks()}
    arrays = {}

    def entry(key, theta, blocks, J, status, it, wall, extra=None):
        dJ = sensitivities(disc, task, theta, blocks)
        out[key] = {"theta": np.asarray(theta).tolist(), "J": float(J), "status": status,
                    "iterations": int(it), "wall_s": wall, "dJdtheta": dJ.tolist(),
                    "dJdtheta_scaled": (dJ * nom).tolist(), "at_bound": _at_bound(theta, task),
                    "passive_J": float(with_design(disc, theta).cost(
                        np.zeros((disc.N, disc.n_u)))), **(extra or {})}
        arrays[f"{key}_blocks"] = np.asarray(blocks)
        log(f"{key}: theta / theta_nom = {np.round(np.asarray(theta) / nom, 4)}, J = {J:.8g} "
            f"({status}, {it} it, {wall:.0f} s); theta_nom dJ/dtheta = {dJ * nom}")

    t0 = time.perf_counter()
    b, J, status, it = solve_controls(disc, task, nom, w0, max_iter=max_iter)
    entry("nominal", nom, b, J, status, it, time.perf_counter() - t0)
    b_nom = b

    t0 = time.perf_counter()
    th_p, J_p, nev = passive_design(disc, task)
    b, J, status, it = solve_controls(disc, task, th_p, w0, max_iter=max_iter)
    entry("sequential", th_p, b, J, status, it, time.perf_counter() - t0,
          {"passive_evaluations": nev, "passive_optimum_J": J_p})

    t0 = time.perf_counter()
    b, th, J, status, it = solve_joint(disc, task, w0, max_iter=max_iter)
    entry("joint", th, b, J, status, it, time.perf_counter() - t0)

    t0 = time.perf_counter()
    o = outer(disc, task, nom, b_nom, max_eval=outer_eval, inner_iter=outer_iter, log=log)
    o["wall_s"] = time.perf_counter() - t0
    arrays["outer_blocks"] = o.pop("blocks")
    o["rel_J_difference"] = abs(o["J"] - out["joint"]["J"]) / abs(o["J"])
    o["theta_rel_difference"] = (np.abs(np.array(o["theta"]) - out["joint"]["theta"])
                                 / nom).tolist()
    out["outer"] = o
    log(f"outer: theta / theta_nom = {np.round(np.array(o['theta']) / nom, 4)}, J = "
        f"{o['J']:.8g} ({o['evaluations']} evaluations, {o['wall_s']:.0f} s); "
        f"|J_outer - J_joint| / J = {o['rel_J_difference']:.2e}")
    arrays["t"] = disc.t
    for key in ("nominal", "sequential", "joint"):
        d = with_design(disc, np.array(out[key]["theta"]))
        arrays[f"{key}_x"] = d.simulate(HeldControls(d, task.hold).expand(
            arrays[f"{key}_blocks"]))
    return out, arrays
