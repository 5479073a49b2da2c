"""Studies beyond the paper: its stated future work (minimum time, co-design).

- :mod:`~bptt.study.future.minimum_time`: minimum time through the corridor of eq. (44)
  per actuator configuration (:func:`bptt.free_final_time` with ``minimize(...,
  design=[T index])``), checked against a bisection over fixed-``T`` solves;
- ``python -m bptt.study.future --out results`` runs the studies and stores
  ``future.json`` and ``future_trajectories.npz`` (:mod:`bptt.study.store`).
"""

from . import minimum_time

__all__ = ["minimum_time"]
