"""False-data-injection attacks on the actuator channel (Sec. 3.1, Eq. (3.1)).

An attack is a small object with one method, :meth:`ActuatorAttack.signal`, giving the
injected omega for every robot and axis over a time grid. The step loop adds it to the
acceleration channel's ``ctrl`` in its ``attack`` stage; the ground truth is logged as the
``attack`` array of the trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fptfc_mj.scenario.schema import AXES, Attack


@dataclass(frozen=True)
class ActuatorAttack:
    """omega_m(t) of (3.1) on a set of robots and axes within a time window [start, stop)."""

    robots: tuple[int, ...]
    axes: tuple[str, ...]
    start: float
    stop: float

    def waveform(self, t: np.ndarray) -> np.ndarray:
        """zeta(t) of (3.1) inside the window, shape of ``t``."""
        raise NotImplementedError

    def signal(self, t: np.ndarray, robot_count: int) -> np.ndarray:
        """(K, R, 2) injected omega; zero off the window, robots and axes."""
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, robot_count, 2))
        active = (t >= self.start) & (t < self.stop)
        wave = np.where(active, self.waveform(t), 0.0)
        for number in self.robots:
            for axis in self.axes:
                out[:, number - 1, AXES.index(axis)] = wave
        return out


@dataclass(frozen=True)
class Sinusoid(ActuatorAttack):
    """a sin(w t + p): the paper's Sec. 5 attack is a = 0.5, w = 2 rad/s on [5 s, 10 s)."""

    amplitude: float
    frequency: float
    phase: float

    def waveform(self, t: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(self.frequency * t + self.phase)


@dataclass(frozen=True)
class Bias(ActuatorAttack):
    """A constant bias a: the step-type persistent attack of the paper's Fig. 16."""

    amplitude: float

    def waveform(self, t: np.ndarray) -> np.ndarray:
        return np.full_like(t, self.amplitude)


def from_scenario(attack: Attack) -> ActuatorAttack:
    """The attack object a scenario's ``attacks[i]`` entry describes."""
    common = dict(robots=attack.robots, axes=attack.axes, start=attack.start, stop=attack.stop)
    if attack.kind == "sinusoid":
        return Sinusoid(**common, amplitude=attack.amplitude, frequency=attack.frequency,
                        phase=attack.phase)
    if attack.kind == "bias":
        return Bias(**common, amplitude=attack.amplitude)
    raise ValueError(f"unknown attack kind {attack.kind!r}")


def total_signal(attacks: tuple[Attack, ...], t: np.ndarray, robot_count: int) -> np.ndarray:
    """(K, R, 2) sum of every attack's omega."""
    out = np.zeros((np.size(t), robot_count, 2))
    for attack in attacks:
        out += from_scenario(attack).signal(t, robot_count)
    return out
