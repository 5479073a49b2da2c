"""Plots of the paper's Figs. 1–8 from trajectory records (dicts of arrays).

A record holds at least ``t, X, Y, U, r, phi, beta, ay, delta_f, delta_r, dT``
in SI units (angles in rad, ``dT`` in N m), as produced by
:func:`bptt.study.case.record`. The functions only draw; nothing is computed here
that the records do not hold.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["tracking_figure", "roll_figure", "comparison_figure", "convergence_figure",
           "speed_figure", "save_figures"]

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


def save_figures(out="results"):
    """Draw Figs. 1–8 and the convergence plot from the stored records."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..case import CASES
    from ..manoeuvres import DoubleLaneChange
    from .runner import load
    results, R = load(out)
    man = DoubleLaneChange(**results["setting"]["manoeuvre"])
    fig = tracking_figure([("ideal driver", R["fig1"])], R["reference"],
                            title="Fig. 1: ideal driver, mu = 1")
    fig.savefig(os.path.join(out, "fig1.png"), dpi=90)
    for name in ("fig2", "fig3", "fig4", "fig5"):
        fig_, act, *_ , desc = CASES[name]
        steer = "delta_r" if "ARS" in act else "delta_f"
        fig = tracking_figure([(act, R[name]), ("no control", R["passive_mu06"])],
                                R["fig1_reached"], steer=steer, title=f"{fig_}: {desc}")
        fig.savefig(os.path.join(out, f"{name}.png"), dpi=90)
    Xc = np.linspace(0, 150, 600)
    corridor = (Xc, man.Y_R(Xc) - man.Y_offset, man.Y_R(Xc) + man.Y_offset)
    fig = roll_figure([("roll-minimising driver", R["fig6"]), ("tracking driver", R["fig1"])],
                        corridor, R["reference"], title="Fig. 6: roll minimisation, mu = 1")
    fig.savefig(os.path.join(out, "fig6.png"), dpi=90)
    fig = roll_figure([("TVD", R["fig7"]), ("no control", R["passive_mu1"])], corridor,
                        R["reference"], title="Fig. 7: roll minimisation with TVD, mu = 1")
    fig.savefig(os.path.join(out, "fig7.png"), dpi=90)
    fig = comparison_figure([("no control", R["passive_mu1"]), ("TVD", R["fig7"]),
                               ("ideal driver", R["fig6"])],
                              title="Fig. 8: passive, TVD and ideal driver (roll minimisation)")
    fig.savefig(os.path.join(out, "fig8.png"), dpi=90)
    fig = convergence_figure({k: v for k, v in R["convergence"].items()},
                               title="Fig. 1 problem: convergence")
    fig.savefig(os.path.join(out, "convergence.png"), dpi=90)
    plt.close("all")
