"""The reproduction of Sec. V: the paper's vehicle example, apart from the method.

- :mod:`~bptt.reproduce.manoeuvres`: double-lane-change reference (41)–(42),
  tracking and roll costs (40), (43), corridor (44), exit conditions (45),
  and :func:`~bptt.reproduce.manoeuvres.vehicle_problem`;
- :mod:`~bptt.reproduce.cases`: the seven optimisations behind Figs. 1–7 and
  how each is built;
- :mod:`~bptt.reproduce.runner`: runs them (``python -m bptt.paper``) and
  stores ``results/``;
- :mod:`~bptt.reproduce.claims`: figures of merit and the claims of Sec. V.C;
- :mod:`~bptt.reproduce.figures`: Figs. 1–8 from the stored records.

The method (``bptt.Problem``, ``discretize``, ``minimize``) knows nothing of
this package; this package uses only the public API of the method and of
:mod:`bptt.vehicle`.
"""

from . import cases, claims, figures, manoeuvres, runner
from .cases import CASES, Setting, build, passive, record
from .claims import claims as judge_claims
from .claims import corridor_metrics, metrics
from .manoeuvres import DoubleLaneChange, vehicle_problem
from .runner import adams_order_accuracy, load, run, run_case

__all__ = ["cases", "claims", "figures", "manoeuvres", "runner", "CASES", "Setting", "build",
           "passive", "record", "judge_claims", "corridor_metrics", "metrics",
           "DoubleLaneChange", "vehicle_problem", "adams_order_accuracy", "load", "run",
           "run_case"]
