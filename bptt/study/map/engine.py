"""Run a grid: in-process (``workers=0``) or on dask.distributed, resumable.

The client is the one writer: every task result comes back to it and is committed
to the store (:mod:`.store`) as soon as it returns. Tasks whose file is already
valid are skipped (counted); a driver task runs before the tasks that replay its
steering (a dask dependency). Faults: an exception escaping a task is retried
(``retries``); a worker that dies mid-task has its task rescheduled elsewhere by
the scheduler; a task that still fails is recorded as ``failed`` with its message
and the study goes on.
"""

from __future__ import annotations

import os
import sys
import time

from .. import interrupt
from .grid import get_grid
from .store import prepare, scan, write_task
from .task import STEER_KEYS, solve

__all__ = ["run_grid", "StudyError", "connect", "warm", "local_cluster", "run_task"]


class StudyError(RuntimeError):
    """A study that cannot start (one-line message)."""


def _worker_name():
    try:
        from distributed import get_worker
        return get_worker().name if get_worker().name is not None else get_worker().address
    except (ImportError, ValueError):
        return "in-process"


def _steer_of(dep):
    """The driver's arrays the dependants need, or an error message."""
    if dep is None:
        return None, None
    if dep["status"] != "ok":
        return None, f"the driver task at this speed failed: {dep['message']}"
    return {k: dep["arrays"]["steer_" + k] for k in STEER_KEYS}, None


def run_task(spec, dep=None, body=None):
    """Solve one task on whichever process runs it (``body``: default :func:`solve`)."""
    steer, err = _steer_of(dep)
    if err is not None:
        from .task import SCALARS
        res = {"scalars": {k: float("nan") for k in SCALARS}, "arrays": {},
               "status": "failed", "message": err}
    else:
        res = (body or solve)(spec, steer) if steer is not None else (body or solve)(spec)
    res["worker"] = str(_worker_name())
    return res


def warm(manoeuvres=("dlc",)):
    """Compile (or load from numba's cache) every kernel a task uses, on this process:
    a driver and one solve per manoeuvre, one iteration each. Returns seconds."""
    from .task import spec as mk
    t0 = time.perf_counter()
    m = {"dy_iter": 1, "lbfgs_iter": 1}
    d = solve(mk("driver", "driver", 1.0, 22.0, "dlc", m))
    steer, err = _steer_of(d)
    if err:
        raise StudyError(f"warm-up failed: {err}")
    for man in manoeuvres:
        r = solve(mk("solve", "TVD", 1.0, 22.0, man, m), steer)
        if r["status"] != "ok":
            raise StudyError(f"warm-up failed: {r['message']}")
    return time.perf_counter() - t0


def connect(address, timeout=10):
    """A dask Client of the scheduler at ``address``; one-line StudyError if unreachable."""
    from distributed import Client
    if not isinstance(address, str) or not address.strip():
        raise StudyError(f"--scheduler must be an address like tcp://host:8786, got {address!r}")
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise StudyError(f"--scheduler {address}: no dask scheduler reachable ({msg[:160]})")


def local_cluster(n):
    """A LocalCluster of ``n`` single-threaded worker processes (nannies restart a
    killed one), numba's cache directory shared."""
    from distributed import LocalCluster
    # one core per worker: numba and BLAS single-threaded (set before the worker imports them)
    env = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    if "NUMBA_CACHE_DIR" in os.environ:   # every worker reads the cache compiled once
        env["NUMBA_CACHE_DIR"] = os.environ["NUMBA_CACHE_DIR"]
    import logging
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                        dashboard_address=None, silence_logs=logging.ERROR,
                        worker_class="distributed.Nanny", env=env)


class _Progress:
    def __init__(self, total, enabled, desc):
        self.done = self.failed = self.running = 0
        self.bar = None
        if enabled and total:
            from tqdm.auto import tqdm
            self.bar = tqdm(total=total, desc=desc, unit="task", file=sys.stderr)

    def update(self, status=None):
        if status == "ok":
            self.done += 1
        elif status == "failed":
            self.failed += 1
        if self.bar is not None:
            if status is not None:
                self.bar.update(1)
            self.bar.set_postfix_str(f"done {self.done}, failed {self.failed}, "
                                     f"running {self.running}", refresh=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _failed(spec, exc):
    from .task import SCALARS
    line = (f"{type(exc).__name__}: {exc}".strip().splitlines() or [type(exc).__name__])[0]
    return {"scalars": {k: float("nan") for k in SCALARS}, "arrays": {}, "status": "failed",
            "message": line[:500], "worker": ""}


def run_grid(grid, out, workers=2, scheduler=None, progress=True, retries=2, body=None,
             log=print, client=None):
    """Run every task of ``grid`` not yet finished in ``out``; returns a summary dict.

    ``workers``: 0 runs in-process without dask (the reference); N >= 1 starts a
    ``LocalCluster`` of N single-threaded worker processes. ``scheduler``: the
    address of an existing dask cluster (then ``workers`` is ignored). ``client``: an
    existing ``distributed.Client`` (tests reuse one cluster). ``retries``: reruns
    of a task whose process raised. ``body(spec, steer=None) -> result``: the task
    body (default :func:`bptt.study.map.task.solve`). The grid, the scheduler and
    ``out`` are checked before any task runs."""
    g = get_grid(grid)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise StudyError(f"--workers must be an integer >= 0, got {workers!r}")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise StudyError(f"retries must be an integer >= 0, got {retries!r}")
    own_client = None
    if client is None and scheduler is not None:
        client = own_client = connect(scheduler)
    try:
        prepare(out, g)
        tasks = g.tasks()
        finished, invalid = scan(out, tasks)
        if invalid:
            log(f"{len(invalid)} task file(s) not valid (checksum, schema or spec): run again")
        summary = {"grid": g.name, "tasks": len(tasks), "skipped": len(finished), "done": 0,
                   "failed": 0, "invalid": len(invalid), "interrupted": False,
                   "workers": workers if client is None else None, "warm_s": {}}
        t0 = time.perf_counter()
        todo = [t for t in tasks if t[0] not in finished]
        prog = _Progress(len(todo), progress, f"map {g.name}")
        try:
            if not todo:
                pass
            elif client is None and workers == 0:
                _run_inprocess(g, out, todo, finished, body, prog, summary)
            else:
                if client is None:
                    tc = time.perf_counter()
                    cluster = local_cluster(workers)
                    own_client = client = _client_of(cluster)
                    summary["cluster_start_s"] = round(time.perf_counter() - tc, 3)
                _run_dask(client, g, out, todo, finished, body, retries, prog, summary)
        except KeyboardInterrupt:
            summary["interrupted"] = True
        finally:
            prog.close()
        summary["wall_s"] = time.perf_counter() - t0
        log(_summary_line(summary))
        if summary["interrupted"]:
            raise KeyboardInterrupt
        return summary
    finally:
        if own_client is not None:
            cluster = own_client.cluster
            own_client.close()
            if cluster is not None:
                cluster.close()


def _client_of(cluster):
    from distributed import Client
    return Client(cluster, set_as_default=False)


def _summary_line(s):
    parts = [f"{s['tasks']} tasks", f"{s['skipped']} skipped as already finished",
             f"{s['done']} done", f"{s['failed']} failed"]
    if s["invalid"]:
        parts.append(f"{s['invalid']} invalid file(s) redone")
    left = s["tasks"] - s["skipped"] - s["done"] - s["failed"]
    if s["warm_s"]:
        parts.append("warm-up " + ", ".join(f"{v:.1f} s" for v in s["warm_s"].values())
                     + " per worker")
    head = f"map {s['grid']}: " + ("interrupted: " if s["interrupted"] else "")
    tail = f"; {left} left (rerun the same command to resume)" if left else ""
    return head + ", ".join(parts) + f" in {s.get('wall_s', 0.0):.1f} s" + tail


def _record(out, g, tid, spec, res, prog, summary):
    write_task(out, tid, spec, res, g.trajectory_every)
    interrupt.check()   # after the write: the finished task is kept, the next one not started
    summary["done" if res["status"] == "ok" else "failed"] += 1
    prog.update(res["status"])


def _dep_entry(entry):
    """A finished driver's file entry in the shape of a task result."""
    header, arrays = entry
    return {"status": header["status"], "message": header["message"], "arrays": arrays}


def _run_inprocess(g, out, todo, finished, body, prog, summary):
    # single-threaded BLAS as on a worker: a threaded dot product sums in another
    # order, and the long runs then part (measured: every J differed)
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1):
        _inprocess(g, out, todo, finished, body, prog, summary)


def _inprocess(g, out, todo, finished, body, prog, summary):
    results = {}
    for tid, spec, dep in todo:
        d = None
        if dep is not None:
            d = results[dep] if dep in results else _dep_entry(finished[dep])
        prog.running = 1
        prog.update()
        res = run_task(spec, d, body)
        if dep is None:
            results[tid] = res
        _record(out, g, tid, spec, res, prog, summary)
    prog.running = 0


def _run_dask(client, g, out, todo, finished, body, retries, prog, summary):
    from distributed import as_completed
    names = list(client.scheduler_info(n_workers=-1)["workers"])
    if not names:
        raise StudyError("the dask cluster has no workers")
    # compile once on one worker (it fills numba's cache), then load it on the others
    mans = tuple(g.manoeuvres)
    first = client.run(warm, mans, workers=names[:1])
    rest = client.run(warm, mans, workers=names[1:]) if names[1:] else {}
    summary["warm_s"] = {str(k): round(v, 3) for k, v in {**first, **rest}.items()}
    futs, specs, drivers = {}, {}, {}
    for tid, spec, dep in todo:
        if dep is None:
            d = None
        elif dep in drivers:
            d = drivers[dep]
        else:
            # in a list: a dict given to scatter is a mapping of key -> data, and every
            # driver's entry would be scattered under the same keys ("arrays", ...)
            d = drivers.setdefault(dep, client.scatter([_dep_entry(finished[dep])])[0])
        f = client.submit(run_task, spec, d, body, key=f"map-{tid}", pure=False,
                          retries=retries, priority=1 if dep is None else 0)
        if dep is None:
            drivers[tid] = f
        futs[f.key] = f
        specs[f.key] = (tid, spec)
    ac = as_completed(list(futs.values()), loop=client.loop)
    try:
        for batch in ac.batches():
            for f in batch:
                tid, spec = specs[f.key]
                try:
                    res = f.result()
                except Exception as exc:   # killed too often, or raised beyond the retries
                    res = _failed(spec, exc)
                _record(out, g, tid, spec, res, prog, summary)
            try:
                prog.running = sum(len(v) for v in client.processing().values())
            except Exception:
                prog.running = 0
            prog.update()
    finally:
        for f in futs.values():
            if not f.done():
                f.cancel()
