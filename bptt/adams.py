"""Adams–Bashforth coefficients and the extended state-space form (Sec. II.C).

The explicit k-step Adams–Bashforth formula, eq. (15),

    x(i+1) = x(i) + tau * sum_{j=1..k} a_j^(k) f(i-j+1),

integrates the Lagrange polynomial through the k most recent slopes over one
step. The coefficients are *derived* here with exact rational arithmetic
rather than typed in, so that any order can be checked against the classical
table (Hairer, Nørsett & Wanner, *Solving ODEs I*, Sec. III.1).
"""

from __future__ import annotations

from fractions import Fraction
from functools import lru_cache

import numpy as np

MAX_ORDER = 6


def _poly_mul(p: list[Fraction], q: list[Fraction]) -> list[Fraction]:
    out = [Fraction(0)] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        for j, b in enumerate(q):
            out[i + j] += a * b
    return out


@lru_cache(maxsize=None)
def adams_bashforth_fractions(k: int) -> tuple[Fraction, ...]:
    """Exact coefficients ``(a_1^(k), ..., a_k^(k))`` of eq. (15).

    With the step scaled to ``s in [0, 1]`` and slope ``f(i-j+1)`` sitting at
    ``s = 1 - j``, ``a_j = int_0^1 L_j(s) ds`` where ``L_j`` is the Lagrange
    basis polynomial of that node.

    >>> adams_bashforth_fractions(2)
    (Fraction(3, 2), Fraction(-1, 2))
    """
    k = check_order(k)
    nodes = [Fraction(1 - j) for j in range(1, k + 1)]
    coeffs = []
    for j, sj in enumerate(nodes):
        poly = [Fraction(1)]
        denom = Fraction(1)
        for m, sm in enumerate(nodes):
            if m != j:
                poly = _poly_mul(poly, [-sm, Fraction(1)])  # (s - s_m)
                denom *= sj - sm
        integral = sum(c / (p + 1) for p, c in enumerate(poly))
        coeffs.append(integral / denom)
    return tuple(coeffs)


def adams_bashforth_coefficients(k: int) -> np.ndarray:
    """Coefficients ``a_j^(k)``, ``j = 1..k``, of eq. (15) as float64."""
    return np.array([float(c) for c in adams_bashforth_fractions(k)])


def check_order(k) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise TypeError(f"order must be an integer 1..{MAX_ORDER}, got {k!r}")
    k = int(k)
    if not 1 <= k <= MAX_ORDER:
        raise ValueError(f"order must be an integer 1..{MAX_ORDER}, got {k}")
    return k


def extended_state(xs: np.ndarray, fs: np.ndarray, i: int, tau: float, k: int) -> np.ndarray:
    """Extended state ``x~(i)`` of eq. (17)–(18), shape ``(n*k,)``.

    Block 1 is ``x(i)``; block ``q >= 2`` carries the weighted history
    ``tau * sum_{l=q..k} a_l f(i - l + q - 1)`` that the Adams step will still
    need.  ``xs``/``fs`` are the stored states and slopes (rows = time
    steps); valid for ``i >= k - 1``. At the hand-over from the RK4 start-up
    (``i = k - 1``) the RK4 slopes enter these blocks (chapter 2 checks the mapping).
    """
    a = adams_bashforth_coefficients(k)
    n = xs.shape[1]
    out = np.zeros(n * k)
    out[:n] = xs[i]
    for q in range(2, k + 1):
        blk = np.zeros(n)
        for l in range(q, k + 1):
            blk += a[l - 1] * fs[i - l + q - 1]
        out[(q - 1) * n:q * n] = tau * blk
    return out


def extended_step(xt: np.ndarray, f_i: np.ndarray, tau: float, k: int) -> np.ndarray:
    """One step of the extended map ``x~(i+1) = f~(x~(i), u(i))``, eq. (17).

    ``f_i`` is ``f(x_1(i), u(i))`` with ``x_1`` the first block of ``xt``.
    """
    a = adams_bashforth_coefficients(k)
    n = f_i.shape[0]
    out = np.empty_like(xt)
    for q in range(1, k + 1):
        nxt = xt[q * n:(q + 1) * n] if q < k else 0.0
        out[(q - 1) * n:q * n] = tau * a[q - 1] * f_i + nxt
    out[:n] += xt[:n]
    return out


def extended_jacobians(X: np.ndarray, U: np.ndarray, tau: float, k: int):
    """Dense extended Jacobians ``X~(i)``, ``U~(i)`` of eqs. (33)–(34).

    ``X`` (n x n) and ``U`` (n x m) are the basic Jacobians of ``f`` at step
    ``i``. Used by the teaching recursion (28)–(32); the fast adjoint never
    forms these ``nk x nk`` matrices.
    """
    a = adams_bashforth_coefficients(k)
    n, m = U.shape
    Xt = np.zeros((n * k, n * k))
    Ut = np.empty((n * k, m))
    for q in range(k):
        Xt[q * n:(q + 1) * n, :n] = tau * a[q] * X
        if q + 1 < k:
            Xt[q * n:(q + 1) * n, (q + 1) * n:(q + 2) * n] = np.eye(n)
        Ut[q * n:(q + 1) * n] = tau * a[q] * U
    Xt[:n, :n] += np.eye(n)
    return Xt, Ut


def tail_weights(k: int) -> tuple[Fraction, ...]:
    """Total weight, in units of tau, that eq. (15) gives the slopes ``f(N-1), f(N-2), ...``.

    The slope ``f(i)`` enters the steps ``i .. i+k-1``; near the end of the
    horizon only the first ``N - i`` of them exist, so ``f(N-q)`` carries the
    partial sum ``a_1 + ... + a_q`` (interior slopes carry the full sum 1).
    For ``k >= 4`` some partial sums are negative: the running cost
    (integrated as the state ``x_{n+1}``, eq. (11)) then *rewards* large
    penalties or control costs at those steps, and the discrete problem can
    be unbounded below.

    >>> [str(w) for w in tail_weights(4)]
    ['55/24', '-1/6', '11/8', '1']
    """
    a = adams_bashforth_fractions(k)
    return tuple(sum(a[:q], Fraction(0)) for q in range(1, k + 1))


# -- a non-negative quadrature for the cost state (beyond the paper) ----------------------

def _bernoulli(n: int) -> Fraction:
    """Bernoulli number ``B_n`` with ``B_1 = -1/2``."""
    B = [Fraction(1)]
    for m in range(1, n + 1):
        acc, binom = Fraction(0), 1
        for j in range(m):
            acc += binom * B[j]
            binom = binom * (m + 1 - j) // (j + 1)
        B.append(-acc / (m + 1))
    return B[n]


def _solve(M: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """Exact Gaussian elimination for a small non-singular system."""
    n = len(b)
    A = [row[:] + [b[i]] for i, row in enumerate(M)]
    for c in range(n):
        piv = next(r for r in range(c, n) if A[r][c] != 0)
        A[c], A[piv] = A[piv], A[c]
        for r in range(n):
            if r != c and A[r][c] != 0:
                f = A[r][c] / A[c][c]
                A[r] = [x - f * y for x, y in zip(A[r], A[c])]
    return [A[i][n] / A[i][i] for i in range(n)]


def _end_correction(k: int, nodes: list[int], rhs) -> list[Fraction]:
    """Minimum-norm corrections ``c`` with ``sum_j c_j s_j^q = rhs(q)``, ``q = 0..k-1``."""
    A = [[Fraction(s) ** q for s in nodes] for q in range(k)]
    AAt = [[sum(x * y for x, y in zip(A[i], A[j])) for j in range(k)] for i in range(k)]
    y = _solve(AAt, [rhs(q) for q in range(k)])
    return [sum(A[q][j] * y[q] for q in range(k)) for j in range(len(nodes))]


@lru_cache(maxsize=None)
def gregory_fractions(k: int) -> tuple[tuple[Fraction, ...], tuple[Fraction, ...]]:
    """End weights ``(left, right)`` of the non-negative cost quadrature of order ``k``.

    The rule integrates over ``[0, N tau]`` from the samples ``F(0..N-1)``
    (there is no control, hence no ``F``, at ``t_N``): weight 1 inside,
    ``left[j]`` at sample ``j`` and ``right[i]`` at sample ``N-1-i``. It is
    Gregory's construction with an open right end: by Euler–Maclaurin,
    ``int_0^N F = sum_{j<N} F(j) + sum_r B_r/r! (F^(r-1)(0) - F^(r-1)(N))``,
    and each end term up to ``r = k`` is replaced by differences of the
    samples there, i.e. corrections ``c`` with ``sum_j c_j j^q = B_{q+1}/(q+1)``
    (left) and ``sum_i c_i (-1-i)^q = -B_{q+1}/(q+1)`` (right), ``q < k``. The
    minimal stencil (``k`` samples) is the classical one, and its open end
    carries negative weights for ``k >= 3`` (at ``k = 3`` they are exactly
    :func:`tail_weights` of ``k = 4``); here the stencil is widened to the
    smallest ``m`` on which the minimum-norm corrections leave every weight
    ``>= 0`` (m = 2, 4, 6, 8, 11 for k = 2..6). ``k = 1`` is the rectangle rule
    (all weights 1, the Euler weights of eq. (15)).

    >>> [str(w) for w in gregory_fractions(2)[0]]
    ['5/12', '13/12']
    """
    k = check_order(k)
    if k == 1:
        return (Fraction(1),), (Fraction(1),)
    m = k
    while True:
        left = _end_correction(k, list(range(m)), lambda q: _bernoulli(q + 1) / (q + 1))
        right = _end_correction(k, [-1 - i for i in range(m)],
                                lambda q: -_bernoulli(q + 1) / (q + 1))
        wl = tuple(1 + c for c in left)
        wr = tuple(1 + c for c in right)
        if min(wl) >= 0 and min(wr) >= 0:
            return wl, wr
        m += 1


def cost_weights(k: int, N: int) -> np.ndarray:
    """Weights ``w(0..N-1)`` (units of tau) of the cost quadrature :func:`gregory_fractions`.

    The running cost is then ``tau * sum_l w(l) F(l)`` instead of the cost
    state of eq. (11) integrated by eq. (15); exact for polynomials of degree
    ``< k`` in ``t``, every weight ``>= 0``. Raises ``ValueError`` when ``N`` is
    too short for the two end stencils.
    """
    left, right = gregory_fractions(k)
    m = len(left)
    if k > 1 and N < 2 * m:
        raise ValueError(f"N must be >= {2 * m} for the order-{k} cost quadrature "
                         f"(two end stencils of {m} samples), got N = {N}")
    w = np.ones(N)
    if k > 1:
        w[:m] = [float(x) for x in left]
        w[N - m:] = [float(x) for x in reversed(right)]
    return w
