"""The paper's matrix recursion for the BPTT gradient, eqs. (22)–(35).

Kept deliberately close to the text, for teaching and as an independent check
of the fast adjoint: it forms the dense extended
Jacobians ``X~(i)`` (``nk x nk``) of eq. (33) and multiplies them, eq. (30),
at a cost of ``O((nk)^3 N)``. The paper covers the Adams steps; the RK4
start-up steps are handled here by forward sensitivities
``dx(r)/du(j)`` through all four RK4 stages, mapped into the extended state
at the hand-over ``i = k - 1``.
"""

from __future__ import annotations

import numpy as np

from .adams import extended_jacobians

__all__ = ["paper_gradient"]


def _rk4_step_jacobians(disc, tr, l):
    """``d x(l+1) / d x(l)`` and ``d x(l+1) / d u(l)`` of one RK4 start-up step (augmented)."""
    m, tau = disc.n_u, disc.tau
    na = disc.n_x + 1
    Z, Ks, Kc = disc.rk4_stages(tr, l)
    t = disc.t[l]
    I = np.eye(na)
    kx, ku = [], []
    offs = (0.0, 0.5 * tau, 0.5 * tau, tau)
    for s in range(4):
        A, B = disc.point_jacobian(Z[s], tr.u[l], t + offs[s], Ks[s], Kc[s])
        if s == 0:
            zx, zu = I, np.zeros((na, m))
        else:
            zx = I + offs[s] * kx[-1]
            zu = offs[s] * ku[-1]
        kx.append(A @ zx)
        ku.append(A @ zu + B)
    w = np.array([1.0, 2.0, 2.0, 1.0]) * tau / 6.0
    Px = I + sum(wi * M for wi, M in zip(w, kx))
    Pu = sum(wi * M for wi, M in zip(w, ku))
    return Px, Pu


def paper_gradient(disc, u) -> np.ndarray:
    """``dJ/du(i)`` by eqs. (28)–(32) with the extended Jacobians (33)–(35)."""
    if disc.cost_rule != "adams":
        raise ValueError('the recursion (28)-(32) integrates the cost state by eq. (15); this '
                         f'discretisation has cost_rule={disc.cost_rule!r}: use '
                         'gradient(u, method="adjoint")')
    tr = disc.trajectory(u)
    N, n, m, k, tau = disc.N, disc.n_x, disc.n_u, disc.order, disc.tau
    a = disc.coefficients
    na = n + 1
    # eq. (35): J_x~(N) = [dPhi/dx(N), 1, 0, ..., 0]
    JxN = np.zeros(na * k)
    JxN[:n] = disc.terminal_gradient(tr.x[N])
    JxN[n] = 1.0

    basic = {}

    def basic_jac(i):
        if i not in basic:
            basic[i] = disc.point_jacobian(tr.x[i], tr.u[i], disc.t[i], tr.f[i], tr.fc[i])
        return basic[i]

    G = np.empty((N, m))
    D = np.eye(na * k)                           # eq. (32): D(N-1) = I
    for i in range(N - 1, k - 2, -1):
        X, U = basic_jac(i)
        Xt, Ut = extended_jacobians(X, U, tau, k)
        G[i] = (D @ Ut).T @ JxN                  # eqs. (28), (29), (31)
        D = D @ Xt                               # eq. (30)
    if k == 1:
        return G
    # D is now d x~(N) / d x~(k-1). Start-up: forward sensitivities.
    steps = [_rk4_step_jacobians(disc, tr, l) for l in range(k - 1)]
    for j in range(k - 1):
        S = [np.zeros((na, m)) for _ in range(k)]     # S[r] = d x(r) / d u(j)
        S[j + 1] = steps[j][1]
        for r in range(j + 1, k - 1):
            S[r + 1] = steps[r][0] @ S[r]
        dF = []                                      # d f(r) / d u(j), r = 0..k-2
        for r in range(k - 1):
            X, U = basic_jac(r)
            dF.append(X @ S[r] + (U if r == j else 0.0))
        dxt = np.zeros((na * k, m))
        dxt[:na] = S[k - 1]
        for q in range(2, k + 1):
            blk = np.zeros((na, m))
            for l in range(q, k + 1):
                blk += a[l - 1] * dF[k - l + q - 2]
            dxt[(q - 1) * na:q * na] = tau * blk
        G[j] = (D @ dxt).T @ JxN
    return G
