"""Checks of the user callables: types when a Problem is built, a probe run, and a replay.

The kernels (:mod:`bptt._kernels`) trust the callables for everything but the
length of what they return, so :class:`bptt.Problem` checks the rest once:

1. *Types* (:mod:`.signatures`, :func:`check_signature`): each callable is
   compiled for the kernel's argument types and its numba return type must be exactly the one
   the kernel reads (``float64`` or a C-contiguous ``float64`` array). A
   non-contiguous view (``M[:, 0]``), a float32/int64 array, ``return 0``,
   an explicit ``float64[:]`` signature or a wrong number of arguments ends
   here, in one sentence naming the callable and the expected signature.
2. *Probe* (:mod:`.probe`, :func:`probe`; the user's derivatives against
   central differences in :mod:`.derivatives`): each callable runs at ``x0``
   with ``u = 0, t = 0`` and ``u = 0.1, t = tf/2, tf`` on copies of its
   arguments, compiled once more with
   ``boundscheck=True``; a changed copy (a write into ``x``, ``u`` or ``p``)
   or an out-of-range index is an error naming the argument and the index.
   Reads past the end made inside functions the callable calls (which the
   bounds check does not reach) are found by running it on arguments placed
   inside larger buffers and changing only the padding.
3. *Replay* (:mod:`.replay`, :func:`step_failure`): when a kernel reports an
   exception at a step, that step is evaluated again in Python, callable by callable, in the
   kernel's order and at its points (RK4 stages, finite-difference points),
   and the first failure is raised with the callable, the step and the time.

The memory guard of a discretisation is :mod:`.memory`.
"""

from .derivatives import check_derivatives
from .memory import available_memory, check_memory
from .probe import bounds_checked, probe
from .replay import (NonFiniteError, nonfinite_failure, point_failure, point_nonfinite, replay,
                     step_failure)
from .signatures import ROLES, check_signature

__all__ = ["ROLES", "check_signature", "probe", "check_derivatives", "bounds_checked",
           "NonFiniteError", "check_memory", "available_memory", "step_failure",
           "nonfinite_failure", "point_nonfinite", "point_failure", "replay"]
