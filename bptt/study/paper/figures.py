"""Plots of the paper's Figs. 1–8 from trajectory records (dicts of arrays).

A record holds at least ``t, X, Y, U, r, phi, beta, ay, delta_f, delta_r, dT``
in SI units (angles in rad, ``dT`` in N m), as produced by
:func:`bptt.study.case.record`. The functions only draw; nothing is computed here
that the records do not hold. They import nothing of the runner: they read the store
(:mod:`bptt.study.store`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["tracking_figure", "roll_figure", "comparison_figure", "convergence_figure",
           "speed_figure", "draw_figures", "save_figures"]

G = 9.81
_DEG = 180.0 / np.pi
_STYLES = ("-", "--", ":", "-.")


def _panel(ax, cases, key, scale, ylabel, title=None):
    for (label, rec), ls in zip(cases, _STYLES):
        ax.plot(rec["t"], np.asarray(rec[key]) * scale, ls, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)


def _path(ax, cases, ref=None, corridor=None):
    if corridor is not None:
        Xc, lo, hi = corridor
        ax.fill_between(Xc, lo, hi, color="0.9", label="corridor (44)")
    if ref is not None:
        ax.plot(ref["X"], ref["Y"], "k", lw=2.5, alpha=0.35, label="reference")
    for (label, rec), ls in zip(cases, _STYLES):
        ax.plot(rec["X"], rec["Y"], ls, label=label)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title("path", fontsize=10)
    ax.grid(alpha=0.3)


def _legend(fig, ax):
    """One legend for all panels, below them: on a panel it would cover the data."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9)


def tracking_figure(cases, ref, steer="delta_f", title=""):
    """Figs. 1–5: path with reference, steering, beta, a_y, r, U, dT and lateral error.

    ``cases`` is a list of ``(label, record)``; ``ref`` a dict with ``t, X, Y``.
    ``steer`` picks the steering panel: ``"delta_f"`` or ``"delta_r"``.
    """
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(2, 4, figsize=(15, 6.5), constrained_layout=True)
    axs = axs.ravel()
    _path(axs[0], cases, ref)
    name = "front" if steer == "delta_f" else "rear"
    _panel(axs[1], cases, steer, _DEG, f"$\\delta_{steer[-1]}$ [deg]", f"{name} road-wheel angle")
    _panel(axs[2], cases, "beta", _DEG, r"$\beta$ [deg]", "side slip angle")
    _panel(axs[3], cases, "ay", 1.0 / G, r"$a_y$ [g]", "lateral acceleration")
    _panel(axs[4], cases, "r", _DEG, "r [deg/s]", "yaw rate")
    _panel(axs[5], cases, "U", 1.0, "U [m/s]", "longitudinal speed")
    _panel(axs[6], cases, "dT", 1.0, r"$\Delta T$ [N m]", "rear torque transfer")
    ax = axs[7]
    for (label, rec), ls in zip(cases, _STYLES):
        ey = np.asarray(rec["Y"]) - np.interp(rec["t"], ref["t"], ref["Y"])
        ax.plot(rec["t"], ey, ls, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$Y - Y_R$ [m]")
    ax.set_title("lateral tracking error", fontsize=10)
    ax.grid(alpha=0.3)
    _legend(fig, axs[0])
    if title:
        fig.suptitle(title)
    return fig


def roll_figure(cases, corridor, ref=None, steer="delta_f", title=""):
    """Figs. 6–7: path in the corridor, steering, roll, a_y, r, beta, U, dT."""
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(2, 4, figsize=(15, 6.5), constrained_layout=True)
    axs = axs.ravel()
    _path(axs[0], cases, ref, corridor)
    _panel(axs[1], cases, steer, _DEG, f"$\\delta_{steer[-1]}$ [deg]", "steering")
    _panel(axs[2], cases, "phi", _DEG, r"$\varphi$ [deg]", "roll angle")
    _panel(axs[3], cases, "ay", 1.0 / G, r"$a_y$ [g]", "lateral acceleration")
    _panel(axs[4], cases, "r", _DEG, "r [deg/s]", "yaw rate")
    _panel(axs[5], cases, "beta", _DEG, r"$\beta$ [deg]", "side slip angle")
    _panel(axs[6], cases, "U", 1.0, "U [m/s]", "longitudinal speed")
    _panel(axs[7], cases, "dT", 1.0, r"$\Delta T$ [N m]", "rear torque transfer")
    _legend(fig, axs[0])
    if title:
        fig.suptitle(title)
    return fig


def comparison_figure(cases, title=""):
    """Fig. 8: roll angle, lateral acceleration and yaw rate side by side."""
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
    _panel(axs[0], cases, "phi", _DEG, r"$\varphi$ [deg]", "roll angle")
    _panel(axs[1], cases, "ay", 1.0 / G, r"$a_y$ [g]", "lateral acceleration")
    _panel(axs[2], cases, "r", _DEG, "r [deg/s]", "yaw rate")
    axs[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def convergence_figure(histories, J_ref=None, title="", ax=None):
    """Cost against iteration for several runs; ``histories`` maps label -> cost array.

    With ``J_ref`` the excess ``J - J_ref`` is drawn on a log scale.
    """
    import matplotlib.pyplot as plt
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    else:
        fig = ax.figure
    for (label, J), ls in zip(histories.items(), _STYLES * 3):
        J = np.asarray(J, float)
        best = np.minimum.accumulate(J)
        y = best - J_ref if J_ref is not None else best
        ax.plot(np.arange(J.size), y, ls, label=label)
    ax.set_xscale("symlog", linthresh=10)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("best J" + (" - J_ref" if J_ref is not None else "") + " [-]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return fig


def speed_figure(runs, J_best, title=""):
    """Excess of the best cost so far over ``J_best``, against iterations and wall time.

    ``runs`` maps label -> ``(cost history, time history or None)``; a run without
    times is drawn in the iteration panel only.
    """
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(14, 4.2), constrained_layout=True)
    for (label, (J, t)), ls in zip(runs.items(), _STYLES * 3):
        ex = np.maximum(np.minimum.accumulate(np.asarray(J, float)) / J_best - 1.0, 1e-7)
        ax[0].plot(np.arange(ex.size), ex, ls, label=label)
        if t is not None:
            ax[1].plot(np.asarray(t, float), ex, ls, label=label)
    ax[0].set_xlabel("iteration (one cost and gradient each) [-]")
    ax[1].set_xlabel("wall time [s]")
    for a in ax:
        a.set_yscale("log")
        a.set_ylabel(f"J_best so far / {J_best:.6g} - 1 [-]")
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def draw_figures(results, R) -> dict:
    """Figs. 1–8 and the convergence plot of a paper run as PNG bytes, ``{file name: bytes}``;
    ``results`` and the records ``R`` as :func:`bptt.study.store.load` returns them. A case
    of another task than tracking (40) or roll (43) gets no figure here."""
    import io

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..case import CASES, MANOEUVRE, passive_name
    from ..manoeuvres import DoubleLaneChange
    man = DoubleLaneChange(**results["setting"]["manoeuvre"])
    Xc = np.linspace(0, 150, 600)
    corridor = (Xc, man.Y_R(Xc) - man.Y_offset, man.Y_R(Xc) + man.Y_offset)
    label = {"driver": "ideal driver"}
    figs = {}
    for c in CASES.values():
        ref = R["reference"] if c.reference == MANOEUVRE else R[c.reference + "_reached"]
        runs = [(label.get(c.actuators, c.actuators), R[c.name])]
        if c.passive:
            runs.append(("no control", R[passive_name(c.mu)]))
        if c.task == "tracking":
            figs[c.name] = tracking_figure(runs, ref, steer=c.steer_signal, title=c.title)
        elif c.task == "roll":
            if c.actuators == "driver":      # Fig. 6: against the tracking driver of Fig. 1
                runs = [("roll-minimising driver", R[c.name])] + [
                    ("tracking driver", R[o.name]) for o in CASES.values()
                    if o.actuators == "driver" and o.task == "tracking" and o.mu == c.mu]
            figs[c.name] = roll_figure(runs, corridor, R["reference"], title=c.title)
    roll = [c for c in CASES.values() if c.task == "roll"]
    if roll:                                  # Fig. 8: passive, then the roll minimisers
        comp = [("no control", R[passive_name(c.mu)]) for c in roll if c.passive][:1]
        comp += [(label.get(c.actuators, c.actuators), R[c.name])
                 for c in sorted(roll, key=lambda c: c.actuators == "driver")]
        figs["fig8"] = comparison_figure(
            comp, title="Fig. 8: passive, TVD and ideal driver (roll minimisation)")
    figs["convergence"] = convergence_figure({k: v for k, v in R["convergence"].items()},
                                             title="Fig. 1 problem: convergence")
    out = {}
    for name, fig in figs.items():
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        out[f"{name}.png"] = buf.getvalue()
    plt.close("all")
    return out


def save_figures(out="results"):
    """Redraw the figures of the store ``out`` from its records and commit them."""
    from .. import store
    st = store.open_store(out)
    results, R = store.load(out)
    st.commit(draw_figures(results, R))
