"""The core's pipeline: one control step of :class:`fptfc_mj.sim.core.Simulation` as a list
of stages (:mod:`fptfc_mj.sim.stage`), in the order they run:

====================  =========  ==========================================================
stage                 phase      what it does to the bus
====================  =========  ==========================================================
``plant.sense``       prepare    the plant's position sensors and true state (w, s0, s1, vel)
``sensor chain``      prepare    realism noise and bias, sensor attacks (w; sensor_error)
``observe``           prepare    the followers' observers take w (their estimates start at
                                 the sensed positions at k = 0 where asked)
``channel chain``     prepare    the followers' broadcasts through delay, loss, link attacks
                                 (recv0, recv1; broadcast_error)
``controller``        prepare    mu of the followers (u_cmd at the followers), its telemetry
``leaders``           prepare    the leader robots' tracking (u_cmd at the leaders)
``attacks``           commit     the actuator attacks (omega)
``limit``             commit     u = u_cmd + omega within the actuator limit
``log``               commit     row k of the trajectory
``check``             commit     divergence: a non-finite state, reading, estimate or input
``plant.actuate``     commit     u written to the plant (with its own nonlinearities)
``plant.physics``     physics    ``control_divisor`` physics steps; MuJoCo's warnings
``observed input``    after      what each observer integrates (u, or u_cmd where it does
                                 not see the attack)
``controller.advance``  after    the observers and networks integrated over dt
``leaders.advance``   after      the leaders' velocity commands integrated over dt
====================  =========  ==========================================================

Every stage keeps its numbers in one home: its ``apply`` calls the numpy equations (or the
compiled twins through its owner's methods), its kernel the same twins.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fptfc_mj import attacks as attack_lib
from fptfc_mj import registry
from fptfc_mj.controllers.base import Reference
from fptfc_mj.errors import DivergenceError, raised_in
from fptfc_mj.method import _compile
from fptfc_mj.sim import arguments
from fptfc_mj.stage import GO, RERUN, STOP, Kernel, Stage

_ACTUATOR = np.uint8(attack_lib.ACTIVE_BITS["actuator"])
_SENSOR = np.uint8(attack_lib.ACTIVE_BITS["sensor"])
_BROADCAST = np.uint8(attack_lib.ACTIVE_BITS["broadcast"])


class CoreStage(Stage):
    """A stage of the core: it reads the simulation's parts (plant, controllers, chains)."""

    def __init__(self, sim):
        self.sim = sim


def _offered(stage: Stage, owner, what: str, ctx, calls: tuple[str, ...] = ()):
    """``owner.kernel(what, ctx)`` where the owner offers kernels, else None with ``why``
    set (a string from the owner is its reason). ``calls``: the owner's methods the stage's
    apply calls; one replaced on the instance, or in a subclass below the class that wrote
    ``kernel``, leaves the kernel mirroring something else: none then."""
    offer = getattr(owner, "kernel", None)
    replaced = _replaced(owner, calls) if offer is not None else None
    if replaced is not None:
        stage.why = replaced
        return None
    found = None if offer is None else offer(what, ctx)
    if found is None or isinstance(found, str):
        stage.why = (f"{type(owner).__name__}: {found}" if found
                     else f"{type(owner).__name__} offers no kernel for {what}")
        return None
    return found


def _replaced(owner, names) -> str | None:
    cls = type(owner)
    kernel_home = _home(cls, "kernel")
    for name in names:
        if name in vars(owner):
            return f"{cls.__name__}.{name} is replaced on the instance"
        home = _home(cls, name)
        if home is not None and kernel_home is not None and home is not kernel_home and \
                issubclass(home, kernel_home):
            return f"{cls.__name__}.{name} overrides the method its kernel mirrors"
    return None


def _home(cls, name):
    return next((base for base in cls.__mro__ if name in vars(base)), None)


def controller_call(sim, g, method: str, *args, **kwargs):
    """Group ``g``'s controller's ``method(*args, **kwargs)``; an exception it raises is
    marked with the plug-in's name where the controller is a user's
    (:func:`fptfc_mj.errors.raised_in`)."""
    try:
        return getattr(g.controller, method)(*args, **kwargs)
    except Exception as exc:
        kind = sim.variants[g.variants[0]].controller.kind
        if registry.controllers.plugin(kind):
            raised_in(exc, f"controller.kind: the controller plug-in {kind!r} raised in "
                           f"{method}()")
        raise


# --------------------------------------------------------------------------- plant

class PlantSense(CoreStage):
    name, phase = "plant.sense", "prepare"

    def apply(self, k, bus):
        plant = self.sim.plant
        bus.w[...] = plant.sense()
        s0, s1 = plant.state()
        bus.s0[...] = s0
        bus.s1[...] = s1
        bus.vel[...] = plant.velocity()
        bus.active[...] = 0

    def kernel(self, ctx):
        return _offered(self, self.sim.plant, "sense", ctx, ("sense", "state", "velocity"))


class PlantActuate(CoreStage):
    name, phase = "plant.actuate", "commit"

    def apply(self, k, bus):
        self.sim.plant.actuate(bus.u)

    def kernel(self, ctx):
        return _offered(self, self.sim.plant, "actuate", ctx, ("actuate",))


class PlantPhysics(CoreStage):
    """``control_divisor`` physics steps with the input held. A batch of MuJoCo variants in
    ``mujoco.batch.Batch`` (the numpy path, or more than one thread) steps natively, called
    from Python between compiled parts."""

    name, phase = "plant.physics", "physics"

    def __init__(self, sim):
        super().__init__(sim)
        self.native = bool(getattr(sim.plant, "native_physics", False))

    def apply(self, k, bus):
        self._stop_warned(k, self.sim.plant.step(self.sim.div))

    def kernel(self, ctx):
        return _offered(self, self.sim.plant, "physics", ctx, ("step",))

    def sync(self):
        self.sim.plant.invalidate()

    def stopped(self, k):
        self._stop_warned(k, self.sim.plant.new_warnings())

    def _stop_warned(self, k, warned):
        """Each running variant with MuJoCo warnings in ``warned`` (per variant) stops at
        step k, naming them."""
        if not any(warned):
            return
        sim = self.sim
        for b, found in enumerate(warned):
            if found and sim.alive[b]:
                sim.stop(b, DivergenceError(sim.t[k], "MuJoCo warning: " + "; ".join(found)))


# --------------------------------------------------------------------------- chains

class _TruthView(NamedTuple):
    what: np.ndarray


@_compile.kernel
def _zero_truth(k, bus, view):
    """The chain's ground truth of step k starts at zero (``view.what``)."""
    view.what[...] = 0.0
    return GO


def _chain_kernels(stage, chain, what, ctx, zero):
    kernels = [Kernel(_zero_truth, _TruthView(zero))] if zero is not None else []
    for element in chain:
        found = _offered(stage, element, what, ctx, ("apply",))
        if found is None:
            return None
        kernels.extend(found if isinstance(found, list) else [found])
    return kernels


def attacked(chain) -> bool:
    """Whether a chain holds an attack (a stage not marked ``realism``): its ground truth
    is logged."""
    return any(not getattr(s, "realism", False) for s in chain)


class SensorChain(CoreStage):
    """``sim.sensor_chain``: each element's ``apply(k, w) -> w``. Every element that is
    not a realism effect is an attack: what it adds is the ``sensor_attack`` ground truth
    (its ``delta`` where it keeps one), and the robots it changes (its ``active`` where it
    keeps one) are labelled. An element's kernel (``kernel("sensor", ctx)``) changes
    ``bus.w`` in place and adds its truth to ``bus.sensor_error`` and ``bus.active``."""

    name, phase = "sensor chain", "prepare"

    def ready(self, k0, k1):
        for element in self.sim.sensor_chain:
            getattr(element, "ready", _nothing)(k0, k1)

    def apply(self, k, bus):
        chain = self.sim.sensor_chain
        if not chain:
            return
        w = np.array(bus.w)
        bus.sensor_error[...] = 0.0
        for element in chain:
            out = element.apply(k, w)
            if not getattr(element, "realism", False):
                delta = getattr(element, "delta", None)
                delta = out - w if delta is None else delta
                active = getattr(element, "active", None)
                active = (delta != 0).any(axis=-1) if active is None else active
                bus.sensor_error[...] += delta
                bus.active[...] |= np.asarray(active, bool) * _SENSOR
            w = out
        bus.w[...] = w

    def kernel(self, ctx):
        chain = self.sim.sensor_chain
        return _chain_kernels(self, chain, "sensor", ctx,
                              ctx.bus.sensor_error if attacked(chain) else None)


class ChannelChain(CoreStage):
    """The followers' broadcasts (their observer states) through ``sim.channel_chain``:
    each element's ``apply(k, s0, s1) -> (s0, s1)``, (B, N, 2) each. An empty chain
    delivers them unchanged (and the law uses its own form). An attack's truth is its
    ``error`` (B, N, 2, 2) where it keeps one. An element's kernel
    (``kernel("channel", ctx)``) changes ``bus.recv0``/``recv1`` in place (they hold the
    sent states when the chain starts) and adds its truth to ``bus.broadcast_error``."""

    name, phase = "channel chain", "prepare"

    def ready(self, k0, k1):
        for element in self.sim.channel_chain:
            getattr(element, "ready", _nothing)(k0, k1)

    def apply(self, k, bus):
        sim = self.sim
        if not sim.channel_chain:
            return
        for g in sim.groups:
            bus.recv0[g.idx], bus.recv1[g.idx] = controller_call(sim, g, "broadcast")
        s0, s1 = np.array(bus.recv0), np.array(bus.recv1)
        bus.broadcast_error[...] = 0.0
        fi = sim.fi
        for element in sim.channel_chain:
            o0, o1 = element.apply(k, s0, s1)
            if not getattr(element, "realism", False):
                error = getattr(element, "error", None)
                if error is None:
                    error = np.stack([o0 - s0, o1 - s1], axis=-1)
                active = getattr(element, "active", None)
                active = (error != 0).any(axis=(-2, -1)) if active is None else active
                bus.broadcast_error[...] += error
                bus.active[:, fi] |= np.asarray(active, bool) * _BROADCAST
            s0, s1 = o0, o1
        bus.recv0[...] = s0
        bus.recv1[...] = s1

    def kernel(self, ctx):
        sim = self.sim
        if not sim.channel_chain:
            return []
        if len(sim.groups) != 1:
            self.why = "the variants' controllers differ"
            return None
        sent = _offered(self, sim.groups[0].controller, "broadcast", ctx, ("broadcast",))
        if sent is None:
            return None
        rest = _chain_kernels(self, sim.channel_chain, "channel", ctx, ctx.bus.broadcast_error)
        return None if rest is None else [sent, *rest]


def _nothing(*args):
    return None


# --------------------------------------------------------------------------- controllers

class _StartView(NamedTuple):
    s0_hat: np.ndarray
    start: np.ndarray
    followers: np.ndarray


@_compile.kernel
def _start_at_sensed(k, bus, view):
    """At k = 0 the estimates of the variants that ask (``view.start``) start at the
    sensed positions."""
    if k != 0:
        return GO
    for b in range(bus.block[0], bus.block[1]):
        if view.start[b]:
            for m in range(view.followers.size):
                for a in range(2):
                    view.s0_hat[b, m, a] = bus.w[b, view.followers[m], a]
    return GO


class Observe(CoreStage):
    """The followers' observers take the sensed positions; only a controller with
    ``needs_true_state`` (the full-state oracle) also gets the true state. A controller's
    compiled ``command`` kernel observes as it commands: this stage's kernel only starts
    the estimates at the sensed positions at k = 0 where asked."""

    name, phase = "observe", "prepare"

    def apply(self, k, bus):
        sim = self.sim
        wf = bus.w[:, sim.fsel]
        for g in sim.groups:
            c = g.controller
            mine = wf[g.idx]
            if k == 0 and g.start_at_sensed.any():
                c.s0_hat = np.where(g.start_at_sensed[:, None, None], mine, c.s0_hat)
            if c.needs_true_state:  # the full-state oracle baseline only
                controller_call(sim, g, "observe", mine,
                                true_state=(bus.s0[:, sim.fsel][g.idx],
                                            bus.s1[:, sim.fsel][g.idx]))
            else:
                controller_call(sim, g, "observe", mine)

    def kernel(self, ctx):
        sim = self.sim
        if len(sim.groups) != 1:
            self.why = "the variants' controllers differ"
            return None
        g = sim.groups[0]
        if _offered(self, g.controller, "command", ctx, ("observe",)) is None:  # arrays settled
            return None
        return Kernel(_start_at_sensed, _StartView(
            g.controller.s0_hat, np.ascontiguousarray(g.start_at_sensed),
            np.asarray(sim.fi, np.int64)), blocks=True)


class Command(CoreStage):
    """mu of the followers from their own observer states, the received in-neighbours'
    states and the leader's broadcast. A controller's ``kernel("command", ctx)`` observes,
    commands (writing ``bus.u_cmd`` at the followers) and logs its telemetry at row k; its
    estimates ``s0_hat``/``s1_hat`` are arrays its kernels change in place (the log stage
    reads them)."""

    name, phase = "controller", "prepare"

    def apply(self, k, bus):
        sim = self.sim
        offsets = sim.offsets(k)
        lead = sim.leader_ref[k]
        rho, rho_dot = sim.rho[k][:, None, None], sim.rho_dot[k][:, None, None]
        off_f = offsets[:, sim.fsel]
        received = (bus.recv0, bus.recv1) if sim.channel_chain else None
        for g in sim.groups:   # read-only views: the tables serve every step and reset
            ref = Reference(leader=readonly(lead[g.idx]), offset=readonly(off_f[g.idx]),
                            rho=readonly(rho[g.idx]), rho_dot=readonly(rho_dot[g.idx]))
            got = None if received is None else (received[0][g.idx], received[1][g.idx])
            bus.u_cmd[g.sel] = arguments.command(controller_call(sim, g, "command", ref, got),
                                                 (g.variants.size, sim.N, 2), sim.variants,
                                                 g.variants)
            log = sim.log.arrays
            for key, value in controller_call(sim, g, "telemetry").items():
                arguments.telemetry(log, key, sim.variants, g.variants)[k][g.sel] = value

    def kernel(self, ctx):
        sim = self.sim
        if len(sim.groups) != 1:
            self.why = "the variants' controllers differ"
            return None
        return _offered(self, sim.groups[0].controller, "command", ctx,
                        ("command", "telemetry"))


def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (what a plug-in is handed of the run's own arrays)."""
    view = a.view()
    view.flags.writeable = False
    return view


class _ObservedView(NamedTuple):
    sees: np.ndarray
    followers: np.ndarray


@_compile.kernel
def _observed_input(k, bus, view):
    """What each follower's observer integrates: the input applied (mu + omega) where it
    sees the attack, its own mu where not."""
    for b in range(bus.block[0], bus.block[1]):
        src = bus.u if view.sees[b] else bus.u_cmd
        for m in range(view.followers.size):
            for a in range(2):
                bus.u_obs[b, m, a] = src[b, view.followers[m], a]
    return GO


class ObservedInput(CoreStage):
    name, phase = "observed input", "after"

    def apply(self, k, bus):
        sim = self.sim
        u_obs = bus.u if sim.all_see else np.where(sim.sees_attack, bus.u, bus.u_cmd)
        bus.u_obs[...] = u_obs[:, sim.fsel]

    def kernel(self, ctx):
        sim = self.sim
        return Kernel(_observed_input, _ObservedView(
            np.ascontiguousarray(sim.sees_attack.reshape(sim.B)),
            np.asarray(sim.fi, np.int64)), blocks=True)


class Advance(CoreStage):
    """The observers and networks integrated over dt with what each observer sees
    (``bus.u_obs``). A controller's ``kernel("advance", ctx)`` updates its state arrays
    in place."""

    name, phase = "controller.advance", "after"

    def apply(self, k, bus):
        sim = self.sim
        for g in sim.groups:
            controller_call(sim, g, "advance", bus.u_obs[g.idx], sim.dt)

    def kernel(self, ctx):
        sim = self.sim
        if len(sim.groups) != 1:
            self.why = "the variants' controllers differ"
            return None
        return _offered(self, sim.groups[0].controller, "advance", ctx, ("advance",))


class Leaders(CoreStage):
    """The leader robots' own tracking of their slots (:mod:`fptfc_mj.controllers.leader`)."""

    name, phase = "leaders", "prepare"

    def apply(self, k, bus):
        sim = self.sim
        target = sim.leader_ref[k][:, None] + sim.offsets(k)[:, sim.lsel]
        bus.u_cmd[:, sim.lsel] = sim.leaders.command(target, bus.w[:, sim.lsel])

    def kernel(self, ctx):
        return _offered(self, self.sim.leaders, "command", ctx, ("command",))


class LeadersAdvance(CoreStage):
    name, phase = "leaders.advance", "after"

    def apply(self, k, bus):
        sim = self.sim
        sim.leaders.advance(bus.u[:, sim.lsel], sim.dt)

    def kernel(self, ctx):
        return _offered(self, self.sim.leaders, "advance", ctx, ("advance",))


# --------------------------------------------------------------------------- attack, limit

class Attacks(CoreStage):
    """omega of the scenario's actuator attacks (or the ``omega`` an environment gives in
    their place: :attr:`override`)."""

    name, phase = "attacks", "commit"
    override: np.ndarray | None = None

    def ready(self, k0, k1):
        getattr(self.sim.actuator_attacks, "ready", _nothing)(k0, k1)

    def apply(self, k, bus):
        if self.override is None:
            omega, active = self.sim.actuator_attacks.omega(k, bus.u_cmd)
        else:
            omega = self.override
            active = (omega != 0).any(axis=-1)
        bus.omega[...] = omega
        bus.active[...] |= np.asarray(active, bool) * _ACTUATOR

    def kernel(self, ctx):
        return _offered(self, self.sim.actuator_attacks, "actuator", ctx, ("omega",))


class _LimitView(NamedTuple):
    limit: np.ndarray
    has_limit: bool


@_compile.kernel
def _limit(k, bus, view):
    """u = u_cmd + omega, within +-limit[b] where the variants have a limit."""
    R = bus.u.shape[1]
    for b in range(bus.block[0], bus.block[1]):
        for r in range(R):
            for a in range(2):
                x = bus.u_cmd[b, r, a] + bus.omega[b, r, a]
                if view.has_limit:
                    x = np.minimum(np.maximum(x, -view.limit[b]), view.limit[b])
                bus.u[b, r, a] = x
    return GO


class Limit(CoreStage):
    name, phase = "limit", "commit"

    def apply(self, k, bus):
        u = bus.u_cmd + bus.omega
        limit = self.sim.limit
        if limit is not None:
            u = np.minimum(np.maximum(u, -limit), limit)
        bus.u[...] = u

    def kernel(self, ctx):
        sim = self.sim
        limit = (np.full(sim.B, np.inf) if sim.limit is None
                 else np.ascontiguousarray(sim.limit.reshape(sim.B)))
        return Kernel(_limit, _LimitView(limit, sim.limit is not None), blocks=True)


# --------------------------------------------------------------------------- log, check

class _LogView(NamedTuple):
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    s1: np.ndarray
    u_cmd: np.ndarray
    attack: np.ndarray
    u_applied: np.ndarray
    attack_active: np.ndarray
    sensor_attack: np.ndarray
    sensor_truth: bool
    broadcast_error: np.ndarray
    rho: np.ndarray
    rho_dot: np.ndarray
    offset: np.ndarray
    leader: np.ndarray
    pos_hat: np.ndarray
    vel_hat: np.ndarray
    s0_hat: np.ndarray
    """(B, N, 2) the follower controller's estimates (its ``s0_hat``, ``s1_hat``)"""
    s1_hat: np.ndarray
    steps: np.ndarray
    tables: tuple


@_compile.kernel
def _log(k, bus, view):
    """Row k of the trajectory from the bus, the tables and the followers' estimates (a
    controller logs its own telemetry with its command)."""
    T = view.tables
    R = bus.w.shape[1]
    fi = T.followers
    view.t[k] = T.t[k]     # shared, but the same value from every block
    lo, hi = bus.block[0], bus.block[1]
    for b in range(lo, hi):
        for r in range(R):
            view.attack_active[k, b, r] = bus.active[b, r]
            for a in range(2):
                view.pos[k, b, r, a] = bus.s0[b, r, a]
                view.vel[k, b, r, a] = bus.vel[b, r, a]
                view.s1[k, b, r, a] = bus.s1[b, r, a]
                view.u_cmd[k, b, r, a] = bus.u_cmd[b, r, a]
                view.attack[k, b, r, a] = bus.omega[b, r, a]
                view.u_applied[k, b, r, a] = bus.u[b, r, a]
                if view.sensor_truth:
                    view.sensor_attack[k, b, r, a] = bus.sensor_error[b, r, a]
    for b in range(lo, hi):
        off = T.offsets[T.offset_of[b], k]
        for r in range(R):
            for a in range(2):
                view.offset[k, b, r, a] = off[r, 0, a]
        for i in range(3):
            for a in range(2):
                view.leader[k, b, i, a] = T.leader[k, b, i, a]
        view.rho[k, b] = T.rho[k, b]
        view.rho_dot[k, b] = T.rho_dot[k, b]
        for m in range(fi.size):
            for a in range(2):
                view.pos_hat[k, b, fi[m], a] = view.s0_hat[b, m, a]
                view.vel_hat[k, b, fi[m], a] = view.s1_hat[b, m, a]
                for n in range(2):
                    view.broadcast_error[k, b, fi[m], a, n] = bus.broadcast_error[b, m, a, n]
        if bus.alive[b]:
            view.steps[b] = k + 1
    return GO


class Log(CoreStage):
    """Row k of every variant (:class:`fptfc_mj.trajectory.TrajectoryLog`)."""

    name, phase = "log", "commit"

    def apply(self, k, bus):
        sim = self.sim
        a = sim.log.arrays
        a["t"][k] = sim.t[k]
        a["pos"][k], a["s1"][k], a["vel"][k] = bus.s0, bus.s1, bus.vel
        a["u_cmd"][k], a["attack"][k], a["u_applied"][k] = bus.u_cmd, bus.omega, bus.u
        a["attack_active"][k] = bus.active
        if attacked(sim.sensor_chain):
            a["sensor_attack"][k] = bus.sensor_error
        a["broadcast_error"][k][:, sim.fsel] = bus.broadcast_error
        for g in sim.groups:
            a["pos_hat"][k][g.sel] = g.controller.s0_hat
            a["vel_hat"][k][g.sel] = g.controller.s1_hat
        a["rho"][k], a["rho_dot"][k] = sim.rho[k], sim.rho_dot[k]
        a["offset"][k] = sim.offsets(k)[:, :, 0]
        a["leader"][k] = sim.leader_ref[k]
        if sim.plant_telemetry is not None:
            for key, value in sim.plant_telemetry().items():
                a[key][k] = value
        sim.log.steps[sim.alive] = k + 1

    def kernel(self, ctx):
        sim = self.sim
        if sim.plant_telemetry is not None and \
                getattr(sim.plant, "logs_telemetry", False) is not True:
            self.why = "the plant's telemetry has no kernel"
            return None
        if len(sim.groups) != 1:
            self.why = "the variants' controllers differ"
            return None
        a, c = ctx.log, sim.groups[0].controller
        return Kernel(_log, _LogView(
            a["t"], a["pos"], a["vel"], a["s1"], a["u_cmd"], a["attack"], a["u_applied"],
            a["attack_active"], a["sensor_attack"], attacked(sim.sensor_chain),
            a["broadcast_error"], a["rho"], a["rho_dot"], a["offset"], a["leader"],
            a["pos_hat"], a["vel_hat"], c.s0_hat, c.s1_hat, ctx.steps, ctx.tables), blocks=True)


ESTIMATES = (("position estimate", "s0_hat"), ("velocity estimate", "s1_hat"),
             ("NN weights beta_1", "beta1"), ("NN weights beta_2", "beta2"))
"""Follower-controller arrays (B, N, ...) the divergence check reads, where the
controller has them."""

_CHECKED = 4
"""Controller arrays the compiled check reads (padded with empty ones)."""


class _CheckView(NamedTuple):
    estimates: tuple


@_compile.reassociating_kernel
def _check(k, bus, view):
    """:meth:`Check.apply`'s fast test: a sum of squares per alive variant over its state,
    readings, input and estimates; a non-finite one (or one whose squares overflow) sends
    step k to the stage methods, which name it. A stopped variant steps on with no input.
    What is tested is only whether the total is finite, so the order of its additions does
    not matter: the kernel lets them be reordered, and the sums over the estimates
    vectorise."""
    for b in range(bus.block[0], bus.block[1]):
        if not bus.alive[b]:
            bus.u[b] = 0.0
            continue
        t0 = t1 = t2 = t3 = 0.0      # four chains: this loop does not vectorise
        for r in range(bus.u.shape[1]):
            for a in range(2):
                t0 += bus.s0[b, r, a] * bus.s0[b, r, a]
                t1 += bus.s1[b, r, a] * bus.s1[b, r, a]
                t2 += bus.w[b, r, a] * bus.w[b, r, a]
                t3 += bus.u[b, r, a] * bus.u[b, r, a]
        t = (t0 + t1) + (t2 + t3)
        for e in view.estimates:
            for i in range(e.shape[1]):
                t += e[b, i] * e[b, i]
        if not np.isfinite(t):
            return RERUN
    return GO


class Check(CoreStage):
    """Divergence, per variant: a non-finite (or overflowing) true state, sensed position,
    follower estimate or network weight, or input stops that variant (named in its error);
    a stopped variant steps on with no input; a step where none is left ends there."""

    name, phase = "check", "commit"

    def apply(self, k, bus):
        sim = self.sim
        bad = self.nonfinite(bus)
        if bad is not None:
            for b, message in enumerate(bad):
                if message is not None and sim.alive[b]:
                    sim.stop(b, DivergenceError(sim.t[k], message))
        if not sim.alive.all():
            if not sim.alive.any():
                return STOP
            bus.u[~sim.alive] = 0.0
        return None

    def kernel(self, ctx):
        sim = self.sim
        if len(sim.groups) != 1:
            self.why = "the variants' controllers differ"
            return None
        c, B = sim.groups[0].controller, sim.B
        arrays = [getattr(c, attr).reshape(B, -1) for _, attr in ESTIMATES if hasattr(c, attr)]
        if len(arrays) > _CHECKED:
            self.why = "more controller arrays than the compiled check reads"
            return None
        arrays += [np.zeros((B, 0))] * (_CHECKED - len(arrays))
        return Kernel(_check, _CheckView(tuple(arrays)), blocks=True)

    def nonfinite(self, bus) -> list[str | None] | None:
        """None when every value the step depends on is finite, else per variant what is
        not and whose (None for the variants that are finite)."""
        sim = self.sim
        estimates = [(what, g, getattr(g.controller, attr)) for g in sim.groups
                     for what, attr in ESTIMATES if hasattr(g.controller, attr)]
        total = 0.0
        for x in (bus.s0, bus.s1, bus.w, bus.u, *(v for _, _, v in estimates)):
            total += np.vdot(x, x)
        if math.isfinite(total):
            return None
        out: list[str | None] = []
        for b in range(sim.B):
            checks = [("true position", bus.s0[b], None),
                      ("true velocity state", bus.s1[b], None),
                      ("sensed position", bus.w[b], None)]
            for what, g, v in estimates:
                row = np.where(g.variants == b)[0]
                if row.size:
                    checks.append((what, v[row[0]], sim.fi))
            checks.append(("control input", bus.u[b], None))
            out.append(_nonfinite_one(checks, sim.scene.names))
        return out


def _nonfinite_one(checks, names) -> str | None:
    total = sum(float(np.vdot(v, v)) for _, v, _ in checks)
    if math.isfinite(total):
        return None
    # causes before effects: states, then estimates, then the input computed from them
    for what, values, rows in checks:
        bad = np.where(~np.isfinite(values).reshape(len(values), -1).all(axis=1))[0]
        if bad.size:
            robots = bad if rows is None else rows[bad]
            return f"non-finite {what} of " + ", ".join(str(names[i]) for i in robots)
    what, values, rows = max(checks, key=lambda c: float(np.abs(c[1]).max()))
    flat = np.abs(values).reshape(len(values), -1).max(axis=1)
    i = int(flat.argmax())
    robot = names[i if rows is None else rows[i]]
    return f"{what} of {robot} reached {flat[i]:.3g} (its square overflows a float)"


def pipeline(sim) -> list[Stage]:
    """The stages of one control step of ``sim``, in order."""
    return [PlantSense(sim), SensorChain(sim), Observe(sim), ChannelChain(sim), Command(sim),
            Leaders(sim), Attacks(sim), Limit(sim), Log(sim), Check(sim), PlantActuate(sim),
            PlantPhysics(sim), ObservedInput(sim), Advance(sim), LeadersAdvance(sim)]
