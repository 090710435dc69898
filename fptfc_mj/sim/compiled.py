"""The compiled driver: a pipeline's stage kernels (:mod:`fptfc_mj.stage`) run by compiled
code, for whole chunks of control steps.

The pipeline splits at its native stages (a step of ``mujoco.batch.Batch``, the store of a
batch stepped by more than one thread) into segments of kernels. Each segment is run by one
loop compiled once for every pipeline, :func:`fptfc_mj.sim.kernel_call.run_segment`: over
the steps, each kernel in order through its address, its status handled (RERUN: step k goes
through the stages' apply; STOP: the run ends after the step). A kernel's address is that
of its by-reference entry, a small function written here once per kernel (under the kernel
cache, named by a digest of the kernel and the package's sources) that reads the bus and
the kernel's view from pointers and calls the kernel; the bus and the views are packed into
buffers once per chunk (:func:`~fptfc_mj.sim.kernel_call.pack`). Composing a new pipeline
therefore compiles nothing but the kernels it has not met, each once per machine.

A pipeline without native stages is one segment that runs a whole chunk in one call (a
single run or a one-thread batch, MuJoCo stepped through its C entry points); otherwise the
driver loops over the steps in Python, each step the segments and the native stages in order.

The kernels are the ones the stages offer; nothing here knows what a stage does.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from fptfc_mj.errors import raised_in
from fptfc_mj.method import _compile
from fptfc_mj.stage import GO, RERUN, STOP, Context, first_without_kernel

_addresses: dict[tuple, int] = {}


class Program:
    """A pipeline's composition: ``parts`` in order, each ``("native", stage index)`` or
    ``("segment", j)``; segment j runs the kernels ``segments[j]`` ((stage index, kernel
    index) pairs), whose functions are ``kernels[j]``."""

    def __init__(self, parts, segments, kernels):
        self.parts = parts
        self.segments = segments
        self.kernels = kernels
        self.stages = [np.array([stage for stage, _ in seg], np.int64) for seg in segments]
        self._addresses: dict = {}

    def views(self, kernels) -> list[tuple]:
        """Each segment's views, in its kernels' order."""
        return [tuple(kernels[s][i].view for s, i in seg) for seg in self.segments]

    def bind(self, bus, views) -> list[Segment]:
        """Each segment ready to run on ``bus`` and ``views`` (packed now: bind again
        where an array they hold was replaced)."""
        from fptfc_mj.sim.kernel_call import pack

        flat = (bus, *(v for seg in views for v in seg))
        try:
            key = _fingerprint(flat)
        except Exception:   # a value numba fingerprints not: its types name the build
            key = tuple(_numba().typeof(v) for v in flat)
        at = self._addresses.get(key)
        if at is None:
            at = self._addresses[key] = self._entries(bus, views)
        bus_buffer = pack(bus)
        out = []
        for at_j, stages, fns, vs in zip(at, self.stages, self.kernels, views):
            buffers = [bus_buffer, *(_entry(fn).pack(v) for fn, v in zip(fns, vs))]
            refs = np.array([b.__array_interface__["data"][0] for b in buffers], np.int64)
            out.append(Segment(at_j, refs, stages, (buffers, vs, bus)))
        return out

    def _entries(self, bus, views) -> list[np.ndarray]:
        typeof = _numba().typeof
        bus_t = typeof(bus)
        return [np.array([address(fn, bus_t, typeof(v)) for fn, v in zip(fns, vs)],
                         dtype=np.int64) for fns, vs in zip(self.kernels, views)]

    def call(self, j: int, k0: int, k1: int, bus, views) -> tuple:
        """Segment j over steps k0 .. k1-1 (``views`` of every segment)."""
        return self.bind(bus, views)[j](k0, k1)


class Segment:
    """One segment bound to its bus and views: ``segment(k0, k1)`` -> (status, the step to
    go on from, a stage index), as :func:`~fptfc_mj.sim.kernel_call.run_segment`."""

    __slots__ = ("at", "refs", "stages", "keep", "run")

    def __init__(self, at, refs, stages, keep):
        from fptfc_mj.sim.kernel_call import run_segment

        self.at, self.refs, self.stages = at, refs, stages
        self.keep = keep     # the buffers and the objects whose arrays they point into
        self.run = run_segment

    def __call__(self, k0: int, k1: int) -> tuple:
        return self.run(k0, k1, self.at, self.refs, self.stages)


def _numba():
    return _compile._load()


def _fingerprint(values) -> bytes:
    from numba._dispatcher import compute_fingerprint

    return compute_fingerprint(values)


def address(fn, bus_t, view_t) -> int:
    """The address of kernel ``fn``'s by-reference entry for a bus of type ``bus_t`` and a
    view of type ``view_t`` (compiled, or loaded from the cache, the first time), for
    :func:`~fptfc_mj.sim.kernel_call.call_ref`."""
    key = (fn, bus_t, view_t)
    found = _addresses.get(key)
    if found is None:
        from numba.core.errors import NumbaError

        from fptfc_mj.sim.kernel_call import entry_types

        if not hasattr(fn, "py_func"):
            raise TypeError(f"stage kernel {_name(fn)} is a plain function: a kernel is "
                            f"compiled, decorated with @fptfc_mj.kernel")
        entry = _entry(fn).ref
        sig = entry_types(bus_t, view_t)
        try:
            entry.compile(sig)
        except NumbaError as e:   # numba's own report: many lines, about a generated file
            raise TypeError(f"stage kernel {_name(fn)} does not compile as fn(k, bus, view) "
                            f"-> int on its stage's view: {_first_cause(e)}") from None
        result = entry.overloads[sig]
        returned = result.signature.return_type
        if not (isinstance(returned, _numba().types.Integer) and returned.bitwidth == 64):
            raise TypeError(f"stage kernel {_name(fn)} returns {returned}: a kernel "
                            f"returns an int (GO, RERUN or STOP)")
        found = _addresses[key] = result.library.get_pointer_to_function(
            result.fndesc.llvm_func_name)
    return found


_entries: dict[int, tuple] = {}

_ENTRY = '''"""The by-reference entry of the stage kernel {name}, and the packer of its
views (generated by fptfc_mj.sim.compiled)."""

import numba
import numpy as np

from fptfc_mj.sim.kernel_call import from_ref, size_of, store


# the kernel inlined into its entry, compiled with the kernel's own options (numba links
# each compiled function on its own: a call of K would copy the whole bus and view onto the
# stack at every step)
K_INLINED = numba.njit(inline="always", **OPTIONS)(K.py_func)


@numba.njit(cache=True, **OPTIONS)
def ref(k, bus_p, view_p, bus_t, view_t):
    return K_INLINED(k, from_ref(bus_p, bus_t), from_ref(view_p, view_t))


@numba.njit(cache=True)
def pack(view):
    buffer = np.empty(size_of(view), np.uint8)
    store(view, buffer)
    return buffer
'''


_INLINED_OPTIONS = ("fastmath", "error_model", "boundscheck")
"""A kernel's compile options its inlined body keeps in its entry (what its arithmetic
means: reassociation, division by zero, bounds)."""


def _entry(fn):
    """Kernel ``fn``'s generated module: its by-reference entry ``ref`` and the packer of
    its views ``pack`` (each view type's build in this kernel's own cache index, so that a
    plug-in's view class is never needed to load another kernel's builds)."""
    found = _entries.get(id(fn))
    if found is None or found[0] is not fn:
        source = _ENTRY.format(name=_name(fn))
        options = {k: v for k, v in getattr(fn, "targetoptions", {}).items()
                   if k in _INLINED_OPTIONS}
        identity, folder = _identity(fn), None
        if identity is None:   # no source names it: this process's own entry, uncached
            source = source.replace("cache=True", "cache=False")
            identity, folder = _name(fn) + str(id(fn)), _private()
        tag = _tag(source, identity, repr(sorted(options.items())))
        found = _entries[id(fn)] = (fn, _load(f"kernel_{tag}", source,
                                              {"K": fn, "OPTIONS": options}, folder))
    return found[1]


_private_folder: list[Path] = []


def _private() -> Path:
    """A folder of this process for the entries nothing outside it can reuse, removed when
    the process exits (in the cache they would pile up, one more file per process)."""
    if not _private_folder:
        import atexit
        import shutil

        folder = Path(tempfile.mkdtemp(prefix="fptfc-mj-entries-"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        _private_folder.append(folder)
    return _private_folder[0]


def _raised(exc: Exception, program: Program, j: int, stages) -> None:
    """Mark ``exc``, raised inside segment j's compiled loop (numba says not where), with
    the stages whose kernels are a user's (outside the package: the project's own return
    RERUN or STOP, they raise nothing): the one that raised is among them."""
    users = [f"stage {stages[stage].name!r} (kernel {_name(fn)})"
             for (stage, _), fn in zip(program.segments[j], program.kernels[j])
             if not _name(fn).startswith("fptfc_mj")]
    if users:
        raised_in(exc, f"{' or '.join(users)} raised")


def _first_cause(error: Exception) -> str:
    """The line of a numba error that says what is wrong (not where numba was)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()
             and not line.startswith(("Failed in ", "During: ", "File ", " "))]
    said = lines[0] if lines else type(error).__name__
    if said.startswith("Cannot bind") and " due to " in said:   # the signature's mismatch
        said = said[said.index(" due to ") + len(" due to "):]
    return said[:200]


def _name(fn) -> str:
    py = getattr(fn, "py_func", fn)
    return f"{py.__module__}.{py.__qualname__}"


def _identity(fn) -> str:
    """What names a kernel in its entry's digest: its module and name, and, where it lies
    outside the package (a plug-in's), the sources of its whole file and of every file
    outside the package whose functions or module it names, transitively (the entry
    inlines the kernel and compiles what it calls: an edit of a helper beside it, or in
    another file of the plug-in, is a new entry — numba's cache checks a function's own
    file only), else of the function alone; None where there is no source (a kernel
    piped on stdin: its entry is this process's own, :func:`_private`)."""
    py = getattr(fn, "py_func", fn)
    name = _name(fn)
    if not py.__module__.startswith("fptfc_mj"):
        h = hashlib.sha256()
        try:
            for path in sorted(p for p in _files(py, {}) if p is not None):
                h.update(path.encode() + b"\0" + Path(path).read_bytes())
        except (OSError, TypeError):
            try:
                h.update(inspect.getsource(py).encode())
            except (OSError, TypeError):
                return None
        name += h.hexdigest()[:16]
    return name


def _files(py, found: dict) -> dict:
    """The source files (outside the package) of ``py`` and of what it names: functions
    (compiled or not) and modules among its globals, their own names in turn (the keys
    of ``found``; its key None lists the functions walked)."""
    path = inspect.getsourcefile(py)
    if path is None:
        raise TypeError("no source file")
    if py in found.setdefault(None, []) or py.__module__.startswith("fptfc_mj"):
        return found
    found[None].append(py)
    found[path] = True
    names, codes = set(), [py.__code__]
    while codes:                 # the names of nested code too (a closure, a generator)
        code = codes.pop()
        names.update(code.co_names)
        codes += [c for c in code.co_consts if hasattr(c, "co_names")]
    for key in sorted(names):
        value = py.__globals__.get(key)
        value = getattr(value, "py_func", None) or getattr(value, "fn", None) or value
        if inspect.ismodule(value):
            module_file = getattr(value, "__file__", None)
            if module_file and module_file.endswith(".py") and \
                    not value.__name__.startswith("fptfc_mj") and \
                    not module_file.startswith(_STDLIB):
                found.setdefault(module_file, value)
        elif inspect.isfunction(value):
            try:
                _files(value, found)
            except (OSError, TypeError):
                pass
    return found


_STDLIB = tuple(sorted({os.path.dirname(os.__file__), sys.prefix, sys.base_prefix}))


def _tag(*parts: str) -> str:
    """A digest of ``parts`` and the package's sources (the kernel cache's name)."""
    return hashlib.sha256("\n".join([_compile.cache_dir().name, *parts]).encode()
                          ).hexdigest()[:20]


def _folder() -> Path:
    numba = _compile.numba
    base = Path(numba.config.CACHE_DIR) if numba is not None and numba.config.CACHE_DIR \
        else Path(tempfile.gettempdir())
    return base / "entries"


def compose(kernels, natives) -> Program:
    """The program of a pipeline: ``kernels`` per stage (lists of :class:`Kernel`; a native
    stage's is empty and its index is in ``natives``)."""
    key = (tuple(tuple(id(k.fn) for k in found) for found in kernels), tuple(sorted(natives)))
    program = _composed.get(key)
    if program is None:
        program = _composed[key] = _compose(kernels, natives)
    return program


_composed: dict[tuple, Program] = {}


def _compose(kernels, natives) -> Program:
    segments, parts = [[]], []
    for index, found in enumerate(kernels):
        if index in natives:
            parts += [("segment", len(segments) - 1), ("native", index)]
            segments.append([])
            continue
        for i, kernel in enumerate(found):
            segments[-1].append((_compile._real(kernel.fn), index, i))
    parts.append(("segment", len(segments) - 1))
    used = [j for j, seg in enumerate(segments) if seg]        # empty segments dropped
    parts = [p if p[0] == "native" else ("segment", used.index(p[1])) for p in parts
             if p[0] == "native" or p[1] in used]
    segments = [segments[j] for j in used]
    return Program(parts, [[(stage, i) for _, stage, i in seg] for seg in segments],
                   [[fn for fn, _, _ in seg] for seg in segments])


def _load(stem: str, source: str, globals_: dict, folder: Path | None = None):
    """The generated module ``fptfc_mj._<stem>`` from its file ``<stem>.py`` (written once)
    in ``folder`` (default: the cache's), with ``globals_`` among its globals."""
    folder = _folder() if folder is None else folder
    path = folder / f"{stem}.py"
    try:
        if not path.exists() or path.read_text() != source:
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
            with os.fdopen(fd, "w") as f:
                f.write(source)
            os.replace(tmp, path)
    except OSError:   # an unwritable cache: a folder of this process
        path = _private() / f"{stem}.py"
        path.write_text(source)
    name = f"fptfc_mj._{stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    module.__dict__.update(globals_)
    sys.modules[name] = module   # numba's cache finds a kernel's module by name
    spec.loader.exec_module(module)
    return module


class Restart(Exception):
    """A block of a run stepped a block of variants at a time met what the whole batch
    steps together (a kernel's RERUN, a stop of every variant, a status no driver knows):
    the run starts again from t = 0 with every variant in every call (the same scenarios
    and seeds: the same numbers as a run never blocked)."""


class Driver:
    """The compiled steps of one :class:`~fptfc_mj.sim.core.Simulation`."""

    def __init__(self, sim):
        self.sim = sim
        self.blockable = False
        """whether every kernel of the last plan steps a block of variants
        (:class:`~fptfc_mj.stage.Kernel`'s ``blocks``)"""
        self.chunks = [0, 0]
        """compiled chunks stepped a block at a time, and every variant in every call"""

    def context(self, k0: int, k1: int) -> Context:
        sim = self.sim
        return Context(sim.bus, sim.tables, sim.log.arrays, sim.log.steps, float(sim.dt),
                       int(sim.div), bool(sim.channel_chain), int(k0), int(k1))

    def plan(self, k0: int, k1: int):
        """(program, views per segment) for steps k0 .. k1-1, or (None, the first stage
        without a kernel)."""
        stages = self.sim.pipeline
        for stage in stages:
            stage.ready(k0, k1)
        kernels, missing = first_without_kernel(stages, self.context(k0, k1))
        if missing is not None:
            return None, missing
        program = compose(kernels, {i for i, s in enumerate(stages) if s.native})
        self.blockable = all(k.blocks for found in kernels for k in found)
        return program, program.views(kernels)

    def warm_up(self) -> bool:
        """Compile (or load) the program for zero steps; whether the pipeline compiles."""
        program, views = self.plan(0, 0)
        if program is None:
            return False
        _compile.announce("pipeline")
        for segment in program.bind(self.sim.bus, views):
            segment(0, 0)
        return True

    def advance(self, k0: int, k1: int) -> bool:
        """Steps k0 .. k1-1 (one chunk, fewer where the run stops); False where a stage
        offers no kernel (nothing was stepped)."""
        sim = self.sim
        program, views = self.plan(k0, k1)
        if program is None:
            return False
        stages, bus = sim.pipeline, sim.bus
        bound = program.bind(bus, views)
        size = sim.blocks_of     # set by run() for a batch of more than a block
        if size is not None and len(program.parts) == 1 and self.blockable:
            self._blocked(k0, k1, program, bound[0], size)
            self.chunks[0] += 1
            return True
        self.chunks[1] += 1
        if len(program.parts) == 1:
            try:
                status, k, who = bound[0](k0, k1)
            except Exception as exc:
                _raised(exc, program, 0, stages)
                raise
            self._sync()
            self._after(status, k, who, k0, k1)
            return True
        stopped = None
        for k in range(k0, k1):
            seg = 0
            for part in program.parts:
                if part[0] == "native":
                    stages[part[1]].apply(k, bus)
                    continue
                try:
                    status, _, who = bound[seg](k, k + 1)
                except Exception as exc:
                    _raised(exc, program, seg, stages)
                    raise
                seg += 1
                if status == RERUN:   # staged, then a new plan: the stages' apply may
                    self._sync()      # have replaced the arrays the views hold
                    sim.k = k
                    sim.staged_step()
                    return True
                if status == STOP:
                    if stages[who].stopped(k):
                        stopped = stages[who]
                elif status != GO:
                    self._sync()
                    self._refuse(status, k, stages[who])
            sim.k = k + 1
            if stopped is not None:
                sim.end_run(k, stopped)
                stopped = None
            if not sim.alive.any():
                break
        self._sync()
        return True

    def _blocked(self, k0: int, k1: int, program, segment, size: int) -> None:
        """Steps k0 .. k1-1 of variants 0 .. size-1, then of the next ``size``, and so on
        (``bus.block``): each block's data stays in the core's caches over the chunk. A
        kernel's STOP whose stage stops only the variants it names (``stopped`` returns
        None: a MuJoCo warning) is handled where it comes, as the driver handles it
        unblocked; anything else raises :class:`Restart` (the variants are independent but
        for what the whole batch does together then)."""
        sim = self.sim
        stages, bus = sim.pipeline, sim.bus
        try:
            for lo in range(0, sim.B, size):
                bus.block[0], bus.block[1] = lo, min(sim.B, lo + size)
                k = k0
                while k < k1:
                    try:
                        status, k, who = segment(k, k1)
                    except Exception as exc:
                        _raised(exc, program, 0, stages)
                        raise
                    if status == GO:
                        break
                    if status != STOP or stages[who].stopped(k - 1) is not None:
                        raise Restart(stages[who].name)
        finally:
            bus.block[0], bus.block[1] = 0, sim.B
            self._sync()
        sim.k = k1

    def _after(self, status, k, who, k0, k1) -> None:
        sim = self.sim
        if status == GO:
            sim.k = k1
        elif status == RERUN:   # the stages' apply step it (naming what diverged)
            sim.k = k
            sim.staged_step()
        elif status == STOP:
            sim.k = k
            if sim.pipeline[who].stopped(k - 1):
                sim.end_run(k - 1, sim.pipeline[who])
        else:
            self._refuse(status, k, sim.pipeline[who])

    def _refuse(self, status: int, k: int, stage) -> None:
        """A kernel returned what no driver knows: every running variant stops at step k,
        and the run raises, naming the stage."""
        sim = self.sim
        sim.k = k
        message = (f"stage {stage.name!r}: its kernel returned {status} at step {k}; a "
                   f"kernel returns GO (0), RERUN (1) or STOP (2)")
        for b in np.where(sim.alive)[0]:
            sim.stop(b, message)
        raise ValueError(message)

    def _sync(self) -> None:
        for stage in self.sim.pipeline:
            stage.sync()


__all__ = ["Driver", "Program", "Restart", "Segment", "compose"]
