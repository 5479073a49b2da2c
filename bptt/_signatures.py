"""Numba signatures of the user callables and the package's defaults for absent ones.

The kernels in :mod:`bptt._kernels` take the user's functions as numba
first-class function values of these fixed types. Because the kernel types no
longer depend on *which* function is passed, the kernels are compiled once and
found again in numba's on-disk cache by every later process.
"""

import numpy as np
from numba import njit, types
from numba.types import float64, int64

VEC = float64[::1]
MAT = float64[:, ::1]

#: phi(x, u, t, p) -> dx/dt ; g(...) and h(...) have the same shape of signature
VECTOR_FN = types.FunctionType(VEC(VEC, VEC, float64, VEC))
#: F0(x, u, t, p) -> float
SCALAR_FN = types.FunctionType(float64(VEC, VEC, float64, VEC))
#: Phi0(x, p) -> float
TERMINAL_FN = types.FunctionType(float64(VEC, VEC))
#: b(x, p) -> array
FINAL_FN = types.FunctionType(VEC(VEC, VEC))
#: analytic Jacobian of phi: (x, u, t, p) -> [d phi/dx, d phi/du], shape (n, n + m)
JACOBIAN_FN = types.FunctionType(MAT(VEC, VEC, float64, VEC))

__all__ = ["VEC", "MAT", "VECTOR_FN", "SCALAR_FN", "TERMINAL_FN", "FINAL_FN",
           "JACOBIAN_FN", "float64", "int64"]


@njit(cache=True)
def no_running_cost(x, u, t, p):
    return 0.0


@njit(cache=True)
def no_terminal_cost(x, p):
    return 0.0


@njit(cache=True)
def no_constraint(x, u, t, p):
    return np.empty(0)


@njit(cache=True)
def no_final(x, p):
    return np.empty(0)


@njit(cache=True)
def no_jacobian(x, u, t, p):
    return np.empty((0, 0))
