"""Many variants of one compiled scene stepped together with ``mujoco.batch.Batch``.

:class:`BatchPlant` is :class:`fptfc_mj.sim.plant.MujocoPlant` with a leading batch axis:
inputs and outputs are (batch, R, 2). The batch is persistent and each step ends at
``mjSTAGE_VEL``, so the position sensors read before the next step belong to the state the
control is computed for — the same split as the single plant's mj_step1 / mj_step2, and the
same numbers (see ``tests/test_batch.py``). Each variant carries its own nonlinearity
coefficients.
"""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np

from fptfc_mj.method.dynamics import drift
from fptfc_mj.sim.model import Scene
from fptfc_mj.sim.plant import Indices

_WARNINGS = [mujoco.mjtWarning(i).name for i in range(mujoco.mjtWarning.mjNWARNING.value)]


class BatchPlant:
    """``batch`` copies of the robots of ``scene``.

    Args:
        scene: the compiled scene every variant shares.
        c1, c2: (batch, 6) coefficients of r_{m,1}, r_{m,2} per variant.
        followers: (R,) bool, which robots carry the nonlinearity.
        threads: MuJoCo threads stepping the batch.
    """

    def __init__(self, scene: Scene, c1: np.ndarray, c2: np.ndarray, followers: np.ndarray,
                 *, threads: int = 1):
        self.model = scene.model
        c1, c2 = np.atleast_2d(c1), np.atleast_2d(c2)
        self.batch = c1.shape[0]
        self.sim = mujoco.batch.Batch(self.model, self.batch, nthread=threads, persistent=True)
        self.ix = Indices.of(scene)
        self._c1 = c1.T[:, :, None, None]                  # (6, batch, 1, 1)
        self._c2 = c2.T[:, :, None, None]
        self._fmask = np.asarray(followers, bool)[:, None].astype(float)
        self._qpos = self.sim.bind("qpos")
        self._qvel = self.sim.bind("qvel")
        self._act = self.sim.bind("act")
        self._ctrl = self.sim.bind("ctrl")
        self._sensordata = self.sim.bind("sensordata")
        self._seen = np.zeros((self.batch, len(_WARNINGS)), np.int64)
        self.timestep = float(self.model.opt.timestep)

    def reset(self) -> None:
        """Every variant at the keyframe ``initial`` with zero velocity states."""
        self.sim.reset(keyframe=self.model.key("initial").id)
        self._seen[:] = self.sim.warning[:, :, 1]

    def set_velocity_state(self, robots: np.ndarray, v: np.ndarray) -> None:
        """Velocity state s1 and joint velocity of ``robots`` to ``v`` (batch, len, 2)."""
        ix = self.ix
        self._act[:, ix.act_cmd[robots]] = v
        self._act[:, ix.act_bias2[robots]] = 0.0
        self._qvel[:, ix.dofs[robots]] = v
        self.sim.forward()

    def sense(self) -> np.ndarray:
        """(batch, R, 2) positions from the ``position`` sensors at the current state."""
        return self._sensordata[:, self.ix.sensor]

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True (s0, s1), each (batch, R, 2)."""
        act = self._act
        return self._qpos[:, self.ix.qpos], act[:, self.ix.act_cmd] + act[:, self.ix.act_bias2]

    def actuate(self, u: np.ndarray) -> None:
        """Write the input (batch, R, 2) to ``cmd`` and the nonlinearities to the biases."""
        self._ctrl[:, self.ix.cmd] = u
        self._write_biases()

    def _write_biases(self) -> None:
        s0, s1 = self.state()
        self._ctrl[:, self.ix.bias1] = self._fmask * drift(s0, s1, self._c1)
        self._ctrl[:, self.ix.bias2] = self._fmask * drift(s0, s1, self._c2)

    def step(self, substeps: int = 1, *, ids: np.ndarray | None = None) -> list[list[str]]:
        """Advance ``substeps`` physics steps with ``cmd`` held; per variant, the names of
        the MuJoCo warnings raised. ``ids``: the variants to step (None: all)."""
        vel = mujoco.mjtStage.mjSTAGE_VEL
        self.sim.step(ids, stage=vel)
        for _ in range(substeps - 1):
            self._write_biases()
            self.sim.step(ids, stage=vel)
        counts = self.sim.warning[:, :, 1]
        new = counts > self._seen
        self._seen[:] = counts
        return [[_WARNINGS[i] for i in np.where(row)[0]] for row in new]
