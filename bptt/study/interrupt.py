"""Interrupts (Ctrl-C, SIGINT) that are never lost.

numba swallows a ``KeyboardInterrupt`` raised while it compiles (measured: a
SIGINT during the compilation of a small function, numba 0.68.1, and the script
runs on), and a cold cache means minutes of compiling. So a run interrupted then
went on to the end and wrote its output as if nothing had happened. The CLIs
run under :func:`sticky`, whose handler also records the signal; the results
store checks the record (:func:`check`) before it writes anything, so a swallowed
interrupt is raised at the next checkpoint, before a file is touched.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["sticky", "check", "Interrupted"]

_seen = threading.Event()


class Interrupted(KeyboardInterrupt):
    """An interrupt that arrived earlier and was swallowed (e.g. by a numba compile)."""


def _handler(signum, frame):
    _seen.set()
    raise KeyboardInterrupt


@contextmanager
def sticky():
    """Record SIGINT while the block runs (the main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _seen.clear()
    old = signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        _seen.clear()


def check():
    """Raise :class:`Interrupted` if a SIGINT was recorded by :func:`sticky`."""
    if _seen.is_set():
        raise Interrupted("interrupted (SIGINT)")
