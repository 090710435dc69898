"""Figures of how the followers track their slots: the formation errors (1, 2, 9) and
the control effort (7)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from fptfc_mj.output.figures.common import Drawn, Run, colors, legend, per_follower
from fptfc_mj.output.figures.registry import figure


def per_axis(r: Run, true: np.ndarray, est: np.ndarray, ylabel: str, title: str, *,
             log_note: str = "") -> Drawn:
    """Per axis (rows), true and estimated (columns): a (K, N, 2) error of every follower."""
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    axs = fig.subplots(2, 2, sharex=True)
    col = colors(len(r.fi))
    for row, axis in enumerate("xy"):
        for c, (data, label) in enumerate(((true, "true"), (est, "estimated (observer)"))):
            ax = axs[row, c]
            for j, name in enumerate(r.fnames):
                ax.plot(r.t, data[:, j, row], color=col[j], lw=0.8, label=name)
            r.mark(ax)
            ax.set_ylabel(f"{ylabel}, {axis} axis")
            ax.set_title(f"{label}{log_note}", fontsize=9)
            ax.grid(alpha=0.3)
    for ax in axs[1]:
        ax.set_xlabel("t (s)")
    legend(axs[0, 1])
    fig.suptitle(r.title(title + "  (dotted: T_phi; shaded: attack window)"), fontsize=10)
    cols = {}
    for j, name in enumerate(r.fnames):
        for v, axis in enumerate("xy"):
            cols[f"{name}_{axis}_true"] = true[:, j, v]
            cols[f"{name}_{axis}_estimated"] = est[:, j, v]
    return Drawn(fig, r.series(**cols))


@figure(1, paper="Fig. 1",
        caption="Position formation error b_m,0 of every follower per axis, true and "
                "estimated")
def position_error(r: Run) -> Drawn:
    return per_axis(r, r.e["b0"], r.e["b0_hat"], "b_m,0 (m)",
                    "Fig. 1  Position formation error b_m,0 = s_m,0 - s_0,0 - l_m,0")


@figure(2, paper="Fig. 2",
        caption="Velocity formation error b_m,1 of every follower per axis, true (the "
                "robot's physical velocity v_m) and estimated")
def velocity_error(r: Run) -> Drawn:
    return per_axis(r, r.e["b1"], r.e["b1_hat"], "b_m,1 (m/s)",
                    "Fig. 2  Velocity formation error b_m,1 = v_m - s_0,1 - l_m,1 "
                    "(v_m physical velocity)")


@figure(7, paper="Fig. 7",
        caption="Control input norm ||mu_m|| of every follower")
def control_input_norm(r: Run) -> Drawn:
    fig = Figure(figsize=(11, 4.8), layout="constrained")
    ax = fig.subplots()
    col = colors(len(r.fi))
    for j, name in enumerate(r.fnames):
        ax.semilogy(r.t, np.maximum(r.e["u_norm"][:, j], 1e-6), color=col[j], lw=0.8,
                    label=name)
    r.mark(ax)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("||mu_m|| (m/s^2)")
    ax.grid(alpha=0.3, which="both")
    legend(ax)
    ax.set_title(r.title("Fig. 7  Control input norm ||mu_m(t)|| of each follower"),
                 fontsize=10)
    return Drawn(fig, r.series(**{f"{n}_mu_norm": r.e["u_norm"][:, j]
                                  for j, n in enumerate(r.fnames)}))


@figure(9, paper="Fig. 9", differs="a surface there",
        caption="True position formation error per follower: RMS and max after T_phi (bars) "
                "and its value at chosen instants (dots)")
def error_per_follower(r: Run) -> Drawn:
    return per_follower(r, r.e["pos_err"], "||b_m,0|| (m)",
                        "Fig. 9  True position formation error ||b_m,0|| per follower",
                        stats=("rms", "max"))
