"""bptt: a conjugate-gradient BPTT-like optimal control solver.

A teaching implementation of J. Kasać, J. Deur, B. Novaković, I. Kolmanovsky and
F. Assadian, "A Conjugate Gradient-Based BPTT-Like Optimal Control Algorithm With
Vehicle Dynamics Control Application", IEEE Trans. Control Syst. Technol. 19(6), 2011.

Public API
----------
Problem
    A Bolza problem with penalty functions, eqs. (1)–(13).
discretize(problem, N, order=1, jacobian="forward", cost_rule="adams") -> Discretization
    Adams–Bashforth discretisation (RK4 start-up), eq. (15); ``simulate``,
    ``cost`` and the exact BPTT ``gradient`` (adjoint or the paper's recursion);
    ``cost_rule="gregory"`` integrates the running cost with non-negative weights.
minimize(disc, u0, method="dai-yuan", step="supersab", ...) -> OptimizeResult
    Gradient descent, SuperSAB and nonlinear conjugate gradients, eqs. (21), (37)–(39).
free_final_time(problem, T_bounds, T0) -> Problem
    The time-scaled problem (``t = T s``) with the final time ``T`` as its last
    parameter, for minimum-time problems (beyond the paper: its future work);
    ``Discretization.param_gradient`` and ``minimize(..., design=...)`` give the
    gradient and the joint optimisation of controls and parameters.
adams_bashforth_coefficients(k)
    The coefficients ``a_j^(k)`` of eq. (15), derived exactly.
Status
    How a run ended (``"converged"``, ``"max_iter"``, ``"callback"``, ``"diverged"``,
    ``"non_finite"``, ``"no_progress"``), shared by every method; ``OptimizeResult.status``.
Trajectory, NonFiniteError, ParamLayout
    One forward pass; the error for NaN/inf; named fields of a parameter array.

Subpackages (imported on first use): ``bptt.vehicle`` (the 10-DOF vehicle of
Sec. V.A), ``bptt.study`` (the study layer: the paper's Sec. V and
studies beyond it), ``bptt.examples``
(benchmark problems with known optima); modules ``bptt.directions`` and
``bptt.steps`` hold the optimiser's parts; ``bptt.controls`` holds controls over blocks
of steps (``HeldControls``, ``coarse_to_fine``, beyond the paper); ``bptt.design``
(``JointDesign``, behind ``minimize(..., design=...)``) and ``bptt.feedback``
(``closed_loop``, ``Scenarios``: feedback gains over scenario sets) build on
``Discretization.param_gradient``, the paper's future work.
"""
from .adams import adams_bashforth_coefficients, adams_bashforth_fractions
from .discrete import Discretization, NonFiniteError, Trajectory, discretize
from .freetime import free_final_time
from .optimize import minimize
from .result import OptimizeResult
from .status import Status
from .layout import ParamLayout
from .problem import Problem

__all__ = ["Problem", "discretize", "Discretization", "minimize", "OptimizeResult", "Status",
           "NonFiniteError", "Trajectory", "ParamLayout", "adams_bashforth_coefficients",
           "adams_bashforth_fractions", "free_final_time"]
__version__ = "0.1.0"


def __getattr__(name):
    # heavy subpackages load lazily so that `import bptt` stays fast
    if name in ("vehicle", "examples", "gradient", "directions", "steps", "layout",
                "ilqr", "lbfgsb", "controls", "design", "feedback"):
        import importlib
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'bptt' has no attribute {name!r}")
