"""The compiled driver: a pipeline's stage kernels (:mod:`fptfc_mj.stage`) composed into
compiled code, for whole chunks of control steps.

The pipeline splits at its native stages (a batch's ``mujoco.batch.Batch`` step) into
segments of kernels. For each segment this module writes a small function,

.. code-block:: python

    def seg0(k0, k1, bus, v0, v1, ...):
        for k in range(k0, k1):
            stop = -1
            s = K0(k, bus, v0)          # the first stage's kernel on its view
            if s == 1: return 1, k, 0   # RERUN: step k goes through the stages' apply
            if s == 2: stop = 0         # STOP after this step
            ...
            if stop >= 0: return 2, k + 1, stop
        return 0, k1, -1

compiled with numba and cached on disk beside the kernels (the source is written under the
kernel cache, named by a digest of itself, the kernels it calls and the package's
sources). A pipeline without native stages is one segment that runs a whole chunk in one
call (a single run, MuJoCo stepped through its C entry points); otherwise the driver loops
over the steps in Python, each step the segments and the native stages in order.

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

from fptfc_mj.method import _compile
from fptfc_mj.stage import CHUNK, GO, RERUN, STOP, Context, first_without_kernel

_programs: dict[str, object] = {}


class Program:
    """A pipeline's composition: ``parts`` in order, each ``("native", stage index)`` or
    ``("segment", j)``; segment j is ``functions[j]`` over the kernels ``segments[j]``
    ((stage index, kernel index) pairs)."""

    def __init__(self, parts, functions, segments):
        self.parts = parts
        self.functions = functions
        self.segments = segments

    def views(self, kernels) -> list[tuple]:
        """Each segment's views, in its kernels' order."""
        return [tuple(kernels[s][i].view for s, i in seg) for seg in self.segments]


def _identity(fn) -> str:
    """What names a kernel in the composition's digest: its module and name, and its
    source where it lies outside the package (a plug-in's)."""
    py = getattr(fn, "py_func", fn)
    name = f"{py.__module__}.{py.__qualname__}"
    if not py.__module__.startswith("fptfc_mj"):
        try:
            name += hashlib.sha256(inspect.getsource(py).encode()).hexdigest()[:16]
        except (OSError, TypeError):
            name += str(id(py))
    return name


def _source(segments) -> str:
    lines = ['"""A pipeline composed by fptfc_mj.sim.compiled (generated)."""', "",
             "import numba", ""]
    for j, seg in enumerate(segments):
        views = "".join(f", v{i}" for i in range(len(seg)))
        lines += ["", "@numba.njit(cache=True)", f"def seg{j}(k0, k1, bus{views}):",
                  "    for k in range(k0, k1):", "        stop = -1"]
        for i, (name, stage) in enumerate(seg):
            lines += [f"        s = {name}(k, bus, v{i})",
                      f"        if s == {RERUN}:", f"            return {RERUN}, k, {stage}",
                      f"        if s == {STOP}:", f"            stop = {stage}"]
        lines += ["        if stop >= 0:", f"            return {STOP}, k + 1, stop",
                  f"    return {GO}, k1, -1", ""]
    return "\n".join(lines)


def _folder() -> Path:
    numba = _compile.numba
    base = Path(numba.config.CACHE_DIR) if numba is not None and numba.config.CACHE_DIR \
        else Path(tempfile.gettempdir())
    return base / "pipelines"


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
    segments, parts, names, fns = [[]], [], {}, []
    for index, found in enumerate(kernels):
        if index in natives:
            parts += [("segment", len(segments) - 1), ("native", index)]
            segments.append([])
            continue
        for i, kernel in enumerate(found):
            fn = _compile._real(kernel.fn)
            key = _identity(fn)
            if key not in names:
                names[key] = f"K{len(names)}"
                fns.append(fn)
            segments[-1].append((names[key], index, i))
    parts.append(("segment", len(segments) - 1))
    used = [j for j, seg in enumerate(segments) if seg]        # empty segments dropped
    parts = [p if p[0] == "native" else ("segment", used.index(p[1])) for p in parts
             if p[0] == "native" or p[1] in used]
    segments = [segments[j] for j in used]
    source = _source([[(name, stage) for name, stage, _ in seg] for seg in segments])
    digest = hashlib.sha256("\n".join([_compile.cache_dir().name, source, *names]).encode())
    tag = digest.hexdigest()[:20]
    module = _programs.get(tag)
    if module is None:
        module = _programs[tag] = _load(tag, source, dict(zip(names.values(), fns)))
    return Program(parts, [getattr(module, f"seg{j}") for j in range(len(segments))],
                   [[(stage, i) for _, stage, i in seg] for seg in segments])


def _load(tag: str, source: str, globals_: dict):
    """The generated module ``fptfc_mj._pipeline_<tag>`` from its file (written once)."""
    folder = _folder()
    path = folder / f"pipeline_{tag}.py"
    try:
        if not path.exists() or path.read_text() != source:
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
            with os.fdopen(fd, "w") as f:
                f.write(source)
            os.replace(tmp, path)
    except OSError:   # an unwritable cache: a folder of this process (compiled uncached)
        folder = Path(tempfile.mkdtemp(prefix="fptfc-mj-pipelines-"))
        path = folder / f"pipeline_{tag}.py"
        path.write_text(source)
    name = f"fptfc_mj._pipeline_{tag}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    module.__dict__.update(globals_)
    sys.modules[name] = module   # numba's cache finds a kernel's module by name
    spec.loader.exec_module(module)
    return module


class Driver:
    """The compiled steps of one :class:`~fptfc_mj.sim.core.Simulation`."""

    def __init__(self, sim):
        self.sim = sim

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
        return program, program.views(kernels)

    def warm_up(self) -> bool:
        """Compile (or load) the program for zero steps; whether the pipeline compiles."""
        program, views = self.plan(0, 0)
        if program is None:
            return False
        _compile.announce("pipeline")
        bus = self.sim.bus
        for fn, v in zip(program.functions, views):
            fn(0, 0, bus, *v)
        return True

    def advance(self, k0: int, k1: int) -> bool:
        """Steps k0 .. k1-1 (one chunk, fewer where the run stops); False where a stage
        offers no kernel (nothing was stepped)."""
        sim = self.sim
        program, views = self.plan(k0, k1)
        if program is None:
            return False
        stages, bus = sim.pipeline, sim.bus
        if len(program.parts) == 1:
            status, k, who = program.functions[0](k0, k1, bus, *views[0])
            self._sync()
            self._after(status, k, who, k0, k1)
            return True
        for k in range(k0, k1):
            seg = 0
            for part in program.parts:
                if part[0] == "native":
                    stages[part[1]].apply(k, bus)
                    continue
                status, _, who = program.functions[seg](k, k + 1, bus, *views[seg])
                seg += 1
                if status == RERUN:
                    self._sync()
                    sim.k = k
                    sim.staged_step()
                    return True   # its stages replaced arrays the views hold: plan anew
                if status == STOP:
                    stages[who].stopped(k)
            else:
                sim.k = k + 1
            if not sim.alive.any():
                break
        self._sync()
        return True

    def _after(self, status, k, who, k0, k1) -> None:
        sim = self.sim
        if status == GO:
            sim.k = k1
        elif status == RERUN:   # the stages' apply step it (naming what diverged)
            sim.k = k
            sim.staged_step()
        else:
            sim.k = k
            sim.pipeline[who].stopped(k - 1)

    def _sync(self) -> None:
        for stage in self.sim.pipeline:
            stage.sync()


__all__ = ["CHUNK", "Driver", "Program", "compose"]
