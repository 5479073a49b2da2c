"""The cases of Sec. V.B: horizon and step, the seven optimisations, and how each is built.

Setting as in the paper: t_f = 6 s, tau = 3 ms (N = 2000), first-order Adams;
exact Jacobians (``bptt.vehicle.jac10`` and the manoeuvre's exact cost row, evaluated
in parallel over the time steps; the paper used forward differences,
``Setting(jacobian="forward")``). Manoeuvre choices are documented in
:class:`bptt.study.manoeuvres.DoubleLaneChange`.
"""

from __future__ import annotations

import numpy as np

from .. import vehicle
from ..discrete import discretize
from .manoeuvres import DoubleLaneChange, driver_rhs, steer_signals, vehicle_problem

__all__ = ["TF", "TAU", "N", "CASES", "Setting", "build", "record", "passive"]

TF, TAU = 6.0, 0.003
N = int(round(TF / TAU))

#: name -> (figure, actuators, mu, task, steering source, description)
CASES = {
    "fig1": ("Fig. 1", "driver", 1.0, "tracking", "optimised", "ideal driver, mu = 1"),
    "fig2": ("Fig. 2", "ARS+TVD", 0.6, "tracking", "fig1", "ARS + TVD, mu = 0.6"),
    "fig3": ("Fig. 3", "ARS", 0.6, "tracking", "fig1", "ARS, mu = 0.6"),
    "fig4": ("Fig. 4", "TVD", 0.6, "tracking", "fig1", "TVD, mu = 0.6"),
    "fig5": ("Fig. 5", "ALSD", 0.6, "tracking", "fig1", "ALSD, mu = 0.6"),
    "fig6": ("Fig. 6", "driver", 1.0, "roll", "optimised", "roll minimisation, driver, mu = 1"),
    "fig7": ("Fig. 7", "TVD", 1.0, "roll", "fig1", "roll minimisation, TVD, mu = 1"),
}


class Setting:
    """Shared configuration of the reproduction (manoeuvre, vehicle, optimiser).

    ``jacobian`` and ``threads`` are those of :func:`bptt.discretize` (threads of the
    parallel Jacobians; None: numba's thread count; results are bitwise the same).
    ``driver_lag``: the driver steers through the lag and rate cost of chapter 6
    (:func:`~bptt.study.manoeuvres.driver_rhs`); False: the paper's driver, whose
    ``u[0]`` is the front road-wheel angle itself and whose cost is (40) alone."""

    def __init__(self, iterations=400, beta_max=1.0, manoeuvre=None, vehicle_params=None,
                 order=1, jacobian="analytic", threads=None, driver_lag=True):
        self.iterations = iterations
        self.beta_max = beta_max
        self.manoeuvre = manoeuvre or DoubleLaneChange()
        self.vp = vehicle_params or vehicle.VehicleParams()
        self.order = order
        self.jacobian = jacobian
        self.threads = threads
        self.driver_lag = bool(driver_lag)
        self.t = np.arange(N + 1) * TAU

    def manoeuvre_for(self, actuators):
        # the driver's control is the front road-wheel angle: allow more than a rear steer
        if actuators == "driver":
            return self.manoeuvre.replace(u0_max=10.0)
        return self.manoeuvre


def record(x, u, t, p, actuators) -> dict:
    """Named signals of a trajectory (SI units, angles in rad) for figures and metrics.

    For the driver with a steering lag (19 states) ``u`` is the driver's command
    and ``delta_f`` the lagged angle the car sees."""
    x, u_car = steer_signals(x, u)
    out = vehicle.trajectory_outputs(x, u_car, t, p)
    L = vehicle.layout
    psi = x[:, L.IPSI]
    ug, vg = out[:, L.O_UG], out[:, L.O_VG]
    return {"t": np.asarray(t), "X": x[:, L.IX], "Y": x[:, L.IY], "U": x[:, L.IU],
            "V": x[:, L.IV], "psi": psi, "r": x[:, L.IR], "phi": x[:, L.IPHI],
            "beta": out[:, L.O_BETA], "ay": out[:, L.O_AY], "delta_f": out[:, L.O_DF],
            "delta_r": x[:, L.IDR], "dT": x[:, L.IDT],
            "vY": np.sin(psi) * ug + np.cos(psi) * vg,   # dY/dt, as the model integrates it
            "u": np.asarray(u), "actuators": actuators}


def build(setting: Setting, actuators, mu, task, delta_f, ref, exit=True):
    """The discretised problem of one case; ``ref`` = dict(t, X, Y) for tracking."""
    p = vehicle.make_params(delta_f, TF, TAU, mu, actuators, setting.vp)
    x0 = vehicle.initial_state(setting.manoeuvre.U0, setting.vp)
    man = setting.manoeuvre_for(actuators)
    # the driver steers through a first-order lag with a steering-rate cost (chapter 6)
    rhs = driver_rhs if actuators == "driver" and setting.driver_lag else vehicle.rhs10
    # the exact derivatives only when asked for (compiling jac10 cold takes seconds)
    exact = setting.jacobian == "analytic"
    if ref is None:
        prob = vehicle_problem(rhs, x0, TF, p, man, task, exit=exit, exact=exact)
    else:
        prob = vehicle_problem(rhs, x0, TF, p, man, task, ref["t"], ref["X"], ref["Y"],
                               exit=exit, exact=exact)
    return discretize(prob, N, order=setting.order, jacobian=setting.jacobian,
                      threads=setting.threads)


def passive(setting: Setting, mu, delta_f):
    """The uncontrolled car with the given front steering (same integrator)."""
    sim = vehicle.simulate(delta_f, tf=TF, dt=TAU, mu=mu, U0=setting.manoeuvre.U0,
                           actuators="none", params=setting.vp)
    return record(sim.states, np.zeros((N, 2)), sim.t, sim.p, "none")
