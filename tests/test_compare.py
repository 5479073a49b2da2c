"""bptt.study.compare.casadi: the chapter-8 code path with and without CasADi.

References: the textbook discrete Riccati recursion for the Euler LQ optimum
(tests/test_ilqr.py), and CasADi's own evaluation of the same Euler sums.
"""
import sys

import numpy as np
import pytest

from bptt.study.compare import casadi as C
from bptt import discretize
from conftest import make_lq
from test_ilqr import _riccati_controls

N = 60
needs_casadi = pytest.mark.skipif(not C.have_casadi(), reason="CasADi not installed (extra [compare])")


def _lq_optimum(n):
    pr = make_lq()                      # the tests' LQ problem, which compare_casadi restates
    d = discretize(pr, n, order=1)
    return d.cost(_riccati_controls(pr, n))


def test_without_casadi_bptt_rows_and_missing_ipopt(monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)      # import casadi -> ImportError
    assert not C.have_casadi()
    st = C.study("lq", N, bptt_methods=("ilqr", "l-bfgs-b"), max_iter=300)
    assert st["J0_casadi"] is None and st["setup"] == {}
    assert st["missing"] == [f"IPOPT {s}" for s in C.IPOPT_ALL]
    rows = {r["method"]: r for r in C.table_rows(st)}
    assert set(rows) == {"bptt iLQR", "bptt L-BFGS-B"} | set(st["missing"])
    J = _lq_optimum(N)
    il = rows["bptt iLQR"]
    assert abs(il["final_cost"] - J) <= 1e-10 * abs(J)     # one Newton step is exact
    assert il[1e-6][0] == 1 and il[1e-3][0] == 1
    lb = rows["bptt L-BFGS-B"]
    assert lb[1e-6][0] is not None and lb[1e-6][0] > 1    # stopped at 1e-6 of the best
    assert abs(lb["final_cost"] - J) <= 1e-6 * abs(J)
    for lab in st["missing"]:
        assert rows[lab]["missing"]
    md = C.markdown_table(C.table_rows(st))
    assert md.count("CasADi not installed") == 4
    assert md.count("\n") == 2 + 6 - 1                    # header, rule, six rows


@needs_casadi
@pytest.mark.parametrize("name", sorted(C.PROBLEMS))
def test_costs_agree_at_the_initial_guess(name):
    J_ca, J_b, rel = C.check_costs(name, N)
    assert np.isfinite(J_b) and rel <= 1e-15             # round-off: a few ulps at most


@needs_casadi
def test_ipopt_reaches_the_riccati_optimum():
    st = C.study("lq", N, ipopt=("multiple:exact", "single:limited-memory"),
                 bptt_methods=("ilqr",))
    J = _lq_optimum(N)
    assert st["missing"] == [] and st["J0_casadi"] == pytest.approx(st["J0"], rel=1e-15)
    for row in C.table_rows(st):
        assert abs(row["final_cost"] - J) <= 1e-8 * abs(J), row["method"]
    assert abs(st["J_best"] - J) <= 1e-10 * abs(J)
