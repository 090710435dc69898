"""The contracts the stepping core drives: a plant and a follower controller.

Every array carries a leading batch axis: ``B`` variants stepped together (a single run is
``B = 1``), ``R`` robots, ``N`` followers, 2 planar axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Plant(Protocol):
    """Robots that take the acceleration-channel input and report positions.

    Attributes:
        scene: the compiled scene (``names`` (R,), ``roles`` (R,) 0 leader / 1 follower,
            ``xml`` the MJCF as simulated, ``model`` its ``mujoco.MjModel``); a plant that
            is not MuJoCo still names its robots through a scene (the ODE plant uses the
            slide robots' scene so that a video can show it).
        batch: B.
        timestep: the physics step, s.
    """

    scene: object
    batch: int
    timestep: float

    def reset(self) -> None:
        """Every variant at its initial state (the scene's keyframe ``initial``)."""

    def set_velocity_state(self, robots: np.ndarray, v: np.ndarray) -> None:
        """Velocity state s1 of ``robots`` (indices into R) to ``v`` (B, len(robots), 2)."""

    def sense(self) -> np.ndarray:
        """(B, R, 2) position-sensor readings at the current state, m."""

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True (s0, s1), each (B, R, 2): position, m, and velocity state, m/s."""

    def velocity(self) -> np.ndarray:
        """(B, R, 2) the robots' physical velocity (the rate of their sensed position),
        m/s; it differs from the velocity state s1 where the plant has the paper's drift
        r1 in its position channel (4.1)."""

    def actuate(self, u: np.ndarray) -> None:
        """Hold the acceleration-channel input ``u`` (B, R, 2), m/s^2 (mu + omega: what the
        actuator command channel carries after any attack), until the next call."""

    def step(self, substeps: int = 1) -> list[list[str]]:
        """Advance ``substeps`` physics steps with the input held. Per variant, the
        warnings raised (each a one-line description naming the robot and joint where
        known); a non-empty list stops that variant as diverged."""


@runtime_checkable
class FollowerController(Protocol):
    """A formation controller for the N followers of B variants.

    The core calls, each control step: :meth:`observe`, :meth:`broadcast` (when the network
    has stages), :meth:`command`, then :meth:`advance` after the attack and the plant step.
    Estimates are exposed as ``s0_hat`` and ``s1_hat`` (B, N, 2), logged as ``pos_hat`` /
    ``vel_hat``. A controller that sets ``needs_true_state`` (an oracle) has ``observe``
    called as ``observe(w, true_state=(s0, s1))``; nobody else sees the true state.
    """

    needs_true_state: bool
    s0_hat: np.ndarray
    s1_hat: np.ndarray

    def reset(self, batch: int) -> None:
        """Initial internal state for ``batch`` variants."""

    def observe(self, w: np.ndarray) -> None:
        """Take the followers' sensed positions ``w`` (B, N, 2) at t_k."""

    def broadcast(self) -> tuple[np.ndarray, np.ndarray]:
        """The states sent to out-neighbours, each (B, N, 2)."""

    def command(self, ref, received=None) -> np.ndarray:
        """mu (B, N, 2) at t_k; ``ref`` a :class:`fptfc_mj.controllers.base.Reference`;
        ``received`` None (the broadcasts delivered unchanged) or the delivered pair."""

    def telemetry(self) -> dict[str, np.ndarray]:
        """Values to log, keyed by trajectory array name (see fptfc_mj.trajectory)."""

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        """Integrate internal states over [t_k, t_k + dt) driven by ``u_observer``."""


PlantFactory = "Callable[[Sequence[Scenario], Scene | None], Plant]"
"""A registered plant is called as ``factory(variants, scene, threads=1)``: the B scenarios
(sharing robots and physics), a scene built before (or None: the plant builds its own)."""

__all__ = ["FollowerController", "Plant", "PlantFactory", "Sequence"]
