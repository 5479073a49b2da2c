"""Scale of the map, measured and projected: ``python -m bptt.study.map.scale``.

- **throughput**: the ``tiny`` grid with 1 and 2 workers (tasks/s, efficiency =
  summed task time / (workers x wall));
- **overhead**: per task, of the scheduler and the client (no-op tasks through
  the engine's submit / as_completed loop) and of the one writer (a typical task
  file committed);
- **projection** (:func:`project`): the wall time of a grid on P workers from its
  task-time distribution, by simulating the engine's schedule (drivers first,
  each dependant ready when its driver is done, a free worker takes the first
  ready task), bounded below by the scheduler's and the writer's per-task costs.

Machine load makes wall times noisy; every task also records its own CPU time
(``cpu_s``), which the projection uses.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np

__all__ = ["project", "overhead", "throughput", "main"]


def project(drivers, dependants, workers, per_task_s=0.0, writer_s=0.0):
    """Projected wall time (s) of a grid on ``workers`` workers.

    ``drivers``: ``{driver id: duration}``; ``dependants``: ``[(driver id, duration)]``
    in submission order. Each task also costs ``per_task_s`` of its worker's time
    (scheduler round trip); the single writer and the scheduler each need at least
    ``n_tasks * writer_s`` and ``n_tasks * per_task_s``. Returns a dict with the
    ``wall_s`` and what bounds it (``critical_path_s``, ``work_s / workers``,
    ``scheduler_s``, ``writer_s``)."""
    free = [0.0] * workers
    done = {}
    for i, (d, t) in enumerate(drivers.items()):   # drivers first (highest priority)
        w = int(np.argmin(free))
        free[w] += t + per_task_s
        done[d] = free[w]
    queue = list(dependants)
    while queue:
        w = int(np.argmin(free))
        ready = [k for k, (d, _) in enumerate(queue) if done[d] <= free[w]]
        if ready:
            d, t = queue.pop(ready[0])
            free[w] += t + per_task_s
        else:   # idle until the next driver finishes
            free[w] = min(done[d] for d, _ in queue)
    n = len(drivers) + len(dependants)
    work = sum(drivers.values()) + sum(t for _, t in dependants)
    crit = max(drivers[d] + t for d, t in dependants) if dependants else max(drivers.values())
    return {"workers": workers, "wall_s": max(max(free), n * writer_s, n * per_task_s),
            "critical_path_s": crit, "work_per_worker_s": work / workers,
            "scheduler_s": n * per_task_s, "writer_s": n * writer_s}


def _noop(i):
    return i


def overhead(workers, n=200):
    """Per-task round trip (s) of ``n`` no-op tasks through submit / as_completed on a
    LocalCluster of ``workers``, and the time to commit one typical task file (s)."""
    from distributed import Client, as_completed

    from .engine import local_cluster
    from .store import write_task
    from .task import SCALARS
    cluster = local_cluster(workers)
    client = Client(cluster, set_as_default=False)
    try:
        client.submit(_noop, -1, pure=False).result()
        t0 = time.perf_counter()
        futs = [client.submit(_noop, i, pure=False) for i in range(n)]
        for _ in as_completed(futs, loop=client.loop):
            pass
        rt = (time.perf_counter() - t0) / n
    finally:
        client.close()
        cluster.close()
    rng = np.random.default_rng(0)
    res = {"status": "ok", "message": "", "scalars": {k: 1.0 for k in SCALARS},
           "arrays": {k: rng.standard_normal(2001) for k in
                      ("t", "X", "Y", "psi", "beta", "ay", "phi", "delta_f", "delta_r", "dT",
                       "U")}}
    res["arrays"]["u"] = rng.standard_normal((2000, 2))
    res["arrays"]["cost_history"] = rng.standard_normal(1500)
    with tempfile.TemporaryDirectory() as d:
        os.makedirs(os.path.join(d, "tasks"))
        ts = []
        for i in range(20):
            t0 = time.perf_counter()
            write_task(d, f"t{i}", {"i": i}, res, every=5)
            ts.append(time.perf_counter() - t0)
    return rt, float(np.median(ts))


def throughput(grid, workers):
    """``(tasks/s, efficiency, summary, dataset)`` of one fresh run of ``grid``."""
    from .dataset import load
    from .engine import run_grid
    with tempfile.TemporaryDirectory() as d:
        s = run_grid(grid, d, workers=workers, progress=False, log=lambda *a: None)
        ds = load(d, trajectories=False)
    busy = float(np.nansum(ds.wall_s.values) + np.nansum(ds.driver_wall_s.values))
    n = s["done"] + s["failed"]
    return n / s["wall_s"], busy / (max(workers, 1) * s["wall_s"]), s, ds


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.map.scale",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--grid", default="tiny")
    ap.add_argument("--out", default=None, help="write the figures as JSON here")
    a = ap.parse_args(argv)
    rep = {"load_average": os.getloadavg(), "cpu_count": os.cpu_count(), "runs": {},
           "overhead": {}}
    for w in (1, 2):
        rt, wr = overhead(w)
        rep["overhead"][w] = {"round_trip_ms": 1e3 * rt, "writer_ms": 1e3 * wr}
        print(f"{w} worker(s): scheduler round trip {1e3 * rt:.2f} ms/task, "
              f"writer {1e3 * wr:.2f} ms/task", flush=True)
    for w in (1, 2):
        tps, eff, s, ds = throughput(a.grid, w)
        cpu = np.concatenate([ds.cpu_s.values.ravel(), ds.driver_cpu_s.values.ravel()])
        wall = np.concatenate([ds.wall_s.values.ravel(), ds.driver_wall_s.values.ravel()])
        rep["runs"][w] = {"tasks_per_s": tps, "efficiency": eff, "wall_s": s["wall_s"],
                          "warm_s": s["warm_s"], "cluster_start_s": s.get("cluster_start_s"),
                          "task_wall_s": [float(x) for x in wall if np.isfinite(x)],
                          "task_cpu_s": [float(x) for x in cpu if np.isfinite(x)]}
        print(f"{a.grid} on {w} worker(s): {tps:.3f} tasks/s, efficiency {eff:.2f}, wall "
              f"{s['wall_s']:.1f} s (cluster start {s.get('cluster_start_s', 0):.1f} s, "
              f"warm-up {list(s['warm_s'].values())} s)", flush=True)
    rep["load_average_end"] = os.getloadavg()
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(rep, fh, indent=1)
    return rep


if __name__ == "__main__":
    main()
