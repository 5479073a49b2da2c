"""Learning-rate rules of Sec. IV: the scalar SuperSAB rule, eq. (38), and a constant rate.

A step rule owns the rate ``eta`` of ``w(i+1) = w(i) + eta d(i)`` and decides
what a trial step's cost means: :meth:`judge` returns ``"accept"``,
``"reject"`` (discard the step, shrink ``eta``, restart from ``-g``),
``"diverge"`` (the cost grows or falls without bound: stop, keep the best
iterate) or ``"non_finite"`` (a NaN/inf cost that the rule does not reject).

Divergence, shared by every rule: a trial cost above ``DIVERGENCE_FACTOR
|J0|``, or below ``-DIVERGENCE_FACTOR max(|J0|, 1)`` (a cost unbounded
below); for a rule that does not react to a rising cost (:class:`ConstantStep`)
also one above ``J_best + GROWTH_FACTOR max(|J0|, |J_best|)`` (a run away from
its best, e.g. a constant ``eta`` beyond the stability limit
``2 / lambda_max`` of eq. (21)). SuperSAB shrinks ``eta`` after every rise
(eq. (38)), so its transients may exceed that and recover.
"""

from __future__ import annotations

import numpy as np

__all__ = ["StepRule", "SuperSAB", "ConstantStep", "step_rule", "initial_rate",
           "DIVERGENCE_FACTOR", "GROWTH_FACTOR"]

#: a cost above this multiple of max(|J0|, tiny), or below minus this multiple of
#: max(|J0|, 1), counts as divergence
DIVERGENCE_FACTOR = 1e8
#: for a rule that keeps eta after a rise: a cost more than this multiple of
#: max(|J0|, |J_best|) above the best counts as divergence
GROWTH_FACTOR = 1e3


class StepRule:
    """Base rule: holds ``eta`` and the divergence test shared by every rule."""

    #: the growth test (GROWTH_FACTOR) applies: the rule does not shrink eta after a rise
    growth_test = True

    def __init__(self):
        self.eta = float("nan")
        self.eta0 = float("nan")
        self.J0 = float("nan")

    def start(self, eta0: float, J0: float):
        self.eta = self.eta0 = float(eta0)
        self.J0 = float(J0)
        return self

    def _diverged(self, J_new, J_best) -> bool:
        J0 = self.J0
        return (J_new > DIVERGENCE_FACTOR * max(abs(J0), 1e-300)
                or (self.growth_test
                    and J_new - J_best > GROWTH_FACTOR * max(abs(J0), abs(J_best), 1e-300))
                or J_new < -DIVERGENCE_FACTOR * max(abs(J0), 1.0))

    def judge(self, J_new, J, J_best=None) -> str:
        """Verdict on a trial cost ``J_new`` from ``J`` (``J_best``: the best so far,
        default ``J``)."""
        if not np.isfinite(J_new):
            return "non_finite"
        return "diverge" if self._diverged(J_new, J if J_best is None else J_best) else "accept"

    def describe(self, J_new, J_best) -> str:
        """Why ``judge`` said ``"diverge"``: the test that held, in words."""
        if J_new < -DIVERGENCE_FACTOR * max(abs(self.J0), 1.0):
            return (f"J = {J_new:.3g} < -{DIVERGENCE_FACTOR:g} max(|J0|, 1): the cost is "
                    f"unbounded below")
        if J_new > DIVERGENCE_FACTOR * max(abs(self.J0), 1e-300):
            return f"J = {J_new:.3g} > {DIVERGENCE_FACTOR:g} |J0|: the cost grows without bound"
        return (f"J = {J_new:.3g} exceeds the best {J_best:.6g} by more than "
                f"{GROWTH_FACTOR:g} max(|J0|, |J_best|) with a constant eta: the cost grows "
                f"without bound")

    def rejected(self):
        """Update ``eta`` after a rejected trial step."""

    def accepted(self, J_new, J, g_new, g):
        """Update ``eta`` after an accepted step."""

    def exhausted(self) -> bool:
        """True when ``eta`` has shrunk so far that no further trial makes sense."""
        return self.eta < 1e-14 * self.eta0


class ConstantStep(StepRule):
    """``eta`` fixed at ``eta0``; every finite step is taken, eq. (21)."""


class SuperSAB(StepRule):
    """Scalar SuperSAB, eq. (38): grow ``eta`` by ``d+`` while successive gradients
    agree (``g_new . g >= 0``), shrink it by ``d-`` when they disagree and by
    ``d--`` when the cost rises.

    ``on_increase="reject"`` (default): a step that raises ``J`` (or makes it
    non-finite) is discarded. ``"paper"``: it is kept, as eq. (38) is
    written (can diverge for a large ``eta0``; a run to non-finite or
    ``1e8 |J0|`` costs then stops as diverged).
    """
    growth_test = False             # eq. (38) shrinks eta after a rise: transients recover

    def __init__(self, d_plus=1.2, d_minus=0.5, d_minus2=0.25, on_increase="reject"):
        super().__init__()
        if not 0.0 < d_minus2 < d_minus < 1.0 < d_plus:
            raise ValueError("SuperSAB factors must satisfy 0 < d_minus2 < d_minus < 1 < d_plus, "
                             f"got d_minus2={d_minus2}, d_minus={d_minus}, d_plus={d_plus}")
        if on_increase not in ("reject", "paper"):
            raise ValueError(f'on_increase must be "reject" or "paper", got {on_increase!r}')
        self.d_plus, self.d_minus, self.d_minus2 = float(d_plus), float(d_minus), float(d_minus2)
        self.on_increase = on_increase

    def judge(self, J_new, J, J_best=None):
        if self.on_increase == "reject" and (not np.isfinite(J_new) or J_new > J):
            return "reject"
        return super().judge(J_new, J, J_best)

    def rejected(self):
        self.eta *= self.d_minus2

    def accepted(self, J_new, J, g_new, g):
        if J_new > J:                      # only with on_increase="paper"
            self.eta *= self.d_minus2
        elif g_new @ g >= 0.0:
            self.eta *= self.d_plus
        else:
            self.eta *= self.d_minus


def step_rule(step: str, d_plus=1.2, d_minus=0.5, d_minus2=0.25, on_increase="reject"):
    """``"supersab"`` -> :class:`SuperSAB`, ``"constant"`` -> :class:`ConstantStep`."""
    if step == "supersab":
        return SuperSAB(d_plus, d_minus, d_minus2, on_increase)
    if step == "constant":
        return ConstantStep()
    raise ValueError(f'step must be "supersab" or "constant", got {step!r}')


def initial_rate(cost, w, J, g) -> float:
    """A first ``eta``: minimiser of the parabola through ``J(w)``, its slope along ``-g``
    and one trial point (shortened while the trial cost is non-finite or huge).

    ``cost(w)`` returns the cost or raises ``FloatingPointError``.
    """
    s = float(g @ g)
    gmax = float(np.max(np.abs(g)))
    if gmax == 0.0:
        return 1.0
    eta_t = 1e-2 * max(1.0, float(np.max(np.abs(w)))) / gmax
    for _ in range(30):
        try:
            J_t = cost(w - eta_t * g)
        except FloatingPointError:
            J_t = np.inf
        if np.isfinite(J_t) and J_t < J + 1e6 * max(abs(J), 1.0):
            break
        eta_t *= 0.1
    c = 2.0 * (J_t - J + eta_t * s) / eta_t ** 2
    if not np.isfinite(c) or c <= 0.0:
        return 10.0 * eta_t
    return float(np.clip(s / c, 1e-3 * eta_t, 1e3 * eta_t))
