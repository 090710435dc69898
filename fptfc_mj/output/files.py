"""Atomic output folders.

A run writes into a fresh staging folder beside its destination and publishes it only at
the end: a complete run replaces the destination's contents; an incomplete one (diverged,
interrupted) goes to ``<destination>.incomplete`` when the destination already holds a
complete run, so a failed rerun never destroys a good one.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path


def staging_dir(destination: Path) -> Path:
    """A new empty folder next to ``destination`` (same file system, so renames are atomic)."""
    destination = Path(destination)
    destination.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f".{destination.name}.", suffix=".partial",
                                 dir=destination.parent))


def holds_complete_run(folder: Path) -> bool:
    """Whether ``folder`` has a metrics.json that says ``complete: true``."""
    try:
        return bool(json.loads((Path(folder) / "metrics.json").read_text()).get("complete"))
    except (OSError, ValueError):
        return False


def publish(staging: Path, destination: Path, *, complete: bool) -> Path:
    """Move ``staging`` into place; returns the folder the outputs now live in."""
    destination = Path(destination)
    if not complete and holds_complete_run(destination):
        destination = destination.with_name(destination.name + ".incomplete")
    old = None
    if destination.exists():
        old = destination.with_name(f".{destination.name}.old-{os.getpid()}")
        os.replace(destination, old)
    os.replace(staging, destination)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return destination


def write_text(path: Path, text: str) -> None:
    """Write via a temporary name and a rename."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_json(path: Path, data) -> None:
    """Strict JSON (no NaN), sorted keys, via a temporary name."""
    write_text(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")
