"""Checks of the user callables: types when a Problem is built, a probe run, and a replay.

The kernels (:mod:`bptt._kernels`) trust the callables for everything but the
length of what they return, so :class:`bptt.Problem` checks the rest once:

1. *Types* (:func:`check_signature`): each callable is compiled for the
   kernel's argument types and its numba return type must be exactly the one
   the kernel reads (``float64`` or a C-contiguous ``float64`` array). A
   non-contiguous view (``M[:, 0]``), a float32/int64 array, ``return 0``,
   an explicit ``float64[:]`` signature or a wrong number of arguments ends
   here, in one sentence naming the callable and the expected signature.
2. *Probe* (:func:`probe`): each callable runs at ``x0`` with ``u = 0, t = 0``
   and ``u = 0.1, t = tf/2, tf`` on copies of its arguments, compiled once more with
   ``boundscheck=True``; a changed copy (a write into ``x``, ``u`` or ``p``)
   or an out-of-range index is an error naming the argument and the index.
   Reads past the end made inside functions the callable calls (which the
   bounds check does not reach) are found by running it on arguments placed
   inside larger buffers and changing only the padding.
3. *Replay* (:func:`step_failure`): when a kernel reports an exception at a
   step, that step is evaluated again in Python, callable by callable, in the
   kernel's order and at its points (RK4 stages, finite-difference points),
   and the first failure is raised with the callable, the step and the time.
"""

from __future__ import annotations

import inspect
import os
import types as pytypes
import weakref

import numpy as np
from numba import njit, types
from numba.core import errors as nb_errors

from . import _kernels as K
from . import _signatures as sig

VEC4 = (sig.VEC, sig.VEC, sig.float64, sig.VEC)
VEC2 = (sig.VEC, sig.VEC)

#: name -> (argument types, return type, signature text); text names the symbols of eqs. (1)-(5)
ROLES = {
    "dynamics": (VEC4, sig.VEC, "phi(x, u, t, p) -> float64[::1] of length n_x"),
    "running_cost": (VEC4, sig.float64, "F0(x, u, t, p) -> float64"),
    "inequality": (VEC4, sig.VEC, "g(x, u, t, p) -> float64[::1]"),
    "equality": (VEC4, sig.VEC, "h(x, u, t, p) -> float64[::1]"),
    "terminal_cost": (VEC2, sig.float64, "Phi0(x, p) -> float64"),
    "final": (VEC2, sig.VEC, "b(x, p) -> float64[::1]"),
    "dynamics_jacobian": (VEC4, sig.MAT, "J(x, u, t, p) -> float64[:, ::1] of shape "
                                         "(n_x, n_x + n_u)"),
    "running_cost_gradient": (VEC4, sig.VEC, "dF0(x, u, t, p) -> float64[::1] of length "
                                             "n_x + n_u"),
    "inequality_jacobian": (VEC4, sig.MAT, "dg(x, u, t, p) -> float64[:, ::1] of shape "
                                           "(n_g, n_x + n_u)"),
    "equality_jacobian": (VEC4, sig.MAT, "dh(x, u, t, p) -> float64[:, ::1] of shape "
                                         "(n_h, n_x + n_u)"),
}
#: derivative callables: their output shape, from the problem's sizes and the probed lengths
_SHAPES = {
    "dynamics_jacobian": (lambda pr, ln: (pr.n_x, pr.n_x + pr.n_u), "(n_x, n_x + n_u)"),
    "running_cost_gradient": (lambda pr, ln: (pr.n_x + pr.n_u,), "(n_x + n_u,)"),
    "inequality_jacobian": (lambda pr, ln: (ln.get("inequality", 0), pr.n_x + pr.n_u),
                            "(n_g, n_x + n_u), n_g = len(inequality(...))"),
    "equality_jacobian": (lambda pr, ln: (ln.get("equality", 0), pr.n_x + pr.n_u),
                          "(n_h, n_x + n_u), n_h = len(equality(...))"),
}
_ARGS_TEXT = {4: "x, u, p C-contiguous float64 arrays and t a float64",
              2: "x, p C-contiguous float64 arrays"}

#: the controls of the probe: u = 0 at t = 0 (where the outputs must be finite), else 0.1
PROBE_U = (0.0, 0.1)
#: padding around each argument in the probe (entries on each side)
PAD = 32
#: longest extension of an argument tried to locate an index the bounds check tripped on
MAX_EXTENSION = 1 << 20
#: the ``jacobian=`` names of ``discretize`` and the kernels' modes
_MODES = {"forward": K.FORWARD, "central": K.CENTRAL, "analytic": K.ANALYTIC}


# ---------------------------------------------------------------- 1. types
def _expected(name):
    argtypes, _, text = ROLES[name]
    return f"{name} must be a numba function {text} ({_ARGS_TEXT[len(argtypes)]})"


def _first_line(exc):
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("Failed in nopython mode")]
    return lines[0] if lines else type(exc).__name__


def _return_hint(rt, want):
    if isinstance(rt, (types.Integer, types.IntegerLiteral, types.Boolean,
                       types.BooleanLiteral)):
        return " (return a float, e.g. 0.0 rather than 0)"
    if isinstance(rt, types.Array):
        if rt.dtype != types.float64:
            return f" (an array of {rt.dtype}: create it with dtype=np.float64)"
        if rt.ndim != getattr(want, "ndim", -1):
            return f" (a {rt.ndim}-D array)"
        if rt.mutable is False:
            return " (a read-only array, e.g. a global constant: return a copy)"
        if rt.layout != "C":
            return (" (a non-contiguous view such as M[:, 0]: return a fresh array, "
                    "e.g. np.ascontiguousarray(M[:, 0]))")
    return ""


def check_signature(fn, name):
    """Compile ``fn`` for its kernel argument types; raise TypeError unless it returns
    exactly what the kernel reads. Returns nothing."""
    argtypes, want, _ = ROLES[name]
    try:
        params = list(inspect.signature(fn.py_func).parameters.values())
    except (TypeError, ValueError):
        params = None
    if params is not None and not any(p.kind == p.VAR_POSITIONAL for p in params):
        if len(params) != len(argtypes):
            names = ", ".join(p.name for p in params)
            raise TypeError(f"{_expected(name)}, but it takes {len(params)} argument"
                            f"{'' if len(params) == 1 else 's'} ({names})")
    if argtypes not in fn.overloads:
        try:
            fn.compile(argtypes)
        except RuntimeError as exc:
            if "compilation disabled" not in str(exc):
                raise
            sigs = "; ".join(f"{s.return_type}({', '.join(map(str, s.args))})"
                             for s in fn.nopython_signatures)
            raise TypeError(
                f"{_expected(name)}, but its explicit signature [{sigs}] does not take "
                "them: write float64[::1] instead of float64[:] or drop the signature"
            ) from None
        except nb_errors.NumbaError as exc:
            raise TypeError(f"{_expected(name)}; numba cannot compile it for these "
                            f"argument types: {_first_line(exc)}") from exc
    rt = fn.overloads[argtypes].signature.return_type
    if rt != want:
        raise TypeError(f"{_expected(name)}, but it returns {rt}{_return_hint(rt, want)}")


# ---------------------------------------------------------------- 2. probe
_BOUNDS_CHECKED = weakref.WeakKeyDictionary()


def bounds_checked(fn, name=None):
    """``fn`` compiled again with ``boundscheck=True`` (memoised; cached on disk when
    ``fn`` is). The copy has its own name so its cache entry never replaces ``fn``'s.
    With the role ``name`` (a key of :data:`ROLES`) it is compiled for the kernel's
    argument types, ready to be passed to a kernel."""
    try:
        checked = _BOUNDS_CHECKED[fn]
    except (KeyError, TypeError):
        checked = _bounds_checked(fn)
    if name is not None:
        argtypes = ROLES[name][0]
        if argtypes not in checked.overloads:
            checked.compile(argtypes)
    return checked


def _bounds_checked(fn):
    py = fn.py_func
    copy = pytypes.FunctionType(py.__code__, py.__globals__, py.__name__, py.__defaults__,
                                py.__closure__)
    copy.__qualname__ = py.__qualname__ + "__bptt_boundscheck"
    copy.__module__ = py.__module__
    copy.__kwdefaults__ = py.__kwdefaults__
    opts = dict(fn.targetoptions, boundscheck=True)
    opts.pop("nopython", None)
    cached = type(getattr(fn, "_cache", None)).__name__ not in ("NullCache", "NoneType")
    try:
        checked = njit(cache=cached, **opts)(copy)
    except Exception:   # no cache locator (e.g. exec'd source): compile without cache
        checked = njit(**opts)(copy)
    try:
        _BOUNDS_CHECKED[fn] = checked
    except TypeError:
        pass
    return checked


def _outcome(fn, args):
    """Result of ``fn(*args)`` in a comparable form: ('ok', value) or ('raised', exc)."""
    try:
        out = fn(*args)
    except Exception as exc:   # noqa: BLE001 - any exception is an outcome
        return ("raised", exc)
    return ("ok", np.array(out, copy=True) if isinstance(out, np.ndarray) else out)


def _same(a, b):
    if a[0] != b[0]:
        return False
    if a[0] == "raised":
        return type(a[1]) is type(b[1]) and str(a[1]) == str(b[1])
    va, vb = a[1], b[1]
    if isinstance(va, np.ndarray) or isinstance(vb, np.ndarray):
        return (isinstance(va, np.ndarray) and isinstance(vb, np.ndarray)
                and va.shape == vb.shape and np.array_equal(va, vb, equal_nan=True))
    return va == vb or (va != va and vb != vb)


def _padded(arr, value, mark=None):
    """``arr`` as a C-contiguous view into a buffer padded with ``value`` on both sides;
    ``mark = (position, other)`` sets one padding entry (position < 0: before the start)."""
    buf = np.full(arr.size + 2 * PAD, value)
    buf[PAD:PAD + arr.size] = arr
    if mark is not None:
        pos, other = mark
        buf[PAD + arr.size + pos if pos >= 0 else PAD + pos] = other
    return buf, buf[PAD:PAD + arr.size]


class Probe:
    """Runs the callables of one problem at its probe points (see the module docstring)."""

    def __init__(self, n_x, n_u, n_p, where=None):
        self.sizes = {"x": ("n_x = len(x0)", n_x), "u": ("n_u", n_u), "p": ("len(params)", n_p)}
        self.where = where      # the place named in messages (default: the probe point)

    def _where(self, t):
        if self.where is not None:
            return self.where
        return f"at the probe point x = x0, u = {PROBE_U[t > 0]:g}, t = {t:g}"

    def run(self, fn, name, args, t):
        """Call ``fn`` (and its bounds-checked copy) at ``args``; return its output.

        Raises IndexError for an out-of-range index, ValueError for a write into an
        argument; an exception of ``fn`` itself is returned as ('raised', exc)."""
        names = ("x", "u", "t", "p") if len(args) == 4 else ("x", "p")
        arrays = [i for i, a in enumerate(args) if isinstance(a, np.ndarray)]
        copies = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        res = _outcome(bounds_checked(fn), copies)
        if res[0] == "raised" and isinstance(res[1], IndexError):
            raise IndexError(self._index_message(fn, name, args, names, arrays, t)) from res[1]
        for i in arrays:
            changed = np.flatnonzero(copies[i] != args[i])
            if changed.size:
                j = changed[0]
                raise ValueError(
                    f"{name} writes into its argument {names[i]} ({names[i]}[{j}] changed "
                    f"from {args[i][j]:g} to {copies[i][j]:g} {self._where(t)}): callables "
                    "must not modify x, u or p (the kernels' states, controls and the "
                    "problem's parameters); work on a copy")
        for i in arrays:        # reads and writes past the ends inside called functions
            self._padding(fn, name, args, names, i, t)
        return res

    def _index_message(self, fn, name, args, names, arrays, t):
        """Which argument and index the bounds check tripped on: the shortest extension
        of one argument that removes the IndexError, then its last entry tells reads
        from writes."""
        checked = bounds_checked(fn)

        def call(i, extra, last=0.0):
            a = [x.copy() if isinstance(x, np.ndarray) else x for x in args]
            a[i] = np.concatenate([args[i], np.zeros(extra)])
            a[i][-1:] = last if extra else a[i][-1:]
            res = _outcome(checked, a)
            return not (res[0] == "raised" and isinstance(res[1], IndexError)), res, a[i]

        for i in arrays:
            hi = 1
            while hi <= MAX_EXTENSION and not call(i, hi)[0]:
                hi *= 2
            if hi > MAX_EXTENSION:
                continue
            lo = hi // 2            # fails at lo (or lo = 0), passes at hi
            while hi - lo > 1:
                mid = (lo + hi) // 2
                lo, hi = (lo, mid) if call(i, mid)[0] else (mid, hi)
            index = args[i].size + hi - 1
            _, ra, va = call(i, hi, 0.0)
            _, rb, _ = call(i, hi, -1234.5)
            if not _same(ra, rb):
                return self._oob(name, names[i], index, t)
            if va[-1] != 0.0:
                return self._oob(name, names[i], index, t, write=True)
            return (f"{name} indexes {names[i]} out of range {self._where(t)} (numba's bounds "
                    f"check; {names[i]} has {self.sizes[names[i]][0]} = {args[i].size} "
                    "entries): a negative index below -len or one computed from the length")
        return (f"{name} indexes an array out of range {self._where(t)} (numba's bounds "
                f"check), not x, u or p (none of them longer by up to {MAX_EXTENSION} "
                "entries removes it): check its own arrays and indices")

    def _oob(self, name, arg, index, t, write=False):
        label, n = self.sizes[arg]
        valid = f"valid indices 0..{n - 1}" if n else "no valid index"
        what = "writes" if write else "reads"
        return (f"{name} {what} {arg}[{index}] {self._where(t)}, but {arg} has {label} = {n} "
                f"entries ({valid}); out of range, numba {what} arbitrary memory")

    def _padding(self, fn, name, args, names, i, t):
        def call(value, mark=None):
            buf, view = _padded(args[i], value, mark)
            a = [x.copy() if isinstance(x, np.ndarray) else x for x in args]
            a[i] = view
            return _outcome(fn, a), buf
        base, buf = call(0.0)
        n = args[i].size
        pad = np.concatenate([buf[:PAD], buf[PAD + n:]])
        if np.any(pad != 0.0):
            after = np.flatnonzero(buf[PAD + n:] != 0.0)
            index = n + after[0] if after.size else np.flatnonzero(buf[:PAD] != 0.0)[-1] - PAD
            raise IndexError(self._oob(name, names[i], index, t, write=True))
        other, _ = call(-1234.5)
        if _same(base, other):
            return
        for pos in list(range(PAD)) + [-j for j in range(1, PAD + 1)]:
            if not _same(call(0.0, (pos, -1234.5))[0], base):
                raise IndexError(self._oob(name, names[i], n + pos if pos >= 0 else pos, t))
        raise IndexError(f"{name} reads past the end of {names[i]} {self._where(t)} "
                         "(its result changes with the memory next to the array)")


def probe(problem):
    """Run every callable of ``problem`` at its probe points; return ``(n_g, n_h, n_b)``.

    The first point, ``(x0, 0, 0, p)``, must give finite values (FloatingPointError);
    every point must give the same output lengths (ValueError)."""
    pr = problem
    pb = Probe(pr.n_x, pr.n_u, pr.params.size)
    times = (0.0, 0.5 * pr.tf, pr.tf)
    lengths = {"dynamics": pr.n_x}
    for name in ("dynamics", "running_cost", "inequality", "equality", "dynamics_jacobian",
                 "running_cost_gradient", "inequality_jacobian", "equality_jacobian",
                 "terminal_cost", "final"):
        fn = getattr(pr, name)
        if fn is None:
            continue
        two = len(ROLES[name][0]) == 2
        for t in (times[:1] if two else times):
            args = (pr.x0, pr.params) if two else (pr.x0, np.full(pr.n_u, PROBE_U[t > 0]), t,
                                                    pr.params)
            kind, out = pb.run(fn, name, args, t)
            if kind == "raised":
                if t == 0.0:
                    raise _same_type(out, f"{name} raised {type(out).__name__}: {out} "
                                          f"{pb._where(t)}") from out
                continue
            first = t == 0.0
            if name in _SHAPES:
                shape, text = _SHAPES[name]
                want = shape(pr, lengths)
                if out.shape != want:
                    raise ValueError(f"{name} must return shape {want} {text}, got "
                                     f"{out.shape} {pb._where(t)}")
            elif isinstance(out, np.ndarray):
                if name in lengths and out.size != lengths[name]:
                    if name == "dynamics" and first:
                        raise ValueError(f"dynamics must return an array of length {pr.n_x} "
                                         f"(len(x0)), got length {out.size}")
                    raise ValueError(f"{name} returned an array of length {out.size} "
                                     f"{pb._where(t)}, but length {lengths[name]} at t = 0: "
                                     "the output length must not change")
                if out.size == 0 and name != "dynamics":
                    raise ValueError(f"{name} returned an empty array {pb._where(t)}; the "
                                     f"kernels would never call it: pass {name}=None instead")
                lengths[name] = out.size
            if first and not np.all(np.isfinite(out)):
                raise FloatingPointError(f"{name} returned non-finite values at x0: {out}")
    return lengths.get("inequality", 0), lengths.get("equality", 0), lengths.get("final", 0)


def _same_type(exc, message):
    """An exception of ``exc``'s type with ``message`` (RuntimeError if the type cannot)."""
    try:
        new = type(exc)(message)
    except Exception:   # noqa: BLE001 - exotic constructor
        return RuntimeError(message)
    return new if str(new) == message else RuntimeError(message)


# ---------------------------------------------------------------- user derivatives
#: derivative callable -> the callable it differentiates
_DERIVATIVE_OF = {"dynamics_jacobian": "dynamics", "running_cost_gradient": "running_cost",
                  "inequality_jacobian": "inequality", "equality_jacobian": "equality"}
#: relative tolerance of the comparison with central differences (their error at the
#: probe points is ~1e-10 relative for smooth functions)
DERIVATIVE_RTOL = 1e-4


def _central(fn, x, u, t, p, j, h):
    n = x.size
    out = []
    for s in (1.0, -1.0):
        z = np.concatenate([x, u])
        z[j] = z[j] + s * h
        out.append(np.asarray(fn(z[:n].copy(), z[n:].copy(), t, p.copy()), dtype=np.float64))
        if s > 0:
            hp = z[j] - (x[j] if j < n else u[j - n])
        else:
            hm = (x[j] if j < n else u[j - n]) - z[j]
    return (out[0] - out[1]) / (hp + hm)


def check_derivatives(problem):
    """Compare each user derivative with central differences of the function it
    differentiates at the probe points; ValueError naming the callable, the entry and
    both values on a mismatch beyond :data:`DERIVATIVE_RTOL` (at two step sizes, so a
    kink next to a probe point is not taken for a wrong derivative)."""
    pr = problem
    n, m = pr.n_x, pr.n_u
    p = pr.params
    for deriv, base in _DERIVATIVE_OF.items():
        dfn, fn = getattr(pr, deriv), getattr(pr, base)
        if dfn is None or fn is None:
            continue
        for t in (0.0, 0.5 * pr.tf, pr.tf):
            x, u = pr.x0.copy(), np.full(m, PROBE_U[t > 0])
            try:
                D = np.asarray(dfn(x.copy(), u.copy(), t, p.copy()), dtype=np.float64)
                f0 = np.asarray(fn(x.copy(), u.copy(), t, p.copy()), dtype=np.float64)
            except Exception:   # noqa: BLE001 - the probe reports raising callables
                continue
            if not (np.all(np.isfinite(D)) and np.all(np.isfinite(f0))):
                continue
            D = D.reshape(-1, n + m)
            z = np.concatenate([x, u])
            for j in range(n + m):
                scale = max(1.0, abs(z[j]))
                cols = [_central(fn, x, u, t, p, j, h * scale).ravel()
                        for h in (K.H_CENTRAL, 1e-3 * K.H_CENTRAL ** 0.5)]
                ref = np.maximum(1.0, np.maximum(np.abs(D[:, j]), np.abs(cols[0])))
                ref = np.maximum(ref, np.abs(f0.ravel()) / scale)
                bad = np.all([np.abs(D[:, j] - c) > DERIVATIVE_RTOL * ref for c in cols],
                             axis=0)
                if np.any(bad):
                    r = int(np.flatnonzero(bad)[0])
                    var = f"x[{j}]" if j < n else f"u[{j - n}]"
                    entry = f"[{j}]" if deriv == "running_cost_gradient" else f"[{r}, {j}]"
                    of = base if deriv == "running_cost_gradient" else f"{base}[{r}]"
                    raise ValueError(
                        f"{deriv}{entry} = {D[r, j]:.9g} at the probe point x = x0, "
                        f"u = {PROBE_U[t > 0]:g}, t = {t:g}, but central differences of "
                        f"{base} give d {of} / d {var} = {cols[0][r]:.9g}: the derivative "
                        "is wrong (or pass check_derivatives=False to skip this check)")


# ---------------------------------------------------------------- 3. replay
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
    if name in _SHAPES:
        shape, text = _SHAPES[name]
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
                    kind, out = _outcome(fn, args)
                if kind == "raised":
                    new = _same_type(out, f"{name} raised {type(out).__name__}: {out} "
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


# ---------------------------------------------------------------- memory
def available_memory():
    """Bytes of memory available to a new allocation (MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(N, n_x, n_u):
    """Raise MemoryError, naming N and the bytes, if one gradient's buffers cannot fit.

    One forward and one backward pass hold states, slopes and adjoints
    (3 (N+1) n_x floats), cost state and running cost (2 (N+1)), controls and
    gradient (2 N n_u)."""
    need = 8 * ((N + 1) * (3 * n_x + 2) + 2 * N * n_u)
    avail = available_memory()
    if avail is not None and need > avail:
        raise MemoryError(
            f"N = {N} needs {need / 2**30:.3g} GiB ({need} bytes) for the trajectory, slope, "
            f"adjoint and gradient buffers of n_x = {n_x}, n_u = {n_u}, more than the "
            f"{avail / 2**30:.3g} GiB of memory available: choose a smaller N")
