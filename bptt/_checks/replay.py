"""Replay of a failed kernel step (:func:`step_failure`) and non-finite error messages.

When a kernel reports an exception at a step, that step is evaluated again in
Python, callable by callable, in the kernel's order and at its points (RK4 stages,
finite-difference points), and the first failure is raised with the callable, the
step and the time.
"""

from __future__ import annotations

import numpy as np

from .. import _kernels as K
from .probe import SHAPES, Probe, outcome, same_type

#: the ``jacobian=`` names of ``discretize`` and the kernels' modes
_MODES = {"forward": K.FORWARD, "central": K.CENTRAL, "analytic": K.ANALYTIC}


def _fd_points(mode, v, label):
    """The finite-difference points of ``_column``/``terminal_gradient`` around ``v``."""
    h = K.H_FORWARD if mode == K.FORWARD else K.H_CENTRAL
    for j in range(v.size):
        for s in ((1,) if mode == K.FORWARD else (1, -1)):
            w = v.copy()
            w[j] = v[j] + s * h * max(1.0, abs(v[j]))
            yield j, s, w, f", at the finite-difference point {label}[{j}] {'+-'[s < 0]} h"


def _evaluations(disc, xi, ui, t, stages, differentiate):
    """The points at which a kernel evaluates the callables at one step, in its order:
    ``(where, x, u, t, names)``; ``ui = None`` means the terminal cost at ``xi``.

    ``stages``: the step is an RK4 start-up step; ``differentiate``: the kernel also
    forms the basic Jacobians there (adjoint, ``point_jacobian``). The RK4 stage points
    need the slope at the previous stage: send ``phi``'s output back (generator send)."""
    pr = disc.problem
    tau, mode = disc.tau, _MODES[disc.jacobian]
    if ui is None:
        terminal = ["terminal_cost"] + (["final"] if pr.n_b else [])
        yield "", xi, None, t, terminal
        if differentiate:
            tmode = K.FORWARD if mode == K.FORWARD else K.CENTRAL
            for _, _, xp, where in _fd_points(tmode, xi, "x"):
                yield where, xp, None, t, terminal
        return
    running = ["running_cost"] + (["equality"] if pr.n_h else []) + \
        (["inequality"] if pr.n_g else [])
    slope = ["dynamics"] + running
    centres = [("", xi, t)]
    ks = yield "", xi, ui, t, slope
    if stages:                                  # as _rk4_stages: z_s = x + c k_{s-1}
        for s, c in ((2, 0.5 * tau), (3, 0.5 * tau), (4, tau)):
            where = f", at RK4 stage {s} of the start-up step"
            z = xi + c * ks
            centres.insert(0, (where, z, t + c))
            ks = yield where, z, ui, t + c, slope
    if not differentiate:
        return
    names = slope
    if mode == K.ANALYTIC:                      # as _kernels._point_columns
        exact, names = [], []
        for piece, deriv in (("running_cost", "running_cost_gradient"),
                             ("equality", "equality_jacobian"),
                             ("inequality", "inequality_jacobian")):
            if piece in running:
                if getattr(pr, deriv) is not None:
                    exact += ([] if piece == "running_cost" else [piece]) + [deriv]
                else:
                    names.append(piece)
    # x(i) first (the parallel Jacobians), then the stage points 4..2, as the adjoint
    for where, xc, tc in centres[-1:] + centres[:-1]:
        if mode == K.ANALYTIC:
            yield where, xc, ui, tc, ["dynamics_jacobian"] + exact
            if not names:
                continue
        n = xc.size
        both = np.concatenate([xc, ui])
        for j, _, w, label in _fd_points(mode, both, "xu"):
            label = label.replace(f"xu[{j}]", f"x[{j}]" if j < n else f"u[{j - n}]")
            yield where + label, w[:n].copy(), w[n:].copy(), tc, names


def _check_output(pr, name, out):
    """None if ``out`` is what the kernel expects from ``name``, else (got, wanted)."""
    want = {"dynamics": pr.n_x, "inequality": pr.n_g, "equality": pr.n_h,
            "final": pr.n_b}.get(name)
    if name in SHAPES:
        shape, text = SHAPES[name]
        shape = shape(pr, {"inequality": pr.n_g, "equality": pr.n_h})
        if np.shape(out) != shape:
            return f"an array of shape {np.shape(out)}", f"shape {shape} {text}"
    elif want is not None and np.size(out) != want:
        what = "n_x = len(x0)" if name == "dynamics" else "its length at x0, t = 0"
        return f"an array of length {np.size(out)}", f"length {want} ({what})"
    return None


def _first_nonfinite(out):
    """The first non-finite entry of a callable's output as text, or None."""
    arr = np.asarray(out, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(arr.ravel()))
    if not bad.size:
        return None
    if arr.ndim == 0:
        return f"{float(arr)}"
    idx = tuple(int(i) for i in np.unravel_index(bad[0], arr.shape))
    return f"{arr[idx]} at index {idx[0] if len(idx) == 1 else idx}"


def replay(disc, xi, ui, t, at, stages=False, differentiate=False, context="",
           checked=False, nonfinite=False):
    """Evaluate the callables at one step as the kernel did (see :func:`_evaluations`);
    return the exception naming the first that raises or returns the wrong length.

    ``checked``: each call also runs bounds-checked and with write detection (as the
    probe), so an out-of-range index or a write names the argument and the index.
    ``nonfinite``: a NaN/inf output is a failure too (NonFiniteError). Returns None
    if nothing failed and ``nonfinite`` is set."""
    pr = disc.problem
    p = pr.params
    gen = _evaluations(disc, np.array(xi, dtype=np.float64),
                       None if ui is None else np.array(ui, dtype=np.float64), t, stages,
                       differentiate)
    sent = None
    try:
        while True:
            where, xe, ue, te, names = gen.send(sent)
            sent = None
            for name in names:
                fn = getattr(pr, name)
                if fn is None:          # the package's default: constant, cannot fail
                    continue
                args = (xe.copy(), p.copy()) if ue is None else (xe.copy(), ue.copy(), te,
                                                                  p.copy())
                if checked:
                    pb = Probe(pr.n_x, pr.n_u, p.size, where=f"{at}{where}")
                    try:
                        kind, out = pb.run(fn, name, args, te)
                    except (IndexError, ValueError) as exc:
                        return exc
                else:
                    kind, out = outcome(fn, args)
                if kind == "raised":
                    new = same_type(out, f"{name} raised {type(out).__name__}: {out} "
                                          f"{at}{where}")
                    new.__cause__ = out
                    return new
                bad = _check_output(pr, name, out)
                if bad is not None:
                    return ValueError(f"{name} returned {bad[0]} {at}{where}; it must return "
                                      f"{bad[1]} at every call")
                if nonfinite:
                    val = _first_nonfinite(out)
                    if val is not None:
                        return NonFiniteError(f"{name} returned a non-finite value ({val}) "
                                              f"{at}{where}")
                if name == "dynamics":
                    sent = out
    except StopIteration:
        pass
    if nonfinite:
        return None
    return RuntimeError(f"{context or 'a kernel'} stopped on an exception {at} that did not "
                        "recur when the step was replayed in Python (is a callable not a "
                        "pure function of its arguments?)")


class NonFiniteError(FloatingPointError):
    """A state, cost, gradient or a callable's value became NaN or infinite."""


def _at(disc, step):
    N = disc.N
    return (f"at step {step} (t = {step * disc.tau:.6g})" if step < N else
            f"at the final state x(N), step N = {N} (t = {disc.problem.tf:.6g})")


def step_failure(disc, phase, step, x, u, checked=False):
    """The exception for a kernel status ``failed_at(step)`` (or a raising terminal cost).

    ``phase``: "forward" (rows of ``x`` valid up to ``step``), "adjoint" (``step = N``:
    the terminal cost's gradient) or "terminal" (the cost ``Phi(x(N))``); ``checked``:
    the kernel ran the bounds-checked callables with write detection
    (:meth:`bptt.Discretization.verify`)."""
    N = disc.N
    at = _at(disc, step)
    context = f"the {phase} pass" + (" (bounds-checked verification)" if checked else "")
    if step >= N:
        return replay(disc, x[N], None, disc.problem.tf, at,
                      differentiate=phase == "adjoint", context=context, checked=checked)
    return replay(disc, x[step], u[step], step * disc.tau, at, stages=step < disc.order - 1,
                  differentiate=phase == "adjoint", context=context, checked=checked)


def nonfinite_failure(disc, phase, step, x, u):
    """The NonFiniteError for a kernel that met a NaN/inf at ``step``: the callable that
    returned it there (replayed in the kernel's order and points), or, if every callable
    was finite, the integration or the sweep that overflowed."""
    N = disc.N
    at = _at(disc, step)
    if step >= N:
        exc = replay(disc, x[N], None, disc.problem.tf, at,
                     differentiate=phase == "adjoint", nonfinite=True)
    else:
        exc = replay(disc, x[step], u[step], step * disc.tau, at,
                     stages=step < disc.order - 1, differentiate=phase == "adjoint",
                     nonfinite=True)
    if exc is not None:
        return exc
    what = {"forward": "the state x(i+1) of the forward pass",
            "terminal": "the cost J = Phi(x(N)) + x_{n+1}(N)",
            "adjoint": "the adjoint (costate) of the backward sweep"}[phase]
    return NonFiniteError(f"{what} became non-finite {at}, although every callable returned "
                          "finite values there: the recursion overflowed (a step tau beyond "
                          "the stability limit, or a divergent trajectory)")


def point_nonfinite(disc, what, x, u, t, step=None):
    """The NonFiniteError for a single-point method whose result is not finite."""
    at = f"at step {step} (t = {t:.6g})" if step is not None else \
        (f"at t = {t:.6g}" if u is not None else "at the final state")
    exc = replay(disc, x, u, t, f"{at} ({what})", differentiate=True, nonfinite=True)
    if exc is not None:
        return exc
    return NonFiniteError(f"{what} gave non-finite values {at}, although every callable "
                          "returned finite values there (the finite differences overflowed)")


def point_failure(disc, what, x, u, t, exc, differentiate=True, stages=False):
    """The exception for a single-point kernel (``what``) that raised ``exc`` at ``(x, u, t)``."""
    at = f"at t = {t:.6g}" if u is not None else "at the final state"
    new = replay(disc, x, u, t, at, stages=stages, differentiate=differentiate, context=what)
    if isinstance(new, RuntimeError) and not isinstance(exc, RuntimeError):
        return exc
    return new

