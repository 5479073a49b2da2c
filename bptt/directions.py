"""Search-direction rules of Sec. IV: ``d(i+1) = -g(i+1) + beta(i) d(i)``, eq. (37).

Each rule is a small object with one job: given the new gradient ``g_new``,
the previous gradient ``g`` and the previous direction ``d``, return the next
direction and the ``beta`` it used. The cap ``beta <= beta_max`` of eq. (39)
applies to every rule, and a direction that is not a descent direction
(``d . g_new >= 0``) is replaced by ``-g_new`` (a restart).
"""

from __future__ import annotations

import numpy as np

__all__ = ["Direction", "SteepestDescent", "FletcherReeves", "PolakRibiere",
           "HestenesStiefel", "DaiYuan", "Momentum", "DIRECTIONS", "direction_rule"]


class Direction:
    """Base rule: ``beta`` from :meth:`beta`, capped at ``beta_max``, with a descent restart."""

    def __init__(self, beta_max: float = 1.0):
        if not beta_max >= 0:
            raise ValueError(f"beta_max must be >= 0, got {beta_max!r}")
        self.beta_max = float(beta_max)

    def beta(self, g_new, g, d) -> float:
        raise NotImplementedError

    def next(self, g_new, g, d):
        """``(d_new, beta_used)`` of eq. (37) with the cap of eq. (39)."""
        b = self.beta(g_new, g, d)
        b = min(b, self.beta_max) if np.isfinite(b) else 0.0
        d_new = -g_new + b * d
        if d_new @ g_new >= 0.0:
            return -g_new, 0.0
        return d_new, b


class SteepestDescent(Direction):
    """``beta = 0``: plain gradient descent, eq. (21)."""

    def beta(self, g_new, g, d):
        return 0.0


class FletcherReeves(Direction):
    """``beta = |g_new|^2 / |g|^2``."""

    def beta(self, g_new, g, d):
        den = g @ g
        return g_new @ g_new / den if den > 0.0 else 0.0


class PolakRibiere(Direction):
    """PR+: ``beta = max(0, g_new . (g_new - g) / |g|^2)``."""

    def beta(self, g_new, g, d):
        den = g @ g
        return max(0.0, g_new @ (g_new - g) / den) if den > 0.0 else 0.0


class HestenesStiefel(Direction):
    """``beta = g_new . (g_new - g) / d . (g_new - g)``."""

    def beta(self, g_new, g, d):
        den = d @ (g_new - g)
        return g_new @ (g_new - g) / den if den != 0.0 else 0.0


class DaiYuan(Direction):
    """Dai–Yuan, the paper's choice: ``beta = |g_new|^2 / d . (g_new - g)``, eq. (39)."""

    def beta(self, g_new, g, d):
        den = d @ (g_new - g)
        return g_new @ g_new / den if den > 0.0 else 0.0


class Momentum(Direction):
    """Heavy ball: a constant ``beta`` (still capped at ``beta_max``)."""

    def __init__(self, beta: float = 0.5, beta_max: float = 1.0):
        super().__init__(beta_max)
        self.momentum = float(beta)

    def beta(self, g_new, g, d):
        return self.momentum


#: method name of :func:`bptt.minimize` -> direction rule
DIRECTIONS = {"gd": SteepestDescent, "fletcher-reeves": FletcherReeves,
              "polak-ribiere": PolakRibiere, "hestenes-stiefel": HestenesStiefel,
              "dai-yuan": DaiYuan, "momentum": Momentum}


def direction_rule(method: str, beta_max: float = 1.0, beta: float = 0.5) -> Direction:
    """The rule named ``method`` (a key of :data:`DIRECTIONS`)."""
    if method not in DIRECTIONS:
        raise ValueError(f"method must be one of {tuple(DIRECTIONS)}, got {method!r}")
    if method == "momentum":
        return Momentum(beta, beta_max)
    return DIRECTIONS[method](beta_max)
