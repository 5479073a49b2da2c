"""python -m bptt.study: the design-space map (:mod:`bptt.study.map`).

    python -m bptt.study --grid tiny --workers 2            # LocalCluster of 2 workers
    python -m bptt.study --grid full --workers 2 --out results/map/full
    python -m bptt.study --grid my_grid.yaml --scheduler tcp://host:8786
    python -m bptt.study --grid tiny --workers 0            # in-process, no dask

Rerunning the same command resumes: finished tasks are skipped (and counted).
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study",
                                 description="the design-space map of chapter 10")
    ap.add_argument("--grid", default="tiny",
                    help="a named grid (tiny, full) or a grid file (.json, .yaml)")
    ap.add_argument("--workers", type=int, default=2,
                    help="worker processes of a LocalCluster (0: in-process, no dask)")
    ap.add_argument("--scheduler", default=None,
                    help="address of an existing dask scheduler (instead of --workers)")
    ap.add_argument("--out", default=None, help="study directory (default: results/map/GRID)")
    ap.add_argument("--retries", type=int, default=2,
                    help="reruns of a task whose process raised (default 2)")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    if a.workers < 0:
        ap.error(f"--workers must be >= 0, got {a.workers}")
    if a.retries < 0:
        ap.error(f"--retries must be >= 0, got {a.retries}")
    from . import interrupt
    from .map import GridError, StoreError, StudyError, get_grid, run_grid
    try:
        g = get_grid(a.grid)
    except GridError as exc:
        ap.error(str(exc))
    out = a.out or os.path.join("results", "map", g.name)
    try:
        with interrupt.sticky():    # a Ctrl-C that numba swallows still stops the run
            run_grid(g, out, workers=a.workers, scheduler=a.scheduler,
                     progress=not a.no_progress, retries=a.retries)
    except (GridError, StudyError, StoreError) as exc:
        ap.error(str(exc))
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":
    main()
