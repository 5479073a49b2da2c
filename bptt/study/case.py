"""One case model: the optimisations of Sec. V.B, one row each, and how a case is built.

A :class:`Case` says everything the runner, :mod:`~bptt.study.paper.best`, the figures,
the claims and the chapters need to know about one optimisation: the actuators, the
road (mu), the task (tracking (40) or roll (43)), where its front steering and its
tracking reference come from, whether the exit conditions (45) and the corridor (44)
apply, and what it is. :data:`CASES` is the table; adding a case is one row.

Setting as in the paper: t_f = 6 s, tau = 3 ms (N = 2000), first-order Adams;
exact Jacobians (``bptt.vehicle.jac10`` and the manoeuvre's exact cost row, evaluated
in parallel over the time steps; the paper used forward differences,
``Setting(jacobian="forward")``). Manoeuvre choices are documented in
:class:`bptt.study.manoeuvres.DoubleLaneChange`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import vehicle
from ..discrete import discretize
from ..vehicle.params import check_mu
from .manoeuvres import DoubleLaneChange, Manoeuvre, driver_rhs, steer_signals

__all__ = ["TF", "TAU", "N", "OPTIMISED", "MANOEUVRE", "Case", "CASES", "Setting",
           "build", "record", "passive", "passive_name", "actuator_name"]

TF, TAU = 6.0, 0.003
N = int(round(TF / TAU))

#: ``Case.steering`` of a case whose front steering is a decision variable
OPTIMISED = "optimised"
#: ``Case.reference`` of a case measured against the manoeuvre's reference (41)-(42)
MANOEUVRE = "manoeuvre"


def actuator_name(actuators) -> str:
    """The actuator configuration's name as :data:`bptt.vehicle.CONFIGURATIONS` spells it
    (case and spaces ignored)."""
    return vehicle.actuators.normalise(actuators)


@dataclass(frozen=True)
class Case:
    """One optimisation of Sec. V.B.

    ``steering``: :data:`OPTIMISED` (the front road-wheel angle is the control
    ``u[0]``: the ideal driver) or the name of the case whose optimised front steering
    is replayed open loop. ``reference``: :data:`MANOEUVRE` (eqs. (41)-(42)) or the name
    of the case whose reached path is tracked (and against which errors are measured).
    ``exit``: the exit conditions (45) of the roll task. ``corridor``: report the
    corridor (44) metrics. ``passive``: compare with the uncontrolled car on the same
    road and steering (:func:`passive_name`). ``manoeuvre``: a
    :class:`~bptt.study.manoeuvres.Manoeuvre` (None: that of the :class:`Setting`, by
    default the double lane change); ``task`` is one of its ``tasks``.
    """
    name: str
    figure: str
    actuators: str
    mu: float
    task: str
    steering: str = OPTIMISED
    reference: str = MANOEUVRE
    exit: bool = True
    corridor: bool = False
    passive: bool = False
    description: str = ""
    manoeuvre: Manoeuvre | None = None

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise ValueError(f"name must be an identifier string, got {self.name!r}")
        object.__setattr__(self, "actuators", actuator_name(self.actuators))
        object.__setattr__(self, "mu", check_mu(self.mu))
        if self.manoeuvre is not None and not isinstance(self.manoeuvre, Manoeuvre):
            raise ValueError(f"manoeuvre must be a bptt.study.manoeuvres.Manoeuvre or None, "
                             f"got {self.manoeuvre!r}")
        tasks = (self.manoeuvre or DoubleLaneChange()).tasks
        if self.task not in tasks:
            raise ValueError(f"task of case {self.name!r} must be one of {tasks}, got "
                             f"{self.task!r}")
        for field in ("steering", "reference"):
            v = getattr(self, field)
            if not isinstance(v, str) or v == self.name:
                raise ValueError(f"{field} of case {self.name!r} must name another case or "
                                 f"be the default, got {v!r}")
        if self.steering == OPTIMISED and self.actuators != "driver":
            raise ValueError(f"case {self.name!r}: an optimised front steering needs "
                             f"actuators='driver', got {self.actuators!r}")
        if self.steering != OPTIMISED and self.actuators == "driver":
            raise ValueError(f"case {self.name!r}: the driver optimises the front steering; "
                             f"steering must be {OPTIMISED!r}, got {self.steering!r}")
        for field in ("exit", "corridor", "passive"):
            if not isinstance(getattr(self, field), bool):
                raise ValueError(f"{field} must be a bool, got {getattr(self, field)!r}")

    @property
    def depends_on(self) -> tuple:
        """The cases whose results this case's problem is built from (steering, reference)."""
        return tuple(dict.fromkeys(v for v in (self.steering, self.reference)
                                   if v not in (OPTIMISED, MANOEUVRE)))

    @property
    def title(self) -> str:
        return f"{self.figure}: {self.description}"

    @property
    def steer_signal(self) -> str:
        """The steering the case's controller acts on: ``"delta_r"`` with rear steering."""
        channels = vehicle.configuration(self.actuators).channels
        return "delta_r" if any(ch.symbol == "delta_r" for ch in channels) else "delta_f"

    def build(self, setting: "Setting", delta_f=None, ref=None):
        """The discretised problem; ``delta_f`` the replayed steering, ``ref`` = dict(t, X, Y)
        the reached path of :attr:`reference` (both from the cases named there)."""
        if (delta_f is None) != (self.steering == OPTIMISED):
            raise ValueError(f"case {self.name!r}: delta_f must be "
                             + ("None" if self.steering == OPTIMISED else
                                f"the front steering of case {self.steering!r}"))
        if (ref is None) != (self.reference == MANOEUVRE):
            raise ValueError(f"case {self.name!r}: ref must be "
                             + ("None" if self.reference == MANOEUVRE else
                                f"the path reached by case {self.reference!r}"))
        return build(setting, self.actuators, self.mu, self.task, delta_f, ref, self.exit,
                     self.manoeuvre)


def passive_name(mu) -> str:
    """Key of the passive car's record at ``mu`` (``passive_mu06``, ``passive_mu1``)."""
    return "passive_mu" + f"{float(mu):g}".replace(".", "")


def _table(*rows):
    table = {c.name: c for c in rows}
    for c in rows:
        for d in c.depends_on:
            if d not in table or list(table).index(d) > list(table).index(c.name):
                raise ValueError(f"case {c.name!r} depends on {d!r}, which must come earlier")
    return table


#: name -> :class:`Case`, in the order the cases depend on each other
CASES = _table(
    Case("fig1", "Fig. 1", "driver", 1.0, "tracking", description="ideal driver, mu = 1"),
    Case("fig2", "Fig. 2", "ARS+TVD", 0.6, "tracking", "fig1", "fig1", passive=True,
         description="ARS + TVD, mu = 0.6"),
    Case("fig3", "Fig. 3", "ARS", 0.6, "tracking", "fig1", "fig1", passive=True,
         description="ARS, mu = 0.6"),
    Case("fig4", "Fig. 4", "TVD", 0.6, "tracking", "fig1", "fig1", passive=True,
         description="TVD, mu = 0.6"),
    Case("fig5", "Fig. 5", "ALSD", 0.6, "tracking", "fig1", "fig1", passive=True,
         description="ALSD, mu = 0.6"),
    # from straight driving: warm-started from Fig. 1 the run stalled in a local minimum
    # (measured: roll unchanged after 400 iterations)
    Case("fig6", "Fig. 6", "driver", 1.0, "roll", corridor=True,
         description="roll minimisation, driver, mu = 1"),
    # no exit conditions: from u = 0 their penalty dominated (measured: roll unchanged); from
    # this run's optimum the TVD does meet (45) (bptt.study.paper.claim_runs, part "exit")
    Case("fig7", "Fig. 7", "TVD", 1.0, "roll", "fig1", exit=False, corridor=True, passive=True,
         description="roll minimisation, TVD, mu = 1"),
)


class Setting:
    """Shared configuration of the reproduction (manoeuvre, vehicle, optimiser).

    ``jacobian`` and ``threads`` are those of :func:`bptt.discretize` (threads of the
    parallel Jacobians; None: numba's thread count; results are bitwise the same).
    ``driver_lag``: the driver steers through the lag and rate cost of chapter 6
    (:func:`~bptt.study.manoeuvres.driver_rhs`); False: the paper's driver, whose
    ``u[0]`` is the front road-wheel angle itself and whose cost is (40) alone.
    ``limits``: the actuator limits as the penalties of eq. (8) (``"penalty"``, the
    paper's) or as bounds on the controls (``"box"``, beyond the paper: for the bounded
    Riccati sweeps and L-BFGS-B, :meth:`bptt.study.manoeuvres.Manoeuvre.problem`)."""

    def __init__(self, iterations=400, beta_max=1.0, manoeuvre=None, vehicle_params=None,
                 order=1, jacobian="analytic", threads=None, driver_lag=True,
                 limits="penalty"):
        self.iterations = iterations
        self.beta_max = beta_max
        self.manoeuvre = manoeuvre or DoubleLaneChange()
        self.vp = vehicle_params or vehicle.VehicleParams()
        self.order = order
        self.jacobian = jacobian
        self.threads = threads
        self.driver_lag = bool(driver_lag)
        self.limits = self.manoeuvre.check_limits(limits)
        self.t = np.arange(N + 1) * TAU

    def manoeuvre_for(self, actuators, manoeuvre=None):
        """The manoeuvre (default: this setting's) as posed to a car with ``actuators``."""
        return (manoeuvre or self.manoeuvre).for_actuators(actuator_name(actuators))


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


def build(setting: Setting, actuators, mu, task, delta_f, ref, exit=True, manoeuvre=None):
    """The discretised problem of one case; ``ref`` = dict(t, X, Y) for tracking;
    ``manoeuvre``: a :class:`~bptt.study.manoeuvres.Manoeuvre` (default: the setting's)."""
    actuators = actuator_name(actuators)
    man = setting.manoeuvre_for(actuators, manoeuvre)
    p = vehicle.make_params(delta_f, TF, TAU, mu, actuators, setting.vp)
    x0 = vehicle.initial_state(man.U0, setting.vp)
    # the driver steers through a first-order lag with a steering-rate cost (chapter 6)
    rhs = vehicle.rhs10
    if actuators == "driver" and setting.driver_lag:
        if man.lagged(driver_rhs) is None:
            raise ValueError(f"{type(man).__name__} poses no driver lag; use "
                             "Setting(driver_lag=False) for its driver cases")
        rhs = driver_rhs
    # the exact derivatives only when asked for (compiling jac10 cold takes seconds)
    exact = setting.jacobian == "analytic"
    r = (None, None, None) if ref is None else (ref["t"], ref["X"], ref["Y"])
    prob = man.problem(rhs, x0, TF, p, task, *r, exit=exit, exact=exact,
                       limits=setting.limits)
    return discretize(prob, N, order=setting.order, jacobian=setting.jacobian,
                      threads=setting.threads)


def passive(setting: Setting, mu, delta_f):
    """The uncontrolled car with the given front steering (same integrator)."""
    sim = vehicle.simulate(delta_f, tf=TF, dt=TAU, mu=mu, U0=setting.manoeuvre.U0,
                           actuators="none", params=setting.vp)
    return record(sim.states, vehicle.configuration("none").control_array(N), sim.t, sim.p,
                  "none")
