"""bptt: a conjugate-gradient BPTT-like optimal control solver (Kasać et al., IEEE TCST 2011)."""
from .problem import Problem
from .discrete import Discretization, NonFiniteError, discretize
from .adams import adams_bashforth_coefficients, adams_bashforth_fractions
__all__ = ["Problem", "discretize", "Discretization", "NonFiniteError",
           "adams_bashforth_coefficients", "adams_bashforth_fractions"]
