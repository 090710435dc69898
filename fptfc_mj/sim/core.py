"""The stepping core: one class, :class:`Simulation`, steps B variants of a scenario (a
single run is B = 1) through one pipeline of stages (:mod:`fptfc_mj.sim.stages`, each
written once over (batch, robots, 2) arrays; the protocol: :mod:`fptfc_mj.stage`):

    plant.sense -> sensor chain -> observe -> channel chain -> controller -> leaders
    -> attacks -> limit -> log -> check -> plant.actuate -> plant.physics
    -> observed input -> controller.advance -> leaders.advance

Two drivers walk it. The staged driver calls each stage's numpy ``apply`` on the step's
:class:`~fptfc_mj.stage.Bus`; the compiled driver (:mod:`fptfc_mj.sim.compiled`) runs
the stages' kernels in one compiled loop, a chunk of steps per call. A
pipeline runs compiled exactly when every stage offers a kernel; :attr:`Simulation.stepping`
names the first stage that does not.

A step runs in two phases: :meth:`Simulation.prepare` (sense to control) and
:meth:`Simulation.commit` (attack to the integrators), so that an environment can see the
controller's command and replace it (``mu``) or the attack's signal (``omega``) in between;
both are staged.

Divergence (one policy, per variant, the ``check`` stage): a non-finite (or overflowing)
true state, sensed position, follower estimate or network weight, or input; after the
physics, any plant warning (MuJoCo's, naming robot and joint). A diverging variant stops
alone (its trajectory ends at that row, which is logged); the others run on; a single run
stops.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fptfc_mj import attacks as attack_lib
from fptfc_mj import controllers, mjsetup, registry
from fptfc_mj.controllers.leader import LeaderTracker
from fptfc_mj.errors import ScenarioError
from fptfc_mj.method import _compile
from fptfc_mj.scenario import Scenario, signals, to_dict
from fptfc_mj.scenario.derived import accel_limit, check_horizon, derived
from fptfc_mj.scenario.signals import rho_table
from fptfc_mj.sim import arguments, plants, realism, stages
from fptfc_mj.sim.compiled import Driver, Restart
from fptfc_mj.stage import BLOCK, STOP, Tables, chunk_for, make_bus
from fptfc_mj.trajectory import TrajectoryLog

#: the plants ``plant=`` takes by default: the MuJoCo robots of ``robots.model``, or the ODE.
PLANTS = ("mujoco", "ode")


@dataclass
class RunResult:
    """What one variant's run produced: the trajectory arrays, the scene, loop timing."""

    arrays: dict[str, np.ndarray]
    scene: object
    loop_seconds: float
    complete: bool
    error: str | None = None
    variant: int = 0


@dataclass
class Pending:
    """A prepared control step k: what the followers sensed, the true state and the
    commands (B, R, 2) — ``mu`` (B, N, 2) is the followers' part of ``u_cmd``."""

    k: int
    w: np.ndarray
    state: tuple[np.ndarray, np.ndarray]
    u_cmd: np.ndarray
    mu: np.ndarray
    received: tuple | None


AUTO_COMPILED_STEPS = 2000
"""Physics steps of one variant (control steps x ``physics.control_divisor``) from which
``compiled="auto"`` takes the compiled kernels. Below it the numpy path costs less than
importing numba and loading the kernels: ~0.9 s of start-up against 0.4-0.6 ms more per
control step through the numpy stages on the paper's nine robots, measured on two shared
cores (docs/benchmarks.md)."""


def compiled_path(sc: Scenario, compiled: bool | str = True) -> tuple[bool, str | None]:
    """(whether a :class:`Simulation` of ``sc`` takes the compiled kernels, why not).

    The rule reads the scenario alone (its horizon and physics), never the batch, the
    command or the machine: the same scenario takes the same path wherever it runs (a
    variant alone and in a sweep's batch alike), so that the same scenario and seed give
    the same numbers bit for bit.
    """
    if compiled not in (True, False, "auto"):
        raise ValueError(f"compiled must be True, False or 'auto', got {compiled!r}")
    if not _compile.enabled():
        return False, "the compiled path is off"
    if compiled is False:
        return False, "compiled=False"
    if compiled is True or os.environ.get(_compile.ENV) == "1":
        return True, None
    facts = derived(sc)
    steps = facts.K * sc.physics.control_divisor
    if steps < AUTO_COMPILED_STEPS:
        return False, (f"a short run ({steps} physics steps < {AUTO_COMPILED_STEPS}, "
                       "compiled='auto'): the numpy path, numba not loaded")
    return True, None


def scene_key(sc: Scenario) -> str:
    """What a compiled scene and the time grid depend on: variants with equal keys can step
    together (robots, physics, horizon and the realism effects built into the MJCF)."""
    return json.dumps([to_dict(sc.robots), to_dict(sc.physics), sc.horizon,
                       repr(realism.scene_options(sc))], sort_keys=True)


def controller_key(sc: Scenario) -> str:
    """What a batched follower controller's parameters depend on (the actuator limit and
    ``observer.sees_attack`` are per variant in the core, so they are left out), and what
    its factory says it reads besides (a ``batch_key(sc)`` attribute of the registered
    factory, JSON-able: a seed, a latency)."""
    observer = {k: v for k, v in to_dict(sc.observer).items()
                if k not in ("sees_attack", "start_at_sensed")}
    law = {k: v for k, v in to_dict(sc.controller).items() if k != "limit"}
    extra = getattr(registry.controllers.get(sc.controller.kind, key="controller.kind"),
                    "batch_key", None)
    return json.dumps([to_dict(sc.graph), observer, to_dict(sc.network), law,
                       sc.performance.clip, None if extra is None else extra(sc)],
                      sort_keys=True)


@dataclass
class _Group:
    """Variants sharing one batched controller: ``idx`` gathers them from (B, ...) arrays,
    ``sel`` scatters into (B, R, ...) arrays at the followers."""

    idx: slice | np.ndarray
    sel: tuple
    controller: object
    start_at_sensed: np.ndarray
    variants: np.ndarray


class Simulation:
    """B variants of one scene stepped together.

    Args:
        scenarios: a :class:`Scenario`, or a sequence of variants that share robots,
            physics and horizon (:func:`scene_key`).
        plant: "mujoco" (the MuJoCo robots of ``robots.model``), "ode" (the paper's model
            integrated in numpy), or any registered plant's name.
        batch: copies of a single scenario to step together (B equal variants give B copies
            of the single run).
        scene: a scene built before for the same robots (e.g. by another Simulation), reused.
        threads: MuJoCo threads stepping a batch.
        fused: step through the compiled driver where every stage offers a kernel
            (:attr:`stepping` says whether, and which stage does not); False: always
            through the stages' ``apply`` (the same numbers, bit for bit).
        compiled: True: the compiled kernels (numba) wherever numba is present; False:
            the numpy path (the same stages, equal to the compiled path to ~1e-10, not bit
            for bit); "auto" (the default, as the run folder): :func:`compiled_path`'s rule
            (a run of fewer than :data:`AUTO_COMPILED_STEPS` physics steps steps on the
            numpy path and never imports numba: it would cost more to compile a pipeline
            than to step it). ``FPTFC_MJ_JIT=0`` in the environment makes every
            choice the numpy path, ``FPTFC_MJ_JIT=1`` makes "auto" the compiled one.
    """

    def __init__(self, scenarios: Scenario | Sequence[Scenario], *, plant: str = "mujoco",
                 batch: int = 1, scene=None, threads: int = 1, fused: bool = True,
                 compiled: bool | str = "auto"):
        variants = arguments.scenarios(scenarios, batch)
        threads = arguments.integer(threads, "threads", low=1, high=arguments.THREADS_MAX)
        fused = arguments.flag(fused, "fused")
        plant = arguments.plant(plant)
        if not variants:
            raise ValueError("no scenario to simulate")
        key = scene_key(variants[0])
        for i, v in enumerate(variants[1:], 1):
            if scene_key(v) != key:
                raise ValueError(f"variant {i} differs from variant 0 in robots, physics, "
                                 "horizon or MJCF-side realism; those must be shared")
        self.variants = variants
        self.sc = sc0 = variants[0]
        check_horizon(sc0)     # the variants share it
        self.B = len(variants)
        self.compiled, self._numpy_why = compiled_path(sc0, compiled)
        with contextlib.nullcontext() if self.compiled else _compile.numpy_path():
            self._build(variants, plant, scene, threads)
        self.use_fused = bool(fused)
        self.reset()

    ESTIMATES = stages.ESTIMATES

    block: int | None = BLOCK
    """Variants per block where :meth:`run` steps a batch of more variants than this a block
    at a time (every kernel of the pipeline offering it, :class:`fptfc_mj.stage.Kernel`'s
    ``blocks``): the same numbers as stepping every variant in every call, bit for bit (a
    block that meets what the whole batch steps together, a diverging variant's step among
    them, starts the run again unblocked: :class:`fptfc_mj.sim.compiled.Restart`). None:
    never."""

    blocks_of: int | None = None
    """The block size the run in progress steps with (set by :meth:`run`), or None."""

    blocked: bool = False
    """Whether the last :meth:`run` stepped a block of variants at a time to its end."""

    def __reduce_ex__(self, protocol):
        raise TypeError("a Simulation is not copied or pickled: its plant holds views into "
                        "MuJoCo's data that a copy would not share; build another from the "
                        "same scenarios (Simulation(sim.variants)), or pickle those")

    # ------------------------------------------------------------------ set-up
    def _build(self, variants, plant, scene, threads) -> None:
        """The plant, the time tables, the controllers and the leaders (what takes the
        compiled or the numpy path is made here)."""
        sc0 = self.sc
        self.plant_kind = plant
        built_for = arguments.built_for(sc0)
        arguments.scene(scene, built_for, derived(sc0).roles)
        self.plant = plants.make(sc0, plant, variants, scene, threads=threads)
        self.scene = self.plant.scene
        arguments.remember_scene(self.scene, built_for)
        facts = derived(sc0)
        self.li, self.fi = facts.leaders, facts.followers
        self.lsel, self.fsel = _selector(self.li), _selector(self.fi)
        self.R, self.N = facts.robots, facts.followers.size
        self.div = sc0.physics.control_divisor
        self.chunk = chunk_for(len(variants), facts.robots, self.div)
        self.dt, self.t, self.K = facts.dt, facts.t, facts.K
        self.leader_ref = np.stack([signals.leader_reference(v, self.t) for v in variants],
                                   axis=1)                                # (K, B, 3, 2)
        self._offset_tables, self._offset_of = _shared_tables(
            variants, lambda v: json.dumps(to_dict(v.formation), sort_keys=True),
            lambda v: signals.formation_offsets(v, self.t))               # (U, K, R, 3, 2)
        self._one_offset = self._offset_tables.shape[0] == 1
        rho = [rho_table(v, self.t) for v in variants]
        self.rho = np.stack([r[0] for r in rho], axis=1)                  # (K, B)
        self.rho_dot = np.stack([r[1] for r in rho], axis=1)
        self.groups = self._make_groups()
        gains = np.array([v.leader.tracking_gains for v in variants], float)[:, :, None, None]
        v0 = self.leader_ref[0, :, None, 1] + self.offsets(0)[:, self.li, 1]
        self.leaders = LeaderTracker(gains[:, 0], gains[:, 1], self.li.size, v0)
        limits = np.array([accel_limit(v) or math.inf for v in variants])
        self.limit = limits[:, None, None] if np.isfinite(limits).any() else None
        self.sees_attack = np.array([v.observer.sees_attack for v in variants])[:, None, None]
        self.all_see = bool(self.sees_attack.all())
        self.tables = Tables(self.t, self.leader_ref, self._offset_tables,
                             np.ascontiguousarray(self._offset_of, np.int64), self.rho,
                             self.rho_dot, np.asarray(self.fi, np.int64),
                             np.asarray(self.li, np.int64))

    def _make_groups(self) -> list[_Group]:
        keys = [controller_key(v) for v in self.variants]
        fi = self.fi
        start = np.array([v.observer.start_at_sensed for v in self.variants])
        groups = []
        for key in dict.fromkeys(keys):
            members = np.array([b for b, k in enumerate(keys) if k == key])
            v = self.variants[members[0]]
            c = controllers.make(v, fi.size)
            if members.size == self.B:
                idx, sel = slice(None), (slice(None), self.fsel)
            else:
                idx, sel = members, (members[:, None], fi[None, :])
            groups.append(_Group(idx, sel, c, start[members], members))
        return groups

    def _make_stages(self) -> None:
        """The stateful stages (random streams, histories), new at every reset."""
        variants = self.variants
        self.actuator_attacks, spoof, corrupt = attack_lib.stages(variants, self.dt)
        self.sensor_chain: list = realism.sensor_chain(variants) + spoof
        self.channel_chain: list = realism.channel_chain(variants) + corrupt

    def offsets(self, k: int) -> np.ndarray:
        """(B, R, 3, 2) formation offsets l_{m,0..2}(t_k)."""
        if self._one_offset:
            return np.broadcast_to(self._offset_tables[0, k], (self.B,) +
                                   self._offset_tables.shape[2:])
        return self._offset_tables[self._offset_of, k]

    @property
    def controller(self):
        """The follower controller (of the first group of variants)."""
        return self.groups[0].controller

    # ------------------------------------------------------------------ public state
    def reset(self, seed: int | None = None) -> None:
        """Back to t = 0. ``seed`` replaces every variant's scenario seed (the random stages:
        sensor noise, packet loss, random attacks) from now on."""
        seed = arguments.seed(seed)
        if seed is not None:
            self.variants = [dataclasses.replace(v, seed=int(seed)) for v in self.variants]
            self.sc = self.variants[0]
        self._make_stages()
        self.plant.reset()
        for g in self.groups:
            try:
                g.controller.reset(g.variants.size)
            except Exception as exc:
                kind = self.variants[g.variants[0]].controller.kind
                if not registry.controllers.plugin(kind):
                    raise
                raise ScenarioError("controller.kind", f"the controller plug-in {kind!r} "
                                    f"failed in reset(): {type(exc).__name__}: {exc}") from exc
        self.leaders.reset()
        self.plant.set_velocity_state(self.li, self.leaders.v_cmd)
        self.log = TrajectoryLog(self.K, self.R, self.scene.names, self.scene.roles,
                                 batch=self.B)
        # a plant's own arrays (the wheeled robots' joint positions, for the video)
        self.plant_telemetry = getattr(self.plant, "telemetry", None)
        if self.plant_telemetry is not None:
            for key, value in self.plant_telemetry().items():
                self.log.arrays[key] = np.full((self.K,) + value.shape, np.nan, value.dtype)
        self.k = 0
        self.errors: list[str | None] = [None] * self.B
        self.bus = make_bus(self.B, self.R, self.N)
        self.alive = self.bus.alive
        self.loop_seconds = 0.0
        self._pending: Pending | None = None
        self._stopped = None
        self.pipeline = self._rebuilt(stages.pipeline(self))
        self._attacks = next((s for s in self.pipeline if isinstance(s, stages.Attacks)), None)
        self._split = next(i for i, s in enumerate(self.pipeline) if s.phase != "prepare")
        self._driver = Driver(self) if self.compiled and self.use_fused else None
        self._warm = self._driver is None

    def _rebuilt(self, built: list) -> list:
        """The new pipeline of a reset: ``built``'s fresh stages in the places of the ones
        they replace, and every stage the user inserted into (or put in place of a stage
        of) the last pipeline kept where it was; a stage the user removed stays out. The
        stages kept are the same objects (one that keeps state of its own starts it anew
        in ``ready(0, ...)``)."""
        old, old_built = getattr(self, "pipeline", None), getattr(self, "_built", None)
        self._built = list(built)
        if old is None or old_built is None or len(old_built) != len(built):
            return list(built)
        fresh = {id(s): new for s, new in zip(old_built, built)}
        return [fresh.get(id(s), s) for s in old]

    def _warm_up(self) -> None:
        """Compile (or load) the pipeline's program before the first compiled steps, outside
        the loop's timing (not at construction: a simulation that is only inspected, or
        stepped through prepare/commit, never pays for it)."""
        if not self._warm:
            self._warm = True
            self._driver.warm_up()

    @property
    def stepping(self) -> str:
        """"compiled" where the run steps through the compiled driver, else "staged: "
        and why (the first stage without a kernel, and its reason)."""
        if not self.compiled:
            return "staged: " + self._numpy_why
        if not self.use_fused:
            return "staged: fused=False"
        program, missing = self._driver.plan(self.k, self.k)
        return "compiled" if program is not None else f"staged: {missing.name}: {missing.why}"

    @property
    def time(self) -> float:
        """t_k of the next control step, s."""
        return float(self.k * self.dt)

    @property
    def done(self) -> bool:
        """The horizon is reached, or no variant is still running."""
        return self.k >= self.K or not self.alive.any()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True (position, velocity state), each (B, R, 2) (copies)."""
        s0, s1 = self.plant.state()
        return np.array(s0), np.array(s1)

    def observation(self) -> dict:
        """What the followers may use at the next control step (prepares it): ``sensed``
        (B, R, 2) positions after the sensor chain, ``pos_hat``/``vel_hat`` (B, N, 2) the
        observers' estimates, ``leader`` (B, 3, 2) the leader's broadcast, ``offset``
        (B, N, 3, 2) the followers' slots, ``rho``/``rho_dot`` (B,), ``received`` the
        neighbours' broadcasts as delivered (None: delivered unchanged)."""
        p = self.prepare()
        s0h, s1h = np.empty((self.B, self.N, 2)), np.empty((self.B, self.N, 2))
        for g in self.groups:
            s0h[g.idx], s1h[g.idx] = g.controller.s0_hat, g.controller.s1_hat
        k = p.k
        return {"sensed": p.w.copy(), "pos_hat": s0h, "vel_hat": s1h,
                "leader": self.leader_ref[k].copy(),
                "offset": np.array(self.offsets(k)[:, self.fi]),
                "rho": self.rho[k].copy(), "rho_dot": self.rho_dot[k].copy(),
                "received": p.received}

    def arrays(self) -> dict[str, np.ndarray]:
        """The trajectory so far: ``trajectory.npz``'s keys and shapes at B = 1; with a
        leading batch axis otherwise (rows past a stopped variant's last are NaN)."""
        if self.B == 1:
            return self.log.finished(0)
        n = int(self.log.steps.max(initial=0))
        out = {key: (np.broadcast_to(v[:n], (self.B, n)).copy() if key == "t"
                     else np.moveaxis(v[:n], 0, 1).copy())
               for key, v in self.log.arrays.items()}
        out["roles"] = np.broadcast_to(self.log.roles, (self.B, self.R)).copy()
        out["names"] = np.broadcast_to(self.log.names, (self.B, self.R)).copy()
        out["steps"] = self.log.steps.copy()
        return out

    def results(self) -> list[RunResult]:
        """One :class:`RunResult` per variant for what has run (``loop_seconds`` is each
        variant's share of the loop time)."""
        share = self.loop_seconds / self.B
        return [RunResult(self.log.finished(b), self.scene, share,
                          self.errors[b] is None and int(self.log.steps[b]) == self.K,
                          self.errors[b], b) for b in range(self.B)]

    # ------------------------------------------------------------------ stepping
    def prepare(self) -> Pending:
        """Sense, observe, communicate and control for step k (once per step: a second
        call returns the same prepared step)."""
        if self._pending is not None:
            return self._pending
        if self.done:
            raise RuntimeError("the simulation has reached its horizon (or diverged); reset() "
                               "starts it again")
        k, bus = self.k, self.bus
        self._stopped = None
        with _quiet():
            for stage in self.pipeline[:self._split]:
                stage.ready(k, k + 1)
                if stage.apply(k, bus) is STOP and self._stopped is None:
                    self._stopped = stage     # the run ends once this step is committed
        received = (bus.recv0.copy(), bus.recv1.copy()) if self.channel_chain else None
        self._pending = Pending(k, bus.w.copy(), (bus.s0.copy(), bus.s1.copy()),
                                bus.u_cmd.copy(), bus.u_cmd[:, self.fsel].copy(), received)
        return self._pending

    def commit(self, mu: np.ndarray | None = None, omega: np.ndarray | None = None) -> None:
        """Attack, actuate, step and log the prepared step (preparing it if needed).

        ``mu`` (B, N, 2) replaces the followers' commands (what their observers then
        integrate, as the controller's own would be); ``omega`` (B, R, 2) replaces the
        scenario's actuator attacks at this step (logged as the ``attack`` ground truth).
        """
        if mu is not None:
            mu = arguments.array(mu, "mu", (self.B, self.N, 2), "batch, followers, 2")
        if omega is not None:
            omega = arguments.array(omega, "omega", (self.B, self.R, 2), "batch, robots, 2")
        p = self.prepare()
        self._pending = None
        if mu is not None:
            self.bus.u_cmd[:, self.fsel] = mu
        attacks = self._attacks
        if omega is not None and attacks is None:
            raise ValueError("omega: the pipeline has no attacks stage to replace")
        if attacks is not None:
            attacks.override = omega
        try:
            self._walk(p.k, self.pipeline[self._split:], self._stopped)
        finally:
            if attacks is not None:
                attacks.override = None

    def staged_step(self) -> None:
        """Step k through every stage's ``apply``."""
        self._walk(self.k, self.pipeline)

    def _walk(self, k: int, walked, stopped=None) -> None:
        """Step k through ``walked``'s ``apply``. A stage returning STOP ends the run after
        step k: the step completes where a variant is still running (as after a kernel's
        STOP), and nothing more of it runs where none is."""
        bus = self.bus
        with _quiet():
            for stage in walked:
                stage.ready(k, k + 1)
                if stage.apply(k, bus) is STOP:
                    if not self.alive.any():
                        break
                    stopped = stopped or stage
        self.k = k + 1
        if stopped is not None:
            self.end_run(k, stopped)

    def end_run(self, k: int, stage) -> None:
        """Every variant still running stops after step k, named as stopped by ``stage``
        (which returned STOP)."""
        for b in np.where(self.alive)[0]:
            self.stop(b, f"stage {stage.name!r} stopped the run after t = {self.t[k]:.4f} s")

    def stop(self, b: int, error: Exception | str) -> None:
        """Variant b stops with ``error`` (its RunResult's; the variant is its index)."""
        self.errors[b] = str(error)
        self.alive[b] = False

    def _advance(self, k_end: int) -> None:
        """Steps to ``k_end`` (fewer where every variant stops): compiled a chunk at a
        time where every stage offers a kernel, else staged; MuJoCo's profiling timers off
        meanwhile (:func:`fptfc_mj.mjsetup.untimed`)."""
        with mjsetup.untimed():
            while self.k < k_end and self.alive.any():
                if self._pending is not None:   # a prepared step is committed as prepared
                    self.commit()
                    continue
                k0 = self.k
                k1 = min(k_end, (k0 // self.chunk + 1) * self.chunk)
                if self._driver is None or not self._driver.advance(k0, k1):
                    while self.k < k1 and self.alive.any():
                        self.staged_step()

    def step(self, n: int = 1) -> None:
        """``n`` control steps (fewer where the horizon or divergence comes first)."""
        n = arguments.integer(n, "n", low=0)
        self._warm_up()
        start = time.perf_counter()
        if n > 0 and not self.done:
            self._advance(min(self.K, self.k + n))
        self.loop_seconds += time.perf_counter() - start

    def run(self, *, progress=None, stop_flag=None):
        """From t = 0 to the horizon: a :class:`RunResult` at B = 1, a list otherwise.

        ``progress`` is called with the number of steps done (every 500; a compiled run's
        at the end of each chunk that ends on a multiple of 500); ``stop_flag()``
        returning true ends the run there (interrupts), the running variants marked
        interrupted. It is asked after every step of a staged run; in a compiled run after
        the first step, then every :attr:`chunk` steps (2000 for a small run, 500 or fewer
        for a big one: :func:`fptfc_mj.stage.chunk_for`), about a second apart at most (no
        signal handler runs inside a compiled call anyway).

        A batch of more than :attr:`block` variants steps a block at a time where every
        kernel offers it (:attr:`blocked` says whether it did to the end); a block that
        meets what the whole batch steps together starts the run again with every variant
        in every call, ``progress`` told of no step twice.
        """
        progress = arguments.callback(progress, "progress")
        stop_flag = arguments.callback(stop_flag, "stop_flag")
        if self.k:
            self.reset()
        self._warm_up()
        start = time.perf_counter()
        size = arguments.integer(self.block, "block", low=1) if self.block is not None \
            else None
        self.blocks_of = size if self._driver is not None and size and self.B > size \
            else None
        told = [0]      # progress is told of each step once (a run started again is not)
        self.blocked = False
        try:
            self._loop(progress, stop_flag, told)
            if self.blocks_of is not None:     # every chunk a block at a time
                blocks, whole = self._driver.chunks
                self.blocked = blocks > 0 and whole == 0
        except Restart:
            self.reset()
            self.blocks_of = None
            self._warm_up()
            self._loop(progress, stop_flag, told)
        finally:
            self.blocks_of = None
        self.loop_seconds += time.perf_counter() - start
        results = self.results()
        return results[0] if self.B == 1 else results

    def _loop(self, progress, stop_flag, told: list) -> None:
        """:meth:`run`'s steps from t = 0; ``progress`` is told of the steps beyond
        ``told[0]``, the last it was told of."""
        while not self.done:
            chunked = self._driver is not None and self.k > 0
            self._advance(min(self.K, (self.k // self.chunk + 1) * self.chunk) if chunked
                          else self.k + 1)
            if not self.alive.any():
                break
            if progress is not None and self.k % 500 == 0 and self.k > told[0]:
                progress(self.k)
                told[0] = self.k
            if stop_flag is not None and stop_flag():
                for b in np.where(self.alive)[0]:
                    self.stop(b, f"interrupted at t = {self.t[self.k - 1]:.4f} s")
                break


def _quiet():
    """numpy's floating warnings off while stepping: the check stage names what turned
    non-finite (numpy's lines would only precede its message), and a batch keeps stepping
    the variants that diverged."""
    return np.errstate(invalid="ignore", over="ignore", divide="ignore")


def _shared_tables(variants, key, make):
    """Tables that many variants share computed once: (unique tables stacked, index of
    each variant's table)."""
    keys = [key(v) for v in variants]
    unique = list(dict.fromkeys(keys))
    tables = np.stack([make(variants[keys.index(u)]) for u in unique])
    return tables, np.array([unique.index(k) for k in keys])


def _selector(index: np.ndarray):
    """A slice for a contiguous run of indices (cheap basic indexing), else the indices."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index
