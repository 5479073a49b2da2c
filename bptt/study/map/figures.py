"""Chapter 10's figures and tables from a map dataset (:func:`bptt.study.map.load`).

Figure of merit per manoeuvre, against the passive car with the same steering on
the same road:

- ``dlc``: the gain is the fall of the RMS lateral error to the driver's path,
  ``1 - rms_ey / rms_ey(passive)`` (the tracking task of eq. (40));
- ``roll``: the fall of the peak roll angle, ``1 - peak_roll / peak_roll(passive)``
  (the roll task of eq. (43)).

Only tasks with ``status == "ok"`` count; a failed or missing task is NaN, and so
is a cell where the passive car is already within :data:`FLOOR` of the target (on
the dry road the ``dlc`` cells replay the driver's own steering: nothing to gain).
"""

from __future__ import annotations

import numpy as np

__all__ = ["OPERATING_POINTS", "MERIT", "MERIT_LABEL", "gain", "best_configuration", "findings", "heatmaps",
           "tradeoff", "failed_table", "compare"]

#: the paper's two operating points: (manoeuvre, mu, speed, what the paper shows there)
OPERATING_POINTS = (("dlc", 0.6, 22.0, "Figs. 2-5: tracking on a wet road"),
                    ("roll", 1.0, 22.0, "Fig. 7: roll minimisation, TVD"))

#: manoeuvre -> the variable its gain is measured on
MERIT = {"dlc": "rms_ey_m", "roll": "peak_roll_deg"}
#: manoeuvre -> (name, unit) of that variable, for labels and prose
MERIT_LABEL = {"dlc": ("RMS lateral error", "m"), "roll": ("peak roll angle", "deg")}
#: below this passive figure (1 cm RMS, 0.01 deg) a relative gain means nothing
FLOOR = {"dlc": 0.01, "roll": 0.01}


def gain(ds):
    """Gain over the passive car per configuration, mu, speed and manoeuvre (DataArray;
    the passive row is 0 by definition)."""
    import xarray as xr
    parts = []
    for man in ds.manoeuvre.values:
        d = ds.sel(manoeuvre=man)
        v = d[MERIT[str(man)]].where(d.status == "ok")
        base = v.sel(configuration="passive")
        parts.append(1.0 - v / base.where(base >= FLOOR[str(man)]))
    return xr.concat(parts, dim=ds.manoeuvre)


def best_configuration(ds):
    """``(name, gain)`` of the best actuator configuration per (mu, speed, manoeuvre);
    name "" where no configuration finished."""
    g = gain(ds).drop_sel(configuration="passive", errors="ignore")
    filled = g.fillna(-np.inf)
    idx = filled.argmax("configuration")
    names = np.asarray(g.configuration.values)[idx.values]
    best = g.max("configuration", skipna=True)
    names = np.where(np.isfinite(best.values), names, "")
    return names, best


def findings(ds):
    """What the map says, per manoeuvre, from the cells where every configuration finished:
    ``{manoeuvre: {"cells", "wins" {name: cells where it is best}, "mean_gain" {name},
    "min_gain" {name}, "max_gain" {name: (gain, mu, speed)}, "losses" {name: cells with a
    gain < 0}, "passive_merit" (min, max) of the passive figure of merit}}``; a manoeuvre
    with no such cell maps to ``{"cells": 0}``."""
    g = gain(ds).drop_sel(configuration="passive", errors="ignore")
    names, best = best_configuration(ds)
    out = {}
    for k, man in enumerate(ds.manoeuvre.values):
        gm = g.sel(manoeuvre=man)
        full = np.all(np.isfinite(gm.values), axis=0)        # (mu, speed): all finished
        if not full.any():
            out[str(man)] = {"cells": 0}
            continue
        confs = [str(c) for c in gm.configuration.values]
        vals = gm.values[:, full]                             # (configuration, cells)
        mus = np.broadcast_to(ds.mu.values[:, None], full.shape)[full]
        vs = np.broadcast_to(ds.speed.values[None, :], full.shape)[full]
        win = names[k][full]
        merit = ds[MERIT[str(man)]].sel(configuration="passive", manoeuvre=man).values[full]
        out[str(man)] = {
            "cells": int(full.sum()),
            "wins": {c: int(np.sum(win == c)) for c in confs},
            "mean_gain": {c: float(np.mean(vals[j])) for j, c in enumerate(confs)},
            "min_gain": {c: float(np.min(vals[j])) for j, c in enumerate(confs)},
            "max_gain": {c: (float(vals[j].max()), float(mus[vals[j].argmax()]),
                             float(vs[vals[j].argmax()])) for j, c in enumerate(confs)},
            "losses": {c: int(np.sum(vals[j] < 0)) for j, c in enumerate(confs)},
            "passive_merit": (float(merit.min()), float(merit.max())),
        }
    return out


def heatmaps(ds, manoeuvre, ax_row=None):
    """One heat map of the gain per actuator configuration over (speed, mu) for
    ``manoeuvre``, the paper's operating point marked; returns the figure."""
    import matplotlib.pyplot as plt
    g = gain(ds).sel(manoeuvre=manoeuvre).drop_sel(configuration="passive", errors="ignore")
    confs = list(g.configuration.values)
    fig, axes = plt.subplots(1, len(confs), figsize=(3.0 * len(confs) + 1, 3.2),
                             sharey=True, squeeze=False, constrained_layout=True)
    mu, v = ds.mu.values, ds.speed.values
    im = None
    for ax, c in zip(axes[0], confs):
        z = g.sel(configuration=c).transpose("mu", "speed").values
        im = ax.pcolormesh(_edges(v), _edges(mu), 100 * z, vmin=-50, vmax=100, cmap="RdYlGn",
                           shading="flat")
        for i, m in enumerate(mu):
            for j, s in enumerate(v):
                txt = "-" if not np.isfinite(z[i, j]) else f"{100 * z[i, j]:.0f}"
                ax.text(s, m, txt, ha="center", va="center", fontsize=7)
        for man, m0, v0, _ in OPERATING_POINTS:
            if man == manoeuvre:
                ax.plot(v0, m0, "s", mfc="none", mec="k", ms=16, mew=1.5)
        ax.set_title(c)
        ax.set_xlabel("entry speed, m/s")
    axes[0][0].set_ylabel("road friction mu")
    fig.colorbar(im, ax=axes[0].tolist(), label=f"gain over passive, % ({MERIT_LABEL[manoeuvre][0]})")
    return fig


def _edges(x):
    x = np.asarray(x, float)
    if x.size == 1:
        return np.array([x[0] - 1, x[0] + 1]) if x[0] > 2 else np.array([x[0] - .05, x[0] + .05])
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def tradeoff(ds, manoeuvre="dlc"):
    """Control effort against the figure of merit, one marker per task, by configuration;
    cells where the passive car is already on target (below :data:`FLOOR`) are left out."""
    import matplotlib.pyplot as plt
    d = ds.sel(manoeuvre=manoeuvre)
    merit = MERIT[manoeuvre]
    room = d[merit].sel(configuration="passive") >= FLOOR[manoeuvre]
    fig, ax = plt.subplots(figsize=(7, 4))
    for c in d.configuration.values:
        if c == "passive":
            continue
        ok = (d.status.sel(configuration=c) == "ok") & room
        x = d.effort.sel(configuration=c).where(ok)
        y = d[merit].sel(configuration=c).where(ok)
        ax.scatter(x.values.ravel(), y.values.ravel(), s=14, label=str(c))
    ax.set_xlabel(r"control effort $\int (u_0/u_{0,max})^2 + (u_1/u_{1,max})^2\,dt$ [s]")
    ax.set_ylabel("{} [{}]".format(*MERIT_LABEL[manoeuvre]))
    ax.set_yscale("log")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title(f"effort against error, manoeuvre {manoeuvre}")
    fig.tight_layout()
    return fig


def failed_table(ds):
    """Markdown rows of every task that did not finish ``ok`` (failed or missing)."""
    rows = ["| configuration | mu | speed | manoeuvre | status | message |",
            "|---|---|---|---|---|---|"]
    st = ds.status.stack(task=("configuration", "mu", "speed", "manoeuvre"))
    msg = ds.message.stack(task=("configuration", "mu", "speed", "manoeuvre"))
    for k in range(st.sizes["task"]):
        if str(st.values[k]) != "ok":
            c, m, v, man = st.task.values[k]
            rows.append(f"| {c} | {m:g} | {v:g} | {man} | {st.values[k]} | "
                        f"{str(msg.values[k]).replace('|', '/')} |")
    for j, v in enumerate(ds.speed.values):
        if str(ds.driver_status.values[j]) != "ok":
            rows.append(f"| driver | 1 | {v:g} | dlc | {ds.driver_status.values[j]} | "
                        f"{str(ds.driver_message.values[j]).replace('|', '/')} |")
    return rows


def compare(a, b, variables=("J", "rms_ey_m", "peak_roll_deg", "effort")):
    """How far two map datasets of one grid are apart: ``{variable: max relative
    difference}``, plus ``"status_equal"`` and ``"bitwise"`` (every result variable
    identical, timing and placement aside)."""
    out = {"status_equal": bool(np.array_equal(a.status.values, b.status.values))}
    for k in variables:
        x, y = a[k].values, b[k].values
        both = np.isfinite(x) & np.isfinite(y)
        same_nan = bool(np.array_equal(np.isnan(x), np.isnan(y)))
        rel = np.abs(x[both] - y[both]) / np.maximum(np.abs(y[both]), 1e-12)
        out[k] = float(rel.max()) if rel.size else 0.0
        out[k + "_nan_equal"] = same_nan
    vol = ("wall_s", "cpu_s", "solve_s", "worker")
    out["bitwise"] = all(
        np.array_equal(a[k].values, b[k].values, equal_nan=a[k].dtype.kind == "f")
        for k in a.data_vars if not k.endswith(vol) and k in b.data_vars)
    return out
