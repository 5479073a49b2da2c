"""The design-space study (chapter 10, "The map"): ``python -m bptt.study``.

For every actuator configuration, road friction mu, entry speed and manoeuvre,
one optimal-control problem (:mod:`.task`), run on dask.distributed or in-process
(:mod:`.engine`), each finished task committed atomically by the client
(:mod:`.store`) and the whole assembled as one labelled ``xarray.Dataset``
(:func:`load`). Grids: :mod:`.grid` (``tiny``, ``full`` or a file).
"""

from .dataset import load
from .engine import StudyError, run_grid
from .grid import GRIDS, Grid, GridError, get_grid
from .store import StoreError

__all__ = ["load", "run_grid", "GRIDS", "Grid", "GridError", "get_grid", "StudyError",
           "StoreError"]
