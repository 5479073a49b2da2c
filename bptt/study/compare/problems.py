"""Data of the problems that more than one comparison states (CasADi, Crocoddyl)."""

import numpy as np

__all__ = ["LQ5"]

#: a 5-state, 2-control LQ problem (eq. (1) with a linear plant), the Riccati solvers'
#: one-Newton-step case: dx/dt = A x + B u, F0 = x'Qx + u'Ru, Phi0 = x'Sx
LQ5 = {"A": [[0.0, 1.0, 0.0, 0.0, 0.0], [-2.0, -0.3, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0],
             [1.0, 0.0, -3.0, -0.2, 0.5], [0.0, 0.0, 0.0, -0.5, -1.0]],
       "B": [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.5, 0.5]],
       "Q": np.diag([1.0, 0.1, 1.0, 0.1, 0.5]), "R": np.diag([0.05, 0.1]),
       "S": np.diag([2.0, 0.5, 2.0, 0.5, 1.0]), "x0": [1.0, -0.5, 0.5, 0.0, -1.0], "tf": 2.0}
