"""The memory guard of a discretisation (:func:`check_memory`)."""

from __future__ import annotations

import os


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
