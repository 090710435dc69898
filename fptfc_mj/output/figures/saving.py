"""How a figure is written: formats, resolution, metadata without dates, its data as CSV.

Nothing here imports matplotlib at import time (the CLI checks ``--figure-format`` and
``--dpi`` without loading it).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fptfc_mj.output import files

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DPI = 150
"""Default resolution of the raster formats, dots per inch."""
FORMATS = ("png", "pdf", "svg")
"""Formats a figure can be written in."""
CSV_ROWS = 2000
"""Time series in a figure's CSV are sampled evenly down to at most this many rows."""


def parse_formats(text: str) -> tuple[str, ...]:
    """``"png,pdf"`` -> ("png", "pdf"); ValueError naming the unknown format."""
    out = tuple(dict.fromkeys(f.strip().lower() for f in text.split(",")))
    bad = [repr(f) if not f else f for f in out if f not in FORMATS]   # '' : an empty entry
    if not out or bad:
        raise ValueError(f"--figure-format: {', '.join(bad) or repr(text)} is not one of "
                         f"{', '.join(FORMATS)}")
    return out


@dataclass(frozen=True)
class Output:
    """How figures are written: formats, resolution, and the run tag kept in each file's
    metadata and in INDEX.md (never in the title)."""

    formats: tuple[str, ...] = ("png",)
    dpi: int = DPI
    tag: str = ""


def save(fig: Figure, path: Path, out: Output, *, title: str,
         data: dict[str, np.ndarray] | None = None) -> list[Path]:
    """Write ``fig`` as ``path`` with each of ``out.formats`` as suffix, and its ``data``
    (columns of equal length) as ``<stem>.csv``; returns the files. Same figure, same bytes:
    no dates or versions in the metadata, fixed SVG ids."""
    import matplotlib

    path = Path(path)
    written = []
    meta = {"png": {"Software": None, "Title": title, "Description": out.tag},
            "pdf": {"Title": title, "Subject": out.tag, "Creator": None, "Producer": None,
                    "CreationDate": None},
            "svg": {"Title": title, "Description": out.tag, "Date": None, "Creator": None}}
    with matplotlib.rc_context({"svg.hashsalt": "fptfc-mj", "svg.fonttype": "path",
                                "pdf.compression": 6}):
        for fmt in out.formats:
            target = path.with_suffix("." + fmt)
            files.write_via(target, lambda tmp, f=fmt: fig.savefig(
                tmp, dpi=out.dpi, metadata=meta[f], format=f))
            written.append(target)
    if data is not None:
        target = path.with_suffix(".csv")
        files.write_text(target, to_csv(data))
        written.append(target)
    return written


def to_csv(data: dict[str, np.ndarray]) -> str:
    """Columns (1-D, padded with empty cells to the longest) as CSV text; numbers with 7
    significant digits, non-finite ones empty."""
    cols = {k: np.atleast_1d(np.asarray(v)) for k, v in data.items()}
    n = max((c.size for c in cols.values()), default=0)
    text = []
    for c in cols.values():
        if c.dtype.kind == "f":
            cell = np.char.mod("%.7g", np.nan_to_num(c, nan=0.0, posinf=0.0, neginf=0.0))
            cell = np.where(np.isfinite(c), cell, "")
        elif c.dtype.kind == "b":
            cell = np.where(c, "1", "0")
        else:
            cell = c.astype(str)
        text.append(np.concatenate([cell.astype(object), np.full(n - c.size, "", object)]))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(cols))
    w.writerows(zip(*text))
    return buf.getvalue()
