"""The paper's Figures 1-16 from a run's logged arrays, drawn with matplotlib.

Everything here reads arrays (a run's ``trajectory.npz``) and the scenario (the manifest's
resolved ``scenario``); nothing steps physics. Figure 8 (several T_phi) needs runs that
differ in T_phi: the caller passes them as ``variants``; without them Fig. 8 shows the run's
own T_phi and says so in its title.

Each figure is one function registered with its number, caption and paper figure
(:func:`~fptfc_mj.output.figures.registry.figure`), in a module by topic: ``tracking``
(Figs. 1, 2, 7, 9), ``formation`` (3, 5, 6, 15), ``envelope`` (8, 14), ``network`` (4, 10,
13), ``attacks`` (11, 12, 16); ``comparison`` holds the comparison's formation grid,
``common`` what they share, ``saving`` how a figure is written. Files are named by number
and content (:data:`NAMES`). Axes carry units; the prescribed envelope rho(t) is drawn on
the sliding-variable figures (8, 14), the only ones it bounds. Every figure is written in
the requested formats (:class:`Output`), with its data as ``figNN_*.csv`` beside it and a
one-line caption in ``INDEX.md`` naming the paper figure it corresponds to. Titles say what
a figure shows; the run it comes from (scenario, controller) is in each file's metadata and
in INDEX.md.

Importing this package loads no matplotlib: the names below load their module on first use
(``python -m fptfc_mj.output.figures`` is the child process a run folder draws in).
"""

from __future__ import annotations

import importlib

from fptfc_mj.output.figures.saving import CSV_ROWS, DPI, FORMATS, Output, parse_formats, to_csv

__all__ = ["CAPTIONS", "CSV_ROWS", "DPI", "FORMATS", "NAMES", "Output", "colors", "draw_all",
           "formation_grid", "parse_formats", "run_tag", "save", "specs", "to_csv"]

_LAZY = {"draw_all": "registry", "run_tag": "registry", "specs": "registry",
         "write_index": "registry", "save": "saving", "formation_grid": "comparison",
         "Run": "common", "Drawn": "common", "snapshot_times": "common", "colors": "common"}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    elif name == "NAMES":     # file of each figure in its first format (PNG)
        value = {n: f"{s.stem}.png" for n, s in _specs().items()}
    elif name == "CAPTIONS":
        value = {n: s.index_caption for n, s in _specs().items()}
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def _specs():
    return importlib.import_module(f"{__name__}.registry").specs()
