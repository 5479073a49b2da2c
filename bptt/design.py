"""Controls and design parameters optimised together (beyond the paper: its stated future
work, "combined parameter and control optimisation").

:class:`JointDesign` wraps a :class:`~bptt.discrete.Discretization` so that the
optimisers of :func:`bptt.minimize` see one decision vector ``w = [u(0); ...;
u(N-1); theta]``, eq. (37) extended by the chosen entries ``theta = p[design]`` of
the parameter array. Its gradient is ``[dJ/du; dJ/dtheta]`` from one forward and
one backward pass (:meth:`~bptt.discrete.Discretization.param_gradient`: the
adjoint of Sec. III with the Adams weights of eq. (15)). ``bptt.minimize(disc, u0,
design=..., design_bounds=...)`` builds it; it is public for users who want the
joint objective itself.
"""

from __future__ import annotations

import numpy as np

from .discrete import Discretization, control_array

__all__ = ["JointDesign"]


def _bounds_side(value, size, name):
    if isinstance(value, (str, bytes)) or value is None or isinstance(value, bool):
        raise TypeError(f"{name} must be a float or an array of {size} floats, got {value!r}")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a float or an array of {size} floats, got "
                        f"{type(value).__name__}") from exc
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ValueError(f"{name} must be a float or an array of shape ({size},) (one per "
                         f"design entry), got shape {arr.shape}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} must not hold NaN, got {arr}")
    return arr


class JointDesign:
    """``disc`` with the parameters ``p[design]`` appended to the controls as unknowns.

    Has the interface :func:`bptt.minimize` needs (``N``, ``n_u``, ``check_u``,
    ``cost``, ``value_and_gradient``, ``simulate``) with ``N = 1`` and ``n_u =
    disc.N * disc.n_u + len(design)``: ``w`` is one row ``[u.ravel(), theta]``.
    ``split(w)`` gives ``(u, p)``, ``join(u, theta)`` the row. ``design_bounds =
    (lo, hi)`` (floats or one per entry, ``-inf``/``inf`` open) and the problem's
    control bounds are ``u_lower``/``u_upper`` of shape (1, n_u), or None when there
    are none. The start ``theta0`` is ``disc.params[design]``.

    ``design_scale`` (floats > 0, one per entry or one for all; default 1): the row
    holds ``theta / design_scale``, so that a design in physical units (an anti-roll
    bar of 4e4 N m/rad next to controls of order 1) enters the optimiser at the
    controls' scale; the gradient entries are ``design_scale dJ/dtheta`` and the
    bounds are divided alike. ``theta``, ``design_bounds``, ``split`` and the result
    stay in the parameter's own units; only the row ``w`` (what ``callback`` sees) is
    scaled.
    """

    def __init__(self, disc: Discretization, design, design_bounds=None, design_scale=None):
        if not isinstance(disc, Discretization):
            raise TypeError(f"disc must be a bptt.Discretization for a design optimisation, "
                            f"got {type(disc).__name__}")
        self.base = disc
        self.design = disc.check_select(design, "design")
        if self.design.size == 0:
            raise ValueError("design must name at least one entry of params, got none")
        n_d = self.design.size
        self.N, self.n_x = 1, disc.n_x
        self._n = disc.N * disc.n_u
        self.n_u = self._n + n_d
        if design_bounds is None:
            lo, hi = np.full(n_d, -np.inf), np.full(n_d, np.inf)
        else:
            if not isinstance(design_bounds, (tuple, list)) or len(design_bounds) != 2:
                raise TypeError(f"design_bounds must be a pair (lo, hi), got {design_bounds!r}")
            lo = _bounds_side(design_bounds[0], n_d, "design_bounds[0] (lo)")
            hi = _bounds_side(design_bounds[1], n_d, "design_bounds[1] (hi)")
            if np.any(lo > hi):
                j = int(np.flatnonzero(lo > hi)[0])
                raise ValueError(f"design_bounds: lo > hi for design entry {j} "
                                 f"(p[{int(self.design[j])}]): {lo[j]} > {hi[j]}")
        if design_scale is None:
            scale = np.ones(n_d)
        else:
            scale = _bounds_side(design_scale, n_d, "design_scale")
            if not np.all(np.isfinite(scale) & (scale > 0)):
                raise ValueError(f"design_scale must be finite and > 0, got {scale}")
        self.scale = scale
        self.design_lower, self.design_upper = lo, hi
        self.bounded = bool(np.any(np.isfinite(lo)) or np.any(np.isfinite(hi)))
        if disc.u_lower is None and not self.bounded:
            self.u_lower = self.u_upper = None
        else:
            ul = np.full(self._n, -np.inf) if disc.u_lower is None else disc.u_lower.ravel()
            uh = np.full(self._n, np.inf) if disc.u_upper is None else disc.u_upper.ravel()
            self.u_lower = np.concatenate([ul, lo / scale])[None, :]
            self.u_upper = np.concatenate([uh, hi / scale])[None, :]
        self.theta0 = np.clip(disc.params[self.design], lo, hi)

    def check_u(self, w) -> np.ndarray:
        """``w`` as a C-contiguous float64 row ``(1, n_u)``."""
        return control_array(w, 1, self.n_u, name="w", what="1")

    def join(self, u, theta=None) -> np.ndarray:
        """The row ``[u.ravel(), theta / design_scale]`` (``theta`` None: ``theta0``)."""
        u = self.base.check_u(u)
        theta = self.theta0 if theta is None else np.asarray(theta, dtype=np.float64)
        if theta.shape != (self.design.size,) or not np.all(np.isfinite(theta)):
            raise ValueError(f"theta must be {self.design.size} finite floats, got {theta!r}")
        return np.concatenate([u.ravel(), theta / self.scale])[None, :]

    def split(self, w):
        """``(u, p)``: the controls (N, n_u) and the full parameter array of ``w``."""
        w = self.check_u(w)[0]
        p = self.base.params
        p[self.design] = w[self._n:] * self.scale
        return w[:self._n].reshape(self.base.N, self.base.n_u).copy(), p

    def _at(self, w):
        u, p = self.split(w)
        return self.base.with_params(p), u

    def cost(self, w) -> float:
        d, u = self._at(w)
        return d.cost(u)

    def value_and_gradient(self, w):
        """``(J, [dJ/du, design_scale dJ/dtheta])``, the gradient as a row (1, n_u)."""
        d, u = self._at(w)
        J, G, dp = d.param_gradient(u, self.design)
        return J, np.concatenate([G.ravel(), dp * self.scale])[None, :]

    def simulate(self, w, include_cost: bool = False) -> np.ndarray:
        d, u = self._at(w)
        return d.simulate(u, include_cost)

    def __repr__(self):
        return f"JointDesign(design={self.design.tolist()}, {self.base!r})"
