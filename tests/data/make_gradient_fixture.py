"""Record gradient_fixture.npz: gradients of the serial column-by-column adjoint.

Recorded at commit 97c119f (the last serial sweep, before the Jacobians were
evaluated in parallel over the time steps), on one machine; tests/test_parallel.py
checks that every later kernel gives these numbers for the finite-difference
modes and for ``jacobian="analytic"`` without derivative callables of the
running cost, to the rounding of the machine it runs on (other CPUs round the
function values differently, and a difference quotient amplifies that), and
bitwise between thread counts. Rerun only to record a deliberate change of
those numbers:

    python tests/data/make_gradient_fixture.py
"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import bptt  # noqa: E402
from bptt import examples  # noqa: E402
from conftest import make_nonlinear, nl_jacobian, test_control  # noqa: E402

N_NL, N_OSC = 40, 300


def cases():
    """name -> (discretization, control): the fixture's cases (shared with the test)."""
    out = {}
    for k in (1, 2, 3, 4):
        for jac in ("forward", "central", "analytic"):
            d = bptt.discretize(make_nonlinear(dynamics_jacobian=nl_jacobian), N_NL, order=k,
                                jacobian=jac)
            out[f"nonlinear_k{k}_{jac}"] = d, test_control(N_NL, seed=7 + k)
    osc = examples.oscillator_chain()
    for k in (1, 3):
        u = 0.1 * np.random.default_rng(1).standard_normal((N_OSC, 2))
        out[f"oscillator_k{k}_forward"] = bptt.discretize(osc, N_OSC, order=k), u
    return out


def record(d, u):
    J, G = d.value_and_gradient(u)
    return {"G": G, "lam": d.costate(u)}


if __name__ == "__main__":
    data = {}
    for name, (d, u) in cases().items():
        for key, val in record(d, u).items():
            data[f"{name}/{key}"] = val
    np.savez_compressed(os.path.join(HERE, "gradient_fixture.npz"), **data)
    print(f"wrote {len(data)} arrays")
