"""Actuator channels and configurations of the vehicle, declared once (Sec. V.A).

A :class:`Channel` is one control input of the car: its name and symbol, the unit of
its control (the optimiser's ``u`` column), the bound of its command, the lag it acts
through, the state it drives and where it enters the model. A :class:`Configuration`
("none", "driver", "ARS", "TVD", "ALSD", "ARS+TVD") is a set of channels; every
configuration name is read through :func:`normalise`, and :func:`configuration`
returns the declaration.

The models read their commands through the tables at the end of this module
(``LAG_*`` for lagged channels, ``STEER_*`` for channels added to the front steer
angle), in :func:`bptt.vehicle.common.actuator_lags` and
:func:`~bptt.vehicle.common.front_steer`; the Jacobian generator follows them
(``python -m bptt.vehicle._adgen``). A new channel is a :class:`Channel` here, its
parameter slots and actuator state in :mod:`bptt.vehicle.layout`, and a regenerated
``jacobian.py``.

Control array layout
--------------------
Every configuration uses the same control array ``u`` of shape ``(N, WIDTH)``,
``WIDTH = 2``: column ``Channel.column`` holds that channel's command, in units of
``VehicleParams.<Channel.scale>`` (1 deg, 1000 N m). A configuration leaves the
columns of the channels it does not have unread (the "driver" uses column 0 as the
front steer command, "ARS" reads column 0 only). ``Configuration.n_u`` is the number
of channels the configuration really has; :meth:`Configuration.pack` and
:meth:`Configuration.unpack` convert between the ``(N, n_u)`` commands and the
``(N, WIDTH)`` array.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout as L

__all__ = ["Channel", "Configuration", "CHANNELS", "CONFIGURATIONS", "WIDTH", "configuration",
           "normalise"]


@dataclass(frozen=True)
class Channel:
    """One actuator channel.

    name : control name (``u`` column label); symbol : the model quantity it commands;
    unit : unit of one control unit (with the default scale) and ``si_unit`` of the
    quantity; bound : largest ``|command|`` in ``si_unit`` (hardware range);
    lag : ``VehicleParams`` field of the time constant of its first-order lag, or None
    (enters directly); state : the state the lag drives (None without lag); enters :
    where it acts in the model; flag : parameter field that switches it on (1.0/0.0);
    scale : parameter field, ``si_unit`` per control unit; column : its column of ``u``.
    """
    name: str
    symbol: str
    unit: str
    si_unit: str
    bound: float
    lag: str | None
    state: str | None
    enters: str
    flag: str
    scale: str
    column: int

    @property
    def bound_text(self) -> str:
        """The bound as text, angles in degrees."""
        if self.si_unit == "rad":
            return f"{np.degrees(self.bound):g} deg"
        return f"{self.bound:g} {self.si_unit}"

    def bound_in_units(self, params) -> float:
        """The bound in control units for ``params`` (a VehicleParams)."""
        return self.bound / getattr(params, self.scale)


#: front steer of the paper's "ideal driver": added to the given front steer signal
FRONT_STEER = Channel(
    "delta_f_cmd", "delta_f", "deg", "rad", np.radians(35.0), None, None,
    "front road-wheel angle delta_f = delta_f(t) + command (both front tyres)",
    "driver", "scale_delta_f", 0)
#: active rear steering (ARS)
REAR_STEER = Channel(
    "delta_r_cmd", "delta_r", "deg", "rad", np.radians(10.0), "tau_actuator", "delta_r",
    "rear road-wheel angle of both rear tyres, through a first-order lag (25 ms)",
    "ars", "scale_delta_r", 0)
#: torque transfer of the rear differential (TVD, ALSD)
TORQUE_TRANSFER = Channel(
    "dT_cmd", "dT", "1000 N m", "N m", 3000.0, "tau_actuator", "dT",
    "transfer T_rr - T_rl between the rear wheels, through a first-order lag (25 ms) "
    "and the differential's speed-ratio gate (diff_transfer)",
    "diff", "scale_dT", 1)

#: every declared channel
CHANNELS = (FRONT_STEER, REAR_STEER, TORQUE_TRANSFER)
#: columns of the control array ``u`` shared by every configuration
WIDTH = 1 + max(ch.column for ch in CHANNELS)


@dataclass(frozen=True)
class Configuration:
    """A set of channels: ``name`` (normalised), ``channels`` (tuple of Channel),
    ``k_diff`` (speed-ratio limit of the differential: None = ``VehicleParams.k_tvd``;
    not read without the torque-transfer channel)
    and ``description``."""
    name: str
    channels: tuple
    k_diff: float | None
    description: str

    @property
    def n_u(self) -> int:
        """Number of controls the configuration really has."""
        return len(self.channels)

    @property
    def width(self) -> int:
        """Columns of its control array (the same for every configuration)."""
        return WIDTH

    @property
    def control_names(self) -> tuple:
        return tuple(ch.name for ch in self.channels)

    @property
    def columns(self) -> tuple:
        """Column of ``u`` (width :data:`WIDTH`) of each channel."""
        return tuple(ch.column for ch in self.channels)

    def has(self, channel: Channel) -> bool:
        return channel in self.channels

    def flags(self) -> dict:
        """Values of the on/off parameter fields of every declared channel."""
        return {ch.flag: float(ch in self.channels) for ch in CHANNELS}

    def bounds(self, params) -> np.ndarray:
        """Largest ``|u|`` per column (control units for ``params``); inf for a column
        the configuration does not read."""
        b = np.full(WIDTH, np.inf)
        for ch in self.channels:
            b[ch.column] = ch.bound_in_units(params)
        return b

    def control_array(self, N: int) -> np.ndarray:
        """Zero controls ``(N, WIDTH)``."""
        return np.zeros((int(N), WIDTH))

    def pack(self, commands) -> np.ndarray:
        """``(N, n_u)`` commands (columns in the order of :attr:`channels`) into the
        ``(N, WIDTH)`` control array (other columns 0)."""
        c = np.asarray(commands, dtype=float)
        if c.ndim != 2 or c.shape[1] != self.n_u:
            raise ValueError(f"commands of {self.name!r} must have shape (N, {self.n_u}) "
                             f"({', '.join(self.control_names) or 'no channel'}), got "
                             f"{c.shape}")
        u = self.control_array(c.shape[0])
        u[:, list(self.columns)] = c
        return u

    def unpack(self, u) -> np.ndarray:
        """The ``(N, n_u)`` commands of this configuration's channels in ``u``."""
        u = np.asarray(u, dtype=float)
        if u.ndim != 2 or u.shape[1] != WIDTH:
            raise ValueError(f"u must have shape (N, {WIDTH}), got {u.shape}")
        return u[:, list(self.columns)]

    def check_controls(self, u, params, what: str = "controls") -> None:
        """ValueError if a command of ``u`` (N, WIDTH) is beyond its channel's bound."""
        for ch in self.channels:
            lim = ch.bound_in_units(params)
            col = np.abs(u[:, ch.column])
            i = int(np.argmax(col))
            if col[i] > lim:
                raise ValueError(
                    f"{what}[{i}, {ch.column}] = {u[i, ch.column]:g} ({ch.name} of "
                    f"{self.name!r}) is beyond the actuator's bound |{ch.symbol}| <= "
                    f"{ch.bound_text} ({lim:g} control units)")


#: speed-ratio limit stored for configurations without a differential (not read)
_NO_DIFF = 1.25
CONFIGURATIONS = {c.name: c for c in (
    Configuration("none", (), _NO_DIFF, "passive car"),
    Configuration("driver", (FRONT_STEER,), _NO_DIFF,
                  "the paper's ideal driver: front steering optimised, no rear actuator"),
    Configuration("ARS", (REAR_STEER,), _NO_DIFF, "active rear steering"),
    Configuration("TVD", (TORQUE_TRANSFER,), None,
                  "torque vectoring differential (speed-ratio limit k_tvd)"),
    Configuration("ALSD", (TORQUE_TRANSFER,), 1.0,
                  "active limited-slip differential: transfer to the slower wheel only"),
    Configuration("ARS+TVD", (REAR_STEER, TORQUE_TRANSFER), None, "rear steering and TVD"),
)}
_KEYS = {k.lower(): k for k in CONFIGURATIONS}


def normalise(actuators) -> str:
    """The declared name of a configuration (case and blanks ignored: "ars + tvd" ->
    "ARS+TVD"); ValueError naming the choices otherwise."""
    key = _KEYS.get(str(actuators).lower().replace(" ", "")) \
        if isinstance(actuators, str) else None
    if key is None:
        raise ValueError(f"actuators must be one of {list(CONFIGURATIONS)}, got {actuators!r}")
    return key


def configuration(actuators) -> Configuration:
    """The :class:`Configuration` of ``actuators`` (a name, see :func:`normalise`, or a
    Configuration)."""
    if isinstance(actuators, Configuration):
        return actuators
    return CONFIGURATIONS[normalise(actuators)]


# ---- tables read by the numba models (compile-time constants) -----------------------
_LAGGED = tuple(ch for ch in CHANNELS if ch.lag is not None)
_STEER = tuple(ch for ch in CHANNELS if ch.lag is None)
#: lagged channels: states i0 + k (i0 the first actuator state of a model), the
#: parameter indices of flag, scale and time constant, and the control column
N_LAG = len(_LAGGED)
LAG_FLAG = tuple(L.VEHICLE.index(ch.flag) for ch in _LAGGED)
LAG_SCALE = tuple(L.VEHICLE.index(ch.scale) for ch in _LAGGED)
LAG_TAU = tuple(L.VEHICLE.index(ch.lag) for ch in _LAGGED)
LAG_COLUMN = tuple(ch.column for ch in _LAGGED)
#: channels added to the front road-wheel angle
N_STEER = len(_STEER)
STEER_FLAG = tuple(L.VEHICLE.index(ch.flag) for ch in _STEER)
STEER_SCALE = tuple(L.VEHICLE.index(ch.scale) for ch in _STEER)
STEER_COLUMN = tuple(ch.column for ch in _STEER)

# the lagged states follow one another in both models, in declaration order
for _names, _i0 in ((L.STATE_NAMES, L.IDR), (L.STATE_NAMES_7, L.J_DR)):
    if tuple(_names[_i0:_i0 + N_LAG]) != tuple(ch.state for ch in _LAGGED):
        raise RuntimeError("the actuator states of the vehicle layout do not follow the "
                          "declared lagged channels")
