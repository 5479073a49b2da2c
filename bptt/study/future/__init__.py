"""Studies beyond the paper: its stated future work (minimum time, co-design, feedback tuning).

- :mod:`~bptt.study.future.minimum_time`: minimum time through the corridor of eq. (44)
  per actuator configuration (:func:`bptt.free_final_time` with ``minimize(...,
  design=[T index])``), checked against a bisection over fixed-``T`` solves;
- :mod:`~bptt.study.future.codesign`: the anti-roll bars optimised jointly with the
  controls for the Fig. 2 task, against the nominal and the sequential design, checked by
  an outer optimisation over the bars (``--studies codesign``: ``future_codesign.json``
  and ``.npz``);
- :mod:`~bptt.study.future.tuning`: a yaw-rate / side-slip feedback law for ARS and TVD,
  its gains tuned over a scenario set (:class:`bptt.feedback.Scenarios`), against the
  open-loop optimum, the linear-quadratic design and the passive car
  (``--studies tuning``: ``future_tuning.json`` and ``.npz``);
- ``python -m bptt.study.future --out results [--studies ...]`` runs the studies (default:
  all) and stores each one's files through its own commit, keeping the others'
  (minimum time: ``future.json`` and ``future_trajectories.npz``; :mod:`bptt.study.store`).
"""

from . import codesign, minimum_time, tuning

__all__ = ["codesign", "minimum_time", "tuning"]
