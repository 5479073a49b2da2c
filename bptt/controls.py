"""Coarser control grids: controls held over blocks of steps, and coarse-to-fine runs.

Beyond the paper, which optimises every sample ``u(0..N-1)`` of eq. (37). Holding
each control over ``hold`` consecutive steps keeps the discretisation (the plant
and cost still step with ``tau``) but leaves ``ceil(N / hold)`` unknowns per
control: the fast, weakly penalised directions of the fine grid are gone, so
the first iterations are spent on the slow ones. The gradient is exact: the
chain rule through ``u = P w`` (``P`` repeats each block value) sums the BPTT
gradient over each block, ``dJ/dw = P^T dJ/du``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .discrete import Discretization, control_array
from .optimize import minimize

__all__ = ["HeldControls", "coarse_to_fine"]


class HeldControls:
    """``disc`` with its controls held constant over blocks of ``hold`` steps.

    Has the interface :func:`bptt.minimize` needs (``N``, ``n_u``, ``check_u``,
    ``cost``, ``value_and_gradient``, ``simulate``), with ``N`` the number of
    blocks; ``expand`` maps block values ``w`` (N, n_u) to the controls of
    ``disc``, ``restrict`` maps controls to block means (the least-squares fit). The
    last block is shorter when ``hold`` does not divide ``disc.N``.
    """

    def __init__(self, disc: Discretization, hold: int):
        if not isinstance(disc, Discretization):
            raise TypeError(f"disc must be a bptt.Discretization, got {type(disc).__name__}")
        if isinstance(hold, bool) or not isinstance(hold, (int, np.integer)) \
                or not 1 <= hold <= disc.N:
            raise ValueError(f"hold must be an integer from 1 to N = {disc.N}, got {hold!r}")
        self.disc, self.hold = disc, int(hold)
        self.N = -(-disc.N // self.hold)
        self.n_u, self.n_x = disc.n_u, disc.n_x
        self._starts = np.arange(0, disc.N, self.hold)
        self._sizes = np.diff(np.append(self._starts, disc.N))   # steps per block

    def check_u(self, w) -> np.ndarray:
        """``w`` as a C-contiguous float64 array of shape ``(N, n_u)`` (blocks)."""
        return control_array(w, self.N, self.n_u, name="w", what="blocks")

    def expand(self, w) -> np.ndarray:
        """Controls ``u`` (disc.N, n_u) of the block values ``w``."""
        return np.repeat(self.check_u(w), self._sizes, axis=0)

    def restrict(self, u) -> np.ndarray:
        """Block values closest (least squares) to the controls ``u``: the block means."""
        u = self.disc.check_u(u)
        return np.add.reduceat(u, self._starts, axis=0) / self._sizes[:, None]

    def cost(self, w) -> float:
        return self.disc.cost(self.expand(w))

    def value_and_gradient(self, w):
        """``(J, dJ/dw)``: the BPTT gradient summed over each block."""
        J, G = self.disc.value_and_gradient(self.expand(w))
        return J, np.add.reduceat(G, self._starts, axis=0)

    def gradient(self, w) -> np.ndarray:
        return self.value_and_gradient(w)[1]

    def simulate(self, w, include_cost: bool = False) -> np.ndarray:
        return self.disc.simulate(self.expand(w), include_cost)

    def __repr__(self):
        return f"HeldControls(hold={self.hold}, blocks={self.N}, {self.disc!r})"


def coarse_to_fine(disc: Discretization, u0, holds=(16, 4, 1), method: str = "l-bfgs-b",
                   final_options=None, **options):
    """Minimise on successively finer control grids, each warm-started from the last.

    ``holds`` are the block lengths (ending with 1, the full grid); ``u0`` is a
    control of ``disc`` (restricted to the first grid by block means); ``options``
    go to every :func:`bptt.minimize` call (e.g. ``max_iter``, ``ftol``, ``window``;
    the ``ftol`` test is what moves a stage on), ``final_options`` override them
    for the full grid.
    Returns ``(result, stages)``: the final :class:`~bptt.OptimizeResult` on the full
    grid, with the histories of all stages concatenated (times from the start of the first),
    its status that of the full-grid stage (its message also names any earlier stage that
    did not succeed), and the list of per-stage results.
    """
    if not isinstance(disc, Discretization):
        raise TypeError(f"disc must be a bptt.Discretization, got {type(disc).__name__}")
    holds = tuple(holds)
    if not holds or holds[-1] != 1 or any(
            isinstance(h, bool) or not isinstance(h, (int, np.integer)) or not 1 <= h <= disc.N
            for h in holds):
        raise ValueError(f"holds must be integers from 1 to N = {disc.N} ending with 1 (the "
                         f"full grid), got {holds!r}")
    if final_options is not None and not isinstance(final_options, dict):
        raise TypeError(f"final_options must be a dict or None, got {type(final_options).__name__}")
    u = disc.check_u(u0)
    stages, t_off, hist = [], 0.0, []
    for h in holds:
        target = HeldControls(disc, h) if h > 1 else disc
        w0 = target.restrict(u) if h > 1 else u
        kw = {**options, **(final_options or {})} if h == 1 else options
        r = minimize(target, w0, method=method, **kw)
        u = target.expand(r.u) if h > 1 else r.u
        hh = dict(r.history)
        hh["time"] = np.asarray(hh["time"]) + t_off
        t_off = float(hh["time"][-1])
        hist.append(hh if not hist else {k: v[1:] for k, v in hh.items()})
        stages.append(r)
    failed = [f"hold {h}: {s.status.value}" for h, s in zip(holds[:-1], stages[:-1])
              if not s.success]
    message = stages[-1].message + (f" (earlier stages that failed: {'; '.join(failed)})"
                                    if failed else "")
    final = replace(stages[-1], message=message,
                    history={k: np.concatenate([h[k] for h in hist]) for k in hist[0]},
                    n_iter=sum(s.n_iter for s in stages), n_eval=sum(s.n_eval for s in stages),
                    method=f"coarse-to-fine {method} (holds {', '.join(map(str, holds))})")
    return final, stages
