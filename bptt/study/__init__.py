"""The study layer: everything built on the method (:mod:`bptt`) and the car
(:mod:`bptt.vehicle`) to reproduce the paper and go beyond it. Neither of those
imports anything from here.

- :mod:`~bptt.study.case`: one case model (:class:`~bptt.study.case.Case`, the table
  :data:`~bptt.study.case.CASES`), and how a case becomes a discrete problem;
- :mod:`~bptt.study.manoeuvres`: what the car is asked to do (the double lane change,
  eqs. (40)-(45));
- :mod:`~bptt.study.store`: the results on disk (versioned schema, atomic writes);
- :mod:`~bptt.study.paper`: Sec. V reproduced (``python -m bptt.paper``): runner,
  claims, figures, best known costs, the vehicle benchmarks;
- :mod:`~bptt.study.compare`: comparisons with other tools (chapter 8, CasADi);
- :mod:`~bptt.study.future`: the paper's future work on the car (chapter 9: minimum
  time through the corridor, ``python -m bptt.study.future``);
- :mod:`~bptt.study.book`: finite-difference references and helpers of the chapters;
- :mod:`~bptt.study.bench`: speed benchmarks (``python -m bptt.bench``).

Subpackages load on first use (``bptt.study.paper`` imports matplotlib only to draw).
"""

import importlib

_SUBMODULES = ("case", "manoeuvres", "store", "paper", "compare", "future", "book", "bench")
#: names of the design-space study, loaded from :mod:`bptt.study.map` on first use
_MAP_NAMES = ("load", "run_grid")

__all__ = [*_SUBMODULES, *_MAP_NAMES]


def __getattr__(name):
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    if name in _MAP_NAMES:
        return getattr(importlib.import_module(".map", __name__), name)
    raise AttributeError(f"module 'bptt.study' has no attribute {name!r}")
