"""The Adams-order study of claim 7 (chapter 4, Secs. 4.6-4.7): every reported optimum is
converged, warm starts change nothing beyond the optimisation error, and the unbounded
orders stay unbounded."""

import numpy as np
import pytest

import bptt
from bptt import examples
from bptt.study.book import quadratic_hessian
from bptt.study.paper import runner

N_LQ = 24          # every order of both cost rules is defined from N = 22 on


@pytest.fixture(scope="module")
def cold():
    return runner.adams_order_accuracy(orders=range(1, 7), N_lq=N_LQ, N_pr=2 * N_LQ)


@pytest.fixture(scope="module")
def warm():
    return runner.adams_order_sweep((12, N_LQ), orders=(1, 2, 3, 4), rules=("adams",))[N_LQ]


def test_every_reported_lq_optimum_is_the_exact_discrete_one(cold):
    """The discrete LQ cost is quadratic in u: its minimiser solves H u = -g0 exactly (an
    independent reference); the reported error differs from that optimum's error by no more
    than the run's stated optimisation error."""
    lq = runner.lq_benchmark()
    J_star = examples.lq_continuous_optimum(lq)
    for rule in ("adams", "gregory"):
        a = cold[rule]["lq"]
        assert a["error"], rule
        for key, err in a["error"].items():
            assert a["status"][key] == "converged"
            d = bptt.discretize(lq, N_LQ, int(key), jacobian="analytic", cost_rule=rule)
            H, g0 = quadratic_hessian(d)
            assert np.linalg.eigvalsh(H)[0] > 0, (rule, key)
            J_N = d.cost(np.linalg.solve(H, -g0)[:, None])
            assert abs(err - abs(J_N - J_star)) <= 2 * a["opt_error"][key] + 1e-12 * J_N, (rule, key)


def test_reported_errors_exceed_their_optimisation_error(cold, warm):
    for res in (cold, warm):
        for rule in res:
            for key in ("lq", "parallel_reactions"):
                a = res[rule][key]
                for k, err in a["error"].items():
                    assert a["status"][k] == "converged"
                    assert err > runner.ORDER_MARGIN * a["opt_error"][k]
                shown = set(a["error"]) | {str(k) for k in a["unbounded"] + a["not_converged"]}
                assert shown == set(a["status"]), (rule, key)


def test_a_warm_start_gives_the_cold_optimum(cold, warm):
    """Started from the coarser grid's optimum, each order ends where a cold start ends,
    to the two runs' optimisation errors."""
    for key in ("lq", "parallel_reactions"):
        c, w = cold["adams"][key], warm["adams"][key]
        common = set(c["error"]) & set(w["error"])
        assert {"1", "2", "3"} <= common, key
        for k in common:
            tol = runner.ORDER_MARGIN * (c["opt_error"][k] + w["opt_error"][k]) + 1e-12
            assert abs(c["error"][k] - w["error"][k]) <= tol, (key, k)


def test_the_paper_rule_is_unbounded_for_k_from_4_on_lq_with_or_without_warm_start(cold, warm):
    lq = runner.lq_benchmark()
    for k in (4, 5, 6):                      # independent: the Hessian has a negative eigenvalue
        H, _ = quadratic_hessian(bptt.discretize(lq, N_LQ, k, jacobian="analytic"))
        assert np.linalg.eigvalsh(H)[0] < 0, k
    assert sorted(cold["adams"]["lq"]["unbounded"]) == [4, 5, 6]
    assert warm["adams"]["lq"]["unbounded"] == [4]
    assert not cold["gregory"]["lq"]["unbounded"]


def test_the_sweep_rejects_grids_that_do_not_nest():
    with pytest.raises(ValueError, match="N_lq"):
        runner.adams_order_sweep((16, 24))
    with pytest.raises(ValueError, match="pr_factor"):
        runner.adams_order_sweep((16,), pr_factor=0)


@pytest.fixture(scope="module")
def stored():
    """The stored sweep of chapter 4 (``python -m bptt.paper --adams-order-sweep``), its
    checksum verified by the store."""
    from pathlib import Path
    from bptt.study import store
    return store.read_json(Path(__file__).resolve().parent.parent / "results", runner.SWEEP_FILE)


def test_the_stored_sweep_is_consistent_with_itself(stored):
    """Every grid of the stored sweep lists every order once (an error, unbounded or not
    converged); every tabulated error is a converged optimum above ORDER_MARGIN (10) times
    its optimisation error; the paper's rule is unbounded for k >= 4 on both problems."""
    assert runner.ORDER_MARGIN >= 10
    Ns = stored["N_lq"]
    assert sorted(int(n) for n in stored["sweep"]) == Ns and len(Ns) >= 2
    orders = {str(k) for k in stored["orders"]}
    for N in Ns:
        res = stored["sweep"][str(N)]
        assert sorted(res) == sorted(stored["rules"]) and "adams" in res
        for rule in res:
            for key, n_steps in (("lq", N), ("parallel_reactions", stored["pr_factor"] * N)):
                a = res[rule][key]
                assert a["tau"] == pytest.approx(1.0 / n_steps, rel=1e-12), (N, rule, key)
                listed = list(a["error"]) + [str(k) for k in a["unbounded"] + a["not_converged"]]
                assert sorted(listed) == sorted(orders) == sorted(a["status"]), (N, rule, key)
                for k, err in a["error"].items():
                    assert a["status"][k] == "converged", (N, rule, key, k)
                    assert np.isfinite(err) and err > runner.ORDER_MARGIN * a["opt_error"][k], \
                        (N, rule, key, k)
        for key in ("lq", "parallel_reactions"):
            assert {4, 5, 6} <= set(res["adams"][key]["unbounded"]), (N, key)


def test_the_stored_lq_errors_are_those_of_the_exact_discrete_optima(stored):
    """On the finest and coarsest stored grids, each tabulated LQ error against the exact
    discrete optimum (H u = -g0, an independent reference), to twice the stated
    optimisation error."""
    lq = runner.lq_benchmark()
    J_star = examples.lq_continuous_optimum(lq)
    for N in (stored["N_lq"][0], stored["N_lq"][-1]):
        for rule, res in stored["sweep"][str(N)].items():
            a = res["lq"]
            for key, err in a["error"].items():
                d = bptt.discretize(lq, N, int(key), jacobian="analytic", cost_rule=rule)
                H, g0 = quadratic_hessian(d)
                J_N = d.cost(np.linalg.solve(H, -g0)[:, None])
                assert abs(err - abs(J_N - J_star)) <= 2 * a["opt_error"][key] + 1e-12 * J_N, \
                    (N, rule, key)
