"""The stage protocol: one control step of :class:`fptfc_mj.sim.core.Simulation` is a
pipeline of stages, each a named place with its parameters and state.

A stage has

- ``name``: what :attr:`~fptfc_mj.sim.core.Simulation.stepping` calls it;
- ``phase``: ``"prepare"`` (sense to control: what an environment sees before it replaces
  the command), ``"commit"`` (attack to actuate), ``"physics"`` or ``"after"`` (the
  integrators, once the physics has stepped);
- ``apply(k, bus)``: the stage in numpy, on the :class:`Bus` of the step (its arrays are
  written in place). It returns None, or :data:`STOP`: the run ends after step k (the step
  completes where a variant is still running, each then stopped, named by the stage;
  nothing more of it runs where none is);
- ``kernel(ctx)``: its compiled form, a :class:`Kernel` (or a list of them, run in order)
  whose ``fn(k, bus, view)`` does what ``apply`` does on the same arrays; or None, and
  then ``why`` says why not. Optional: the base class offers none;
- ``ready(k0, k1)``: called before steps k0 .. k1-1 by both drivers (a stage drawing its
  random numbers a chunk at a time fills its table here);
- ``sync()``: called after compiled steps (a cache of the plant's state is stale then);
- ``stopped(k)``: called when its kernel returned :data:`STOP` after completing step k; True
  (the default) ends the run, None leaves the variants the stage did not stop running.

A kernel's ``view`` is a ``NamedTuple`` of the stage's arrays and numbers (never a
positional tuple): the kernel reads ``view.gain``, not ``view[3]``. A kernel returns 0, or
:data:`RERUN` where step k must be stepped by the stages' ``apply`` (a non-finite value: the
methods name it; nothing of the step that matters has happened — every ``prepare`` and
``commit`` kernel is a function of k and the state, so running step k again gives the same
values), or :data:`STOP` where the step completed and the run stops after it (a MuJoCo
warning: ``stopped(k)`` names it; where ``stopped(k)`` returns True, as by default, every
variant still running stops, named by the stage, as after ``apply``'s STOP). Any other
value is refused, naming the stage.

The drivers (:mod:`fptfc_mj.sim.core`, :mod:`fptfc_mj.sim.compiled`): the staged driver
calls each stage's ``apply`` in order; the compiled driver runs the kernels in order in one
compiled loop, through their addresses, exactly when every stage offers one (or is
``native``: one call into MuJoCo's own C code, made from Python between compiled segments,
e.g. ``mujoco.batch.Batch``'s step).
Otherwise the run is staged and ``stepping`` names the first stage without a kernel.

A subclass that overrides ``apply`` and not ``kernel`` offers no kernel (its kernel would
not be the ``apply`` that runs): :meth:`Stage.kernel_for` checks it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

#: kernel and apply results
GO, RERUN, STOP = 0, 1, 2

#: control steps per table of a stage's random numbers, and per compiled call of a run
#: whose steps are not cheap (:func:`chunk_for`)
CHUNK = 500

#: control steps per compiled call of a run whose steps are cheap (:func:`chunk_for`)
LONG_CHUNK = 4 * CHUNK


#: robot-steps of physics (batch x robots x physics steps) one compiled call of a big run
#: moves at most (:func:`chunk_for`): 1000 robots at two physics steps a control step fit
#: 500 steps
CALL_WORK = 2**20


def chunk_for(batch: int, robots: int, divisor: int) -> int:
    """Control steps per compiled call of a run: :data:`LONG_CHUNK` where one control step
    moves at most 100 robot-steps of physics (``batch * robots * divisor``: the paper's
    nine robots, alone, also at ten physics steps a control step), else the largest divisor
    of :data:`CHUNK` whose call moves at most :data:`CALL_WORK` robot-steps (500 for 1000
    robots, 250 for 256 variants of the paper, 1 at the least).

    Each call first prepares the stages' tables and views (~0.7 ms). At ~20 µs a step that
    is ~7% of a 500-step chunk, and under 2% of a long one. A bigger run's calls are cut
    shorter so that a stop flag is asked, and Ctrl-C seen (no signal handler runs inside a
    compiled call), within a second or so: 1000 robots take ~0.6 ms a step, 256 variants of
    the paper ~2.5 ms. The outputs do not depend on the chunks: a kernel reads step k's row
    of the tables wherever its call starts (tests/test_pipeline.py runs a batch in chunks
    of 2000, 125 and 7)."""
    work = batch * robots * divisor
    if work <= 100:
        return LONG_CHUNK
    return next(c for c in range(CHUNK, 0, -1) if CHUNK % c == 0 and (c * work <= CALL_WORK
                                                                      or c == 1))


class Kernel(NamedTuple):
    """A stage's compiled form: ``fn(k, bus, view) -> int`` on a named ``view``.

    ``blocks``: the kernel steps only the variants ``bus.block[0] .. bus.block[1] - 1``
    (each variant's arrays; nothing shared it writes but a value every block writes alike,
    as the log's time) and its status is about them: the
    compiled driver may then run a big batch a block of variants at a time
    (:data:`BLOCK`). A kernel that does not say so makes its runs step every variant
    in every call, as they always did."""

    fn: Callable
    view: tuple
    blocks: bool = False


#: variants a block holds where a batch's run steps a block at a time
#: (:class:`fptfc_mj.sim.core.Simulation`'s ``block``): each block's MjData, state and rows
#: stay in the core's caches over a whole chunk of steps, and each kernel's code and
#: MuJoCo's are fetched once a step for the whole block. 256 variants of the paper, 300
#: steps, one process, the sizes in turn, the fastest of 16 runs each (µs a variant-step):
#: blocks of 16: 6.46, 32: 6.45, 64: 6.30 (medians 6.73, 6.66, 6.55); 32 to 128 within 0.1
#: of each other (docs/benchmarks.md)
BLOCK = 64


class Bus(NamedTuple):
    """The arrays one control step passes from stage to stage, (B, R, 2) unless said."""

    w: np.ndarray
    """positions the followers sense (the plant's sensors, then the sensor chain)"""
    s0: np.ndarray
    """true positions"""
    s1: np.ndarray
    """true velocity states"""
    vel: np.ndarray
    """the bodies' physical velocities"""
    u_cmd: np.ndarray
    """commands: the followers' mu, the leaders' own tracking"""
    omega: np.ndarray
    """actuator attack"""
    u: np.ndarray
    """the input applied: u_cmd + omega within the limit"""
    active: np.ndarray
    """(B, R) uint8 attack labels of the step (bits of ``attacks.ACTIVE_BITS``)"""
    sensor_error: np.ndarray
    """what the sensor attacks added to w"""
    recv0: np.ndarray
    """(B, N, 2) the followers' broadcast position estimates as delivered"""
    recv1: np.ndarray
    """(B, N, 2) ... and velocity estimates"""
    u_obs: np.ndarray
    """(B, N, 2) what each follower's observer integrates (u, or u_cmd where it does not
    see the attack)"""
    broadcast_error: np.ndarray
    """(B, N, 2, 2) delivered minus sent (the broadcast attacks' ground truth)"""
    alive: np.ndarray
    """(B,) bool: variants still running"""
    block: np.ndarray
    """(2,) int64: the variants a kernel that offers ``blocks`` steps, lo .. hi - 1 (all
    of them, 0 .. B, but while the driver steps a block)"""


def make_bus(B: int, R: int, N: int) -> Bus:
    """A bus of zeros for B variants of R robots, N of them followers."""
    z = np.zeros
    return Bus(w=z((B, R, 2)), s0=z((B, R, 2)), s1=z((B, R, 2)), vel=z((B, R, 2)),
               u_cmd=z((B, R, 2)), omega=z((B, R, 2)), u=z((B, R, 2)),
               active=z((B, R), np.uint8), sensor_error=z((B, R, 2)), recv0=z((B, N, 2)),
               recv1=z((B, N, 2)), u_obs=z((B, N, 2)),
               broadcast_error=z((B, N, 2, 2)), alive=np.ones(B, bool),
               block=np.array([0, B], np.int64))


class Tables(NamedTuple):
    """What the scenario gives every step, over the horizon (read-only)."""

    t: np.ndarray
    """(K,) control times"""
    leader: np.ndarray
    """(K, B, 3, 2) the leader's reference: position, velocity, acceleration"""
    offsets: np.ndarray
    """(U, K, R, 3, 2) the formation offsets of U distinct formations"""
    offset_of: np.ndarray
    """(B,) int64: each variant's formation"""
    rho: np.ndarray
    """(K, B) performance function"""
    rho_dot: np.ndarray
    """(K, B) its derivative"""
    followers: np.ndarray
    """(N,) int64 robot index of each follower"""
    leaders: np.ndarray
    """(L,) int64 robot index of each leader robot"""


class Context(NamedTuple):
    """What a stage's ``kernel(ctx)`` may build its view from besides its own state."""

    bus: Bus
    tables: Tables
    log: dict
    """the trajectory log's arrays by name, (K, B, ...)"""
    steps: np.ndarray
    """(B,) int64: the log's filled rows"""
    dt: float
    divisor: int
    received: bool
    """whether a channel chain delivers the broadcasts (else the law uses its own form)"""
    k0: int
    """the first step the kernels will run (a table's first row)"""
    k1: int
    """one past the last"""


class Stage:
    """Base of the stages: no kernel unless a subclass offers one (:meth:`kernel_for`)."""

    name = "stage"
    phase = "commit"
    native = False
    why = "it offers no compiled kernel"

    def ready(self, k0: int, k1: int) -> None:
        pass

    def apply(self, k: int, bus: Bus):
        raise NotImplementedError

    def kernel(self, ctx: Context):
        return None

    def sync(self) -> None:
        pass

    def stopped(self, k: int) -> bool | None:
        """Its kernel returned STOP at step k (the step has completed). True (this default):
        the run ends, every variant still running stopped, named by the stage; a stage that
        stops some variants itself (a MuJoCo warning in one variant of a batch) returns
        None."""
        return True

    def kernel_for(self, ctx: Context):
        """:meth:`kernel` as a list of kernels, or None (``why`` says why) — also where a
        subclass (or the instance) replaced ``apply`` below the class that wrote
        ``kernel``."""
        if self.native:
            return []
        own = _owner(type(self), "kernel")
        mover = "apply" in vars(self) or _owner(type(self), "apply") is not own and \
            issubclass(_owner(type(self), "apply"), own)
        if own is Stage:
            return None
        if mover:
            self.why = f"{type(self).__name__}.apply replaces the apply its kernel mirrors"
            return None
        found = self.kernel(ctx)
        if found is None:
            return None
        found = list(found) if isinstance(found, list) else [found]
        for k in found:
            if not isinstance(k, Kernel) or not callable(k.fn):
                raise TypeError(f"stage {self.name!r}: kernel() returned {k!r:.80}; a stage "
                                "offers Kernel(fn, view) with fn a @fptfc_mj.kernel function, "
                                "a list of them, or None")
            fault = view_fault(k.view)
            if fault is not None:
                fn = getattr(k.fn, "py_func", None) or getattr(k.fn, "fn", k.fn)
                raise TypeError(f"stage {self.name!r}: the view of its kernel "
                                f"{getattr(fn, '__qualname__', fn)!r} {fault}; a view is a "
                                "NamedTuple of arrays, numbers and tuples of them (no list, "
                                "dict, set or object array)")
        return found


def view_fault(view) -> str | None:
    """What makes ``view`` no kernel view, or None: a view is a NamedTuple, and a list, a
    dict, a set or an object array in it (in a tuple in it) is refused here, where numba
    would take it with a message that names neither the stage nor the field, or pack it
    wrongly (a list in a packed view read garbage: IndexError on its first item).
    Anything else is numba's to type (the plant's function pointers, records)."""
    if not (isinstance(view, tuple) and hasattr(type(view), "_fields")):
        return f"is a {type(view).__name__}, not a NamedTuple"
    return _value_fault(view, "view")


def _value_fault(value, path: str) -> str | None:
    if isinstance(value, np.ndarray):
        return (None if value.dtype.kind in "biufc" else
                f"holds {path}, an array of {value.dtype}")
    if isinstance(value, tuple):
        names = getattr(type(value), "_fields", None)
        for i, member in enumerate(value):
            fault = _value_fault(member, f"{path}.{names[i]}" if names else f"{path}[{i}]")
            if fault is not None:
                return fault
        return None
    if isinstance(value, (list, dict, set, frozenset)):
        return f"holds {path}, a {type(value).__name__}"
    return None


def _owner(cls, name: str):
    for base in cls.__mro__:
        if name in vars(base):
            return base
    return object


def first_without_kernel(stages, ctx: Context):
    """(kernels per stage, None) where every stage offers one, else (None, the first stage
    without)."""
    found = []
    for stage in stages:
        kernels = stage.kernel_for(ctx)
        if kernels is None:
            return None, stage
        found.append(kernels)
    return found, None
