"""Sec. V of the paper reproduced: the vehicle example, apart from the method.

- :mod:`~bptt.study.paper.runner`: runs the seven cases of :data:`bptt.study.case.CASES`
  twice (``python -m bptt.paper``) and stores ``results/`` (:mod:`bptt.study.store`);
- :mod:`~bptt.study.paper.claims`: figures of merit and the claims of Sec. V.C;
- :mod:`~bptt.study.paper.figures`: Figs. 1-8 from the stored records;
- :mod:`~bptt.study.paper.best`: the best cost known per case, speed and formulation
  studies (``python -m bptt.study.paper.best``);
- :mod:`~bptt.study.paper.claim_runs`: the runs behind claims 8–11 and Fig. 7 with the exit
  conditions (``python -m bptt.study.paper.claim_runs``);
- :mod:`~bptt.study.paper.bench`: benchmarks on the paper's vehicle problem.

The manoeuvre (eqs. (40)-(45)) is :mod:`bptt.study.manoeuvres`, the case model
:mod:`bptt.study.case`; both are re-exported here for the chapters.
"""

from .. import case, manoeuvres
from ..case import CASES, Setting, build, passive, record
from ..manoeuvres import DoubleLaneChange, vehicle_problem
from . import claims, figures, runner
from .claims import claims as judge_claims
from .claims import corridor_metrics, metrics
from .runner import adams_order_accuracy, load, run, run_case

__all__ = ["case", "claims", "figures", "manoeuvres", "runner", "CASES", "Setting", "build",
           "passive", "record", "judge_claims", "corridor_metrics", "metrics",
           "DoubleLaneChange", "vehicle_problem", "adams_order_accuracy", "load", "run",
           "run_case"]
