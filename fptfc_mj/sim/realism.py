"""Physical effects beyond the paper's ideal plant (the scenario's ``realism`` section).

Two kinds:

- effects of the robot and its surroundings, built into the MJCF (:func:`scene_options`):
  robot-robot collisions, floor contact with friction and gravity, the drive's ctrlrange and
  force limits, the velocity servo's finite bandwidth, and a plant whose mass and floor
  friction differ from what the drive assumes;
- effects on the information path, stage objects of the stepping core over B variants:
  position-sensor noise and bias (``sensor_chain``: ``apply(k, w) -> w``, w (B, R, 2)),
  communication delay and packet loss of the neighbours' broadcast states
  (``channel_chain``: ``apply(k, s0, s1) -> (s0, s1)``, each (B, N, 2)).

Control at a lower rate than physics is ``physics.control_divisor`` (the loop holds the
input over the divisor's physics steps; the observer integrates over the control period).
Every random stage draws from its own stream of the scenario's seed. See docs/realism.md.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fptfc_mj.draws import Blocks
from fptfc_mj.errors import ScenarioError
from fptfc_mj.method import _compile
from fptfc_mj.scenario.derived import derived, plant_friction, plant_mass
from fptfc_mj.scenario.schema import Scenario
from fptfc_mj.sim.model import Contact
from fptfc_mj.stage import CHUNK, GO, Kernel

#: solref time constant of the floor contact, s (2.5 physics steps at 2 ms; a hard floor).
FLOOR_TIMECONST = 0.005
#: the realism keys only the MuJoCo plant can realise.
MUJOCO_ONLY = ("collisions", "floor", "servo", "mismatch")
#: stream numbers of the random stages (each draws from SeedSequence([seed, stream])).
STREAM_SENSOR, STREAM_LOSS = 1, 2


# --------------------------------------------------------------------------- MJCF side


def servo_gain(sc: Scenario) -> float:
    """kv of the velocity servo, N s/m: robots.mass x realism.servo.bandwidth (the drive is
    tuned for the mass it assumes), else physics.servo_gain (the ideal's stiff servo)."""
    if sc.realism.servo is not None:
        return sc.robots.mass * sc.realism.servo.bandwidth
    return sc.physics.servo_gain


def friction_force(sc: Scenario) -> float:
    """The Coulomb friction force the drive assumes and feeds forward, N: assumed friction
    coefficient x assumed mass x gravity; 0 without a floor."""
    fl = sc.realism.floor
    if fl is None:
        return 0.0
    return fl.sliding_friction * sc.robots.mass * fl.gravity


def scene_options(sc: Scenario) -> dict:
    """Keyword arguments of :func:`fptfc_mj.sim.model.build` for the scenario; with no
    realism effect they are the ideal plant's (build's defaults)."""
    r = sc.realism
    col, fl, lim = r.collisions, r.floor, r.actuator_limits
    opts: dict = {"servo_gain": servo_gain(sc), "mass": plant_mass(sc)}
    if col is not None:
        opts["robot_contact"] = Contact((col.timeconst, col.dampratio), col.friction)
    if fl is not None:
        opts["floor_contact"] = Contact((FLOOR_TIMECONST, 1.0), plant_friction(sc),
                                        fl.torsional_friction)
        opts["gravity"] = fl.gravity
        opts["friction_compensation"] = friction_force(sc) > 0.0
    if lim is not None:
        opts["accel_limit"] = lim.acceleration
        opts["speed_limit"] = lim.speed
        opts["force_limit"] = lim.force
    return opts


def check_plant(sc: Scenario, plant: str) -> None:
    """ScenarioError naming the first realism key the chosen plant cannot realise."""
    if plant == "mujoco":
        return
    for key in MUJOCO_ONLY:
        if getattr(sc.realism, key) is not None:
            raise ScenarioError(f"realism.{key}", f"is a physical effect of the MuJoCo plant; "
                                f"the {plant} plant cannot realise it (use --plant mujoco)")
    lim = sc.realism.actuator_limits
    for key in ("speed", "force"):
        if lim is not None and getattr(lim, key) is not None:
            raise ScenarioError(f"realism.actuator_limits.{key}", f"is a limit of the MuJoCo "
                                f"plant's drive; the {plant} plant cannot realise it (use "
                                "--plant mujoco, or set it to null)")


# --------------------------------------------------------------------------- sensor chain
# Every stage works on B variants at once: positions (B, R, 2), broadcasts (B, N, 2); each
# variant keeps its own parameters and its own random stream, so variant b of a batch draws
# exactly what a run of that scenario alone draws.


class SensorError:
    """Position-sensor error: w = s0 + bias + noise, noise ~ N(0, std^2) per robot and axis,
    drawn once per control sample from each variant's stream (a block of
    :data:`~fptfc_mj.stage.CHUNK` samples at a time, :class:`~fptfc_mj.draws.Blocks`: the
    numbers a per-sample draw gives).

    Args:
        std: (B,) noise standard deviations, m (0: no draw).
        bias: (B, 2) biases per axis, m.
        rngs: B generators (None where a variant has no sensor section).
        robots: R, the robots sensed.
    """

    realism = True  # an effect of the world, not an attack: no ground truth logged

    def __init__(self, std, bias, rngs, robots: int):
        self.std = np.asarray(std, float)
        self.bias = np.asarray(bias, float)[:, None, :]
        self.rngs = list(rngs)
        self._noisy = [b for b, s in enumerate(self.std) if s]
        B = self.std.size
        self.noise = Blocks([(B, robots, 2)], [float], self._draw)

    def _draw(self, k0, k1):
        z = np.zeros((k1 - k0,) + self.noise.shapes[0])
        for b in self._noisy:
            z[:, b] = self.rngs[b].standard_normal((k1 - k0,) + z.shape[2:])
        return (z,)

    def ready(self, k0: int, k1: int) -> None:
        self.noise.ready(k0, k1)

    def apply(self, k: int, w: np.ndarray) -> np.ndarray:
        (z,) = self.noise.row(k)
        out = w + self.bias
        for b in self._noisy:
            out[b] += self.std[b] * z[b]
        return out

    def kernel(self, what: str, ctx):
        """The sensor chain's kernel (:mod:`fptfc_mj.stage`): :meth:`apply` on ``bus.w``."""
        (z,) = self.noise.rows(ctx.k0, ctx.k1)
        noisy = np.zeros(self.std.size, bool)
        noisy[self._noisy] = True
        return Kernel(_sensor_error, SensorErrorView(
            z, ctx.k0, np.ascontiguousarray(self.bias[:, 0]), self.std, noisy))


class SensorErrorView(NamedTuple):
    noise: np.ndarray
    """(k1 - k0, B, R, 2) standard normal draws of steps k0 .. k1-1"""
    k0: int
    bias: np.ndarray
    """(B, 2)"""
    std: np.ndarray
    """(B,)"""
    noisy: np.ndarray
    """(B,) bool: the variants that draw"""


@_compile.kernel
def _sensor_error(k, bus, view):
    """:meth:`SensorError.apply` on ``bus.w`` in place (the same operations)."""
    z = view.noise[k - view.k0]
    w = bus.w
    for b in range(w.shape[0]):
        for r in range(w.shape[1]):
            for a in range(2):
                x = w[b, r, a] + view.bias[b, a]
                if view.noisy[b]:
                    x = x + view.std[b] * z[b, r, a]
                w[b, r, a] = x
    return GO


def sensor_chain(variants) -> list:
    """The sensor stages the variants ask for (none when no variant has a sensor section)."""
    sections = [v.realism.sensor for v in variants]
    if all(s is None for s in sections):
        return []
    std = [0.0 if s is None else s.noise_std for s in sections]
    bias = [(0.0, 0.0) if s is None else s.bias for s in sections]
    rngs = [None if s is None else stream(v, STREAM_SENSOR) for v, s in zip(variants, sections)]
    return [SensorError(std, bias, rngs, derived(variants[0]).robots)]


# --------------------------------------------------------------------------- channel chain
# The channel stages keep their state keyed by the step (slot k of a ring written, slot
# k - n read): a step run twice (a compiled attempt, then the stages' apply) reads and
# writes the same slots.


class ChannelDelay:
    """Deliver at control step k the states broadcast at step k - steps[b] (at k < steps,
    the first broadcast: nothing older exists).

    Args:
        steps: (B,) latencies in control steps.
        followers: N, the followers broadcasting.
    """

    realism = True  # an effect of the world, not an attack: no ground truth logged

    def __init__(self, steps, followers: int):
        self.steps = np.asarray(steps, np.int64)
        slots, B = int(self.steps.max()) + 1, self.steps.size
        self._ring = np.zeros((2, slots, B, followers, 2))   # [s0 or s1, slot k % slots]
        self._rows = np.arange(B)

    def apply(self, k: int, s0: np.ndarray, s1: np.ndarray):
        ring = self._ring
        slots = ring.shape[1]
        ring[0, k % slots], ring[1, k % slots] = s0, s1
        src = (k - np.minimum(self.steps, k)) % slots
        return ring[0, src, self._rows], ring[1, src, self._rows]

    def kernel(self, what: str, ctx):
        """The channel chain's kernel: :meth:`apply` on ``bus.recv0``/``recv1``."""
        return Kernel(_channel_delay, ChannelDelayView(self.steps, self._ring))


class ChannelDelayView(NamedTuple):
    steps: np.ndarray
    """(B,) int64"""
    ring: np.ndarray
    """(2, slots, B, N, 2) the broadcasts of the last ``slots`` steps"""


@_compile.kernel
def _channel_delay(k, bus, view):
    ring = view.ring
    slots = ring.shape[1]
    now = k % slots
    r0, r1 = bus.recv0, bus.recv1
    for b in range(r0.shape[0]):
        for m in range(r0.shape[1]):
            for a in range(2):
                ring[0, now, b, m, a] = r0[b, m, a]
                ring[1, now, b, m, a] = r1[b, m, a]
    for b in range(r0.shape[0]):
        src = (k - min(view.steps[b], k)) % slots
        for m in range(r0.shape[1]):
            for a in range(2):
                r0[b, m, a] = ring[0, src, b, m, a]
                r1[b, m, a] = ring[1, src, b, m, a]
    return GO


class PacketLoss:
    """Each follower's broadcast is lost with probability ``p[b]`` per control step; its
    receivers keep the last state they got. Loss is per sender (one broadcast packet heard
    by every out-neighbour or by none): the law's ``received`` form takes one state per
    sender. The first broadcast (k = 0) always arrives and draws nothing; every later step
    draws one number per sender from the variant's stream (a block at a time).

    Args:
        p: (B,) loss probabilities.
        rngs: B generators (None where a variant loses nothing).
        followers: N, the followers broadcasting.
    """

    realism = True  # an effect of the world, not an attack: no ground truth logged

    def __init__(self, p, rngs, followers: int):
        self.p = np.asarray(p, float)
        self.rngs = list(rngs)
        self._lossy = [b for b, r in enumerate(self.rngs) if r is not None]
        B = self.p.size
        self.losses = Blocks([(B, followers)], [bool], self._draw)
        self._held = np.zeros((2, 2, B, followers, 2))   # [slot k % 2, s0 or s1]
        self._counted = 0            # losses in the blocks no longer kept
        self._upto = np.zeros(1, np.int64)               # one past the last step applied

    def _draw(self, k0, k1):
        lost = np.zeros((k1 - k0,) + self.losses.shapes[0], bool)
        first = max(k0, 1)
        for b in self._lossy:
            lost[first - k0:, b] = self.rngs[b].random((k1 - first, lost.shape[2])) < self.p[b]
        dropped = self.losses.blocks.get(k0 // CHUNK - Blocks.KEPT)
        if dropped is not None:
            self._counted += int(dropped[0].sum())
        return (lost,)

    @property
    def lost(self) -> int:
        """Broadcasts lost so far."""
        upto = int(self._upto[0])
        total = self._counted
        for j, (lost,) in self.losses.blocks.items():
            total += int(lost[:max(0, min(CHUNK, upto - j * CHUNK))].sum())
        return total

    def ready(self, k0: int, k1: int) -> None:
        self.losses.ready(k0, k1)

    def apply(self, k: int, s0: np.ndarray, s1: np.ndarray):
        self._upto[0] = max(self._upto[0], k + 1)
        held = self._held
        if k == 0:
            held[0, 0], held[0, 1] = s0, s1
            return np.array(s0), np.array(s1)
        (lost,) = self.losses.row(k)
        keep, prev = lost[..., None], held[(k - 1) % 2]
        out = np.where(keep, prev[0], s0), np.where(keep, prev[1], s1)
        held[k % 2, 0], held[k % 2, 1] = out
        return out

    def kernel(self, what: str, ctx):
        """The channel chain's kernel: :meth:`apply` on ``bus.recv0``/``recv1``."""
        (lost,) = self.losses.rows(ctx.k0, ctx.k1)
        return Kernel(_packet_loss, PacketLossView(lost, ctx.k0, self._held, self._upto))


class PacketLossView(NamedTuple):
    lost: np.ndarray
    """(k1 - k0, B, N) bool: the broadcasts lost at steps k0 .. k1-1"""
    k0: int
    held: np.ndarray
    """(2, 2, B, N, 2) what was delivered at the last two steps (slot k % 2)"""
    upto: np.ndarray
    """(1,) int64: one past the last step applied"""


@_compile.kernel
def _packet_loss(k, bus, view):
    view.upto[0] = max(view.upto[0], k + 1)
    r0, r1 = bus.recv0, bus.recv1
    now, prev = k % 2, (k - 1) % 2
    for b in range(r0.shape[0]):
        for m in range(r0.shape[1]):
            lost = k > 0 and view.lost[k - view.k0, b, m]
            for a in range(2):
                if lost:
                    r0[b, m, a] = view.held[prev, 0, b, m, a]
                    r1[b, m, a] = view.held[prev, 1, b, m, a]
                view.held[now, 0, b, m, a] = r0[b, m, a]
                view.held[now, 1, b, m, a] = r1[b, m, a]
    return GO


def delay_steps(sc: Scenario) -> int:
    """realism.delay.latency in control steps (cross_check made it a whole number), at most
    the run's: a longer delay delivers the first broadcast throughout, as that many does, and
    the states are buffered per step."""
    d = sc.realism.delay
    if d is None:
        return 0
    facts = derived(sc)
    return min(int(round(d.latency / facts.dt)), facts.K)


def channel_chain(variants) -> list:
    """The channel stages the variants ask for (possibly none): delay, then loss."""
    chain: list = []
    followers = derived(variants[0]).followers.size
    if any(v.realism.delay is not None for v in variants):
        chain.append(ChannelDelay([delay_steps(v) for v in variants], followers))
    if any(v.realism.packet_loss is not None for v in variants):
        losses = [v.realism.packet_loss for v in variants]
        chain.append(PacketLoss([0.0 if x is None else x.probability for x in losses],
                                [None if x is None else stream(v, STREAM_LOSS)
                                 for v, x in zip(variants, losses)], followers))
    return chain


def stream(sc: Scenario, number: int) -> np.random.Generator:
    """The random stream ``number`` of the scenario's seed."""
    return np.random.default_rng([sc.seed, number])
