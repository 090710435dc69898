"""Figures of the formation itself: each robot's path (3) and positions (5), snapshots
(6) and the communication graph (15)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from fptfc_mj.method import graph
from fptfc_mj.output.figures.common import (
    LEGEND_MAX,
    Drawn,
    Run,
    colors,
    extent,
    finish_multiples,
    panels,
    pick_robots,
    snapshot_times,
)
from fptfc_mj.output.figures.registry import figure
from fptfc_mj.scenario.derived import derived


@figure(3, paper="Fig. 3", differs="the (x, y, t) trajectories, as small multiples",
        caption="Path of every robot relative to the reference, one panel per robot, over its "
                "desired offset")
def trajectories(r: Run) -> Drawn:
    shown = pick_robots(r, range(len(r.names)))
    fig, axs = panels(len(shown), panel=3.4)
    ref = r.a["leader"][:, None, 0]                                  # (K, 1, 2)
    rel = r.a["pos"] - ref                                           # (K, R, 2)
    desired = r.a["offset"]
    span = extent(rel[:, shown]) + 0.2
    cols = {"reference_x": ref[:, 0, 0], "reference_y": ref[:, 0, 1]}
    for ax, i in zip(axs, shown):
        lead = i in r.li
        ax.plot(desired[:, i, 0], desired[:, i, 1], color="0.55", lw=1.2, ls="--",
                label="desired offset l_m")
        ax.plot(rel[:, i, 0], rel[:, i, 1], color="k" if lead else "tab:blue", lw=0.8,
                label="robot")
        ax.plot(*rel[0, i], marker="o", mfc="white", mec="k", ms=5, ls="none", label="start")
        ax.plot(*rel[-1, i], marker="o", color="tab:red", ms=4, ls="none", label="end")
        ax.plot(0, 0, marker="*", color="k", ms=7, ls="none", label="reference s_0,0")
        ax.set_title(r.names[i] + (" (leader)" if lead else ""), fontsize=9)
        ax.set_xlim(-span, span)
        ax.set_ylim(-span, span)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        cols[f"{r.names[i]}_x"] = r.a["pos"][:, i, 0]
        cols[f"{r.names[i]}_y"] = r.a["pos"][:, i, 1]
        cols[f"{r.names[i]}_offset_x"] = desired[:, i, 0]
        cols[f"{r.names[i]}_offset_y"] = desired[:, i, 1]
    finish_multiples(fig, axs, r, shown, "y - s_0,0,y (m)", "x - s_0,0,x (m)",
                     "Fig. 3  Path of each robot relative to the reference (solid) over its "
                     "desired offset (dashed){note}")
    return Drawn(fig, r.series(**cols))


@figure(5, paper="Fig. 5",
        caption="Position of every robot per axis over its desired position, one panel per "
                "robot")
def leader_follower_positions(r: Run) -> Drawn:
    shown = pick_robots(r, range(len(r.names)))
    fig, axs = panels(len(shown), panel=2.2)
    desired = r.a["leader"][:, None, 0] + r.a["offset"]       # (K, R, 2)
    cols = {"reference_x": r.a["leader"][:, 0, 0], "reference_y": r.a["leader"][:, 0, 1]}
    for ax, i in zip(axs, shown):
        for v, (axis, c) in enumerate((("x", "tab:blue"), ("y", "tab:orange"))):
            ax.plot(r.t, desired[:, i, v], color=c, lw=1.6, alpha=0.45, label=f"desired {axis}")
            ax.plot(r.t, r.a["pos"][:, i, v], color=c, lw=0.9, label=axis)
            cols[f"{r.names[i]}_{axis}"] = r.a["pos"][:, i, v]
            cols[f"{r.names[i]}_desired_{axis}"] = desired[:, i, v]
        r.mark(ax)
        ax.set_title(r.names[i] + (" (leader)" if i in r.li else ""), fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in axs[:len(shown)]:
        ax.sharex(axs[0])
    finish_multiples(fig, axs, r, shown, "position (m)", "t (s)",
                     "Fig. 5  Position of each robot (thin) over its desired s_0,0 + l_m "
                     "(wide, light){note}; dotted: T_phi; shaded: attack")
    return Drawn(fig, r.series(**cols))


def _formation_panel(ax, r: Run, k: int, col) -> None:
    lead = r.a["leader"][k, 0]
    desired = lead[None] + r.a["offset"][k]
    pos = r.a["pos"][k]
    ax.plot(*lead, marker="*", color="k", ms=12, ls="none")
    for i in range(len(r.names)):
        ax.plot(*desired[i], marker="o", mfc="none", mec=col[i], ms=9, ls="none")
        ax.plot(*pos[i], marker="o", color=col[i], ms=5, ls="none")
        ax.plot([desired[i, 0], pos[i, 0]], [desired[i, 1], pos[i, 1]], color=col[i], lw=0.7)
    span = max(1.0, extent(pos - lead) + 0.2)
    ax.set_xlim(lead[0] - span, lead[0] + span)
    ax.set_ylim(lead[1] - span, lead[1] + span)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)


@figure(6, paper="Fig. 6",
        caption="Formation snapshots: robots, desired slots and the reference")
def formation_snapshots(r: Run) -> Drawn:
    times = snapshot_times(r.t, r.T_phi, r.window)
    fig = Figure(figsize=(13, 6.8), layout="constrained")
    axs = fig.subplots(2, 4).ravel()
    col = colors(len(r.names))
    for ax, when in zip(axs, times):
        k = int(np.argmin(np.abs(r.t - when)))
        _formation_panel(ax, r, k, col)
        ax.set_title(f"t = {r.t[k]:.2f} s", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    for ax in axs[len(times):]:
        ax.set_visible(False)
    if len(r.names) <= LEGEND_MAX:
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], marker="o", color=col[i], ls="none", ms=5)
                   for i in range(len(r.names))]
        fig.legend(handles, r.names, loc="outside right upper", fontsize=8, frameon=False)
    fig.suptitle(r.title("Fig. 6  Formation snapshots: robots (dots), their desired slots "
                         "(rings), reference (star)"), fontsize=10)
    ks = [int(np.argmin(np.abs(r.t - when))) for when in times]
    desired = r.a["leader"][:, None, 0] + r.a["offset"]
    R = len(r.names)
    data = {"t_s": np.repeat(r.t[ks], R), "robot": np.tile(r.names, len(ks)),
            "x": r.a["pos"][ks, :, 0].ravel(), "y": r.a["pos"][ks, :, 1].ravel(),
            "desired_x": desired[ks, :, 0].ravel(), "desired_y": desired[ks, :, 1].ravel()}
    return Drawn(fig, data)


FIG15_MAX_FOLLOWERS = 40
"""Fig. 15 draws every edge up to this many followers; a swarm gets a summary instead."""


@figure(15, paper="Fig. 15",
        caption="Communication topology with edge weights")
def communication_graph(r: Run) -> Drawn:
    sc = r.sc
    if sc.graph.edges:
        N = len(derived(sc).followers)
        if N > FIG15_MAX_FOLLOWERS:
            fig = Figure(figsize=(8, 2.0), layout="constrained")
            ax = fig.subplots()
            ax.axis("off")
            ax.text(0.5, 0.5, f"{N} followers, {len(sc.graph.edges)} edges (graph.edges); "
                    f"not drawn above {FIG15_MAX_FOLLOWERS} followers", ha="center",
                    va="center", fontsize=10)
            ax.set_title(r.title("Fig. 15  Communication topology"), fontsize=9)
            m_, n_, w_ = (np.array(c) for c in zip(*sc.graph.edges))
            return Drawn(fig, {"follower_m": m_, "hears_n": n_, "weight": w_})
        A = np.zeros((N, N))
        for m, n, w in sc.graph.edges:
            A[m - 1, n - 1] = w
    else:
        A = np.array(sc.graph.adjacency, float)
    g = graph.matrices(A, normalize=sc.graph.normalize)
    N = A.shape[0]
    ang = np.pi / 2 - 2 * np.pi * np.arange(N) / N
    xy = np.stack([np.cos(ang), np.sin(ang)], axis=1) * 1.0
    lead_xy = np.array([0.0, 0.0])
    fig = Figure(figsize=(8, 7.5), layout="constrained")
    ax = fig.subplots()

    def arrow(p, q, label, color):
        ax.annotate("", xy=q, xytext=p, arrowprops=dict(
            arrowstyle="-|>", color=color, lw=1.3, shrinkA=14, shrinkB=14,
            connectionstyle="arc3,rad=0.12"))
        mid = 0.5 * (p + q) + 0.08 * np.array([-(q - p)[1], (q - p)[0]])
        ax.text(*mid, label, fontsize=8, color=color, ha="center", va="center")

    for m in range(N):
        for n in range(N):
            if A[m, n] > 0:                               # m hears n: edge n -> m
                arrow(xy[n], xy[m], f"{A[m, n]:g} ({g.weights[m, n]:.2f})", "tab:blue")
        if g.pinning[m, m] > 0:
            arrow(lead_xy, xy[m], "c = 1", "k")
    ax.plot(*lead_xy, marker="*", color="k", ms=22, ls="none")
    ax.text(0.0, -0.14, "leader\n(broadcast s_0)", ha="center", va="top", fontsize=8)
    for m in range(N):
        ax.plot(*xy[m], marker="o", color="tab:orange", ms=24, ls="none")
        ax.text(*xy[m], str(m + 1), ha="center", va="center", fontsize=10)
        ax.text(*(xy[m] * 1.2), r.fnames[m] if m < len(r.fnames) else "", ha="center",
                va="center", fontsize=7)
    ax.set_xlim(-1.45, 1.45)
    ax.set_ylim(-1.45, 1.45)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(r.title("Fig. 15  Communication topology: edge n -> m when follower m hears "
                         "n; weight as given (normalised)"), fontsize=9)
    mm, nn = np.nonzero(A > 0)
    data = {"follower_m": mm + 1, "hears_n": nn + 1, "weight": A[mm, nn],
            "normalised_weight": g.weights[mm, nn],
            "pinned_followers": np.flatnonzero(np.diag(g.pinning) > 0) + 1}
    return Drawn(fig, data)
