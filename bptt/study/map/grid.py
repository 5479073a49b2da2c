"""Grids of the map: named (``tiny``, ``full``) or read from a JSON or YAML file.

A grid is the product ``configurations x mu x speed x manoeuvres`` plus one driver
task per speed (the ideal driver on a dry road, whose steering every other task at
that speed replays). Keys of a grid file::

    configurations: [passive, ARS, TVD]     # of task.CONFIGURATIONS
    mu: [0.6, 1.0]                          # road friction, 0 < mu <= 1.2
    speed: [22]                             # entry speed, m/s, 5 <= speed <= 40
    manoeuvres: [dlc]                       # of task.MANOEUVRES
    method: {dy_iter: 40, lbfgs_iter: 40}   # optional, over task.METHOD
    trajectory_every: 5                     # optional: keep every k-th sample

Every error names the file and the key and says what was expected, in one line.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

from .task import CONFIGURATIONS, MANOEUVRES, METHOD, spec, task_id

__all__ = ["Grid", "GridError", "GRIDS", "get_grid"]

KEYS = ("name", "configurations", "mu", "speed", "manoeuvres", "method", "trajectory_every")


class GridError(ValueError):
    """A grid that cannot be run (one-line message naming the file and key)."""


@dataclass(frozen=True)
class Grid:
    """The axes of a map and the method options of its tasks."""
    name: str
    configurations: tuple
    mu: tuple
    speed: tuple
    manoeuvres: tuple
    method: dict = field(default_factory=dict)
    trajectory_every: int = 5

    def as_dict(self) -> dict:
        return {"name": self.name, "configurations": list(self.configurations),
                "mu": list(self.mu), "speed": list(self.speed),
                "manoeuvres": list(self.manoeuvres), "method": dict(self.method),
                "trajectory_every": self.trajectory_every}

    def driver_spec(self, speed) -> dict:
        return spec("driver", "driver", 1.0, speed, "dlc", self.method)

    def cell_spec(self, configuration, mu, speed, manoeuvre) -> dict:
        kind = "passive" if configuration == "passive" else "solve"
        return spec(kind, configuration, mu, speed, manoeuvre, self.method)

    def tasks(self):
        """``[(id, spec, id of the driver it depends on or None)]``: the drivers first."""
        out = []
        for v in self.speed:
            d = self.driver_spec(v)
            out.append((task_id(d), d, None))
        for v in self.speed:
            did = task_id(self.driver_spec(v))
            for man in self.manoeuvres:
                for mu in self.mu:
                    for c in self.configurations:
                        s = self.cell_spec(c, mu, v, man)
                        out.append((task_id(s), s, did))
        return out


def _num_list(src, d, key, lo, hi):
    v = d.get(key)
    if not isinstance(v, list) or not v:
        raise GridError(f"{src}: '{key}' must be a non-empty list of numbers, got {v!r}")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise GridError(f"{src}: '{key}' must hold finite numbers, got {x!r}")
        if not lo < x <= hi if key == "mu" else not lo <= x <= hi:
            raise GridError(f"{src}: '{key}' values must lie in "
                            f"{'(' if key == 'mu' else '['}{lo}, {hi}], got {x!r}")
        out.append(float(x))
    if len(set(out)) != len(out):
        raise GridError(f"{src}: '{key}' has repeated values: {v!r}")
    return tuple(sorted(out))


def _name_list(src, d, key, allowed):
    v = d.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
        raise GridError(f"{src}: '{key}' must be a non-empty list of names, got {v!r}")
    bad = [x for x in v if x not in allowed]
    if bad:
        raise GridError(f"{src}: '{key}' has unknown {bad!r}; expected names of {list(allowed)}")
    if len(set(v)) != len(v):
        raise GridError(f"{src}: '{key}' has repeated names: {v!r}")
    return tuple(x for x in allowed if x in v)


def from_dict(d, src="grid") -> Grid:
    """Validate a grid mapping (as read from a file) and return the :class:`Grid`."""
    if not isinstance(d, dict):
        raise GridError(f"{src}: a grid must be a mapping of {list(KEYS)}, got {type(d).__name__}")
    unknown = sorted(set(d) - set(KEYS))
    if unknown:
        raise GridError(f"{src}: unknown key(s) {unknown}; expected some of {list(KEYS)}")
    missing = [k for k in ("configurations", "mu", "speed", "manoeuvres") if k not in d]
    if missing:
        raise GridError(f"{src}: missing key(s) {missing}")
    method = d.get("method", {}) or {}
    if not isinstance(method, dict):
        raise GridError(f"{src}: 'method' must be a mapping over {list(METHOD)}, got {method!r}")
    bad = sorted(set(method) - set(METHOD))
    if bad:
        raise GridError(f"{src}: 'method' has unknown option(s) {bad}; expected {list(METHOD)}")
    m = {}
    for k, v in method.items():
        integer = k in ("dy_iter", "lbfgs_iter", "window")
        ok = (not isinstance(v, bool) and isinstance(v, int if integer else (int, float))
              and math.isfinite(v) and (v >= 0 if k != "window" else v >= 1))
        if not ok or (k == "beta_max" and v <= 0):
            want = "an integer >= 0" if integer else "a finite number >= 0"
            raise GridError(f"{src}: method option '{k}' must be "
                            f"{'an integer >= 1' if k == 'window' else want}, got {v!r}")
        m[k] = int(v) if integer else float(v)
    every = d.get("trajectory_every", 5)
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise GridError(f"{src}: 'trajectory_every' must be an integer >= 1, got {every!r}")
    name = d.get("name", os.path.splitext(os.path.basename(src))[0])
    if not isinstance(name, str) or not name:
        raise GridError(f"{src}: 'name' must be a non-empty string, got {name!r}")
    return Grid(name=name,
                configurations=_name_list(src, d, "configurations", CONFIGURATIONS),
                mu=_num_list(src, d, "mu", 0.0, 1.2),
                speed=_num_list(src, d, "speed", 5.0, 40.0),
                manoeuvres=_name_list(src, d, "manoeuvres", MANOEUVRES),
                method=m, trajectory_every=every)


#: the named grids
GRIDS = {
    # for tests and the chapter's live run: 7 tasks of about a second each
    "tiny": {"name": "tiny", "configurations": ["passive", "ARS", "TVD"], "mu": [0.6, 0.8],
             "speed": [22.0], "manoeuvres": ["dlc"],
             "method": {"dy_iter": 40, "lbfgs_iter": 40}},
    # the map: 5 configurations x 8 frictions x 5 speeds x 2 manoeuvres + 5 drivers
    "full": {"name": "full", "configurations": list(CONFIGURATIONS),
             "mu": [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0],
             "speed": [14.0, 18.0, 22.0, 26.0, 30.0], "manoeuvres": list(MANOEUVRES)},
}


def get_grid(name_or_file) -> Grid:
    """A named grid (:data:`GRIDS`), a grid file (``.json``, ``.yaml``/``.yml``), a
    mapping or a :class:`Grid`."""
    if isinstance(name_or_file, Grid):
        return name_or_file
    if isinstance(name_or_file, dict):
        return from_dict(name_or_file)
    if not isinstance(name_or_file, (str, os.PathLike)):
        raise GridError(f"grid must be a name of {list(GRIDS)}, a file or a mapping, "
                        f"got {type(name_or_file).__name__}")
    src = os.fspath(name_or_file)
    if src in GRIDS:
        return from_dict(GRIDS[src], src)
    if not os.path.isfile(src):
        raise GridError(f"grid {src!r} is neither a named grid {list(GRIDS)} nor a file")
    ext = os.path.splitext(src)[1].lower()
    try:
        with open(src, encoding="utf-8") as fh:
            text = fh.read()
        if ext in (".yaml", ".yml"):
            import yaml
            data = yaml.safe_load(text)
        elif ext == ".json":
            data = json.loads(text)
        else:
            raise GridError(f"{src}: a grid file must end in .json, .yaml or .yml")
    except GridError:
        raise
    except Exception as exc:   # the parser's own error, reduced to one line
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GridError(f"{src}: not valid {'YAML' if ext != '.json' else 'JSON'}: {first}")
    return from_dict(data, src)
