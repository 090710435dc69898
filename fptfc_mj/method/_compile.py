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

numba is imported on first use, not with the equations (its import is ~0.5 s, more than
numpy's): a command that simulates nothing (``check``) or steps on the numpy path never
loads it. The decorators, applied while a module is imported, hand out a stand-in
(:class:`Pending`) that calls the dispatcher once it exists; the first call of any kernel
or twin (or the first :data:`numba` attribute read) imports numba, makes every pending
dispatcher in the order they were declared and puts each in the stand-in's place in the
package's modules, so that a kernel compiled later finds the dispatchers it calls among its
globals. Called from a function instead (a closure's loops), they import numba at once.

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

import contextlib
import contextvars
import functools
import hashlib
import importlib.util
import os
import sys
import threading
import types
from pathlib import Path

#: environment variable: "0" selects the numpy path everywhere, "1" the compiled one
#: wherever a caller leaves the choice to a policy (``Simulation(compiled="auto")``)
ENV = "FPTFC_MJ_JIT"


_PACKAGE = Path(__file__).resolve().parents[1]
_UNSET = object()
_lock = threading.RLock()
_pending: list[Pending] = []
_scalars: dict[str, object] = {}
_numpy_only = contextvars.ContextVar("fptfc_mj_numpy_only", default=False)


@functools.cache
def _digest() -> str:
    """Of the sources holding scalar-form equations and kernels (method/, controllers/,
    sim/, attacks.py: the plant's, the core's and the attacks' kernels call the others)."""
    h = hashlib.sha256()
    for path in sorted([*_PACKAGE.glob("method/*.py"), *_PACKAGE.glob("controllers/*.py"),
                        *_PACKAGE.glob("sim/*.py"), *_PACKAGE.glob("sim/wheeled/*.py"),
                        _PACKAGE / "attacks.py"]):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where numba keeps the compiled kernels: ``<user cache>/fptfc-mj/numba/<digest>``."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fptfc-mj" / "numba" / _digest()


@functools.cache
def _findable() -> bool:
    return importlib.util.find_spec("numba") is not None


def installed() -> bool:
    """Whether numba can serve (imported or importable), without importing it."""
    mod = globals().get("numba", _UNSET)
    return _findable() if mod is _UNSET else mod is not None


def loaded() -> bool:
    """Whether numba has been imported by this module (its dispatchers made)."""
    return globals().get("numba", _UNSET) not in (_UNSET, None)


def _load():
    """numba, imported now if it was not (None where it is not installed); the pending
    dispatchers are made with it."""
    with _lock:
        mod = globals().get("numba", _UNSET)
        if mod is not _UNSET:
            return mod
        os.environ.setdefault("NUMBA_CACHE_DIR", str(cache_dir()))
        try:
            import numba as mod
        except ImportError:  # the numpy path serves alone
            mod = None
        else:
            if mod.config.CACHE_DIR != os.environ["NUMBA_CACHE_DIR"]:  # imported before us
                mod.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
            from fptfc_mj.method import _kcache

            _kcache.install(mod)  # a checked folder, damaged entries recompiled (_kcache.py)
        globals()["numba"] = mod
        if mod is not None:
            _make_pending(mod)
        return mod


def __getattr__(name: str):
    if name == "numba":        # ``_compile.numba``: the module (imported now) or None
        return _load()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _twins_getattr(name: str):
    if name in _scalars and _load() is not None:
        return twins.__dict__[name]
    raise AttributeError(f"no compiled twin named {name!r}")


#: the compiled twins by name, for kernels: ``twins.sliding_surface(e0, e1, gamma)``
twins = types.ModuleType("fptfc_mj.method.twins")
twins.__getattr__ = _twins_getattr


def enabled() -> bool:
    """Whether the controllers use their compiled kernels (numba present, not disabled by
    ``FPTFC_MJ_JIT=0`` nor inside :func:`numpy_path`). Imports nothing."""
    return os.environ.get(ENV, "1") != "0" and not _numpy_only.get() and installed()


@contextlib.contextmanager
def numpy_path():
    """Within: :func:`enabled` is false (in this thread or task), so that what is built
    here (a simulation's plant and controllers) takes its numpy path."""
    token = _numpy_only.set(True)
    try:
        yield
    finally:
        _numpy_only.reset(token)


class Pending:
    """A dispatcher to be: called, it imports numba (making every pending dispatcher) and
    calls its own. Once made it stands in nowhere: :func:`_load` puts the dispatcher in its
    place in the package's modules and in the modules of the pending functions."""

    def __init__(self, fn, kind: str, options: dict):
        self.fn, self.kind, self.options = fn, kind, options
        self.dispatcher = None

    def __call__(self, *args):
        if self.dispatcher is None:
            _load()
        return self.dispatcher(*args)

    def __repr__(self) -> str:
        return f"<pending {self.kind} {self.fn.__module__}.{self.fn.__qualname__}>"


def _real(value):
    return value.dispatcher if isinstance(value, Pending) else value


def _make_pending(mod) -> None:
    """Every pending dispatcher, in the order declared (a twin after the twins it calls),
    then each in its stand-in's place among the package's modules' globals."""
    for p in _pending:
        if p.kind != "scalar":
            p.dispatcher = _njit(mod, p.fn, p.options)
    _replace_in_modules()
    for p in _pending:
        if p.kind == "scalar":
            p.dispatcher = _make_twin(mod, p.fn)
    _replace_in_modules()
    _pending.clear()


def _replace_in_modules() -> None:
    """Each made dispatcher in its stand-in's place, in the package's modules and in the
    module of every pending function (a plug-in's kernel that calls another of its file)."""
    owners = {p.fn.__module__ for p in _pending}
    for name, module in list(sys.modules.items()):
        if module is None or not (name == "fptfc_mj" or name.startswith("fptfc_mj.")
                                  or name in owners):
            continue
        space = vars(module)
        for key, value in list(space.items()):
            if isinstance(value, Pending) and value.dispatcher is not None:
                space[key] = value.dispatcher
            elif isinstance(getattr(value, "jit", None), Pending) and value.jit.dispatcher:
                value.jit = value.jit.dispatcher


def _make_twin(mod, fn):
    """``fn``'s compiled twin, inlined where called; a scalar-form equation it calls is
    called as that one's twin (compiled over a copy of the module's globals with each
    such function replaced)."""
    names = {name: _real(value.jit) for name, value in fn.__globals__.items()
             if name in fn.__code__.co_names and getattr(value, "jit", None) is not None}
    twin = fn
    if names:
        twin = types.FunctionType(fn.__code__, {**fn.__globals__, **names}, fn.__name__,
                                  fn.__defaults__, fn.__closure__)
        twin.__qualname__, twin.__module__ = fn.__qualname__, fn.__module__
    jit = mod.njit(inline="always", cache=True)(twin)
    fn.jit = jit
    setattr(twins, fn.__name__, jit)
    return jit


def _lazily(depth: int) -> bool:
    """Whether a decorator may hand out a stand-in: numba not imported yet and its caller
    (``depth`` frames up from here) a module's top level."""
    return not loaded() and sys._getframe(depth).f_code.co_name == "<module>"


def scalar(fn):
    """Mark ``fn`` as a scalar-form equation and give it the compiled twin ``fn.jit``
    (None without numba; a :class:`Pending` until numba is imported). ``fn`` itself is
    returned unchanged for the numpy path.

    An equation that calls another scalar-form equation of its module (defined above it)
    calls that one's twin in ``fn.jit``: the twin is compiled over a copy of the module's
    globals with each such function replaced by its own twin.
    """
    if not installed():
        fn.jit = None
        return fn
    with _lock:
        if _scalars.get(fn.__name__, fn) is not fn:
            raise ValueError(f"two scalar-form equations named {fn.__name__!r}")
        _scalars[fn.__name__] = fn
        if _lazily(2):
            fn.jit = Pending(fn, "scalar", {})
            _pending.append(fn.jit)
        else:
            _make_twin(_load(), fn)
    return fn


def _dispatcher(fn, kind: str, options: dict):
    if not installed():
        return None
    with _lock:
        if _lazily(3):
            p = Pending(fn, kind, options)
            _pending.append(p)
            return p
        return _njit(_load(), fn, options)


def _njit(mod, fn, options: dict):
    """``fn`` compiled with ``options`` (an intrinsic of numba's where ``options`` has
    ``intrinsic``); uncached, said in one line, where numba has no
    place to cache it: a function whose source is no file (a script piped on stdin,
    ``python -c``), where numba's ``cache=True`` raises."""
    if options.get("intrinsic"):
        from numba.extending import intrinsic

        return intrinsic(fn)
    try:
        return mod.njit(**options)(fn)
    except RuntimeError as exc:
        if not options.get("cache") or "no locator available" not in str(exc):
            raise
    from fptfc_mj.method import _kcache

    _kcache.say(f"no-locator {fn.__code__.co_filename}", f"the kernel {fn.__qualname__!r} "
                f"cannot be cached (its source is {fn.__code__.co_filename}, not a file); "
                "compiling it uncached, in every process")
    return mod.njit(**{**options, "cache": False})(fn)


def helper(fn):
    """A compiled-only piece that kernels inline (a graph product's row loop): numba, or
    None without it."""
    return _dispatcher(fn, "helper", {"inline": "always", "cache": True})


def kernel(fn):
    """A per-step kernel: compiled (cached) with numba, or None without it."""
    return _dispatcher(fn, "kernel", {"cache": True})


def intrinsic(fn):
    """A compiled-only piece written in LLVM code (numba's ``extending.intrinsic``:
    ``fn(typingctx, *argument_types)`` returns a signature and its code generator), or None
    without numba; made when numba is imported, as the dispatchers are."""
    return _dispatcher(fn, "intrinsic", {"intrinsic": True})


def reassociating_kernel(fn):
    """:func:`kernel` whose floating-point sums may be reordered (numba's ``reassoc``
    flag alone: no assumption of finite values), so that they vectorise: only for a kernel
    whose result does not depend on the order of its additions (a test of whether a sum is
    finite)."""
    return _dispatcher(fn, "kernel", {"cache": True, "fastmath": {"reassoc"}})


_announced: set[str] = set()


def announce(name: str) -> None:
    """Say on stderr, once per process, that the kernels ``name`` are being compiled when
    the cache holds no build of them for these sources (a marker file is written with the
    first build)."""
    if name in _announced or _load() is None:
        return
    _announced.add(name)
    cache = _load().config.CACHE_DIR
    marker = Path(cache) / f"{name}.built"
    if marker.exists():
        return
    print(f"fptfc-mj: compiling the {name} kernels (numba, once; cached in "
          f"{cache})", file=sys.stderr, flush=True)
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
    except OSError:  # a read-only cache: numba itself falls back; say it again next time
        pass
