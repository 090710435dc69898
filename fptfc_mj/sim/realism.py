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

import numpy as np

from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.derived import derived, plant_friction, plant_mass
from fptfc_mj.scenario.schema import Scenario
from fptfc_mj.sim.model import Contact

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
    drawn once per control sample from each variant's stream.

    Args:
        std: (B,) noise standard deviations, m (0: no draw).
        bias: (B, 2) biases per axis, m.
        rngs: B generators (None where a variant has no sensor section).
    """

    realism = True  # an effect of the world, not an attack: no ground truth logged

    def __init__(self, std, bias, rngs):
        self.std = np.asarray(std, float)
        self.bias = np.asarray(bias, float)[:, None, :]
        self.rngs = list(rngs)
        self._noisy = [b for b, s in enumerate(self.std) if s]

    def apply(self, k: int, w: np.ndarray) -> np.ndarray:
        out = w + self.bias
        for b in self._noisy:
            out[b] += self.std[b] * self.rngs[b].standard_normal(w.shape[1:])
        return out


def sensor_chain(variants) -> list:
    """The sensor stages the variants ask for (none when no variant has a sensor section)."""
    sections = [v.realism.sensor for v in variants]
    if all(s is None for s in sections):
        return []
    std = [0.0 if s is None else s.noise_std for s in sections]
    bias = [(0.0, 0.0) if s is None else s.bias for s in sections]
    rngs = [None if s is None else stream(v, STREAM_SENSOR) for v, s in zip(variants, sections)]
    return [SensorError(std, bias, rngs)]


# --------------------------------------------------------------------------- channel chain


class ChannelDelay:
    """Deliver at control step k the states broadcast at step k - steps[b] (at k < steps,
    the first broadcast: nothing older exists)."""

    realism = True  # an effect of the world, not an attack: no ground truth logged

    def __init__(self, steps):
        self.steps = np.asarray(steps, int)
        self._history: list[tuple[np.ndarray, np.ndarray]] = []
        self._rows = np.arange(self.steps.size)

    def apply(self, k: int, s0: np.ndarray, s1: np.ndarray):
        self._history.append((np.array(s0), np.array(s1)))
        if len(self._history) > int(self.steps.max()) + 1:
            self._history.pop(0)
        back = np.minimum(self.steps, len(self._history) - 1)
        if (back == back[0]).all():
            return self._history[-1 - int(back[0])]
        old = [self._history[-1 - int(n)] for n in back]
        return (np.stack([h[0][b] for b, h in enumerate(old)]),
                np.stack([h[1][b] for b, h in enumerate(old)]))


class PacketLoss:
    """Each follower's broadcast is lost with probability ``p[b]`` per control step; its
    receivers keep the last state they got. Loss is per sender (one broadcast packet heard
    by every out-neighbour or by none): the law's ``received`` form takes one state per
    sender. The first broadcast always arrives."""

    realism = True  # an effect of the world, not an attack: no ground truth logged

    def __init__(self, p, rngs):
        self.p = np.asarray(p, float)
        self.rngs = list(rngs)
        self._lossy = [b for b, r in enumerate(self.rngs) if r is not None]
        self._held: tuple[np.ndarray, np.ndarray] | None = None
        self.lost = 0

    def apply(self, k: int, s0: np.ndarray, s1: np.ndarray):
        if self._held is None:
            self._held = (np.array(s0), np.array(s1))
            return self._held
        lost = np.zeros(s0.shape[:-1], bool)                       # (B, N)
        for b in self._lossy:
            lost[b] = self.rngs[b].random(s0.shape[1:-1]) < self.p[b]
        self.lost += int(lost.sum())
        keep = lost[..., None]
        self._held = (np.where(keep, self._held[0], s0), np.where(keep, self._held[1], s1))
        return self._held


def delay_steps(sc: Scenario) -> int:
    """realism.delay.latency in control steps (cross_check made it a whole number)."""
    d = sc.realism.delay
    if d is None:
        return 0
    return int(round(d.latency / derived(sc).dt))


def channel_chain(variants) -> list:
    """The channel stages the variants ask for (possibly none): delay, then loss."""
    chain: list = []
    if any(v.realism.delay is not None for v in variants):
        chain.append(ChannelDelay([delay_steps(v) for v in variants]))
    if any(v.realism.packet_loss is not None for v in variants):
        losses = [v.realism.packet_loss for v in variants]
        chain.append(PacketLoss([0.0 if x is None else x.probability for x in losses],
                                [None if x is None else stream(v, STREAM_LOSS)
                                 for v, x in zip(variants, losses)]))
    return chain


def stream(sc: Scenario, number: int) -> np.random.Generator:
    """The random stream ``number`` of the scenario's seed."""
    return np.random.default_rng([sc.seed, number])
