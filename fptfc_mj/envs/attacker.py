"""The attack agent's environment: it chooses omega for the scenario's attacked robots and
axes each control step, within the scenario's bound; the followers run the scenario's
controller. :class:`AttackerGame` holds the mechanics over B variants of one batched core;
:class:`AttackerEnv` (Gymnasium) is its batch 1, :class:`fptfc_mj.envs.vector.
AttackerVectorEnv` its batch B.

Reward of step k (t_k -> t_{k+1}): ``dt * mean_m |s0_m(t_{k+1}) - s0_leader(t_{k+1}) -
l_m(t_{k+1})|``, the true formation error (m) of the followers' positions against their
slots on the leader reference, averaged over followers and integrated over the step (m s):
an episode's return is the time integral of the mean true formation error.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from fptfc_mj import attacks as attack_lib
from fptfc_mj.envs import core
from fptfc_mj.envs import render as sp_render
from fptfc_mj.envs import spaces as sp
from fptfc_mj.scenario import robot_numbers, signals
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.load import time_grid
from fptfc_mj.scenario.schema import SEED_MAX


class AttackerGame:
    """B variants of one scenario under an attack agent, stepped together."""

    def __init__(self, scenario, *, batch: int = 1, overrides=(), plant: str = "mujoco",
                 threads: int = 1, normalize_actions: bool = False):
        self.scenario = sp.load(scenario, overrides)
        self.batch = sp.positive_int(batch, "num_envs")
        self.threads = sp.positive_int(threads, "threads")
        core.check(self.scenario, plant=plant, threads=self.threads)   # not at the first reset
        self.plant = plant
        self.normalize = sp.flag(normalize_actions, "normalize_actions")
        self.channels = sp.attack_channels(self.scenario)
        self.observation_space, self.omega_space = sp.attacker_spaces(self.scenario,
                                                                       self.channels)
        self.action_space = (sp.normalized(self.omega_space) if self.normalize
                             else self.omega_space)
        sc = self.scenario
        _, followers = robot_numbers(sc)
        self.fi = followers - 1
        self.R = derived(sc).robots
        t = time_grid(sc)
        self.dt = float(derived(sc).dt)
        after = t + self.dt                                      # t_{k+1}, k = 0..K-1
        self.K = t.size
        self.t = t
        self.slots_next = (signals.leader_reference(sc, after)[:, None, 0]
                           + signals.formation_offsets(sc, after)[:, self.fi, 0])  # (K, N, 2)
        self.slots_now = (signals.leader_reference(sc, t[:1])[:, None, 0]
                          + signals.formation_offsets(sc, t[:1])[:, self.fi, 0])
        self.windows = np.stack([self.channels.active(float(x)) for x in t])    # (K, C)
        self._seeds: tuple | None = None
        self._played = None
        self.sim = None
        self._frames = None

    def k(self, what: str = "step") -> int:
        """The index of the next control step; RuntimeError naming ``what`` before the first
        reset."""
        if self.sim is None:
            raise RuntimeError(f"{what} before reset: call reset() first")
        return self.sim.k

    def scenario_actions(self) -> np.ndarray:
        """(K, C) the scenario's own deterministic actuator attacks (sinusoid, bias, ramp)
        as channel actions, m/s^2: played back, they reproduce the scenario's run (made
        once: a step's look-up, not the whole horizon's waveform per step); ValueError
        naming ``scenario_action`` for a random kind."""
        if self._played is None:
            try:
                omega = attack_lib.total_signal(self.scenario.attacks, self.t, self.R)
            except ValueError as e:
                raise ValueError(f"scenario_action: {e} to play back") from None
            self._played = omega[:, self.channels.robot, self.channels.axis]
        return self._played

    def reset(self, seeds: list[int]) -> dict:
        """Every variant at t = 0, variant b with random stages seeded ``seeds[b]``."""
        seeds = tuple(int(s) for s in seeds)
        if self.sim is None or seeds != self._seeds:
            import dataclasses

            variants = [dataclasses.replace(self.scenario, seed=s) for s in seeds]
            self.sim = core.simulation(variants, plant=self.plant, threads=self.threads)
            self._seeds = seeds
        self.sim.reset()
        pos, vel = self.sim.state()
        return self._obs(pos, vel, self.slots_now[0], 0.0)

    def omega(self, action, *, name: str = "action") -> np.ndarray:
        """(B, R, 2) omega, m/s^2, from (B, C) channel actions (the action space's values;
        normalised ones times the bounds): checked (:func:`spaces.check_action`), clipped to
        the bounds, zero outside the channels' windows."""
        ch = self.channels
        space = self.action_space
        batched = sp.box((self.batch, *space.shape), np.broadcast_to(space.low, (
            self.batch, *space.shape)), np.broadcast_to(space.high, (self.batch, *space.shape)))
        a = sp.check_action(action, batched, name=name, labels=ch.labels)
        if self.normalize:
            a = a * ch.bound
        out = np.zeros((self.batch, self.R, 2))
        out[:, ch.robot, ch.axis] = np.where(self.windows[self.sim.k], a, 0.0)  # distinct
        return out

    def step(self, action, *, name: str = "action"):
        """(obs, reward (B,), diverged (B,), at_horizon, info) after one control step.

        Raises:
            RuntimeError: before the first :meth:`reset`.
            ValueError: a wrong action (:meth:`omega`), nothing stepped.
        """
        k = self.k()
        omega = self.omega(action, name=name)
        self.sim.prepare()
        self.sim.commit(omega=omega)
        pos, vel = self.sim.state()
        diverged = core.diverged(self.sim)
        b0 = pos[:, self.fi] - self.slots_next[k]                                 # (B, N, 2)
        reward = self.dt * np.sqrt(np.einsum("bni,bni->bn", b0, b0)).mean(axis=1)
        if diverged.any() or not np.isfinite(reward).all():
            reward = np.where(diverged | ~np.isfinite(reward), 0.0, reward)
        obs = self._obs(pos, vel, self.slots_next[k], self.t[k] + self.dt, b0)
        return obs, reward, diverged, self.sim.k >= self.K, {"omega": omega}

    def _obs(self, pos, vel, slots, t: float, b0=None) -> dict:
        obs = {"pos": pos, "vel": vel,
               "formation_error": pos[:, self.fi] - slots if b0 is None else b0,
               "time": np.full((pos.shape[0], 1), t)}
        space = self.observation_space
        if not all(((v >= space[k].low) & (v <= space[k].high)).all() for k, v in obs.items()):
            obs = sp.clamp(obs, space)                       # a diverged step: in the space
        return obs

    def frames(self) -> sp_render.Frames:
        """The ``rgb_array`` painter of this game's scene."""
        if self._frames is None:
            self._frames = sp_render.Frames(self.scenario, self.sim.scene)
        return self._frames

    def frame(self, b: int) -> np.ndarray:
        """(H, W, 3) uint8: variant ``b`` as the MP4 would draw it now."""
        a = self.sim.arrays()
        pos, _ = self.sim.state()
        return self.frames().frame(a if self.batch == 1 else sp_render.variant(a, b), pos[b])


class AttackerEnv(gymnasium.Env):
    """An attack agent against the scenario's formation (Gymnasium ``Env``).

    Action: Box (C,), omega on each attacked (robot, axis) channel (``channels.labels``),
    m/s^2, within +-bound (``attacks[i].bound``, default the attack's |amplitude|); with
    ``normalize_actions=True`` a float32 Box in [-1, 1], omega = action x bound. Values
    beyond the bounds are clipped; a NaN, a wrong shape (a scalar or a transposed array
    included) or non-numbers are a ValueError naming ``action``. Applied only inside the
    attack's [start, stop) window; it replaces the scenario's own waveform.
    Observation: Dict ``pos`` (R, 2) m, ``vel`` (R, 2) m/s (true states), ``formation_error``
    (N, 2) m, ``time`` (1,) s (see :data:`fptfc_mj.envs.spaces.UNITS`; finite bounds, see
    :mod:`fptfc_mj.envs.spaces`).
    Reward: the true formation error, module docstring. The episode ends at the horizon
    (``truncated``) or when the core reports divergence (``terminated``, reward 0); a step
    after that, or before the first reset, is a RuntimeError.

    ``reset(seed=s)`` seeds every random stage of the scenario with ``s``: the same seed and
    actions give the same episode bit for bit. Without a seed the first episode uses the
    scenario's ``seed``, later ones draw from the env's generator.

    ``render_mode``: ``rgb_array`` (the MP4's frame of the run so far, the scenario's
    ``video`` settings) or ``human`` (the desktop viewer); ``metadata["render_fps"]`` is
    the control rate (:mod:`fptfc_mj.envs.render`).
    """

    metadata = {"render_modes": list(sp_render.RENDER_MODES), "render_fps": 1000.0}

    def __init__(self, scenario, *, overrides=(), plant: str = "mujoco",
                 normalize_actions: bool = False, render_mode: str | None = None):
        self.render_mode = sp_render.check_mode(render_mode)
        self.game = AttackerGame(scenario, overrides=overrides, plant=plant,
                                 normalize_actions=normalize_actions)
        sp_render.check_camera(self.game.scenario, plant, self.render_mode)
        self.metadata = {**type(self).metadata, "render_fps": sp_render.fps(self.game.scenario)}
        self.observation_space = self.game.observation_space
        self.action_space = self.game.action_space
        self.channels = self.game.channels
        self._seeded = False
        self._ended: str | None = "reset"
        self._window = None

    def reset(self, *, seed: int | None = None, options=None):
        if seed is None and not self._seeded:
            seed = self.game.scenario.seed      # the first episode, and the generator's seed
        if seed is not None:
            seed = sp.seed(seed, "seed")        # a Python int (Gymnasium refuses numpy's)
        super().reset(seed=seed)
        if seed is not None:
            stage_seed, self._seeded = seed, True
        else:
            stage_seed = int(self.np_random.integers(SEED_MAX))
        obs = self.game.reset([stage_seed])
        self._ended = None
        if self.render_mode == "human":
            self.render()
        return _first(obs), {"seed": stage_seed}

    def step(self, action):
        if self._ended is not None:
            raise RuntimeError("step before reset: call reset() first" if self._ended ==
                               "reset" else f"step after the episode ended ({self._ended}): "
                               "call reset()")
        a = sp.check_action(action, self.action_space, labels=self.channels.labels)
        obs, reward, diverged, end, info = self.game.step(a[None])
        err = self.game.sim.errors[0]
        terminated, truncated = bool(diverged[0]), bool(end and not diverged[0])
        if terminated or truncated:
            self._ended = "terminated: diverged" if terminated else "truncated at the horizon"
        if self.render_mode == "human":
            self.render()
        return (_first(obs), float(reward[0]), terminated, truncated,
                {"omega": info["omega"][0], "error": err})

    def render(self):
        """``rgb_array``: (H, W, 3) uint8 frame; ``human``: draws the window, None."""
        if self.render_mode is None or self.game.sim is None:
            return None
        if self.render_mode == "rgb_array":
            return self.game.frame(0)
        self._window = sp_render.window(self._window, self.game.sim, self.game.scenario)
        self._window.show()
        return None

    def close(self):
        self._window = sp_render.close(self._window)

    def scenario_action(self) -> np.ndarray:
        """(C,) the scenario's own attack at this step (the paper's sinusoid on paper.yaml),
        in the action space's units (normalised with ``normalize_actions``)."""
        if self._ended not in (None, "reset"):
            raise RuntimeError(f"scenario_action after the episode ended ({self._ended}): "
                               "call reset()")
        a = self.game.scenario_actions()[min(self.game.k("scenario_action"),
                                                self.game.K - 1)].copy()
        return a / np.where(self.channels.bound > 0, self.channels.bound, 1.0) \
            if self.game.normalize else a

    @property
    def simulation(self):
        """The stepping core under the env (read its ``arrays()`` for the trajectory)."""
        return self.game.sim


def _first(obs: dict) -> dict:
    return {k: v[0] for k, v in obs.items()}
