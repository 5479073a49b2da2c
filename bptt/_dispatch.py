"""Cheaper conversion of the user's callables when a kernel receives them (beyond the paper).

Every kernel takes the user's functions as numba first-class function arguments
(:mod:`bptt._signatures`). On each call numba, for each such argument,

1. types it (its ``_numba_type_``: a new ``types.Dispatcher`` built and interned), and
2. converts it by asking ``numba.experimental.function_type`` for two addresses of
   its compiled overload (the C wrapper's and the jitted function's),

tens of microseconds per argument per call, paid again on every call of every kernel
although neither the type nor the addresses change while the overload exists.
:func:`install` keeps both:

- the type, once per function (``_numba_type_`` computed on first use and then kept
  on the function, as ``functools.cached_property`` does);
- the addresses, in a memo on the function per signature, valid while its overloads
  are unchanged: a counter on the function counts every change of its
  overloads (``add_overload``, and the reset of a recompile), and a memo entry made
  under another count is looked up afresh.

Calls, return values and exceptions are unchanged: the same type and the same
addresses are used, only not computed again. If this numba lacks any of the hooks,
nothing is changed.
"""

import functools

__all__ = ["install", "installed"]

_state = {"installed": False}
_GEN = "_bptt_overloads_generation"   # instance attribute: count of overload changes
_MEMO = "_bptt_addresses"              # instance attribute: (slot, signature) -> address


def _counting(method):
    """Wrap a method that changes a dispatcher's overloads: bump its count before and
    after (a lookup during the change never matches an entry of either side)."""
    @functools.wraps(method)
    def changed(self, *args, **kwargs):
        d = self.__dict__
        d[_GEN] = d.get(_GEN, 0) + 1
        try:
            return method(self, *args, **kwargs)
        finally:
            d[_GEN] = d.get(_GEN, 0) + 1
    changed.__wrapped__ = method
    return changed


def _memoised(original, slot, dispatcher_class):
    def lookup(func, sig):
        d = getattr(func, "__dict__", None)
        memo = None if d is None else d.get(_MEMO)
        # the key is the signature object's id: the entry holds the object, so its id is
        # not reused while the entry exists (numba passes the same object at each call site)
        key = (slot, id(sig))
        if memo is not None:
            hit = memo.get(key)
            if hit is not None and hit[0] == d.get(_GEN, 0):
                return hit[1]
        addr = original(func, sig)      # may compile, which changes the count
        if isinstance(func, dispatcher_class) and tuple(sig.args) in func.overloads:
            if memo is None:
                memo = d.setdefault(_MEMO, {})
            memo[key] = (d.get(_GEN, 0), addr, sig)
        return addr
    lookup.__wrapped__ = original
    return lookup


def install():
    """Keep the numba type and the addresses of first-class function arguments (idempotent)."""
    if _state["installed"]:
        return True
    try:
        from numba.core.dispatcher import Dispatcher
        from numba.experimental import function_type as ft
        w, j = ft._get_wrapper_address, ft._get_jit_address
        add, reset = Dispatcher.add_overload, Dispatcher._reset_overloads
        numba_type = Dispatcher._numba_type_.fget
    except (ImportError, AttributeError):
        return False
    Dispatcher.add_overload = _counting(add)
    Dispatcher._reset_overloads = _counting(reset)
    # interned, so the kept object is the one numba would build again; a non-data
    # descriptor: after the first use the instance's entry is read without a call
    kept = functools.cached_property(numba_type)
    kept.__set_name__(Dispatcher, "_numba_type_")
    Dispatcher._numba_type_ = kept

    ft._get_wrapper_address = _memoised(w, 0, Dispatcher)
    ft._get_jit_address = _memoised(j, 1, Dispatcher)
    _state["installed"] = True
    return True


def installed():
    return _state["installed"]
