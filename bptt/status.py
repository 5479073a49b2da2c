"""How an optimiser run ended: one enumeration shared by every method of the package.

Every method (the CG/GD loop of Sec. IV, eqs. (37)–(39); L-BFGS-B; iLQR/DDP;
coarse-to-fine) ends with one :class:`Status`. A status never claims more
than happened:

- ``CONVERGED`` only when a stated test passed on finite numbers: the relative
  gradient norm ``|g| <= gtol |g0|``, the windowed best-cost test
  (``ftol``/``window``), iLQR's predicted-decrease test, or an exactly zero
  gradient that a central difference of the cost confirmed
  (:func:`zero_gradient_refuted`);
- ``MAX_ITER``: the iteration budget ran out (the paper runs a fixed M);
- ``CALLBACK``: the callback asked to stop;
- ``DIVERGED``: the cost grew (or fell) without bound;
- ``NON_FINITE``: the cost or gradient became NaN/inf at the trial points and
  no finite step could be found;
- ``NO_PROGRESS``: no step decreased the cost and no stopping test holds.

``success`` is True for the first three: the run ended as it was asked to,
with no failure detected (``MAX_ITER`` included, as the paper's fixed-M runs).
A ``str``-valued enumeration: ``Status.CONVERGED == "converged"``.
"""

from __future__ import annotations

import enum

import numpy as np

__all__ = ["Status", "zero_gradient_refuted"]


class Status(str, enum.Enum):
    """Outcome of an optimiser run; compares equal to its string value."""
    CONVERGED = "converged"
    MAX_ITER = "max_iter"
    CALLBACK = "callback"
    DIVERGED = "diverged"
    NON_FINITE = "non_finite"
    NO_PROGRESS = "no_progress"

    def __str__(self):
        return self.value

    __format__ = str.__format__

    @property
    def success(self) -> bool:
        """True for ``CONVERGED``, ``MAX_ITER`` and ``CALLBACK``."""
        return self in (Status.CONVERGED, Status.MAX_ITER, Status.CALLBACK)

    @classmethod
    def of(cls, value) -> "Status":
        """The member named by ``value`` (a member or its string), or a ``ValueError``."""
        try:
            return cls(value)
        except ValueError:
            raise ValueError(f"status must be one of {tuple(s.value for s in cls)}, "
                             f"got {value!r}") from None


def zero_gradient_refuted(cost, w, J):
    """Check an exactly zero gradient at ``w`` by central differences of ``cost``.

    Along two fixed test directions ``d`` (unit norm) the step ``h`` grows from
    ``1e-4 max(1, |w|_max)`` by tens (up to ``max(1, |w|_max)``) until the cost
    changes by more than its rounding level ``1e3 eps |J|``; there the odd part
    ``J(w + h d) - J(w - h d)`` (``2 h`` times the slope) must not exceed the
    even part ``J(w + h d) + J(w - h d) - 2 J`` (``h^2`` times the curvature).
    At a true stationary point the odd part is ``O(h^3)``; a wrong derivative
    (e.g. an all-zero user Jacobian, or a difference quotient lost in the
    rounding of a large cost) leaves a slope. Returns None when the zero is
    confirmed (or the cost does not change along ``d`` at all), else the
    measured slope. ``cost(w)`` may raise ``FloatingPointError``: that probe
    is skipped.
    """
    w = np.asarray(w, dtype=float).ravel()
    scale = max(1.0, float(np.max(np.abs(w)))) if w.size else 1.0
    noise = 1e3 * np.finfo(float).eps * abs(J)
    rng = np.random.default_rng(20110611)
    for d in (np.ones(w.size), rng.standard_normal(w.size)):
        d = d / np.linalg.norm(d)
        for h in scale * 10.0 ** np.arange(-4, 1):
            try:
                Jp, Jm = cost(w + h * d), cost(w - h * d)
            except FloatingPointError:
                break
            if not (np.isfinite(Jp) and np.isfinite(Jm)):
                break
            odd, even = abs(Jp - Jm), abs(Jp + Jm - 2.0 * J)
            if max(odd, even) <= noise:
                continue                    # not resolved yet: a longer step
            if odd > even:
                return (Jp - Jm) / (2.0 * h)
            break
    return None


def zero_gradient_message(slope, it):
    """The ``NO_PROGRESS`` message for a zero gradient that the cost contradicts."""
    return (f"stopped at iteration {it}: the gradient is exactly zero but a central difference "
            f"of the cost gives the slope {slope:.3g} along a test direction, so the "
            f"derivatives are wrong (e.g. a user dynamics_jacobian); not converged")
