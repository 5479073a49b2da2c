"""The map's store on disk: one file per finished task, committed by rename.

Layout of a study directory::

    DIR/grid.json              the grid (written once, before any task)
    DIR/tasks/<task id>.npz    one finished task: arrays + a JSON header

A task file is written by one writer (the client) to a temporary name in the same
directory, flushed to disk, then renamed to its final name (``os.replace``), so a
file under a final name is always complete. Its header carries a SHA-256 of the
header and of every array byte; a file whose checksum, schema or spec does not
match is not read as valid (it is reported and the task is run again). Temporary
files left by a killed writer are removed at the next start.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile

import numpy as np

from ..store import write_atomic

__all__ = ["SCHEMA", "StoreError", "prepare", "write_task", "read_task", "scan"]

SCHEMA = "bptt.study.map/1"


class StoreError(RuntimeError):
    """A study directory that cannot be used (one-line message)."""


def _tasks_dir(out):
    return os.path.join(out, "tasks")


def prepare(out, grid):
    """Create ``out`` (or check it) for ``grid``, before any work.

    Refuses a directory written for another grid, or one that cannot be written;
    removes temporary files of an interrupted writer."""
    try:
        os.makedirs(_tasks_dir(out), exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=_tasks_dir(out), prefix=".probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise StoreError(f"--out {out!r} is not a writable directory: {exc.strerror or exc}")
    path = os.path.join(out, "grid.json")
    want = {"schema": SCHEMA, "grid": grid.as_dict()}
    if os.path.exists(path):
        try:
            with open(path, encoding="utf-8") as fh:
                have = json.load(fh)
        except (OSError, ValueError) as exc:
            raise StoreError(f"{path} is unreadable ({exc}); remove it or use another --out")
        if have.get("schema") != SCHEMA:
            raise StoreError(f"{path} has schema {have.get('schema')!r}, expected {SCHEMA!r}; "
                             "use another --out")
        if have.get("grid") != want["grid"]:
            raise StoreError(f"{out!r} holds the study of grid {have['grid'].get('name')!r} "
                             "with other axes or options; use another --out")
    else:
        _atomic_bytes(path, (json.dumps(want, indent=1) + "\n").encode())
    for name in os.listdir(_tasks_dir(out)):
        if name.startswith(".") and ".tmp" in name:
            os.remove(os.path.join(_tasks_dir(out), name))


def _atomic_bytes(path, data: bytes):
    # one atomic-write routine for the whole study layer (temporary name, fsync, rename)
    write_atomic(path, data)


def _digest(header: dict, arrays: dict) -> str:
    h = hashlib.sha256(json.dumps(header, sort_keys=True).encode())
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_task(out, tid, spec, result, every=1):
    """Commit one finished task (``result`` of :func:`bptt.study.map.task.solve`).

    Trajectories are kept at every ``every``-th sample, as float32; the scalars, the
    cost history and a driver's steering (``steer_*``, replayed by its dependants on
    resume) are float64, exact."""
    arrays = {}
    for k, v in result.get("arrays", {}).items():
        a = np.asarray(v, float)
        if k == "cost_history" or k.startswith("steer_"):   # kept exact: resume replays them
            arrays[k] = np.ascontiguousarray(a)
        else:
            arrays[k] = np.ascontiguousarray(a[::every], dtype=np.float32)
    header = {"schema": SCHEMA, "id": tid, "spec": spec, "status": result["status"],
              "message": result.get("message", ""),
              "solver_status": result.get("solver_status", ""), "worker": result.get("worker", ""),
              "scalars": {k: float(v) for k, v in result["scalars"].items()},
              "trajectory_every": every}
    header["sha256"] = _digest(header, arrays)
    buf = io.BytesIO()
    np.savez(buf, __header__=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays)
    _atomic_bytes(os.path.join(_tasks_dir(out), tid + ".npz"), buf.getvalue())


def read_task(path, spec=None):
    """``(header, arrays)`` of a task file, or ``None`` if it is not a valid entry
    (truncated, wrong checksum or schema, or not the spec asked for)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(bytes(z["__header__"]).decode())
            arrays = {k: z[k] for k in z.files if k != "__header__"}
    except Exception:   # any unreadable file is simply not a finished task
        return None
    digest = header.pop("sha256", None)
    if header.get("schema") != SCHEMA or digest != _digest(header, arrays):
        return None
    if spec is not None and header.get("spec") != spec:
        return None
    return header, arrays


def scan(out, tasks):
    """``(finished, invalid)``: the ids of ``tasks`` (``[(id, spec, dep)]``) with a valid
    file, and those whose file exists but is not valid (they are run again)."""
    finished, invalid = {}, []
    d = _tasks_dir(out)
    for tid, s, _ in tasks:
        path = os.path.join(d, tid + ".npz")
        if not os.path.exists(path):
            continue
        entry = read_task(path, s)
        if entry is None:
            invalid.append(tid)
        else:
            finished[tid] = entry
    return finished, invalid
