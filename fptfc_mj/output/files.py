"""Atomic output folders.

A run writes every file into a fresh staging folder beside its destination (the folder is
the temporary name) and publishes it by renames only at the end: a complete run replaces the
destination's contents; an incomplete one (diverged, interrupted) goes to
``<destination>.incomplete`` when the destination already holds a complete run, so a failed
rerun never destroys a good one. A run that fails before publishing (an exception, a second
Ctrl-C) removes its staging folder and leaves the destination as it was.

Replacing a folder is two renames (the old one aside, the new one in), then the old one is
deleted: a power cut between them leaves the old run in ``.<name>.old-<pid>`` beside it.
:func:`check_destination` refuses, before anything runs, a destination that exists and
holds something other than a run, so ``--out ~`` cannot replace a home folder.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from fptfc_mj.errors import OutputError

RUN_MARKERS = ("manifest.json", "metrics.json")


def staging_dir(destination: Path) -> Path:
    """A new empty folder next to ``destination`` (same file system, so renames are atomic).

    Raises OutputError (see :func:`check_destination`) when ``destination`` holds something
    other than a run: every writer of a run folder starts here, so none can replace one.
    """
    destination = Path(destination)
    check_destination(destination)
    return Path(tempfile.mkdtemp(prefix=f".{destination.name}.", suffix=".partial",
                                 dir=destination.parent))


def check_destination(destination: Path) -> None:
    """OutputError unless ``destination`` (and its ``.incomplete`` sibling) is absent, an
    empty folder or a folder a previous run published (it has manifest.json or
    metrics.json)."""
    destination = Path(destination)
    parent = destination.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create output folder {str(parent)!r}: "
                          f"{exc.strerror or exc}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write into {str(parent)!r}; choose another --out")
    for folder in (destination, destination.with_name(destination.name + ".incomplete")):
        if not folder.exists() and not folder.is_symlink():
            continue
        if folder.is_symlink() or not folder.is_dir():
            raise OutputError(f"output {str(folder)!r} exists and is not a folder; choose "
                              "another --out")
        if any(folder.iterdir()) and not any((folder / m).is_file() for m in RUN_MARKERS):
            raise OutputError(f"output folder {str(folder)!r} is not empty and holds no run "
                              "(no manifest.json or metrics.json); a run replaces its "
                              "folder's contents, so choose another --out")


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
    write_via(path, lambda tmp: tmp.write_text(text))


def write_via(path: Path, writer) -> None:
    """``writer(tmp)`` writes the file at a temporary name beside ``path``, which is then
    renamed to ``path`` (a reader never sees a half-written file); the temporary file is
    removed if ``writer`` fails."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        writer(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json(path: Path, data) -> None:
    """Strict JSON (no NaN), sorted keys, via a temporary name."""
    write_text(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")
