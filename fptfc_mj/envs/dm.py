"""dm_env adapters of the environments, their specs made from the same spaces.

:func:`to_dm_env` wraps a Gymnasium env (:class:`fptfc_mj.envs.AttackerEnv`) or a PettingZoo
parallel env (:class:`fptfc_mj.envs.FormationEnv`, observations, actions and rewards keyed by
agent). The dm_env contract: ``step`` on a fresh environment or after a LAST step resets;
the discount is 0 when the episode terminated (divergence) and 1 otherwise, truncation at
the horizon included.
"""

from __future__ import annotations

import dm_env
import numpy as np
from dm_env import specs
from gymnasium import spaces


def spec_of(space: spaces.Space, name: str = ""):
    """The dm_env spec of a Gymnasium space (Box, Discrete, Dict)."""
    if isinstance(space, spaces.Dict):
        return {k: spec_of(s, k) for k, s in space.spaces.items()}
    if isinstance(space, spaces.Discrete):
        return specs.DiscreteArray(int(space.n), dtype=space.dtype, name=name)
    if isinstance(space, spaces.Box):
        if np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high)):
            return specs.BoundedArray(space.shape, space.dtype, space.low, space.high,
                                      name=name)
        return specs.Array(space.shape, space.dtype, name=name)
    raise TypeError(f"no dm_env spec for {type(space).__name__}")


def to_dm_env(env) -> dm_env.Environment:
    """``env`` as a ``dm_env.Environment``: Gymnasium envs and PettingZoo parallel envs
    (TypeError naming ``env`` for anything else, a vector env or an AEC env included)."""
    from gymnasium.vector import VectorEnv
    from pettingzoo import AECEnv

    other = ("a Gymnasium vector env (wrap its single env)" if isinstance(env, VectorEnv)
             else "a PettingZoo AEC env (wrap its parallel env)" if isinstance(env, AECEnv)
             else None)
    if other is None and hasattr(env, "possible_agents"):
        return _ParallelAdapter(env)
    if other is not None or not all(hasattr(env, a) for a in (
            "observation_space", "action_space", "reset", "step")):
        raise TypeError(f"env: expected a Gymnasium Env or a PettingZoo ParallelEnv, got "
                        f"{other or type(env).__name__}")
    return _GymAdapter(env)


class _Adapter(dm_env.Environment):
    """reset / step bookkeeping; subclasses turn one env step into a TimeStep."""

    def __init__(self, env, obs_spec, act_spec):
        self.env = env
        self._obs_spec, self._act_spec = obs_spec, act_spec
        self._needs_reset = True

    def reset(self) -> dm_env.TimeStep:
        obs, _ = self.env.reset()
        self._needs_reset = False
        return dm_env.restart(obs)

    def step(self, action) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        obs, reward, term, trunc, _ = self.env.step(action)
        step = self._timestep(obs, reward, term, trunc)
        self._needs_reset = step.last()
        return step

    def observation_spec(self):
        return self._obs_spec

    def action_spec(self):
        return self._act_spec


class _GymAdapter(_Adapter):
    def __init__(self, env):
        super().__init__(env, spec_of(env.observation_space), spec_of(env.action_space,
                                                                       "action"))

    @staticmethod
    def _timestep(obs, reward, terminated, truncated) -> dm_env.TimeStep:
        if terminated:
            return dm_env.termination(reward, obs)
        return dm_env.truncation(reward, obs) if truncated else dm_env.transition(reward, obs)

    def reward_spec(self):
        return specs.Array((), np.float64, name="reward")


class _ParallelAdapter(_Adapter):
    def __init__(self, env):
        self.agents = list(env.possible_agents)
        super().__init__(env, {a: spec_of(env.observation_space(a)) for a in self.agents},
                         {a: spec_of(env.action_space(a), a) for a in self.agents})

    def _timestep(self, obs, rewards, term, trunc) -> dm_env.TimeStep:
        rewards = {a: np.float64(rewards[a]) for a in self.agents}
        terminated, ended = any(term.values()), any(term.values()) or any(trunc.values())
        discount = {a: np.float64(0.0 if terminated else 1.0) for a in self.agents}
        kind = dm_env.StepType.LAST if ended else dm_env.StepType.MID
        return dm_env.TimeStep(kind, rewards, discount, obs)

    def reward_spec(self):
        return {a: specs.Array((), np.float64, name=a) for a in self.agents}

    def discount_spec(self):
        return {a: specs.BoundedArray((), np.float64, 0.0, 1.0, name=a) for a in self.agents}
