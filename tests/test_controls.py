"""Controls held over blocks of steps and coarse-to-fine runs (bptt.controls)."""
import numpy as np
import pytest

import bptt
from bptt.study.book import fd_gradient, quadratic_hessian
from bptt.controls import HeldControls, coarse_to_fine
from conftest import make_lq, test_control


@pytest.mark.parametrize("hold", (1, 3, 7))
def test_gradient_matches_central_differences(nonlinear, hold):
    d = bptt.discretize(nonlinear, 30, order=2, jacobian="central")
    P = HeldControls(d, hold)
    w = P.restrict(test_control(30))
    assert w.shape == (-(-30 // hold), d.n_u)
    g, gf = P.gradient(w), fd_gradient(P.cost, w)
    assert np.max(np.abs(g - gf)) <= 1e-6 * np.max(np.abs(gf))


def test_expand_and_restrict():
    d = bptt.discretize(make_lq(), 10, jacobian="analytic")
    P = HeldControls(d, 4)                       # blocks of 4, 4 and 2 steps
    w = np.array([[1.0], [2.0], [3.0]])
    np.testing.assert_array_equal(P.expand(w)[:, 0], [1, 1, 1, 1, 2, 2, 2, 2, 3, 3])
    np.testing.assert_array_equal(P.restrict(P.expand(w)), w)   # restrict inverts expand
    u = np.arange(10.0)[:, None]
    np.testing.assert_allclose(P.restrict(u)[:, 0], [1.5, 5.5, 8.5])
    assert P.cost(w) == d.cost(P.expand(w))


def test_held_lq_optimum_is_the_projected_quadratic():
    # J(P w) is quadratic with Hessian P^T H P: its minimiser solves P^T H P w = -P^T g0
    d = bptt.discretize(make_lq(), 40, jacobian="analytic")
    H, g0 = quadratic_hessian(d)
    Pm = np.repeat(np.eye(8), 5, axis=0)
    w_star = np.linalg.solve(Pm.T @ H @ Pm, -Pm.T @ g0)
    P = HeldControls(d, 5)
    r = bptt.minimize(P, np.zeros((8, 1)), method="l-bfgs-b", max_iter=200)
    np.testing.assert_allclose(r.u[:, 0], w_star, rtol=1e-6, atol=1e-8)
    r_dy = bptt.minimize(P, np.zeros((8, 1)), max_iter=300)
    assert abs(r_dy.cost - P.cost(w_star)) <= 1e-9 * P.cost(w_star)
    # coarser grids cannot do better than the full one
    assert P.cost(w_star) >= bptt.minimize(d, np.zeros((40, 1)), method="l-bfgs-b").cost


def test_coarse_to_fine_reaches_the_full_optimum():
    d = bptt.discretize(make_lq(), 64, jacobian="analytic")
    full = bptt.minimize(d, np.zeros((64, 1)), method="l-bfgs-b", max_iter=300)
    r, stages = coarse_to_fine(d, np.zeros((64, 1)), holds=(8, 2, 1), max_iter=300)
    assert [s.u.shape[0] for s in stages] == [8, 32, 64]
    assert [s.cost for s in stages] == sorted((s.cost for s in stages), reverse=True)
    assert abs(r.cost - full.cost) <= 1e-9 * full.cost
    assert r.u.shape == (64, 1) and r.n_iter == sum(s.n_iter for s in stages)
    h = r.history
    assert h["cost"].size == 1 + sum(s.history["cost"].size - 1 for s in stages)
    assert np.all(np.diff(h["time"]) >= 0)


def test_bad_input_rejected(nonlinear):
    d = bptt.discretize(nonlinear, 20, jacobian="central")
    with pytest.raises(ValueError, match="hold must be an integer from 1 to N = 20"):
        HeldControls(d, 0)
    with pytest.raises(TypeError, match="disc must be a bptt.Discretization"):
        HeldControls("disc", 2)
    P = HeldControls(d, 4)
    with pytest.raises(ValueError, match=r"w must have shape \(blocks, n_u\) = \(5, "):
        P.cost(np.zeros((20, d.n_u)))
    with pytest.raises(ValueError, match="holds must be integers from 1 to N = 20 ending with 1"):
        coarse_to_fine(d, np.zeros((20, d.n_u)), holds=(4, 2))
    with pytest.raises(TypeError, match="disc must be a bptt.Discretization"):
        bptt.minimize(P, np.zeros((5, d.n_u)), method="ilqr")


def test_optimize_does_not_import_controls():
    """minimize accepts HeldControls by its interface, so optimize needs no import of controls
    (controls imports minimize: one direction only)."""
    import ast
    import pathlib
    src = pathlib.Path(bptt.__file__).with_name("optimize.py").read_text()
    imported = {n.module or a.name for n in ast.walk(ast.parse(src))
                if isinstance(n, ast.ImportFrom) for a in n.names}
    assert "ilqr" in imported and "controls" not in imported and "bptt.controls" not in imported
