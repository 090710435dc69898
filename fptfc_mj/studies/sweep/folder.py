"""A study folder written in place over several runs (a sweep's, a tune's): no links among
its files, and one writer at a time.

- :func:`refuse_links`: a file of the folder that is a symbolic link (a ``study.journal``
  pointing elsewhere, a planted ``results.csv``) is refused before anything is written:
  the project never reads or writes through a link it did not make.
- :class:`Writer`: an exclusive ``flock`` on :data:`LOCK_FILE` inside the folder, held while
  a command writes it. A second command into the same folder is refused at once, naming the
  folder and the process that holds it. The kernel releases the lock when its process ends
  however it ends (SIGKILL, a power cut), so the lock of a dead process is simply taken.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
from pathlib import Path

from fptfc_mj.errors import OutputError

LOCK_FILE = "writer.lock"
"""The lock file inside the folder (it stays; the lock is the flock on it, not its being
there). It holds the process id of the last writer."""


def refuse_links(folder: Path, names) -> None:
    """OutputError (exit 2) naming the first of ``names`` (paths inside ``folder``) that is a
    symbolic link; ``names`` may include ``variants/*`` for every file of that sub-folder."""
    folder = Path(folder)
    for name in names:
        if name.endswith("/*"):
            sub = folder / name[:-2]
            if sub.is_symlink() or not sub.is_dir():
                candidates = [sub]
            else:
                candidates = sorted(sub.iterdir())
        else:
            candidates = [folder / name]
        for path in candidates:
            if path.is_symlink():
                raise OutputError(f"{str(path)!r} is a symbolic link (to "
                                  f"{os.readlink(path)!r}); fptfc-mj never writes through a "
                                  "link it did not make: remove the link or give another --out")


class Writer:
    """The exclusive right to write ``folder`` (see the module docstring).

    Use as a context manager, or :meth:`acquire` / :meth:`release`. ``what`` names the
    command in the refusal ("tune", "sweep").
    """

    def __init__(self, folder: Path, what: str):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self.what = what
        self._fd: int | None = None

    def check(self) -> None:
        """Refuse now if another process holds the lock, without creating anything (for a
        check before the folder is touched)."""
        try:
            fd = self._open(os.O_RDONLY)
        except FileNotFoundError:
            return
        try:
            self._lock(fd)
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def acquire(self) -> Writer:
        fd = self._open(os.O_RDWR | os.O_CREAT)
        try:
            self._lock(fd)
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)     # closing the descriptor releases the flock
            self._fd = None

    def __enter__(self) -> Writer:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def _open(self, flags: int) -> int:
        """The lock file opened with ``flags``, never through a link, and a regular file:
        OutputError otherwise (FileNotFoundError passes). O_NONBLOCK: a FIFO in its place
        made the open wait for a writer for ever (the sweep hung before its first line)."""
        try:
            fd = os.open(self.path, flags | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK,
                         0o666)
        except FileNotFoundError:
            raise
        except OSError as exc:
            raise self._unusable(exc) from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise OutputError(f"the lock file {str(self.path)!r} is not a regular file; "
                              "remove it or give another --out")
        return fd

    def _lock(self, fd: int) -> None:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(f"{str(self.folder)!r} is being written by another "
                              f"{self.what} ({self._holder(fd)}); wait for it to end or give "
                              "another --out") from None

    @staticmethod
    def _holder(fd: int) -> str:
        try:
            text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        except OSError:
            text = ""
        return f"process {text}" if text.isdigit() else "another process"

    def _unusable(self, exc: OSError) -> OutputError:
        if exc.errno == errno.ELOOP:
            return OutputError(f"{str(self.path)!r} is a symbolic link; fptfc-mj never writes "
                               "through a link it did not make: remove it or give another "
                               "--out")
        return OutputError(f"cannot open the lock file {str(self.path)!r}: "
                           f"{exc.strerror or exc}")
