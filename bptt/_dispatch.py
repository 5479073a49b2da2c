"""Memoised addresses of the user's callables when a kernel receives them (beyond the paper).

Every kernel takes the user's functions as numba first-class function arguments
(:mod:`bptt._signatures`). On each call numba converts each such argument by asking
``numba.experimental.function_type`` for two addresses of its compiled overload
(the C wrapper's and the jitted function's), a lookup that costs tens of
microseconds per argument per call, paid again on every call of every kernel
although the addresses never change while the overload exists. :func:`install`
wraps the two look-ups with a memo per (function, signature), keyed weakly on the
function object and checked against the function's current overload on every use
(a recompiled function gets its new address). Calls, return values and exceptions
are unchanged: the same addresses are used, only not looked up again.

If this numba does not have the two functions, nothing is changed.
"""

import weakref

__all__ = ["install", "installed"]

_state = {"installed": False}


def _memoised(original, slot, memo):
    def lookup(func, sig):
        overloads = getattr(func, "overloads", None)
        if overloads is None:           # not a jitted dispatcher: numba's own path
            return original(func, sig)
        try:
            per = memo.get(func)
            if per is None:
                per = memo.setdefault(func, {})
        except TypeError:               # not weak-referenceable
            return original(func, sig)
        # numba types are interned: their ids name the signature without hashing it (the
        # entry holds the signature, so the ids stay taken while it exists)
        key = (slot, id(sig.return_type)) + tuple(map(id, sig.args))
        hit = per.get(key)
        if hit is not None:
            cres, addr, _ = hit
            for c in overloads.values():    # still this overload (not recompiled)?
                if c is cres:
                    return addr
        addr = original(func, sig)
        cres = overloads.get(tuple(sig.args))
        if cres is not None:
            per[key] = (cres, addr, sig)
        return addr
    lookup.__wrapped__ = original
    return lookup


def install():
    """Memoise numba's address look-ups of first-class function arguments (idempotent)."""
    if _state["installed"]:
        return True
    try:
        from numba.experimental import function_type as ft
        w, j = ft._get_wrapper_address, ft._get_jit_address
    except (ImportError, AttributeError):
        return False
    memo = weakref.WeakKeyDictionary()
    ft._get_wrapper_address = _memoised(w, 0, memo)
    ft._get_jit_address = _memoised(j, 1, memo)
    _state["installed"] = True
    return True


def installed():
    return _state["installed"]
