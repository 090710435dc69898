"""A compiled twin for each scalar-form equation, so that every equation keeps one home.

An equation of :mod:`fptfc_mj.method` written for one follower and axis (or one row), with
operators and numpy ufuncs only (``np.minimum``/``np.maximum``, not ``np.clip``), works on
numpy arrays by broadcasting. :func:`scalar` gives it a compiled twin ``fn.jit`` (numba,
inlined where called) that the per-step kernels of the controllers call inside their loops
over batch, follower and axis — positionally: numba does not bind keyword arguments between
compiled functions. Only the sums over RBF centres and the graph products are written per
path (``np.vecdot`` / ``F @`` in numpy, a loop in a kernel).

numba is a dependency of the package (the quick start runs the compiled step), but nothing
needs it: without numba, or with ``FPTFC_MJ_JIT=0`` in the environment, ``fn.jit`` is None,
:func:`enabled` is false and every controller takes its numpy path.

Kernels reach the twins as attributes of :data:`twins` (``twins.transform(...)``), one
namespace for every module's equations.

The compilation cache lives under the user's cache directory (``$XDG_CACHE_HOME`` or
``~/.cache``, then ``fptfc-mj/numba/<digest>``), never in the repository or a run folder.
numba checks a cached kernel against its own file only, not against the equations it
inlines, so the digest covers the sources of every equation and kernel: a changed equation
gets a fresh cache. A run that finds no build there says that it is compiling
(:func:`announce`), once per process.
"""

from __future__ import annotations

import hashlib
import os
import sys
import types
from pathlib import Path

#: environment variable: "0" selects the numpy path everywhere
ENV = "FPTFC_MJ_JIT"


_PACKAGE = Path(__file__).resolve().parents[1]


def _digest() -> str:
    """Of the sources holding scalar-form equations and kernels (method/, controllers/,
    sim/: the plant's, the core's and the fused step's kernels call the others)."""
    h = hashlib.sha256()
    for path in sorted([*_PACKAGE.glob("method/*.py"), *_PACKAGE.glob("controllers/*.py"),
                        *_PACKAGE.glob("sim/*.py")]):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where numba keeps the compiled kernels: ``<user cache>/fptfc-mj/numba/<digest>``."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fptfc-mj" / "numba" / _digest()


os.environ.setdefault("NUMBA_CACHE_DIR", str(cache_dir()))
try:
    import numba
except ImportError:  # the numpy path serves alone
    numba = None
else:
    if numba.config.CACHE_DIR != os.environ["NUMBA_CACHE_DIR"]:  # numba imported before us
        numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
    from fptfc_mj.method import _kcache

    _kcache.install(numba)  # a checked folder, damaged entries recompiled (method/_kcache.py)


#: the compiled twins by name, for kernels: ``twins.sliding_surface(e0, e1, gamma)``
twins = types.ModuleType("fptfc_mj.method.twins")


def enabled() -> bool:
    """Whether the controllers use their compiled kernels (numba present, not disabled)."""
    return numba is not None and os.environ.get(ENV, "1") != "0"


def scalar(fn):
    """Mark ``fn`` as a scalar-form equation and give it the compiled twin ``fn.jit``
    (None without numba). ``fn`` itself is returned unchanged for the numpy path.

    An equation that calls another scalar-form equation of its module (defined above it)
    calls that one's twin in ``fn.jit``: the twin is compiled over a copy of the module's
    globals with each such function replaced by its own twin.
    """
    if numba is None:
        fn.jit = None
        return fn
    names = {name: value.jit for name, value in fn.__globals__.items()
             if name in fn.__code__.co_names and getattr(value, "jit", None) is not None}
    twin = fn
    if names:
        twin = types.FunctionType(fn.__code__, {**fn.__globals__, **names}, fn.__name__,
                                  fn.__defaults__, fn.__closure__)
        twin.__qualname__, twin.__module__ = fn.__qualname__, fn.__module__
    fn.jit = numba.njit(inline="always", cache=True)(twin)
    if getattr(twins, fn.__name__, fn.jit) is not fn.jit:
        raise ValueError(f"two scalar-form equations named {fn.__name__!r}")
    setattr(twins, fn.__name__, fn.jit)
    return fn


def helper(fn):
    """A compiled-only piece that kernels inline (a graph product's row loop): numba, or
    None without it."""
    return None if numba is None else numba.njit(inline="always", cache=True)(fn)


def kernel(fn):
    """A per-step kernel: compiled (cached) with numba, or None without it."""
    return None if numba is None else numba.njit(cache=True)(fn)


_announced: set[str] = set()


def announce(name: str) -> None:
    """Say on stderr, once per process, that the kernels ``name`` are being compiled when
    the cache holds no build of them for these sources (a marker file is written with the
    first build)."""
    if name in _announced or numba is None:
        return
    _announced.add(name)
    marker = Path(numba.config.CACHE_DIR) / f"{name}.built"
    if marker.exists():
        return
    print(f"fptfc-mj: compiling the {name} kernels (numba, once; cached in "
          f"{numba.config.CACHE_DIR})", file=sys.stderr, flush=True)
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
    except OSError:  # a read-only cache: numba itself falls back; say it again next time
        pass
