"""The ideal plant: the paper's (4.1) for the followers and (4.2) for the leaders, integrated
in numpy with explicit Euler (:func:`fptfc_mj.method.dynamics.euler_step`).

It has the methods of :class:`fptfc_mj.sim.plant.MujocoPlant`, so the step loop, the
controllers and the outputs cannot tell the two apart: the same physics step, the same
zero-order hold of the input over ``substeps`` steps (the nonlinearities re-evaluated every
physics step, as the MuJoCo plant rewrites its bias actuators), the sensed position being
the state at the start of the step.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.method.dynamics import euler_step

_NO_DRIFT = np.zeros(6)


class OdePlant:
    """R robots as (R, 2) position and velocity states.

    Args:
        initial_position: (R, 2) initial positions, m; initial velocity states are 0.
        timestep: physics step, s.
        c1, c2: (6,) coefficients of r_{m,1} and r_{m,2} (method.dynamics.TERMS order).
        followers: (R,) bool, which robots follow (4.1); the others are leaders, (4.2): a
            double integrator ds0/dt = s1, ds1/dt = u.
    """

    def __init__(self, initial_position: np.ndarray, timestep: float, c1: np.ndarray,
                 c2: np.ndarray, followers: np.ndarray):
        self._x0 = np.array(initial_position, float)
        self.timestep = float(timestep)
        self._c1, self._c2 = np.asarray(c1, float), np.asarray(c2, float)
        self._fol = np.asarray(followers, bool)
        self._lead = ~self._fol
        self.time = 0.0
        self.reset()

    def reset(self) -> None:
        """Initial positions, zero velocity states, zero input, time 0."""
        self.s0 = self._x0.copy()
        self.s1 = np.zeros_like(self._x0)
        self.u = np.zeros_like(self._x0)
        self.time = 0.0

    def set_velocity_state(self, robots: np.ndarray, v: np.ndarray) -> None:
        """Set the velocity state s1 of ``robots`` (indices) to ``v`` (len(robots), 2)."""
        self.s1[robots] = v

    def sense(self) -> np.ndarray:
        """(R, 2) positions at the current state (a copy)."""
        return self.s0.copy()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True (s0, s1), each (R, 2)."""
        return self.s0, self.s1

    def actuate(self, u: np.ndarray) -> None:
        """Hold the acceleration-channel input ``u`` (R, 2), m/s^2, until the next call."""
        self.u = np.array(u, float)

    def step(self, substeps: int = 1) -> list[str]:
        """Advance ``substeps`` Euler steps of (4.1)/(4.2) with the input held; no warnings."""
        f, ld, dt = self._fol, self._lead, self.timestep
        for _ in range(substeps):
            s0, s1 = self.s0.copy(), self.s1.copy()
            s0[f], s1[f] = euler_step(self.s0[f], self.s1[f], self.u[f], dt, self._c1,
                                      self._c2)
            s0[ld], s1[ld] = euler_step(self.s0[ld], self.s1[ld], self.u[ld], dt, _NO_DRIFT,
                                        _NO_DRIFT)
            self.s0, self.s1 = s0, s1
            self.time += dt
        return []
