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

    #: the method name of :func:`bptt.minimize` (None: the class name)
    name = None

    def __init__(self, beta_max: float = 1.0):
        if isinstance(beta_max, bool) or not isinstance(beta_max, (int, float, np.integer,
                                                                   np.floating)) \
                or not beta_max >= 0:
            raise ValueError(f"beta_max must be a float >= 0, got {beta_max!r}")
        self.beta_max = float(beta_max)

    @property
    def label(self) -> str:
        return self.name or type(self).__name__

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
    name = "gd"

    def beta(self, g_new, g, d):
        return 0.0


class FletcherReeves(Direction):
    """``beta = |g_new|^2 / |g|^2``."""
    name = "fletcher-reeves"

    def beta(self, g_new, g, d):
        den = g @ g
        return g_new @ g_new / den if den > 0.0 else 0.0


class PolakRibiere(Direction):
    """PR+: ``beta = max(0, g_new . (g_new - g) / |g|^2)``."""
    name = "polak-ribiere"

    def beta(self, g_new, g, d):
        den = g @ g
        return max(0.0, g_new @ (g_new - g) / den) if den > 0.0 else 0.0


class HestenesStiefel(Direction):
    """``beta = g_new . (g_new - g) / d . (g_new - g)``."""
    name = "hestenes-stiefel"

    def beta(self, g_new, g, d):
        den = d @ (g_new - g)
        return g_new @ (g_new - g) / den if den != 0.0 else 0.0


class DaiYuan(Direction):
    """Dai–Yuan, the paper's choice: ``beta = |g_new|^2 / d . (g_new - g)``, eq. (39)."""
    name = "dai-yuan"

    def beta(self, g_new, g, d):
        den = d @ (g_new - g)
        return g_new @ g_new / den if den > 0.0 else 0.0


class Momentum(Direction):
    """Heavy ball: a constant ``beta`` (still capped at ``beta_max``)."""
    name = "momentum"

    def __init__(self, beta: float = 0.5, beta_max: float = 1.0):
        super().__init__(beta_max)
        if isinstance(beta, bool) or not isinstance(beta, (int, float, np.integer, np.floating)) \
                or not np.isfinite(beta):
            raise ValueError(f"beta must be a finite float for method 'momentum', got {beta!r}")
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
