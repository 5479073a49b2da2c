"""The map as one labelled dataset: :func:`load` assembles the store into xarray.

Dimensions ``configuration x mu x speed x manoeuvre`` for every task's scalars
(``task.SCALARS``), ``status`` (``"ok"``, ``"failed"``, ``"missing"`` where the task
has not finished), ``message``, ``solver_status`` (the optimiser's: converged,
max_iter, no_progress, ...; ``simulated`` for the passive car) and ``worker``; ``driver_*`` variables over
``speed`` for the ideal-driver tasks; trajectories over an extra ``time`` (or
``step`` for the controls) dimension, NaN where a task has no trajectory.
"""

from __future__ import annotations

import json
import os

import numpy as np

from .grid import from_dict
from .store import SCHEMA, StoreError, scan
from .task import SCALARS, TRAJ_KEYS

__all__ = ["load", "STATUS_MISSING"]

STATUS_MISSING = "missing"


def load(out, trajectories=True):
    """The study in ``out`` as an ``xarray.Dataset`` (see the module docstring).

    Only valid task files are read (checksum, schema and spec checked); the
    dataset's ``attrs`` say how many tasks are finished, failed and missing."""
    import xarray as xr
    path = os.path.join(out, "grid.json")
    try:
        with open(path, encoding="utf-8") as fh:
            meta = json.load(fh)
    except (OSError, ValueError) as exc:
        raise StoreError(f"{out!r} is not a map study directory (no readable grid.json: {exc})")
    if meta.get("schema") != SCHEMA:
        raise StoreError(f"{path}: schema {meta.get('schema')!r}, expected {SCHEMA!r}")
    g = from_dict(meta["grid"], path)
    tasks = g.tasks()
    finished, _ = scan(out, tasks)
    dims = ("configuration", "mu", "speed", "manoeuvre")
    shape = (len(g.configurations), len(g.mu), len(g.speed), len(g.manoeuvres))
    index = {"configuration": {c: i for i, c in enumerate(g.configurations)},
             "mu": {m: i for i, m in enumerate(g.mu)},
             "speed": {v: i for i, v in enumerate(g.speed)},
             "manoeuvre": {m: i for i, m in enumerate(g.manoeuvres)}}
    sc = {k: np.full(shape, np.nan) for k in SCALARS}
    status = np.full(shape, STATUS_MISSING, dtype=object)
    message = np.full(shape, "", dtype=object)
    worker = np.full(shape, "", dtype=object)
    solver = np.full(shape, "", dtype=object)
    dsc = {k: np.full(len(g.speed), np.nan) for k in SCALARS}
    dstatus = np.full(len(g.speed), STATUS_MISSING, dtype=object)
    dmessage = np.full(len(g.speed), "", dtype=object)
    t_coord = None
    traj, dtraj = {}, {}
    for tid, s, dep in tasks:
        if tid not in finished:
            continue
        header, arrays = finished[tid]
        if dep is None:
            j = index["speed"][s["speed"]]
            for k in SCALARS:
                dsc[k][j] = header["scalars"].get(k, np.nan)
            dstatus[j], dmessage[j] = header["status"], header["message"]
            target, at = dtraj, (j,)
            lead = (len(g.speed),)
        else:
            at = (index["configuration"][s["configuration"]], index["mu"][s["mu"]],
                  index["speed"][s["speed"]], index["manoeuvre"][s["manoeuvre"]])
            for k in SCALARS:
                sc[k][at] = header["scalars"].get(k, np.nan)
            status[at], message[at], worker[at] = (header["status"], header["message"],
                                                   header["worker"])
            solver[at] = header.get("solver_status", "")
            target, lead = traj, shape
        if not trajectories:
            continue
        for k in TRAJ_KEYS + ("u",):
            if k not in arrays:
                continue
            a = arrays[k]
            if k == "t":
                t_coord = a.astype(float) if t_coord is None else t_coord
                continue
            if k not in target:
                target[k] = np.full(lead + a.shape, np.nan, dtype=np.float32)
            target[k][at] = a
    coords = {"configuration": list(g.configurations), "mu": list(g.mu),
              "speed": list(g.speed), "manoeuvre": list(g.manoeuvres)}
    data = {k: (dims, v) for k, v in sc.items()}
    data.update(status=(dims, status.astype(str)), message=(dims, message.astype(str)),
                worker=(dims, worker.astype(str)), solver_status=(dims, solver.astype(str)))
    data.update({"driver_" + k: (("speed",), v) for k, v in dsc.items()})
    data.update(driver_status=(("speed",), dstatus.astype(str)),
                driver_message=(("speed",), dmessage.astype(str)))
    for prefix, src, lead_dims in (("", traj, dims), ("driver_", dtraj, ("speed",))):
        for k, a in src.items():
            extra = ("time",) if k != "u" else ("step", "channel")
            data[prefix + "traj_" + k] = (lead_dims + extra, a)
    if t_coord is not None:
        coords["time"] = t_coord
    n_ok = int(np.sum(status == "ok")) + int(np.sum(dstatus == "ok"))
    n_failed = int(np.sum(status == "failed")) + int(np.sum(dstatus == "failed"))
    attrs = {"grid": json.dumps(g.as_dict()), "schema": SCHEMA, "tasks": len(tasks),
             "ok": n_ok, "failed": n_failed, "missing": len(tasks) - n_ok - n_failed}
    return xr.Dataset(data, coords=coords, attrs=attrs)
