"""Attacks: false data injected at one named place of the step loop.

The paper's attack (Sec. 3.1, Eq. (3.1)) is omega_m(t) added to the acceleration channel of
follower m. This module generalises it. Each scenario ``attacks[i]`` entry is scheduled per
robot, per axis and per time window [start, stop), and acts at one ``target``:

- ``actuator``: omega added to the ``cmd`` ctrl in the loop's ``attack`` stage
  (:class:`ActuatorStage`); ground truth: the trajectory's ``attack`` array.
- ``sensor``: added to the position-sensor reading w in the ``sensor_chain``
  (:class:`SensorStage`, spoofing); ground truth: ``sensor_attack``.
- ``broadcast``: applied to the observer state (s0_hat, s1_hat) a follower sends its
  out-neighbours, in the ``channel_chain`` (:class:`ChannelStage`: corrupted, delayed or
  dropped); ground truth: ``broadcast_error`` (delivered minus sent).

Kinds: the waveforms sinusoid, bias (a step), ramp (a stress test: unbounded, it breaks the
paper's bounded-attack assumption), Gaussian noise and Bernoulli on/off deception; replay
(record a window of the true signal, play it back later in its place); and, on broadcasts
only, delay and drop. Every random kind draws from its own seeded generator.

All stages work on batched arrays: (batch, robots, 2) for actuator and sensor, (batch,
followers, 2) for broadcasts; ``batch`` indexes the variants of a sweep that step together.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from fptfc_mj.method import _compile
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.schema import ATTACK_KINDS, AXES, Attack
from fptfc_mj.stage import Kernel

#: bits of the trajectory's ``attack_active`` labels
ACTIVE_BITS = {"actuator": 1, "sensor": 2, "broadcast": 4}


from fptfc_mj.scenario.waveforms import (  # noqa: E402,F401  (their home: waveforms)
    ActuatorAttack,
    Bias,
    Ramp,
    Sinusoid,
    from_scenario,
    total_signal,
)

# --------------------------------------------------------------------------- scheduling


class Injection:
    """One scheduled attack of one variant: what it adds to the clean signal at step k.

    Args:
        spec: the scenario's attack entry.
        rows: indices into the signal's robot axis (robots for actuator and sensor,
            followers for broadcasts), one per attacked robot.
        dt: control step, s (t_k = k dt).
        seed: seed of the random kinds (a SeedSequence entropy).
    """

    def __init__(self, spec: Attack, rows: np.ndarray, dt: float, seed):
        self.spec = spec
        self.rows = np.asarray(rows, int)
        self.cols = np.array([AXES.index(a) for a in spec.axes], int)
        self.dt = dt
        self.rng = np.random.default_rng(seed)
        self.wave = from_scenario(spec) if spec.kind in ("sinusoid", "bias", "ramp") else None
        self.plugin = None
        if spec.kind not in ATTACK_KINDS:  # a registered kind: its factory makes the model
            from fptfc_mj import registry

            self.plugin = registry.attacks.make(spec.kind, spec, self.rows, dt, self.rng)
        self.period = max(1, int(round(spec.period / dt))) if spec.period > 0 else 1
        self.delay_steps = int(round(spec.delay / dt))
        self.on = False
        self.recorded: list[np.ndarray] = []
        self.k_start = None
        self.idx = (self.rows[:, None], self.cols[None, :])

    def active(self, t: float) -> bool:
        return self.spec.start <= t < self.spec.stop

    def record(self, t: float, clean: np.ndarray) -> None:
        """Replay: keep the clean signal (rows, axes) inside the recording window."""
        s = self.spec
        if s.kind == "replay" and s.record_start <= t < s.record_stop:
            self.recorded.append(clean[self.idx].copy())

    def wave_values(self, t):
        """A waveform kind's value at t (a time or an array of times): the one evaluation
        that :meth:`delta` and :meth:`ActuatorStage.table` share."""
        return self.wave.waveform(np.asarray(t, float))

    def delta(self, k: int, t: float, clean: np.ndarray) -> np.ndarray:
        """(rows, axes) value to add to ``clean[rows, axes]`` at step k (inside the window).

        ``clean``: (robots or followers, 2) the signal of this variant before this attack.
        """
        s, shape = self.spec, (self.rows.size, self.cols.size)
        if self.k_start is None:
            self.k_start = k
        if self.wave is not None:
            return np.full(shape, float(self.wave_values(t)))
        if self.plugin is not None:
            out = np.asarray(self.plugin.delta(k, t, clean), float)
            if out.shape != shape:
                raise ValueError(f"attack kind {s.kind!r} returned shape {out.shape}; expected "
                                 f"{shape} (attacked rows x axes)")
            return out
        if s.kind == "noise":
            return self.rng.normal(0.0, s.amplitude, size=shape)
        if s.kind == "bernoulli":
            if (k - self.k_start) % self.period == 0:
                self.on = bool(self.rng.random() < s.probability)
            return np.full(shape, s.amplitude if self.on else 0.0)
        if s.kind == "replay":
            if not self.recorded:
                return np.zeros(shape)
            played = self.recorded[(k - self.k_start) % len(self.recorded)]
            return played - clean[self.idx]
        raise ValueError(f"attack kind {s.kind!r} is not an additive injection")


def _seed(sc, index: int, attack: Attack):
    return attack.seed if attack.seed is not None else [sc.seed, index]


def schedule(scenarios: Sequence, target: str, dt: float) -> list[list[Injection]]:
    """Per variant, the :class:`Injection` objects of its attacks on ``target``."""
    out = []
    for sc in scenarios:
        followers = list(derived(sc).followers + 1)
        inj = []
        for i, attack in enumerate(sc.attacks):
            if attack.target != target:
                continue
            if target == "broadcast":
                rows = [followers.index(n) for n in attack.robots]
            else:
                rows = [n - 1 for n in attack.robots]
            inj.append(Injection(attack, np.array(rows), dt, _seed(sc, i, attack)))
        out.append(inj)
    return out


def _flag(active: np.ndarray, b: int, rows: np.ndarray) -> None:
    active[b, rows] = True


class ActuatorStage:
    """The loop's ``attack`` stage: omega (batch, R, 2) for the commands mu of step k."""

    def __init__(self, scenarios: Sequence, dt: float):
        self.per_variant = schedule(scenarios, "actuator", dt)
        self.dt = dt
        self.any = any(self.per_variant)

    def omega(self, k: int, u_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(omega (batch, R, 2), active (batch, R) bool) at step k."""
        t = k * self.dt
        omega = np.zeros_like(u_cmd)
        active = np.zeros(u_cmd.shape[:2], bool)
        if not self.any:
            return omega, active
        for b, injections in enumerate(self.per_variant):
            for inj in injections:
                inj.record(t, u_cmd[b])
                if inj.active(t):
                    omega[b][inj.idx] += inj.delta(k, t, u_cmd[b])
                    _flag(active, b, inj.rows)
        return omega, active

    def tabled(self) -> bool:
        """Whether every injection is a waveform kind (no random stream, no recording, no
        registered kind): omega is then a function of time alone (:meth:`table`)."""
        return all(inj.wave is not None for v in self.per_variant for inj in v)

    def table(self, k0: int, k1: int, robots: int) -> tuple[np.ndarray, np.ndarray]:
        """(omega (k1 - k0, batch, R, 2), active (k1 - k0, batch, R)) of steps k0 .. k1-1 at
        once, as :meth:`omega` gives them step by step (waveform kinds only: :meth:`tabled`);
        the fused step reads its rows."""
        t = np.arange(k0, k1) * self.dt
        omega = np.zeros((t.size, len(self.per_variant), robots, 2))
        active = np.zeros((t.size, len(self.per_variant), robots), bool)
        for b, injections in enumerate(self.per_variant):
            for inj in injections:
                on = (inj.spec.start <= t) & (t < inj.spec.stop)
                if not on.any():
                    continue
                mine = omega[:, b]
                mine[:, inj.rows[:, None], inj.cols[None, :]] += np.where(
                    on, inj.wave_values(t), 0.0)[:, None, None]
                active[:, b, inj.rows] |= on[:, None]
        return omega, active


    def kernel(self, what: str, ctx):
        """The stage kernel (:mod:`fptfc_mj.stage`): the rows of :meth:`table` for the
        steps ``ctx.k0`` .. ``ctx.k1 - 1``; a reason where an injection is not a
        waveform."""
        if not self.tabled():
            kinds = sorted({inj.spec.kind for v in self.per_variant for inj in v
                            if inj.wave is None})
            return f"actuator attacks of kind {', '.join(kinds)} have no table"
        omega, active = self.table(ctx.k0, ctx.k1, ctx.bus.u.shape[1])
        return Kernel(_actuator_stage, TableView(omega, active, ctx.k0,
                                                 np.uint8(ACTIVE_BITS["actuator"])))


class TableView(NamedTuple):
    omega: np.ndarray
    """(k1 - k0, B, R, 2)"""
    active: np.ndarray
    """(k1 - k0, B, R) bool"""
    k0: int
    bit: np.uint8


@_compile.kernel
def _actuator_stage(k, bus, view):
    """Row k of the attack table: ``bus.omega`` and the actuator label."""
    row = k - view.k0
    bus.omega[...] = view.omega[row]
    for b in range(bus.active.shape[0]):
        for r in range(bus.active.shape[1]):
            if view.active[row, b, r]:
                bus.active[b, r] |= view.bit
    return 0


class SensorStage:
    """A ``sensor_chain`` stage: spoofed position readings. After :meth:`apply`, ``delta``
    (batch, R, 2) holds what was added and ``active`` (batch, R) where an attack was on."""

    def __init__(self, scenarios: Sequence, dt: float):
        self.per_variant = schedule(scenarios, "sensor", dt)
        self.dt = dt

    def apply(self, k: int, w: np.ndarray) -> np.ndarray:
        t = k * self.dt
        self.delta = np.zeros_like(w)
        self.active = np.zeros(w.shape[:2], bool)
        for b, injections in enumerate(self.per_variant):
            for inj in injections:
                inj.record(t, w[b])
                if inj.active(t):
                    self.delta[b][inj.idx] += inj.delta(k, t, w[b] + self.delta[b])
                    _flag(self.active, b, inj.rows)
        return w + self.delta


class ChannelStage:
    """A ``channel_chain`` stage: what the network delivers of each follower's broadcast.

    Waveform kinds corrupt the chosen state (``state``: position or velocity); ``delay``
    delivers the state of ``delay`` s earlier (the first broadcast before that exists);
    ``drop`` loses the broadcast with probability ``probability`` each step, and the
    neighbours hold the last state they received. After :meth:`apply`, ``error``
    (batch, N, 2, 2) is delivered minus sent ([..., 0] position, [..., 1] velocity state)
    and ``active`` (batch, N) marks the attacked senders.
    """

    def __init__(self, scenarios: Sequence, dt: float):
        self.per_variant = schedule(scenarios, "broadcast", dt)
        self.dt = dt
        delays = [inj.delay_steps for v in self.per_variant for inj in v
                  if inj.spec.kind == "delay"]
        self.history: deque | None = deque(maxlen=max(delays) + 1) if delays else None
        self.held: np.ndarray | None = None

    def apply(self, k: int, s0: np.ndarray, s1: np.ndarray):
        t = k * self.dt
        sent = np.stack([s0, s1], axis=-1)                       # (batch, N, 2, 2)
        if self.history is not None:
            self.history.append(sent.copy())
        out = sent.copy()
        self.active = np.zeros(s0.shape[:2], bool)
        for b, injections in enumerate(self.per_variant):
            for inj in injections:
                if not inj.active(t):
                    continue
                _flag(self.active, b, inj.rows)
                rows, cols = inj.rows[:, None], inj.cols[None, :]
                kind = inj.spec.kind
                if kind == "delay":
                    back = min(inj.delay_steps, len(self.history) - 1)
                    out[b, rows, cols] = self.history[-1 - back][b, rows, cols]
                elif kind == "drop":
                    lost = inj.rng.random() < inj.spec.probability
                    if lost and self.held is not None:
                        out[b, rows, cols] = self.held[b, rows, cols]
                else:
                    which = 0 if inj.spec.state == "position" else 1
                    clean = out[b, :, :, which]
                    out[b, rows, cols, which] += inj.delta(k, t, clean)
        self.held = out
        self.error = out - sent
        return out[..., 0], out[..., 1]


def stages(scenarios: Sequence, dt: float):
    """(actuator stage, sensor stages, channel stages) for the variants ``scenarios``;
    the chains are empty where no variant attacks that target."""
    targets = {a.target for sc in scenarios for a in sc.attacks}
    sensor = [SensorStage(scenarios, dt)] if "sensor" in targets else []
    channel = [ChannelStage(scenarios, dt)] if "broadcast" in targets else []
    return ActuatorStage(scenarios, dt), sensor, channel
