"""The attack agent over B variants in one batched core (Gymnasium ``VectorEnv``).

Sub-environment b is :class:`fptfc_mj.envs.AttackerEnv` of the same scenario with its random
stages seeded ``seed + b``; the vector env equals B single envs fed the same actions. All
variants share the horizon, so they end together and the next ``step`` resets the batch
(``AutoresetMode.NEXT_STEP``: that step returns the first observations, reward 0). A variant
that diverges earlier is ``terminated`` once, then held (reward 0, its last observation,
neither flag) until the batch ends: the batched core resets all variants together. A step's
info holds ``omega`` (B, R, 2) and ``error`` (B,), each variant's as the single env's info
(what diverged, or None).
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fptfc_mj.envs import render as sp_render
from fptfc_mj.envs import spaces as sp
from fptfc_mj.envs.attacker import AttackerGame
from fptfc_mj.scenario.schema import SEED_MAX


class AttackerVectorEnv(VectorEnv):
    """``num_envs`` attack agents, one batched core. Spaces: those of AttackerEnv, batched
    (``normalize_actions`` as there); actions of shape (num_envs, C), checked as the single
    env's; ``threads``: MuJoCo threads stepping the batch. ``render_mode``: ``rgb_array``
    (a tuple of every variant's frame) or ``human`` (variant 0 in the desktop viewer, drawn
    at every reset and step)."""

    metadata = {"render_modes": list(sp_render.RENDER_MODES), "render_fps": 1000.0,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, scenario, *, num_envs: int = 1, overrides=(), plant: str = "mujoco",
                 threads: int = 1, normalize_actions: bool = False,
                 render_mode: str | None = None):
        self.render_mode = sp_render.check_mode(render_mode)
        self.game = AttackerGame(scenario, batch=num_envs, overrides=overrides, plant=plant,
                                 threads=threads, normalize_actions=normalize_actions)
        sp_render.check_camera(self.game.scenario, plant, self.render_mode)
        self.metadata = {**type(self).metadata, "render_fps": sp_render.fps(self.game.scenario)}
        self.num_envs = self.game.batch
        num_envs = self.num_envs
        self._window = None
        self.single_observation_space = self.game.observation_space
        self.single_action_space = self.game.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.channels = self.game.channels
        self._seeded = False
        self._reset_next = False
        self._ended = np.zeros(num_envs, bool)
        self._last = None

    def reset(self, *, seed: int | list[int] | None = None, options=None):
        if seed is None and not self._seeded:
            seed = self.game.scenario.seed      # the first episode, and the generator's seed
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds (one per "
                                 f"sub-environment), got {len(seed)}")
            seeds = [sp.seed(s, f"seed[{b}]") for b, s in enumerate(seed)]
        elif seed is not None:
            seeds = [sp.seed(seed, "seed") + b for b in range(self.num_envs)]
            sp.seed(seeds[-1], f"seed + {self.num_envs - 1}")
        super().reset(seed=seeds[0] if seed is not None else None)   # a Python int
        if isinstance(seed, (list, tuple)):
            self.np_random = np.random.default_rng(seeds)     # later episodes: from all
        if seed is not None:
            self._seeded = True
        else:
            seeds = [int(s) for s in self.np_random.integers(SEED_MAX, size=self.num_envs)]
        obs = self.game.reset(seeds)
        self._reset_next = False
        self._ended[:] = False
        self._last = obs
        if self.render_mode == "human":
            self.render()
        return obs, {"seed": np.array(seeds)}

    def scenario_action(self) -> np.ndarray:
        """(B, C) the scenario's own attack at this step, for every variant."""
        k = min(self.game.k("scenario_action"), self.game.K - 1)
        a = self.game.scenario_actions()[k]
        if self.game.normalize:
            bound = self.channels.bound
            a = a / np.where(bound > 0, bound, 1.0)
        return np.tile(a, (self.num_envs, 1))

    def render(self):
        """``rgb_array``: a tuple of (H, W, 3) uint8 frames, one per variant; ``human``:
        variant 0 in the window, None."""
        if self.render_mode is None or self.game.sim is None:
            return None
        if self.render_mode == "rgb_array":
            return tuple(self.game.frame(b) for b in range(self.num_envs))
        self._window = sp_render.window(self._window, self.game.sim, self.game.scenario)
        self._window.show()
        return None

    def close_extras(self, **kwargs):
        self._window = sp_render.close(self._window)

    def step(self, actions):
        B = self.num_envs
        self.game.k()                           # RuntimeError before the first reset
        if self._reset_next:
            obs, info = self.reset()
            zeros = np.zeros(B, bool)
            return obs, np.zeros(B), zeros, zeros.copy(), info
        obs, reward, diverged, end, info = self.game.step(actions, name="actions")
        newly = diverged & ~self._ended
        held = self._ended
        reward = np.where(held, 0.0, reward)
        obs = {k: np.where(held.reshape((B,) + (1,) * (v.ndim - 1)), self._last[k], v)
               for k, v in obs.items()}
        terminated = newly
        truncated = np.full(B, bool(end)) & ~diverged
        self._ended = self._ended | diverged
        self._last = obs
        self._reset_next = bool(end) or bool(self._ended.all())
        error = np.empty(B, object)
        error[:] = self.game.sim.errors
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, {**info, "error": error}
