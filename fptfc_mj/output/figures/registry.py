"""The figures as a registry: each figure function is registered once, with its number,
caption and the paper figure it corresponds to (``@figure``), and :func:`draw_all` writes
the registered ones.

A figure is ``fn(run: Run) -> Drawn``; its files are ``figNN_<function name>.<format>``
and ``figNN_<function name>.csv``, its line in ``INDEX.md`` the caption and the paper's
figure (with what differs from it, if anything).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fptfc_mj.output import files
from fptfc_mj.output.figures.saving import CSV_ROWS, DPI, Output, save
from fptfc_mj.scenario.schema import Scenario

TOPICS = ("tracking", "formation", "envelope", "network", "attacks")
"""The modules of :mod:`fptfc_mj.output.figures` that register figures."""


@dataclass(frozen=True)
class FigureSpec:
    """One registered figure.

    Attributes:
        number: its number, 1-16 (the paper's numbering).
        name: the file name after ``figNN_`` (the function's name).
        caption: one sentence on what it shows.
        paper: the paper's figure it corresponds to, e.g. ``"Fig. 3"``.
        differs: how it differs from the paper's figure (None: it does not).
        draw: the figure function.
    """

    number: int
    name: str
    caption: str
    paper: str
    differs: str | None
    draw: Callable

    @property
    def stem(self) -> str:
        """``figNN_name``, the files' name without suffix."""
        return f"fig{self.number:02d}_{self.name}"

    @property
    def index_caption(self) -> str:
        """The caption with the paper's figure, as INDEX.md prints it."""
        paper = self.paper + (f", {self.differs}" if self.differs else "")
        return f"{self.caption} (paper {paper})."


_REGISTRY: dict[int, FigureSpec] = {}


def figure(number: int, *, caption: str, paper: str, differs: str | None = None):
    """Register the decorated function as figure ``number`` (see :class:`FigureSpec`)."""

    def register(fn: Callable) -> Callable:
        if number in _REGISTRY and _REGISTRY[number].draw is not fn:
            raise ValueError(f"figure {number} is registered twice ({_REGISTRY[number].name}, "
                             f"{fn.__name__})")
        _REGISTRY[number] = FigureSpec(number, fn.__name__, caption, paper, differs, fn)
        return fn

    return register


def specs() -> dict[int, FigureSpec]:
    """Every registered figure by number, in order (importing the topic modules)."""
    for topic in TOPICS:
        importlib.import_module(f"fptfc_mj.output.figures.{topic}")
    return dict(sorted(_REGISTRY.items()))


def run_tag(sc: Scenario) -> str:
    """The run a figure comes from, for its metadata and INDEX.md."""
    return f"scenario {sc.name}, controller {sc.controller.kind}, seed {sc.seed}"


def draw_all(arrays: dict, sc: Scenario, folder: Path, *,
             variants: list[tuple[float, dict, Scenario]] | None = None,
             only: list[int] | None = None, formats: tuple[str, ...] = ("png",),
             dpi: int = DPI, complete: bool = True) -> list[Path]:
    """Write Figures 1-16 of one run into ``folder``, each in every format of ``formats``
    with its data as ``figNN_*.csv``, and ``INDEX.md``; returns the figures' paths in the
    first format.

    Args:
        arrays: the run's trajectory arrays (:func:`fptfc_mj.trajectory.load`).
        sc: its resolved scenario.
        folder: where the files go (created if missing).
        variants: (T_phi, arrays, scenario) of runs differing only in T_phi, for Fig. 8.
        only: figure numbers to draw (default all).
        formats: any of :data:`~fptfc_mj.output.figures.saving.FORMATS`.
        dpi: resolution of the raster formats.
        complete: False where the run is incomplete although its samples reach the horizon
            (it diverged at its last sample): every figure says so, as a shorter run's do.
    """
    from fptfc_mj.output.figures.common import Run

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = Output(tuple(formats), int(dpi), run_tag(sc))
    run = Run(arrays, sc, variants, complete)
    paths, drawn = [], []
    for number, spec in specs().items():
        if only is not None and number not in only:
            continue
        fig, data = spec.draw(run)
        path = folder / f"{spec.stem}.{out.formats[0]}"
        title = fig.get_suptitle() or fig.axes[0].get_title()
        save(fig, path, out, title=title, data=data)
        paths.append(path)
        drawn.append(spec)
    write_index(folder, drawn, out, run.incomplete)
    return paths


def write_index(folder: Path, drawn: list[FigureSpec], out: Output,
                incomplete: str | None = None) -> Path:
    """figures/INDEX.md: one line per figure, its files and its caption (and first, where
    the run is incomplete, that it is)."""
    lines = ["# Figures", "", f"Run: {out.tag}. Formats: {', '.join(out.formats)} at "
             f"{out.dpi} dpi; each figure's data in `<stem>.csv` (time series sampled down to "
             f"at most {CSV_ROWS} rows).", "", "| figure | files | caption |", "|---|---|---|"]
    if incomplete is not None:
        lines[2:2] = [f"**{incomplete}.**", ""]
    for spec in drawn:
        names = ", ".join(f"`{spec.stem}.{f}`" for f in out.formats) + f", `{spec.stem}.csv`"
        lines.append(f"| {spec.number} | {names} | {spec.index_caption} |")
    path = Path(folder) / "INDEX.md"
    files.write_text(path, "\n".join(lines) + "\n")
    return path
