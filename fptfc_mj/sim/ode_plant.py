"""The ideal plant: the paper's (4.1) for the followers and (4.2) for the leaders, integrated
in numpy with explicit Euler (:func:`fptfc_mj.method.dynamics.euler_step`), for B variants.

It has the methods of :class:`fptfc_mj.sim.plant.MujocoPlant` (the Plant protocol), so the
core, the controllers and the outputs cannot tell the two apart: the same physics step, the
same zero-order hold of the input over ``substeps`` steps (the nonlinearities re-evaluated
every physics step, as the MuJoCo plant rewrites its bias actuators), the sensed position
being the state at the start of the step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fptfc_mj.method.dynamics import drift, euler_step
from fptfc_mj.sim.plant import drift_coefficients

_NO_DRIFT = np.zeros(6)


class OdePlant:
    """R robots of B variants as (B, R, 2) position and velocity states.

    Args:
        variants: the B scenarios (sharing robots and physics); their ``nonlinearity``
            gives r_{m,1}, r_{m,2}.
        scene: the slide robots' scene; it names the robots (and lets a video show the
            trajectory); nothing of it is stepped.
    """

    def __init__(self, variants: Sequence, scene):
        sc = variants[0]
        self.scene = scene
        self.batch = B = len(variants)
        self._x0 = np.broadcast_to(np.array(sc.robots.initial_position, float),
                                   (B, len(scene.names), 2)).copy()
        self.timestep = float(sc.physics.timestep)
        self._c1, self._c2 = drift_coefficients(variants)
        self._fol = np.asarray(scene.roles == 1)
        self._lead = ~self._fol
        self.reset()

    def reset(self) -> None:
        """Initial positions, zero velocity states, zero input, time 0."""
        self.s0 = self._x0.copy()
        self.s1 = np.zeros_like(self._x0)
        self.u = np.zeros_like(self._x0)
        self.time = 0.0

    def set_velocity_state(self, robots: np.ndarray, v: np.ndarray) -> None:
        """Set the velocity state s1 of ``robots`` (indices) to ``v`` (B, len(robots), 2)."""
        self.s1[:, robots] = v

    def sense(self) -> np.ndarray:
        """(B, R, 2) positions at the current state (a copy)."""
        return self.s0.copy()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True (s0, s1), each (B, R, 2)."""
        return self.s0, self.s1

    def velocity(self) -> np.ndarray:
        """(B, R, 2) the position's rate ds0/dt of (4.1), m/s: s1 + r1(s) for followers,
        s1 for leaders (4.2)."""
        v = self.s1.copy()
        f = self._fol
        v[:, f] = self.s1[:, f] + drift(self.s0[:, f], self.s1[:, f], self._c1)
        return v

    def actuate(self, u: np.ndarray) -> None:
        """Hold the acceleration-channel input ``u`` (B, R, 2), m/s^2, until the next call."""
        self.u = np.array(u, float)

    def step(self, substeps: int = 1) -> list[list[str]]:
        """Advance ``substeps`` Euler steps of (4.1)/(4.2) with the input held; no warnings."""
        f, ld, dt = self._fol, self._lead, self.timestep
        for _ in range(substeps):
            s0, s1 = self.s0.copy(), self.s1.copy()
            s0[:, f], s1[:, f] = euler_step(self.s0[:, f], self.s1[:, f], self.u[:, f], dt,
                                            self._c1, self._c2)
            s0[:, ld], s1[:, ld] = euler_step(self.s0[:, ld], self.s1[:, ld], self.u[:, ld],
                                              dt, _NO_DRIFT, _NO_DRIFT)
            self.s0, self.s1 = s0, s1
            self.time += dt
        return [[] for _ in range(self.batch)]


def make(variants: Sequence, scene=None, *, threads: int = 1) -> OdePlant:
    """The ideal plant (``--plant ode``) of ``variants``; ``threads`` is unused."""
    from fptfc_mj.sim import realism
    from fptfc_mj.sim.model import build_scene

    for v in variants:
        realism.check_plant(v, "ode")
    return OdePlant(variants, scene if scene is not None else build_scene(variants[0]))
