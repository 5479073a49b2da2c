"""What every optimiser of the package returns and the bookkeeping they share.

:class:`OptimizeResult` (one result object for every method, as scipy's and
python-control's), the evaluation-counting :class:`Objective` on the flat
decision vector ``w`` of eq. (37), the per-iteration :class:`Record` and a
progress bar.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .discrete import Discretization, NonFiniteError
from .status import Status

__all__ = ["OptimizeResult", "STATUSES", "Status", "Objective", "Record", "make_result",
           "stall_message", "progress_bar"]

#: the values of :class:`~bptt.status.Status`; ``success`` is True for the first three
STATUSES = tuple(s.value for s in Status)


@dataclass
class OptimizeResult:
    """Outcome of :func:`minimize`.

    ``u`` is the best iterate found and ``states`` its trajectory ``x(0..N)``;
    ``status`` is a :class:`~bptt.status.Status` (equal to its string, one of
    :data:`STATUSES`):

    - ``"converged"``: a stated test held on finite numbers (``gtol``, ``ftol``
      over ``window``, iLQR's predicted decrease, an exactly zero gradient
      confirmed by central differences, or no decrease possible at working
      precision); ``message`` names the test;
    - ``"max_iter"``: the iteration budget was used up (the paper's fixed M);
    - ``"callback"``: the callback asked to stop;
    - ``"diverged"``: the cost grew or fell without bound (see
      :mod:`bptt.steps`);
    - ``"non_finite"``: the cost or gradient became NaN/inf and no finite step
      was found;
    - ``"no_progress"``: no step decreased the cost and no stopping test holds.

    ``success`` is True for the first three (the run ended as asked, no failure
    detected). ``history`` holds one entry per iteration (index 0: the start):
    cost, grad_norm, eta, beta, time, accepted (iLQR/DDP add reg). A joint
    control-and-design run (``minimize(..., design=...)``) also sets ``design`` and
    ``params``.
    """
    u: np.ndarray
    states: np.ndarray
    cost: float
    success: bool
    status: str
    message: str
    n_iter: int
    n_eval: int
    method: str
    history: dict = field(repr=False)
    eta0: float = float("nan")
    #: with ``minimize(..., design=...)``: the optimal design ``p[design]`` and the full
    #: parameter array ``p`` at the optimum (None otherwise)
    design: np.ndarray | None = None
    params: np.ndarray | None = None

    def __post_init__(self):
        self.status = Status.of(self.status)
        if self.success != self.status.success:
            raise ValueError(f"success must be {self.status.success} for status "
                             f"{self.status.value!r}, got {self.success!r}")

    def __repr__(self):
        design = "" if self.design is None else f", design={np.array2string(self.design)}"
        return (f"OptimizeResult(method={self.method!r}, cost={self.cost:.10g}{design}, "
                f"n_iter={self.n_iter}, status={self.status.value!r}, message={self.message!r})")


class Objective:
    """``w -> J`` and ``w -> (J, dJ/dw)`` on the flat decision vector, counting evaluations."""

    def __init__(self, disc: Discretization):
        self.disc, self.n_eval = disc, 0
        self.shape = (disc.N, disc.n_u)

    def start(self, u0):
        """``(w0, J0, g0)`` at the initial control, with a clear error if it is not finite."""
        w = self.disc.check_u(u0).ravel().copy()
        try:
            J, g = self.value_and_gradient(w)
        except NonFiniteError as exc:
            raise NonFiniteError(f"u0 gives a non-finite cost or gradient: {exc}") from exc
        return w, J, g

    def cost(self, w):
        self.n_eval += 1
        return self.disc.cost(w.reshape(self.shape))

    def value_and_gradient(self, w):
        self.n_eval += 1
        J, G = self.disc.value_and_gradient(w.reshape(self.shape))
        if not np.all(np.isfinite(G)):
            raise NonFiniteError("the gradient is not finite")
        return J, G.ravel()


class Record:
    """Per-iteration history and the best iterate.

    ``extra`` names further float columns (e.g. iLQR's ``reg``), passed to
    :meth:`add` as keywords (NaN when left out).
    """
    base = ("cost", "grad_norm", "eta", "beta", "time", "accepted")

    def __init__(self, w, J, gn, extra=(), **first):
        self.rows, self.t0 = [], time.perf_counter()
        self.keys = self.base + tuple(extra)
        self._extra = tuple(extra)
        self.best_w, self.best_J, self.g0 = w.copy(), J, gn
        self.J0 = J
        self._running_best = []     # best accepted cost so far, one entry per accepted row
        self.add(J, gn, np.nan, np.nan, True, **first)

    def add(self, J, gn, eta, beta, accepted, **extra):
        row = (J, gn, eta, beta, time.perf_counter() - self.t0, accepted)
        if self._extra or extra:
            unknown = set(extra) - set(self._extra)
            if unknown:
                raise TypeError(f"unknown history columns {sorted(unknown)}")
            row += tuple(extra.get(k, np.nan) for k in self._extra)
        self.rows.append(row)
        if accepted:
            prev = self._running_best[-1] if self._running_best else np.inf
            self._running_best.append(min(prev, J))

    def take(self, w, J):
        if J < self.best_J:
            self.best_w, self.best_J = w.copy(), J

    def stalled(self, ftol, window) -> bool:
        """True when the best accepted cost fell by at most ``ftol |J_best|`` over the
        last ``window`` accepted iterations (the ``ftol``/``window`` test)."""
        rb = self._running_best
        n = len(rb)
        return n > window and rb[n - window - 1] - rb[-1] <= ftol * abs(rb[-1])

    def as_dict(self):
        cols = list(zip(*self.rows))
        return {k: np.array(c, dtype=bool if k == "accepted" else float)
                for k, c in zip(self.keys, cols)}


def stall_message(ftol, window, it):
    return (f"converged: the best cost fell by <= {ftol:g} (relative) over the last "
            f"{window} iterations, after {it} iterations")


def make_result(disc, rec, status, message, it, n_eval, method, eta0=float("nan")):
    """The :class:`OptimizeResult` of the best iterate of ``rec``; ``status`` a
    :class:`~bptt.status.Status` (or its string), ``success`` follows from it."""
    status = Status.of(status)
    u = rec.best_w.reshape(disc.N, disc.n_u).copy()
    return OptimizeResult(u=u, states=disc.simulate(u), cost=float(rec.best_J),
                          success=status.success, status=status, message=message,
                          n_iter=it, n_eval=n_eval, method=method, history=rec.as_dict(),
                          eta0=float(eta0))


class _NoBar:
    def update(self, n=1):
        pass

    def set_postfix(self, **kw):
        pass

    def close(self):
        pass


class _Bar:
    """A tqdm bar that ends full when the run stops early (a stop is not a failure:
    the notebook bar would otherwise stay red at, e.g., 9 %)."""

    def __init__(self, total, desc):
        from tqdm.auto import tqdm
        self._bar = tqdm(total=total, desc=desc, leave=True)

    def update(self, n=1):
        self._bar.update(n)

    def set_postfix(self, **kw):
        self._bar.set_postfix(**kw)

    def close(self):
        if self._bar.n < self._bar.total:
            self._bar.total = self._bar.n
            self._bar.refresh()
        self._bar.close()


def progress_bar(progress, total, desc):
    """A progress bar (``update``, ``set_postfix``, ``close``), or a silent stand-in."""
    return _Bar(total, desc) if progress else _NoBar()
