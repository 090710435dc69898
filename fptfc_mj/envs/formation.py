"""Learning followers: one PettingZoo agent per follower of the scenario's formation.

Each agent observes only what a follower may (its sensed position, its own observer state,
the broadcasts of its in-neighbours over the graph of :mod:`fptfc_mj.method.graph`, the
leader's broadcast, its and its in-neighbours' formation offsets, rho(t)); its action is its
mu, m/s^2. The scenario's controller keeps running beside the agents: its observers make the
broadcasts, and its command is the reference policy (:meth:`FormationEnv.reference_action`).
Every agent taking the reference action reproduces the core's own run exactly.

Reward of agent m for step k: ``-dt * |e_{m,0}(t_{k+1})|``, its true position consensus error
(4.17) (m) from the true positions, integrated over the step (m s).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from fptfc_mj.envs import core
from fptfc_mj.envs import render as sp_render
from fptfc_mj.envs import spaces as sp
from fptfc_mj.method import control
from fptfc_mj.scenario import robot_numbers, signals
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.load import time_grid


class FormationEnv(ParallelEnv):
    """Followers as agents (PettingZoo ``ParallelEnv``); names are the scene's robot names,
    ``follower_<robot number>``.

    Observation of an agent: Dict (:data:`fptfc_mj.envs.spaces.UNITS`) ``sensed`` (2,),
    ``estimate`` (2, 2), ``offset`` (3, 2), ``leader`` (3, 2), ``rho`` (2,), and, for a
    follower with in-neighbours, ``neighbours`` (n_in, 2, 2) and ``neighbour_offset``
    (n_in, 3, 2); finite bounds (:mod:`fptfc_mj.envs.spaces`). Action: Box (2,), mu, m/s^2,
    unbounded as in the paper (a NaN or an infinity is a ValueError naming the agent); with
    ``normalize_actions=True`` a float32 Box in [-1, 1], mu = action x ``action_bound``
    (m/s^2; default the scenario's ``controller.limit``), values beyond it clipped.
    ``state()``: every robot's true position and velocity state and t, flattened
    (``state_space``). The scenario's attacks apply as written.
    The episode ends at the horizon (truncations) or on divergence (terminations, each
    agent's info ``error`` saying what diverged); the last
    observation then repeats the one of the last step (nothing is sensed past it); a step
    after that, or before the first reset, is a RuntimeError.
    """

    metadata = {"name": "fptfc_mj_formation_v0", "render_modes": list(sp_render.RENDER_MODES),
                "render_fps": 1000.0, "is_parallelizable": True}

    def __init__(self, scenario, *, overrides=(), plant: str = "mujoco",
                 normalize_actions: bool = False, action_bound: float | None = None,
                 render_mode: str | None = None):
        self.render_mode = sp_render.check_mode(render_mode)
        self.scenario = sc = sp.load(scenario, overrides)
        sp_render.check_camera(sc, plant, self.render_mode)
        self.metadata = {**type(self).metadata, "render_fps": sp_render.fps(sc)}
        self.normalize = sp.flag(normalize_actions, "normalize_actions")
        self.possible_agents = sp.follower_names(sc)
        self.agents: list[str] = []
        self.hoods = sp.neighbourhoods(sc)
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        _, followers = robot_numbers(sc)
        self.fi = followers - 1
        bounds = sp.grid_bounds(sc)
        self._obs_spaces = {a: sp.follower_space(h, bounds, self.fi)
                            for a, h in zip(self.possible_agents, self.hoods)}
        self.bound = None
        if self.normalize:
            self.bound = sp.action_bound(action_bound, sc)
            self._act_space = sp.normalized(sp.box((2,)))
        else:
            if action_bound is not None:
                raise ValueError("action_bound: only with normalize_actions=True (mu is "
                                 "unbounded otherwise, as in the paper)")
            self._act_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
        self.state_space = sp.state_space(sc)
        from fptfc_mj.scenario.swarm import graph_matrices

        self.F = graph_matrices(sc).F
        t = time_grid(sc)
        self.K = t.size
        self.dt = float(derived(sc).dt)
        after = t + self.dt
        self.lead_next = signals.leader_reference(sc, after)[:, None, 0]            # (K, 1, 2)
        self.offs_next = signals.formation_offsets(sc, after)[:, self.fi, 0]        # (K, N, 2)
        self.sim = core.simulation([sc], plant=plant)
        self._prepared = None
        self._obs = None
        self._ended: str | None = "reset"
        self._frames = self._window = None

    def observation_space(self, agent):
        self._agent(agent, "agent")                  # ValueError naming the agents
        return self._obs_spaces[agent]

    def action_space(self, agent):
        self._agent(agent, "agent")
        return self._act_space

    # ------------------------------------------------------------------ episode
    def reset(self, seed=None, options=None):
        """t = 0; ``seed`` replaces the scenario seed of every random stage (None: the
        scenario's own ``seed``)."""
        self.sim.reset(seed=self.scenario.seed if seed is None else sp.seed(seed))
        self.agents = list(self.possible_agents)
        self._ended = None
        self._prepare()
        if self.render_mode == "human":
            self.render()
        return self._obs, {a: {} for a in self.agents}

    def reference_action(self, agent: str) -> np.ndarray:
        """The scenario controller's mu (2,) for ``agent`` at this step, m/s^2 (normalised
        and clipped to [-1, 1] with ``normalize_actions``); RuntimeError where no step is
        to come (before the first reset, after the episode ended)."""
        self._check_running("reference_action")
        mu = self._prepared.mu[0, self._agent(agent, "agent")].copy()
        if self.normalize:
            return np.clip(mu / self.bound, -1.0, 1.0).astype(np.float32)
        return mu

    def state(self) -> np.ndarray:
        """(4 R + 1,) the true positions (R, 2), m, and velocity states (R, 2), m/s, of every
        robot, then t, s (``state_space``)."""
        pos, vel = self.sim.state()
        s = np.concatenate([pos[0].ravel(), vel[0].ravel(), [self.sim.time]])
        space = self.state_space
        return np.clip(np.nan_to_num(s, nan=0.0), space.low, space.high)

    def _check_running(self, what: str) -> None:
        if self._ended is not None:
            raise RuntimeError(f"{what} before reset: call reset() first" if self._ended ==
                               "reset" else f"{what} after the episode ended ({self._ended}): "
                               "call reset()")

    def step(self, actions):
        self._check_running("step")
        if not isinstance(actions, dict):
            raise ValueError(f"actions: expected a mapping of agent names to actions, got "
                             f"{type(actions).__name__}")
        mu = self._prepared.mu.copy()
        for agent, a in actions.items():
            i = self._agent(agent, "actions")
            mu[0, i] = self._mu(a, agent)
        k = self.sim.k
        self.sim.commit(mu=mu)
        pos, _ = self.sim.state()
        e0 = control.consensus_error(self.F, pos[:, self.fi], self.lead_next[k][None],
                                     self.offs_next[k][None])[0]
        diverged = bool(core.diverged(self.sim)[0])
        cost = np.linalg.norm(e0, axis=-1)
        rewards = {a: (0.0 if diverged or not np.isfinite(cost[i]) else -self.dt * cost[i])
                   for a, i in self._index.items()}
        end = self.sim.k >= self.K
        if not (diverged or end):
            self._prepare()
        terminations = {a: diverged for a in self.agents}
        truncations = {a: end and not diverged for a in self.agents}
        obs = self._obs
        infos = {a: ({"error": self.sim.errors[0]} if diverged else {}) for a in self.agents}
        if diverged or end:
            self.agents = []
            self._ended = "terminated: diverged" if diverged else "truncated at the horizon"
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _agent(self, agent, name: str) -> int:
        if agent not in self._index:
            raise ValueError(f"{name}: no agent {agent!r}; agents are "
                             f"{', '.join(self.possible_agents)}")
        return self._index[agent]

    def _mu(self, action, agent: str) -> np.ndarray:
        """One agent's mu (2,), m/s^2, from its action, checked."""
        a = sp.check_action(action, self._act_space, name=f"actions[{agent!r}]",
                            labels=("x", "y"))
        if self.normalize:
            return a * self.bound
        if not np.isfinite(a).all():
            raise ValueError(f"actions[{agent!r}]: mu must be finite, got {a.tolist()}")
        return a

    def render(self):
        """``rgb_array``: (H, W, 3) uint8 frame (the MP4's, of the run so far); ``human``:
        the desktop viewer, None."""
        if self.render_mode is None:
            return None
        if self.render_mode == "rgb_array":
            if self._frames is None:
                self._frames = sp_render.Frames(self.scenario, self.sim.scene)
            pos, _ = self.sim.state()
            return self._frames.frame(self.sim.arrays(), pos[0])
        self._window = sp_render.window(self._window, self.sim, self.scenario)
        self._window.show()
        return None

    def close(self):
        self._window = sp_render.close(self._window)

    def arrays(self) -> dict:
        """The trajectory so far (trajectory.npz's keys and shapes)."""
        return self.sim.arrays()

    # ------------------------------------------------------------------ observations
    def _prepare(self) -> None:
        self._prepared = self.sim.prepare()
        o = self.sim.observation()
        w = self._prepared.w[0][self.fi]
        s0, s1 = o["pos_hat"][0], o["vel_hat"][0]
        r0, r1 = (s0, s1) if o["received"] is None else (o["received"][0][0],
                                                          o["received"][1][0])
        leader, offset = o["leader"][0], o["offset"][0]
        rho = np.array([float(o["rho"][0]), float(o["rho_dot"][0])])
        # a reading past the spaces' bound (a sensor or broadcast attack that large): clamped
        past = not all((np.abs(x) <= sp.STATE_BOUND).all() for x in (w, s0, s1, r0, r1))
        obs = {}
        for agent, h in zip(self.possible_agents, self.hoods):
            m, nb = h.index, h.neighbours
            entry = {"sensed": w[m].copy(), "estimate": np.stack([s0[m], s1[m]]),
                     "offset": offset[m].copy(), "leader": leader.copy(), "rho": rho.copy()}
            if nb.size:
                entry["neighbours"] = np.stack([r0[nb], r1[nb]], axis=1)
                entry["neighbour_offset"] = offset[nb].copy()
            obs[agent] = sp.clamp(entry, self._obs_spaces[agent]) if past else entry
        self._obs = obs
