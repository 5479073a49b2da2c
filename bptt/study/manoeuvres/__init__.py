"""Manoeuvres: what the car is asked to do (reference, costs, constraints, exit conditions).

- :mod:`~bptt.study.manoeuvres.lane_change`: the paper's double lane change,
  eqs. (40)-(45), and :func:`~bptt.study.manoeuvres.lane_change.vehicle_problem`.
"""

from . import lane_change
from .lane_change import *  # noqa: F401,F403  (the lane change's public names)
from .lane_change import __all__ as _lane_change_all

__all__ = ["lane_change", *_lane_change_all]
