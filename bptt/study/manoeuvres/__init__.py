"""Manoeuvres: what the car is asked to do (reference, costs, constraints, exit conditions).

- :mod:`~bptt.study.manoeuvres.base`: the protocol, :class:`Manoeuvre`, which turns a
  manoeuvre's pieces into a :class:`bptt.Problem`;
- :mod:`~bptt.study.manoeuvres.lane_change`: the paper's double lane change,
  eqs. (40)-(45), and :func:`~bptt.study.manoeuvres.lane_change.vehicle_problem`.

A new manoeuvre is one module here with one :class:`Manoeuvre` subclass, and a row of
:data:`bptt.study.case.CASES` that names it (``Case(..., manoeuvre=...)``).
"""

from . import base, lane_change
from .base import Manoeuvre
from .lane_change import *  # noqa: F401,F403  (the lane change's public names)
from .lane_change import __all__ as _lane_change_all

__all__ = ["base", "lane_change", "Manoeuvre", *_lane_change_all]
