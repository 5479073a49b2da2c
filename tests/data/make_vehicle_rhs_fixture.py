"""Record rhs10/rhs7 values of the committed model into vehicle_rhs_fixture.npz.

The committed fixture was recorded from the model of commit 869ac58 (before the
exact Jacobians).  Run once (``python tests/data/make_vehicle_rhs_fixture.py``) from the model the
stored results were computed with; ``tests/test_vehicle_jacobian.py`` then checks
that the right-hand sides stay the same to rounding.  The parameter arrays are not
stored: the test rebuilds them from (configuration, mu, tyre set, variant), so a
change of the packing layout does not invalidate the fixture.
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from test_vehicle_jacobian import CASES, case_params, sample_points

from bptt.vehicle import rhs7, rhs10


def main():
    rng = np.random.default_rng(20110101)
    rec = {k: [] for k in ("case", "x10", "u", "t", "f10", "f7")}
    for c in range(len(CASES)):
        p = case_params(c)
        X10, X7, U, T = sample_points(rng, 3, p)
        for i in range(len(T)):
            rec["case"].append(c)
            rec["x10"].append(X10[i])
            rec["u"].append(U[i])
            rec["t"].append(T[i])
            rec["f10"].append(rhs10(X10[i], U[i], T[i], p))
            rec["f7"].append(rhs7(X7[i], U[i], T[i], p))
    out = os.path.join(os.path.dirname(__file__), "vehicle_rhs_fixture.npz")
    np.savez_compressed(out, **{k: np.array(v) for k, v in rec.items()})
    print(out, len(rec["t"]), "points")


if __name__ == "__main__":
    main()
