"""The comparison's formation grid: one panel per controller (``fptfc-mj compare``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from fptfc_mj.output.figures.common import colors
from fptfc_mj.output.figures.saving import DPI, Output, save
from fptfc_mj.scenario import signals
from fptfc_mj.scenario.schema import Scenario


def formation_grid(runs: list[tuple[str, dict, Scenario]], path: Path, *,
                   formats: tuple[str, ...] = ("png",), dpi: int = DPI) -> Path:
    """One panel per controller: each follower's position relative to the reference,
    s_m,0 - s_0,0, after T_phi (thin), its desired offset path l_m (dashed) and its final
    position (dot): the formation as each controller holds it."""
    cols = min(4, len(runs))
    rows = int(np.ceil(len(runs) / cols))
    fig = Figure(figsize=(3.6 * cols, 3.6 * rows + 0.6), layout="constrained")
    axs = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, (label, arrays, sc) in zip(axs, runs):
        t = arrays["t"]
        count = arrays["pos"].shape[1]
        col = colors(count)
        after = t >= sc.performance.T_phi
        lead = arrays["leader"][:, 0]
        offs = signals.formation_offsets(sc, t)[:, :, 0]
        for i in range(count):
            rel = arrays["pos"][:, i] - lead
            ax.plot(offs[after, i, 0], offs[after, i, 1], color="k", lw=0.8, ls="--")
            ax.plot(rel[after, 0], rel[after, 1], color=col[i], lw=0.5, alpha=0.8)
            ax.plot(*rel[-1], marker="o", color=col[i], ms=4)
        ax.set_xlim(-1.5, 1.5)
        ax.set_ylim(-1.5, 1.5)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("x - s_0,0,x (m)")
        ax.set_ylabel("y - s_0,0,y (m)")
    for ax in axs[len(runs):]:
        ax.set_visible(False)
    title = ("Formation held by each controller after T_phi, relative to the reference "
             "(dashed: desired offsets; dot: final position)")
    fig.suptitle(title, fontsize=10)
    data: dict[str, list] = {"controller": [], "robot": [], "final_x_rel_m": [],
                             "final_y_rel_m": []}
    for label, arrays, _ in runs:
        rel = arrays["pos"][-1] - arrays["leader"][-1, 0]
        for i, name in enumerate(arrays["names"]):
            for key, v in (("controller", label), ("robot", str(name)),
                           ("final_x_rel_m", rel[i, 0]), ("final_y_rel_m", rel[i, 1])):
                data[key].append(v)
    tag = "controllers " + ", ".join(label for label, _, _ in runs)
    path = Path(path).with_suffix("." + formats[0])
    save(fig, path, Output(tuple(formats), int(dpi), tag), title=title,
         data={k: np.array(v) for k, v in data.items()})
    return path
