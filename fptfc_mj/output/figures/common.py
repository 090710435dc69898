"""What the figures share: one run's arrays with the derived signals (:class:`Run`),
what a figure function returns (:class:`Drawn`), colours, legends, small multiples."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from matplotlib.figure import Figure

from fptfc_mj.output import metrics
from fptfc_mj.output.figures.saving import CSV_ROWS
from fptfc_mj.scenario.schema import Scenario

MULTIPLES_MAX = 16
"""Small multiples show at most this many robots."""
LEGEND_MAX = 12
"""Above this many series a figure names them by colour scale instead of a legend."""


class Drawn(NamedTuple):
    """What a figure function returns: the figure, and its data as equal-length columns
    (``figNN_*.csv``; None: no data file)."""

    figure: Figure
    data: dict[str, np.ndarray] | None


class Run:
    """The arrays of one run with the derived signals the figures share.

    Args:
        arrays: the run's trajectory arrays (:func:`fptfc_mj.trajectory.load`).
        sc: its resolved scenario.
        variants: (T_phi, arrays, scenario) of runs differing only in T_phi, for Fig. 8
            (None: Fig. 8 shows the run's own T_phi and says so).
        complete: False where the run is incomplete although its samples reach the
            horizon (it diverged at its last sample).
    """

    def __init__(self, arrays: dict, sc: Scenario,
                 variants: list[tuple[float, dict, Scenario]] | None = None,
                 complete: bool = True):
        self.a, self.sc = arrays, sc
        self.variants = variants
        self.t = arrays["t"]
        self.fi = np.where(arrays["roles"] == 1)[0]
        self.li = np.where(arrays["roles"] == 0)[0]
        self.names = [str(n) for n in arrays["names"]]
        self.fnames = [self.names[i] for i in self.fi]
        self.e = metrics.errors(arrays, sc)
        self.T_phi = sc.performance.T_phi
        self.window = metrics.attack_window(sc)
        self.kind = sc.controller.kind
        self.has_nn = bool(np.isfinite(arrays["r_hat"][:, self.fi]).any())
        step = max(1, int(np.ceil(self.t.size / CSV_ROWS)))
        self.rows = np.arange(0, self.t.size, step)           # the CSVs' time samples
        #: what every title says of a run that stopped before its horizon (else None)
        self.incomplete = incomplete_note(self.t, sc, complete)

    def mark(self, ax, *, t_phi: bool = True) -> None:
        """T_phi as a dotted line, the attack window shaded."""
        if t_phi:
            ax.axvline(self.T_phi, color="0.3", ls=":", lw=1.0)
        if self.window is not None:
            ax.axvspan(*self.window, color="tab:red", alpha=0.08, lw=0)

    def title(self, text: str) -> str:
        """A figure's title, with a second line where the run is incomplete."""
        return text if self.incomplete is None else f"{text}\n{self.incomplete}"

    def series(self, **columns) -> dict[str, np.ndarray]:
        """{"t": t} and the given (K, ...) columns at the CSV's time samples."""
        out = {"t_s": self.t[self.rows]}
        for k, v in columns.items():
            out[k] = np.asarray(v)[self.rows]
        return out


def incomplete_note(t: np.ndarray, sc: Scenario, complete: bool = True) -> str | None:
    """What a figure of a run whose samples ``t`` end before ``sc``'s horizon says, or of a
    run not ``complete`` whose samples reach it (None where it is complete): a figure
    alone, copied out of its folder, still tells it."""
    from fptfc_mj.scenario.derived import derived

    grid = derived(sc).t
    end = f"{t[-1]:.4f}" if t.size else "0"
    if t.size >= grid.size:
        return None if complete else (
            f"INCOMPLETE RUN: its data reach t = {end} s of its {sc.horizon:g} s, but it is "
            "complete: false (metrics.json says why)")
    return (f"INCOMPLETE RUN: it stopped at t = {end} s of its {sc.horizon:g} s "
            "(metrics.json says why); the data end there")


def extent(values) -> float:
    """The largest |value| an axis is scaled by: over the values whose square is finite (0
    where none is). A diverged run's last sample may hold what its divergence check stopped
    at, a non-finite value or one whose square overflows, which no axis can span."""
    v = np.abs(np.asarray(values, float))
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.max(v[np.isfinite(v * v)], initial=0.0))


def colors(n: int):
    """n colours that stay distinct: tab10 up to 10, tab20 up to 20, then evenly spaced on
    a perceptually ordered map (series are then told apart by their order, see
    :func:`legend`)."""
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    if n <= 20:
        return [colormaps["tab20"](i) for i in range(n)]
    cmap = colormaps["viridis"]
    return [cmap(i / max(1, n - 1)) for i in range(n)]


def in_order(n: int):
    """n colours in order (early dark, late light) for series that are instants."""
    from matplotlib import colormaps

    return [colormaps["viridis"](0.9 * i / max(1, n - 1)) for i in range(n)]


def legend(ax, **kw) -> None:
    """The axes' legend outside the data, right of the axes; with more than
    :data:`LEGEND_MAX` entries a note on the colour order instead."""
    kw.pop("loc", None)
    kw.pop("ncol", None)
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    if len(handles) > LEGEND_MAX:
        ax.text(1.01, 1.0, f"{len(handles)} series:\ncolour from\n{labels[0]} (dark)\nto "
                f"{labels[-1]} (light)", transform=ax.transAxes, va="top", fontsize=7)
        return
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0, fontsize=8, frameon=False, **kw)


def pick_robots(r: Run, idx) -> list[int]:
    """At most :data:`MULTIPLES_MAX` of the robot indices ``idx``, evenly spread."""
    idx = list(idx)
    if len(idx) <= MULTIPLES_MAX:
        return idx
    pick = np.unique(np.rint(np.linspace(0, len(idx) - 1, MULTIPLES_MAX)).astype(int))
    return [idx[i] for i in pick]


def panels(n: int, width: float = 11.0, panel: float = 2.6):
    """A figure of ``n`` small multiples (3 or 4 columns) and its axes, the unused ones
    hidden."""
    cols = min(n, 4 if n > 9 else 3)
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(width, panel * rows + 0.8), layout="constrained")
    axs = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax in axs[n:]:
        ax.set_visible(False)
    return fig, axs


def finish_multiples(fig, axs, r: Run, shown: list[int], ylabel: str, xlabel: str,
                     title: str) -> None:
    """Axis labels on the outer panels, one legend under the grid, the title (``{note}``
    in it says when only some robots are shown)."""
    axs[0].set_ylabel(ylabel)
    axs[len(shown) - 1].set_xlabel(xlabel)
    h, lab = axs[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=len(h), fontsize=8, frameon=False)
    note = "" if len(shown) == len(r.names) else f" ({len(shown)} of {len(r.names)} robots)"
    fig.suptitle(r.title(title.format(note=note)), fontsize=10)


def no_network(ax, r: Run) -> None:
    """The panel of a network figure when the controller has no network."""
    ax.text(0.5, 0.5, f"controller '{r.kind}' has no neural network:\nnothing to show",
            ha="center", va="center", transform=ax.transAxes)


def snapshot_times(t: np.ndarray, T_phi: float, window) -> list[float]:
    """Eight instants: start, during the envelope's fall, T_phi, the attack, the end."""
    end = float(t[-1])
    marks = [0.0, 0.25 * T_phi, 0.5 * T_phi, T_phi]
    if window is not None:
        marks += [window[0], 0.5 * (window[0] + window[1]), window[1]]
    else:
        marks += [0.25 * end, 0.5 * end, 0.75 * end]
    marks.append(end)
    return [m for m in marks if m <= end][:8]


def per_follower(r: Run, z: np.ndarray, ylabel: str, title: str, *,
                 stats: tuple[str, str]) -> Drawn:
    """Bars of two statistics of ``z`` (K, N) per follower, and dots of its value at the
    snapshot instants, over the discrete followers (no surface between them)."""
    N = len(r.fi)
    x = np.arange(N)
    after = r.t >= r.T_phi
    if stats[0] == "rms":
        a = np.sqrt(np.mean(z[after] ** 2, axis=0)) if after.any() else np.full(N, np.nan)
        b = z[after].max(axis=0) if after.any() else np.full(N, np.nan)
        names = ("RMS after T_phi", "max after T_phi")
    else:
        a, b = np.nanmean(z, axis=0), z[-1]
        names = ("mean over the run", "final value")
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    axs = fig.subplots(2, 1, sharex=True)
    axs[0].bar(x - 0.2, a, 0.4, label=names[0], color="tab:blue")
    axs[0].bar(x + 0.2, b, 0.4, label=names[1], color="tab:orange")
    axs[0].set_ylabel(ylabel)
    axs[0].grid(alpha=0.3, axis="y")
    legend(axs[0])
    times = snapshot_times(r.t, r.T_phi, r.window)
    ks = [int(np.argmin(np.abs(r.t - w))) for w in times]
    col = in_order(len(ks))
    offsets = np.linspace(-0.3, 0.3, len(ks))
    for c, k in enumerate(ks):
        axs[1].plot(x + offsets[c], z[k], marker="o", ls="none", ms=4, color=col[c],
                    label=f"t = {r.t[k]:.2f} s")
    axs[1].set_yscale("log" if np.nanmin(z[ks]) > 0 else "linear")
    axs[1].set_ylabel(ylabel)
    axs[1].grid(alpha=0.3, axis="y", which="both")
    legend(axs[1])
    labels = r.fnames if N <= 40 else [r.fnames[i] if i % max(1, N // 20) == 0 else ""
                                       for i in range(N)]
    axs[1].set_xticks(x, labels, rotation=45 if N > 8 else 0, fontsize=8)
    axs[1].set_xlabel("follower")
    fig.suptitle(r.title(title), fontsize=10)
    data = {"follower": np.array(r.fnames), names[0].replace(" ", "_"): a,
            names[1].replace(" ", "_"): b}
    for k in ks:
        data[f"t={r.t[k]:.3f}s"] = z[k]
    return Drawn(fig, data)
