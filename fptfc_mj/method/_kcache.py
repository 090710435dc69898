"""The compiled kernels' cache, guarded: numba's on-disk cache for the project's functions,
which never raises and never writes beside the sources.

numba keeps a compiled function in two files, an index (``.nbi``) and data (``.nbc``),
under ``numba.config.CACHE_DIR``; when that folder cannot be written it falls back to a
``__pycache__`` next to the source — inside the package, for an editable install. For the
project's own functions (their module under ``fptfc_mj``) :func:`install` makes numba:

- use the cache folder only (:func:`usable` picks it: the one asked for, else a temporary
  folder for this process, else none, each fallback said in one line on stderr), and
  compile uncached where there is none;
- treat a cache entry that cannot be read (a cut or damaged file: any error while loading
  it) as absent: the function is compiled again and its entry rewritten, with one warning
  line per process naming the folder;
- carry on uncached when an entry cannot be saved (a full disk), with one line.

Other users of numba in the process are left as numba makes them.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import sys
import tempfile

#: the top-level modules whose functions the guard covers
SCOPE: tuple[str, ...] = ("fptfc_mj",)

_said: set[str] = set()

#: no folder can cache the kernels in this process (they compile uncached)
uncached = False


def say(kind: str, text: str) -> None:
    """One line on stderr, once per process for each ``kind``."""
    if kind in _said:
        return
    _said.add(kind)
    print(f"fptfc-mj: {text}", file=sys.stderr, flush=True)


def _writable(path: str) -> OSError | None:
    """None where ``path`` exists (or can be made) and a file can be written in it."""
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError as exc:
        return exc
    return None


def usable(path: str) -> str:
    """``path`` where the kernels can be cached there; else a temporary folder (removed at
    exit), else ``path`` itself with :data:`uncached` set, each fallback said in one line."""
    global uncached
    why = _writable(path) if path else None
    if path and why is None:
        return path
    try:
        tmp = tempfile.mkdtemp(prefix="fptfc-mj-numba-")
    except OSError as exc:
        say("cache-dir", f"the kernel cache folder {path} cannot be written "
            f"({type(why).__name__}: {why.strerror or why}) and no temporary folder can be "
            f"made ({exc.strerror or exc}); compiling the kernels uncached")
        uncached = True
        return path
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    say("cache-dir", f"the kernel cache folder {path} cannot be written "
        f"({type(why).__name__}: {why.strerror or why}); caching the kernels in a temporary "
        f"folder {tmp} for "
        "this process only")
    return tmp


def _classes(numba):
    """The guarded cache class over this numba's caching module."""
    from numba.core import caching

    class FolderOnly(caching.CompileResultCacheImpl):
        """Locates entries in ``numba.config.CACHE_DIR`` only (never ``__pycache__``)."""

        _locator_classes = [caching.UserProvidedCacheLocator]

    class GuardedCache(caching.FunctionCache):
        """A function's cache whose damaged entries are compiled again and whose failed
        saves leave it uncached."""

        _impl_class = FolderOnly

        def load_overload(self, sig, target_context):
            try:
                return super().load_overload(sig, target_context)
            except Exception as exc:  # noqa: BLE001 - any unreadable entry is recompiled
                say("damaged", f"warning: a damaged kernel cache entry in {self._cache_path} "
                    f"({type(exc).__name__}); compiling it again")
                with contextlib.suppress(OSError):
                    os.unlink(self._cache_file._index_path)   # rewritten by the save
                return None

        def save_overload(self, sig, data):
            try:
                super().save_overload(sig, data)
            except Exception as exc:  # noqa: BLE001 - a cache that cannot be written
                say("save", f"the kernel cache in {self._cache_path} cannot be written "
                    f"({type(exc).__name__}: {exc}); the kernels run uncached")
                self.disable()

    return GuardedCache, caching.NullCache


def install(numba) -> None:
    """Guard the caching of every function of the project compiled with ``cache=True``
    from now on: the cache folder checked (:func:`usable`), damaged entries recompiled,
    nothing written outside that folder."""
    from numba.core import dispatcher

    numba.config.CACHE_DIR = usable(numba.config.CACHE_DIR or "")
    if getattr(dispatcher.Dispatcher.enable_caching, "_fptfc_mj", False):
        return
    guarded, null = _classes(numba)
    plain = dispatcher.Dispatcher.enable_caching

    def enable_caching(self):
        module = getattr(self.py_func, "__module__", "") or ""
        if module.partition(".")[0] not in SCOPE:
            return plain(self)
        if uncached or not numba.config.CACHE_DIR:
            self._cache = null()
            return
        try:
            self._cache = guarded(self.py_func)
        except (OSError, RuntimeError) as exc:   # no folder to cache in: compile uncached
            say("uncached", f"the kernels cannot be cached ({exc}); compiling them uncached")
            self._cache = null()

    enable_caching._fptfc_mj = True
    dispatcher.Dispatcher.enable_caching = enable_caching
