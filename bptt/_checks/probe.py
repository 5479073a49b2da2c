"""The probe run of the user callables (:func:`probe`) and their bounds-checked copies.

Each callable runs at ``x0`` with ``u = 0, t = 0`` and ``u = 0.1, t = tf/2, tf`` on
copies of its arguments, compiled once more with ``boundscheck=True``
(:func:`bounds_checked`); a changed copy (a write into ``x``, ``u`` or ``p``) or an
out-of-range index is an error naming the argument and the index. Reads past the end
made inside functions the callable calls (which the bounds check does not reach) are
found by running it on arguments placed inside larger buffers and changing only the
padding.
"""

from __future__ import annotations

import types as pytypes
import weakref

import numpy as np
from numba import njit

from .signatures import ROLES

#: derivative callables: their output shape, from the problem's sizes and the probed lengths
SHAPES = {
    "dynamics_jacobian": (lambda pr, ln: (pr.n_x, pr.n_x + pr.n_u), "(n_x, n_x + n_u)"),
    "running_cost_gradient": (lambda pr, ln: (pr.n_x + pr.n_u,), "(n_x + n_u,)"),
    "inequality_jacobian": (lambda pr, ln: (ln.get("inequality", 0), pr.n_x + pr.n_u),
                            "(n_g, n_x + n_u), n_g = len(inequality(...))"),
    "equality_jacobian": (lambda pr, ln: (ln.get("equality", 0), pr.n_x + pr.n_u),
                          "(n_h, n_x + n_u), n_h = len(equality(...))"),
    "dynamics_param_jacobian": (lambda pr, ln: (pr.n_x, pr.param_derivative_columns.size),
                                "(n_x, n_c), n_c = len(param_derivative_columns)"),
    "running_cost_param_gradient": (lambda pr, ln: (pr.param_derivative_columns.size,),
                                    "(n_c,), n_c = len(param_derivative_columns)"),
    "terminal_cost_param_gradient": (lambda pr, ln: (pr.param_derivative_columns.size,),
                                     "(n_c,), n_c = len(param_derivative_columns)"),
    "running_cost_hessian": (lambda pr, ln: (pr.n_x + pr.n_u, pr.n_x + pr.n_u),
                             "(n_x + n_u, n_x + n_u)"),
}
#: the controls of the probe: u = 0 at t = 0 (where the outputs must be finite), else 0.1
PROBE_U = (0.0, 0.1)
#: padding around each argument in the probe (entries on each side)
PAD = 32
#: longest extension of an argument tried to locate an index the bounds check tripped on
MAX_EXTENSION = 1 << 20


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


def outcome(fn, args):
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
        res = outcome(bounds_checked(fn), copies)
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
            res = outcome(checked, a)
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
            return outcome(fn, a), buf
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
                 "running_cost_hessian", "dynamics_param_jacobian",
                 "running_cost_param_gradient", "terminal_cost", "final",
                 "terminal_cost_param_gradient"):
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
                    raise same_type(out, f"{name} raised {type(out).__name__}: {out} "
                                          f"{pb._where(t)}") from out
                continue
            first = t == 0.0
            if name in SHAPES:
                shape, text = SHAPES[name]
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


def same_type(exc, message):
    """An exception of ``exc``'s type with ``message`` (RuntimeError if the type cannot)."""
    try:
        new = type(exc)(message)
    except Exception:   # noqa: BLE001 - exotic constructor
        return RuntimeError(message)
    return new if str(new) == message else RuntimeError(message)

