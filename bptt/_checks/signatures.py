"""Types of the user callables, checked when a Problem is built (:func:`check_signature`).

Each callable is compiled for the kernel's argument types and its numba return type
must be exactly the one the kernel reads (``float64`` or a C-contiguous ``float64``
array). A non-contiguous view (``M[:, 0]``), a float32/int64 array, ``return 0``, an
explicit ``float64[:]`` signature or a wrong number of arguments ends here, in one
sentence naming the callable and the expected signature.
"""

from __future__ import annotations

import inspect

from numba import types
from numba.core import errors as nb_errors

from .. import _signatures as sig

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
    "dynamics_param_jacobian": (VEC4, sig.MAT, "dphi/dp(x, u, t, p) -> float64[:, ::1] of "
                                               "shape (n_x, n_c)"),
    "running_cost_param_gradient": (VEC4, sig.VEC, "dF0/dp(x, u, t, p) -> float64[::1] of "
                                                   "length n_c"),
    "terminal_cost_param_gradient": (VEC2, sig.VEC, "dPhi0/dp(x, p) -> float64[::1] of "
                                                    "length n_c"),
    "running_cost_hessian": (VEC4, sig.MAT, "d2F0(x, u, t, p) -> float64[:, ::1] of shape "
                                            "(n_x + n_u, n_x + n_u)"),
}
_ARGS_TEXT = {4: "x, u, p C-contiguous float64 arrays and t a float64",
              2: "x, p C-contiguous float64 arrays"}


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

