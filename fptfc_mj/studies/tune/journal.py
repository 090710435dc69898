"""``study.journal``: the tune's Optuna study, as Optuna's journal file, read so that no cut
or damaged write makes it unreadable.

Optuna appends one JSON line per storage operation (fsynced). A write cut short (a full
disk, a kill inside the write, any damage) leaves a line that is not whole; Optuna's own
reader then fails on every later open, and its next append would be glued onto the cut
line. Here the file is read first (:func:`load`): every line up to the first one that is
not a whole JSON operation is replayed in memory, the rest is not trusted. When something
must go (a damaged tail, trials a cut-short batch left unfinished), the journal is
rebuilt from what is kept (:func:`rebuild`: a new file written beside it, then renamed
over it), so the file Optuna opens is always whole.

The folder's writer lock (:class:`fptfc_mj.studies.sweep.folder.Writer`) keeps every other
process out while a tune runs, so Optuna's per-append lock (a symbolic link beside the
journal, stale for 30 s after a kill) is replaced by :class:`_HeldByFolder`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from optuna.storages import JournalStorage
from optuna.storages.journal import BaseJournalBackend, JournalFileBackend, JournalFileOpenLock

JOURNAL = "study.journal"
REBUILT = "study.journal.rebuild"
"""The rebuilt journal while it is written (renamed over the journal when whole)."""
OPTUNA_LOCK = "study.journal.lock"
"""Optuna's lock link, made by earlier versions of this command (never made now)."""
FILES = (JOURNAL, REBUILT, OPTUNA_LOCK)


class _HeldByFolder(JournalFileOpenLock):
    """Optuna's journal lock, held for the whole run by the folder's writer lock."""

    def __init__(self) -> None:     # no lock file of its own
        pass

    def acquire(self) -> bool:
        return True

    def release(self) -> None:
        return None


def storage(path: Path) -> JournalStorage:
    """Optuna's storage on the journal at ``path`` (whole: opened after :func:`load`)."""
    return JournalStorage(JournalFileBackend(str(path), lock_obj=_HeldByFolder()))


class _Memory(BaseJournalBackend):
    """Journal operations held in memory (a replay that writes nothing)."""

    def __init__(self, logs: list[dict]):
        self.logs = logs

    def read_logs(self, log_number_from: int) -> Iterable[dict[str, Any]]:
        return self.logs[log_number_from:]

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        self.logs.extend(logs)


@dataclass
class Loaded:
    """What the journal at ``path`` holds, as far as it is whole.

    Attributes:
        studies: Optuna's FrozenStudy of each study it holds (one for a tune folder).
        trials: the trials of the first study, in order (FrozenTrial).
        size: bytes in the file (0 when there is none).
        whole: bytes of the operations replayed.
        lines: operations replayed.
        bad_line: the 1-based number of the first line not trusted, or None.
    """

    studies: list = field(default_factory=list)
    trials: list = field(default_factory=list)
    size: int = 0
    whole: int = 0
    lines: int = 0
    bad_line: int | None = None

    @property
    def damaged(self) -> bool:
        return self.bad_line is not None


def load(path: Path) -> Loaded:
    """Read the journal at ``path``: the operations up to the first line that is not a
    whole JSON operation (or that Optuna cannot replay), replayed in memory."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return Loaded()
    logs, ends, pos = [], [], 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        if end < 0:
            break
        try:
            op = json.loads(data[pos:end])
        except (ValueError, RecursionError):
            break
        if not (isinstance(op, dict) and isinstance(op.get("op_code"), int)
                and isinstance(op.get("worker_id"), str)):
            break
        logs.append(op)
        pos = end + 1
        ends.append(pos)
    n, memory = _replay(logs)
    out = Loaded(size=len(data), whole=ends[n - 1] if n else 0, lines=n,
                 bad_line=None if n == len(logs) and pos == len(data) else n + 1)
    out.studies = memory.get_all_studies()
    if out.studies:
        sid = memory.get_study_id_from_name(out.studies[0].study_name)
        out.trials = memory.get_all_trials(sid, deepcopy=False)
    return out


def _replay(logs: list[dict]) -> tuple[int, JournalStorage]:
    """The longest prefix of ``logs`` that Optuna replays, and its storage."""
    def attempt(n: int):
        try:
            return JournalStorage(_Memory(logs[:n]))
        except Exception:            # an operation Optuna cannot apply: damage
            return None

    memory = attempt(len(logs))
    if memory is not None:
        return len(logs), memory
    low, high = 0, len(logs)        # attempt(low) works, attempt(high) does not
    while high - low > 1:
        mid = (low + high) // 2
        if attempt(mid) is None:
            high = mid
        else:
            low = mid
    return low, attempt(low)


def rebuild(path: Path, name: str, trials: list, *, study=None) -> None:
    """Replace the journal at ``path`` by one holding the study ``name`` (with the direction
    and attributes of ``study``, an Optuna FrozenStudy, when given; else minimised, no
    attributes) and ``trials`` (FrozenTrials, renumbered from 0 in order): written whole at
    :data:`REBUILT` beside it, flushed, then renamed over it."""
    import optuna

    path = Path(path)
    tmp = path.with_name(REBUILT)
    if tmp.exists() or tmp.is_symlink():
        tmp.unlink()
    target = storage(tmp)
    rebuilt = optuna.create_study(study_name=name, storage=target, directions=(
        study.directions if study is not None else [optuna.study.StudyDirection.MINIMIZE]))
    sid = target.get_study_id_from_name(name)
    if study is not None:
        for key, value in study.user_attrs.items():
            target.set_study_user_attr(sid, key, value)
        for key, value in study.system_attrs.items():
            target.set_study_system_attr(sid, key, value)
    rebuilt.add_trials(trials)
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
