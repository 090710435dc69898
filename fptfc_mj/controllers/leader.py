"""The leader robots' own tracking loop: feed-forward of the reference acceleration with a
PD correction on the sensed position and the robot's own commanded velocity (4.2)."""

from __future__ import annotations

import numpy as np


class LeaderTracker:
    """u = a_ref + kp (p_ref - p) + kd (v_ref - v_cmd), v_cmd the integral of u.

    The integral v_cmd is the leader robot's own velocity command (its velocity state in the
    plant, with no nonlinearity), so the leader reads no joint velocity.
    """

    def __init__(self, kp, kd, count: int, v0: np.ndarray):
        """``kp``, ``kd``: gains, scalars or (batch, 1, 1); ``v0``: (batch, count, 2) or
        (count, 2) initial velocity commands."""
        self.kp, self.kd = kp, kd
        v0 = np.asarray(v0, float)
        self.v0 = v0.reshape(v0.shape[:-2] + (count, 2))
        self.v_cmd = self.v0.copy()

    def reset(self) -> None:
        self.v_cmd = self.v0.copy()

    def command(self, ref: np.ndarray, p: np.ndarray) -> np.ndarray:
        """ref: (..., L, 3, 2) the leaders' targets (position, velocity, acceleration);
        p: (..., L, 2) their sensed positions."""
        return (ref[..., 2, :] + self.kp * (ref[..., 0, :] - p)
                + self.kd * (ref[..., 1, :] - self.v_cmd))

    def advance(self, u: np.ndarray, dt: float) -> None:
        self.v_cmd = self.v_cmd + dt * u
