"""Output folders the project owns, published atomically.

Every folder a command publishes carries a marker file, :data:`MARKER`, that only the
project writes: it names the command that wrote the folder and lists every file and
sub-folder it wrote. A destination is usable when it is absent, an empty folder, or a
folder whose marker lists everything in it (a sub-folder with a marker of its own counts as
the project's too); anything else is refused before any work (:func:`check_destination`),
so no command ever replaces or deletes a file it did not write, whatever the folder's name
or contents look like.

A run writes into a fresh staging folder beside its destination and publishes it by
renames at the end: a complete run replaces the destination; an incomplete one (diverged,
interrupted) goes to ``<destination>.incomplete`` when the destination already holds a
complete run, so a failed rerun never destroys a good one. A run that fails before
publishing removes its staging folder.

Publishing is safe under concurrency: two writers of one destination each move whatever is
there aside and rename their own in, retrying when the other got in between; the last
complete writer wins and neither raises. Staging folders (``.<name>.<pid>.<random>.partial``)
and moved-aside folders (``.<name>.old-<pid>-<random>``) of a process that no longer runs
(a SIGKILL, a power cut), or older than :data:`STALE_SECONDS`, are removed by the next
publish into the same parent. Published folders get normal permissions (0777 less the
umask: 0755 with the usual umask 022; files 0644).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import secrets
import shutil
import stat
import time
from dataclasses import dataclass
from pathlib import Path

from fptfc_mj.errors import OutputError

MARKER = ".fptfc-mj.json"
"""The marker file of a folder the project wrote."""
MAX_NAME_BYTES = 200
"""Longest folder name accepted (the staging name adds about 30 bytes to it; 255 is the
usual file-system limit)."""
MAX_COMPONENT_BYTES = 255
"""Longest name of a folder above the destination (the usual file-system limit)."""
MAX_PATH_BYTES = 3800
"""Longest destination path accepted (PATH_MAX is 4096; files inside add their names)."""
MAX_DEPTH = 128
"""Most folders a destination path may nest (pathlib makes missing parents recursively, one
Python frame each)."""
MAX_MARKER_BYTES = 16 * 2**20
STALE_SECONDS = 24 * 3600
"""Age past which a leftover staging or moved-aside folder is removed even if its process
id is in use again."""
PUBLISH_TRIES = 100


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def canonical(destination: Path | str) -> Path:
    """The absolute, normalised form of ``destination`` (symbolic links of its parent
    resolved, its own name kept); OutputError when it names no folder."""
    text = os.fspath(destination)
    if text == "":
        raise OutputError("--out is empty; give the output folder's path")
    if "\x00" in text:
        raise OutputError("--out contains a NUL character")
    path = Path(os.path.abspath(text))
    if path.name in ("", ".", ".."):
        raise OutputError(f"output {text!r} is a file-system root; give a folder inside it")
    if len(os.fsencode(path)) > MAX_PATH_BYTES:
        raise OutputError(f"output path {text[:60]!r}... is {len(os.fsencode(path))} bytes "
                          f"as an absolute path; the limit is {MAX_PATH_BYTES}")
    for part in path.parent.parts:   # before any folder of it is made
        if len(os.fsencode(part)) > MAX_COMPONENT_BYTES:
            raise OutputError(f"output {text[:60]!r}...: the folder name {part[:40]!r}... "
                              f"is {len(os.fsencode(part))} bytes; the limit is "
                              f"{MAX_COMPONENT_BYTES}")
    try:
        for ancestor in (path.parent, *path.parent.parents):
            if ancestor.is_symlink() and not ancestor.exists():   # resolving would hide it
                raise OutputError(f"output {text!r}: {str(ancestor)!r} is a broken link")
        parent = path.parent.resolve()
    except (OSError, RuntimeError) as exc:
        why = getattr(exc, "strerror", None) or exc
        raise OutputError(f"cannot resolve output folder {text[:80]!r}: {why}") from None
    return parent / path.name


def check_destination(destination: Path | str, *, kind: str | None = None) -> Path:
    """The canonical path of ``destination`` (see :func:`canonical`) after checking it can
    be written: OutputError (one line, the CLI's exit 2) unless its name and path are short
    enough, it is not the working folder or one above it, its parent is (or can be made) a
    writable folder, and it and its ``.incomplete`` sibling are each absent, empty or owned
    by the project (:func:`foreign_entry`). ``kind`` (``"run"``, ``"sweep"``, ...) also
    refuses a folder whose marker names another kind of command (``figures RUN --out RUN``
    would replace the run with its figures). Creates nothing."""
    path = canonical(destination)
    shown = repr(os.fspath(destination))
    if len(os.fsencode(path.name)) > MAX_NAME_BYTES:
        raise OutputError(f"output folder name {path.name[:40]!r}... is "
                          f"{len(os.fsencode(path.name))} bytes; the limit is {MAX_NAME_BYTES}")
    if len(os.fsencode(path)) > MAX_PATH_BYTES:
        raise OutputError(f"output path {shown[:60]}... is longer than {MAX_PATH_BYTES} bytes")
    if len(path.parts) > MAX_DEPTH:
        raise OutputError(f"output path {shown[:60]}... nests {len(path.parts)} folders; the "
                          f"limit is {MAX_DEPTH}")
    cwd = Path.cwd().resolve()
    if path == cwd or path in cwd.parents:
        raise OutputError(f"output {shown} is the working folder or one above it; a command "
                          "replaces its output folder, so choose a folder inside it")
    ancestor = path.parent
    while not ancestor.exists():
        if ancestor.is_symlink():
            raise OutputError(f"output {shown}: {str(ancestor)!r} is a broken link")
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"output {shown}: {str(ancestor)!r} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write into {str(ancestor)!r}; choose another --out")
    if os.path.ismount(path):   # a container's volume: publishing renames into its place
        raise OutputError(f"output {shown} is a mount point, which a command cannot replace "
                          "(it publishes its folder by renaming it into place); give a folder "
                          "inside it")
    for folder in (path, path.with_name(path.name + ".incomplete")):
        look = _look(folder)
        if look is None:
            continue
        if not look.is_dir:
            what = ("is a symbolic link (a command replaces its output folder, not what a "
                    "link points to)" if folder.is_symlink() else "exists and is not a folder")
            raise OutputError(f"output {str(folder)!r} {what}; choose another --out")
        if look.foreign is not None:
            old = (" (a run folder of an fptfc-mj without markers looks like this: remove it "
                   "yourself if it is one)" if not look.marker and
                   (folder / "manifest.json").is_file() else "")
            raise OutputError(f"output folder {str(folder)!r} {_holds(look.foreign)}; a "
                              "command replaces its output folder's contents, so choose "
                              f"another --out (or move it){old}")
        if kind is None:
            continue
        part = _part_of(folder) if not look.marker else None
        if part is not None and part[1] != kind:
            raise OutputError(f"output folder {str(folder)!r} is part of a {part[0]} folder "
                              f"({str(folder.parent)!r}), not a {kind} folder; choose another "
                              "--out")
        if look.marker.get("kind") not in (None, kind):
            raise OutputError(f"output folder {str(folder)!r} holds a "
                              f"{look.marker.get('kind')} folder, not a {kind} folder; "
                              "choose another --out")
    return path


def _part_of(folder: Path) -> tuple[str, str | None] | None:
    """(the parent's kind, the command that may replace it) of a marker-less sub-folder its
    parent's marker vouches for (a run's ``figures/``, which ``figures RUN`` redraws; a
    sweep's ``variants/`` records, which no command replaces), or None."""
    above = _vouching(folder)
    if not above:
        return None
    return str(above.get("kind")), "figures" if folder.name == "figures" else None


def _vouching(folder: Path) -> dict:
    """The marker of ``folder``'s parent where it lists ``folder`` as its own, else {}."""
    above = read_marker(folder.parent)
    return above if above and folder.name + "/" in above["files"] else {}


def read_marker(folder: Path) -> dict:
    """The marker of ``folder`` ({} when there is none or it is not the project's)."""
    marker = Path(folder) / MARKER
    try:
        if marker.is_symlink() or not marker.is_file():
            return {}
        if marker.stat().st_size > MAX_MARKER_BYTES:
            return {}
        data = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return {}
    if not isinstance(data, dict) or data.get("written_by") != "fptfc-mj":
        return {}
    # entries are paths (text): a list or mapping among them, a marker the project never
    # wrote, ended a sweep into the folder in a TypeError (set() of the entries)
    if not isinstance(data.get("files"), list) or \
            not all(isinstance(x, str) for x in data["files"]):
        return {}
    return data


def foreign_entry(folder: Path) -> str | None:
    """The first entry under ``folder`` (a relative path) that the project did not write,
    or None when every entry is listed by its folder's marker or lies in a sub-folder with a
    marker of its own that vouches for it. An empty folder has none."""
    folder = Path(folder)
    try:
        entries = sorted(os.listdir(folder))
    except FileNotFoundError:
        return None  # gone (another writer moved it aside): nothing foreign is there
    except OSError as exc:
        return f". (unreadable: {exc.strerror})"
    if not entries:
        return None
    marker = read_marker(folder)
    if not marker:
        # a sub-folder the project wrote inside a marked folder (a run's figures/)
        above = _vouching(folder)
        if above:
            inner = _foreign_under(folder.parent, folder.name + "/",
                                   {str(x) for x in above["files"]}, _stamps(above))
            return None if inner is None else inner.removeprefix(folder.name + "/")
        # a folder of the project's outputs only (renders/<name>/ holding what `validate`
        # wrote before any run): each entry a folder with a marker of its own that vouches
        return _foreign_under(folder, "", set(), {})
    if marker.get("staging"):
        return None  # a staging folder: only the project writes into one (random name)
    listed = {str(x) for x in marker["files"]}
    return _foreign_under(folder, "", listed, _stamps(marker))


CHANGED = " (changed since fptfc-mj wrote it)"
"""The end of a :func:`foreign_entry` that the project wrote and something changed since."""
LINKED = " (now a symbolic link)"
"""The end of a :func:`foreign_entry` the project wrote as a file, a link now."""


def _stamps(marker: dict) -> dict:
    stamps = marker.get("stamps")
    return stamps if isinstance(stamps, dict) else {}


def _foreign_under(root: Path, rel: str, listed: set[str], stamps: dict) -> str | None:
    here = root / rel if rel else root
    for name in sorted(os.listdir(here)):
        sub = f"{rel}{name}"
        full = here / name
        if sub == MARKER:
            continue
        if full.is_dir() and not full.is_symlink():
            if read_marker(full):
                inner = foreign_entry(full)
                inner = None if inner is None else f"{sub}/{inner}"
            elif sub + "/" in listed:
                inner = _foreign_under(root, sub + "/", listed, stamps)
            else:
                return sub + "/"
            if inner is not None:
                return inner
        elif sub not in listed:
            return sub
        elif sub in stamps and full.is_symlink():
            return sub + LINKED
        elif sub in stamps and _stamp(full) != stamps[sub]:
            return sub + CHANGED
    return None


def _holds(foreign: str) -> str:
    """``holds 'x', which fptfc-mj did not write`` or ``holds 'x', changed since ...``."""
    if foreign.endswith(CHANGED):
        return f"holds {foreign.removesuffix(CHANGED)!r}, changed since fptfc-mj wrote it"
    if foreign.endswith(LINKED):
        return (f"holds {foreign.removesuffix(LINKED)!r}, a symbolic link where fptfc-mj "
                "wrote a file")
    return f"holds {foreign!r}, which fptfc-mj did not write"


@dataclass(frozen=True)
class _Look:
    """One consistent reading of an existing destination."""

    is_dir: bool
    foreign: str | None
    marker: dict
    empty: bool
    identity: tuple[int, int, int]


def _identity(st: os.stat_result) -> tuple[int, int, int]:
    """A folder's identity: its inode, and its change time, since a folder removed and
    another made in its place may get the same inode (renaming one into place sets its
    change time)."""
    return st.st_dev, st.st_ino, st.st_ctime_ns


def _look(folder: Path) -> _Look | None:
    """What ``folder`` holds (None when it does not exist), read again whenever another
    writer moved it aside or swapped its own folder in while it was being read (a
    published folder never changes in place, so an unchanged :func:`_identity` before and
    after the reading means one folder was read)."""
    folder = Path(folder)
    for _ in range(PUBLISH_TRIES):
        try:
            before = os.stat(folder, follow_symlinks=False)
        except FileNotFoundError:
            return None
        if stat.S_ISLNK(before.st_mode) or not stat.S_ISDIR(before.st_mode):
            return _Look(False, folder.name, {}, False, _identity(before))
        try:
            empty = not os.listdir(folder)
            foreign = foreign_entry(folder)
            marker = read_marker(folder)
            after = os.stat(folder, follow_symlinks=False)
        except FileNotFoundError:
            continue        # moved aside while being read: look again
        if _identity(after) == _identity(before):
            return _Look(True, foreign, marker, empty, _identity(before))
    raise OutputError(f"output folder {str(folder)!r} kept changing while it was read "
                      "(other writers replacing it); try again")


def listing(folder: Path) -> list[str]:
    """Every file (``a/b``) and sub-folder (``a/``) under ``folder``, sorted; sub-folders
    with a marker of their own are listed but not entered."""
    out = []
    folder = Path(folder)
    for dirpath, dirnames, filenames in os.walk(folder):
        rel = Path(dirpath).relative_to(folder).as_posix()
        prefix = "" if rel == "." else rel + "/"
        for d in list(dirnames):
            out.append(prefix + d + "/")
            if (Path(dirpath) / d / MARKER).is_file():
                dirnames.remove(d)
        out += [prefix + f for f in filenames if prefix + f != MARKER]
    return sorted(out)


def write_marker(folder: Path, kind: str, entries: list[str] | None = None, *,
                 stamps: bool = False) -> None:
    """Mark ``folder`` as the project's: ``entries`` (default: everything in it now). With
    ``stamps``, each file's size and modification time too (a folder whose files are all
    written: a published one), so that a file changed since is not taken as the
    project's (:func:`foreign_entry`)."""
    folder = Path(folder)
    entries = listing(folder) if entries is None else sorted(set(entries))
    data = {"written_by": "fptfc-mj", "kind": kind, "files": entries}
    if stamps:
        data["stamps"] = {e: _stamp(folder / e) for e in entries if not e.endswith("/")}
    write_json(folder / MARKER, data)


def _stamp(path: Path) -> list[int]:
    st = os.lstat(path)
    return [st.st_size, st.st_mtime_ns]


def staging_dir(destination: Path, *, kind: str = "run") -> Path:
    """A new folder next to ``destination`` (same file system, so renames are atomic),
    marked as the project's. Raises OutputError (see :func:`check_destination`) when
    ``destination`` cannot be used: every writer of an output folder starts here."""
    destination = check_destination(destination, kind=kind)
    try:
        destination.parent.mkdir(parents=True, exist_ok=True)
        path = destination.parent / (f".{destination.name}.{os.getpid()}."
                                     f"{secrets.token_hex(4)}.partial")
        path.mkdir(mode=0o777)
    except FileExistsError:
        return staging_dir(destination, kind=kind)
    except OSError as exc:
        raise OutputError(f"cannot create output folder {str(destination)!r}: no folder can be "
                          f"made in {str(destination.parent)!r} ({exc.strerror or exc}); "
                          "choose another --out") from None
    try:
        write_json(path / MARKER, {"written_by": "fptfc-mj", "kind": kind, "staging": True,
                                   "files": []})
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)
        raise
    return path


def holds_complete_run(folder: Path) -> bool:
    """Whether ``folder`` holds complete outputs: its metrics.json (a run's) or, where it
    has none, its manifest.json (a comparison's) says ``complete: true``."""
    for name in ("metrics.json", "manifest.json"):
        path = Path(folder) / name
        try:
            if not path.is_file() or path.stat().st_size > MAX_MARKER_BYTES:
                continue
            return bool(json.loads(path.read_text()).get("complete"))
        except (OSError, ValueError, RecursionError, AttributeError):
            return False
    return False


def publish(staging: Path, destination: Path, *, complete: bool, kind: str | None = None
            ) -> Path:
    """Move ``staging`` into place; returns the folder the outputs now live in.

    ``kind`` names the folder in its marker (default: the kind ``staging_dir`` gave it).
    Other commands' outputs nested in the folder being replaced (:func:`nested_outputs`)
    are moved into the new one, not removed with the old.
    """
    staging, destination = Path(staging), canonical(destination)
    kind = kind or read_marker(staging).get("kind") or "run"
    write_marker(staging, kind, stamps=True)
    _chmod_tree(staging)
    if not complete and holds_complete_run(destination):
        destination = destination.with_name(destination.name + ".incomplete")
    for _ in range(PUBLISH_TRIES):
        old = destination.with_name(f".{destination.name}.old-{os.getpid()}-"
                                    f"{secrets.token_hex(4)}")
        moved = False
        look = _look(destination)
        if look is not None:
            if look.foreign is not None:
                raise OutputError(f"output folder {str(destination)!r} now "
                                  f"{_holds(look.foreign)}; nothing was published")
            if look.marker.get("kind") not in (None, kind):   # made since the check
                raise OutputError(f"output folder {str(destination)!r} now holds a "
                                  f"{look.marker.get('kind')} folder, not a {kind} folder; "
                                  "nothing was published: choose another --out")
            for name in nested_outputs(destination):   # a first look: refused before
                if os.path.lexists(staging / name):
                    raise OutputError(f"output folder {str(destination)!r} holds {name!r}, "
                                      "another fptfc-mj output, where this command writes its "
                                      "own; nothing was published: move it and run again")
            try:
                if _identity(os.stat(destination, follow_symlinks=False)) != look.identity:
                    continue    # another writer swapped it since: look again
                os.replace(destination, old)
                moved = True
            except FileNotFoundError:
                pass  # another writer moved it first
        try:
            os.replace(staging, destination)
        except OSError as exc:
            if moved:
                shutil.rmtree(old, ignore_errors=True)
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
            continue    # another writer renamed its folder in between: move it aside, retry
        if moved:   # the folder replaced is this writer's alone now: read it exactly
            _carry(old, destination, nested_outputs(old))
            shutil.rmtree(old, ignore_errors=True)
        break
    else:
        raise OutputError(f"could not publish {str(destination)!r}: other writers kept "
                          "replacing it")
    remove_leftovers(destination)
    return destination


def nested_outputs(folder: Path) -> list[str]:
    """The sub-folders of ``folder`` that are other commands' outputs nested in it: a marker
    of their own, and not listed by ``folder``'s marker (``validate``'s default
    renders/<name>/validation/ inside the run folder renders/<name>/). A figures folder is
    not one: it was drawn from the outputs being replaced, and goes with them."""
    own = {str(x) for x in read_marker(folder).get("files", [])}
    out = []
    try:
        names = sorted(os.listdir(folder))
    except FileNotFoundError:   # moved aside by another writer meanwhile
        return out
    for name in names:
        full = folder / name
        if name + "/" in own or full.is_symlink() or not full.is_dir():
            continue
        marker = read_marker(full)
        if marker and not marker.get("staging") and marker.get("kind") != "figures":
            out.append(name)
    return out


def _carry(old: Path, destination: Path, names: list[str]) -> None:
    """Move the nested outputs ``names`` from the replaced folder (moved aside to ``old``)
    into its replacement; OutputError if one cannot be moved, the replaced folder kept
    under a name no clean-up removes (:func:`remove_leftovers` takes ``old``'s)."""
    for name in names:
        try:
            if os.path.lexists(destination / name):   # written meanwhile: never replaced
                raise FileExistsError(errno.EEXIST, "the new folder has one")
            os.replace(old / name, destination / name)
        except OSError as exc:
            kept = destination.with_name(f"{destination.name}.replaced-"
                                         f"{secrets.token_hex(4)}")
            try:
                os.replace(old, kept)
            except OSError:
                kept = old
            raise OutputError(f"could not keep {name!r} in {str(destination)!r} "
                              f"({exc.strerror or exc}); the replaced folder, with it, is "
                              f"{str(kept)!r}") from None


def remove_leftovers(destination: Path) -> list[Path]:
    """Remove staging and moved-aside folders of ``destination`` (and of its
    ``.incomplete`` sibling) whose process no longer runs or that are older than
    :data:`STALE_SECONDS`; only folders the project marked. Returns those removed."""
    destination = Path(destination)
    base = destination.name.removesuffix(".incomplete")
    pattern = re.compile(r"\." + re.escape(base) + r"(\.incomplete)?"
                         r"(\.(?P<pid>\d+)\.[0-9a-f]+\.partial|\.old-(?P<opid>\d+)-[0-9a-f]+)")
    removed = []
    try:
        siblings = list(destination.parent.iterdir())
    except OSError:
        return removed
    now = time.time()
    for p in siblings:
        m = pattern.fullmatch(p.name)
        if m is None or p.is_symlink() or not p.is_dir():
            continue
        pid = int(m.group("pid") or m.group("opid"))
        try:
            old = now - p.stat().st_mtime > STALE_SECONDS
        except OSError:
            continue
        if (old or not _alive(pid)) and read_marker(p):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _chmod_tree(folder: Path) -> None:
    """Folders 0777 and files 0666, less the umask (mkdtemp-style 0700 is not kept)."""
    mask = _umask()
    for dirpath, _, filenames in os.walk(folder):
        os.chmod(dirpath, 0o777 & ~mask)
        for f in filenames:
            p = os.path.join(dirpath, f)
            if not os.path.islink(p):
                os.chmod(p, 0o666 & ~mask)


class OwnedFolder:
    """A folder written in place over several runs (a sweep's): its marker lists each
    entry before the entry is written, so a crash never leaves an unlisted file. A command
    seals the summaries it has written (:meth:`seal`): a later command refuses the folder
    if one was changed since, as a published run folder is refused. A command unseals them
    just before it rewrites them (one that dies midway leaves no stale seal)."""

    def __init__(self, path: Path, kind: str):
        self.path = check_destination(path, kind=kind)
        self.kind = kind
        self.created = None
        """the outermost folder this object made (None: the folder was there before)"""
        for folder in (self.path, *self.path.parents):
            if folder.exists():
                break
            self.created = folder
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create output folder {str(self.path)!r}: "
                              f"{exc.strerror or exc}") from None
        marker = read_marker(self.path)
        self.fresh = not marker
        """whether the folder held no marker before (absent or empty: checked above)"""
        self.entries = set(marker.get("files", []))
        self.stamps = {e: v for e, v in _stamps(marker).items() if e in self.entries}
        self._write()
        remove_leftovers(self.path)

    def _write(self) -> None:
        data = {"written_by": "fptfc-mj", "kind": self.kind, "files": sorted(self.entries)}
        if self.stamps:
            data["stamps"] = dict(sorted(self.stamps.items()))
        write_json(self.path / MARKER, data)

    def claim(self, *relative: str) -> None:
        """List ``relative`` paths (``a/b``; folders ``a/``) before writing them."""
        new = set()
        for rel in relative:
            parts = rel.strip("/").split("/")
            for i in range(1, len(parts)):
                new.add("/".join(parts[:i]) + "/")
            new.add(rel)
        if not new <= self.entries:
            self.entries |= new
            self._write()

    def seal(self, *relative: str) -> None:
        """Stamp the files ``relative`` (listed, written) in the marker: a change to one
        after this makes the folder another's (:func:`foreign_entry`)."""
        for rel in relative:
            if rel in self.entries and (self.path / rel).is_file():
                self.stamps[rel] = _stamp(self.path / rel)
        self._write()

    def unseal(self, *relative: str) -> None:
        """Drop the stamps of ``relative``: they are about to be rewritten."""
        if any(rel in self.stamps for rel in relative):
            for rel in relative:
                self.stamps.pop(rel, None)
            self._write()

    def discard(self, *relative: str) -> None:
        """Remove the listed files ``relative`` (outputs of an earlier run that this one no
        longer writes), then unlist them: a crash in between leaves a listed, absent file,
        never an unlisted one. Only entries of the marker are touched."""
        gone = [rel for rel in relative if rel in self.entries]
        for rel in gone:
            p = self.path / rel
            if p.is_file() and not p.is_symlink():
                p.unlink()
        if gone:
            self.entries -= set(gone)
            for rel in gone:
                self.stamps.pop(rel, None)
            self._write()

    def withdraw(self, *own: str) -> bool:
        """Undo this object's folder where it was new (absent or empty before) and still
        holds nothing but its marker, listed empty folders, listed empty files and the
        listed files ``own`` (the command's lock): those go, and the folders this object
        made, so that a command that stopped before its first output (an incomplete
        installation) leaves nothing behind; whether it did. Anything else in it keeps
        the folder as it is."""
        if not self.fresh or not self.path.is_dir():
            return False
        files, folders = [], []
        for p in sorted(self.path.rglob("*"), reverse=True):
            rel = p.relative_to(self.path).as_posix()
            if p.is_symlink():
                return False
            if p.is_dir() and rel + "/" in self.entries:
                folders.append(p)
            elif rel == MARKER or (p.is_file() and rel in self.entries
                                   and (rel in own or p.stat().st_size == 0)):
                files.append(p)
            else:
                return False
        try:   # another command may have come in meanwhile: then what it wrote stays
            for p in files:
                p.unlink()
            for p in folders:
                p.rmdir()
            folder = self.path
            while self.created is not None:
                folder.rmdir()
                if folder == self.created:
                    break
                folder = folder.parent
        except OSError:
            return False
        return True


def check_new_file(path: Path, flag: str) -> None:
    """OutputError (naming ``flag``) unless a file the command writes beside its output
    folder can go to ``path`` (canonical): outside every folder the project wrote (one with
    a :data:`MARKER`: the file in it is one the folder's marker does not list, so every
    later command into that folder was refused), and in a folder where a file can really
    be made (:func:`_try_write`: ``os.access`` says yes to root anywhere, so ``/proc/x``
    passed and failed after the work was done)."""
    for folder in path.parents:
        if folder.is_dir() and read_marker(folder):
            raise OutputError(f"{flag} {str(path)!r} is inside {str(folder)!r}, a folder "
                              "fptfc-mj wrote, which holds only what fptfc-mj writes there "
                              "(a rerun would be refused); give a path outside it")
    _try_write(path, flag)


def _try_write(path: Path, flag: str) -> None:
    """Make ``path``'s missing folders and a file beside it, as the writer will, then
    remove exactly what was made; OutputError naming ``flag`` if that fails."""
    missing = []
    ancestor = path.parent
    while not (ancestor.exists() or ancestor.is_symlink()):
        missing.append(ancestor)
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"{flag}: cannot write into {str(ancestor)!r}: not a folder")
    made: list[Path] = []
    probe = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(3)}.probe")
    where = ancestor
    try:
        for folder in reversed(missing):
            folder.mkdir()
            made.append(folder)
            where = folder
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
        made.append(probe)
    except OSError as exc:
        raise OutputError(f"{flag} {str(path)!r}: cannot write into {str(where)!r}: "
                          f"{exc.strerror or exc}") from None
    finally:
        for p in reversed(made):       # what this check made, and nothing else
            with contextlib.suppress(OSError):
                p.unlink() if p == probe else p.rmdir()


def write_text(path: Path, text: str) -> None:
    """Write via a temporary name and a rename."""
    write_via(path, lambda tmp: tmp.write_text(text))


def write_via(path: Path, writer):
    """``writer(tmp)`` writes the file at a temporary name beside ``path``, which is then
    renamed to ``path`` (a reader never sees a half-written file); returns what ``writer``
    returned. The temporary file is removed if ``writer`` fails, and an OSError that names
    no file names ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(3)}.tmp")
    try:
        result = writer(tmp)
        os.replace(tmp, path)
        return result
    except OSError as exc:
        if exc.filename is None or os.fspath(exc.filename) == os.fspath(tmp):
            exc.filename = str(path)        # the file the user knows, not its temporary name
        raise
    finally:
        with contextlib.suppress(OSError):  # its own failure must not hide the writer's
            if tmp.exists() or tmp.is_symlink():
                tmp.unlink()


def write_json(path: Path, data) -> None:
    """Strict JSON (no NaN), sorted keys, via a temporary name."""
    write_text(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")
