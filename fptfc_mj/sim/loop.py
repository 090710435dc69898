"""The step loop: every control step runs sense -> observe -> communicate -> control ->
attack -> actuate -> step -> log, each a named method of :class:`StepLoop`.

- ``sense``: mj_step1 and the robots' ``position`` sensors (never qpos or qvel), then the
  ``sensor_chain`` (noise, bias, spoofing: objects with ``apply(k, w) -> w``).
- ``observe``: the follower controllers take the sensed positions (innovation, features);
  only a controller with ``needs_true_state`` (the full-state oracle) also gets the true state.
- ``communicate``: each follower's broadcast (its observer state) passes the
  ``channel_chain`` (delay, loss, corruption: objects with ``apply(k, s0, s1) -> (s0, s1)``);
  an empty chain delivers it unchanged.
- ``control``: mu for the followers from their own observer states, the received
  in-neighbours' states and the leader's broadcast; the leader robots' own tracking.
- ``attack``: omega added to the acceleration channel; the actuator limit, if any.
- ``actuate``: the input written to each robot's ``cmd`` ctrl (and the plant's biases).
- ``step``: the physics (``control_divisor`` steps with the input held) and the controller's
  internal integration over the same interval.
- ``log``: one row of the trajectory.

The loop is batched: :class:`StepLoop` given a list of scenarios that share one compiled
scene (same robots and physics options, see :func:`scene_key`) steps them together on a
``mujoco.batch.Batch`` (:class:`fptfc_mj.sim.batch.BatchPlant`), every array carrying a
leading batch axis (batch, robots, 2). Variants whose controller parameters agree share one
batched controller. Given one scenario, it runs the single MuJoCo plant with batch 1.
Attacks are stage objects (:mod:`fptfc_mj.attacks`): the ``attack`` stage asks the actuator
stage for omega each step; sensor and broadcast attacks join the two chains.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fptfc_mj import attacks as attack_lib
from fptfc_mj import controllers
from fptfc_mj.controllers.base import Reference
from fptfc_mj.controllers.leader import LeaderTracker
from fptfc_mj.errors import DivergenceError
from fptfc_mj.method import performance
from fptfc_mj.method.dynamics import coefficients
from fptfc_mj.output.log import TrajectoryLog
from fptfc_mj.scenario import robot_numbers, signals, to_dict
from fptfc_mj.scenario.schema import Scenario
from fptfc_mj.sim import model as scene_model
from fptfc_mj.sim.plant import MujocoPlant


def rho_table(sc: Scenario, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """rho(t), rho_dot(t) of the scenario's performance function over ``t``."""
    p = sc.performance
    if p.form == "exponential":
        return performance.exponential(t, theta0=p.theta0, theta_T=p.theta_T, T=p.T_phi,
                                       base=p.base)
    return performance.power(t, span=p.theta0, rho_inf=p.theta_T, T=p.T_phi, k=p.power)


def build_scene(sc: Scenario) -> scene_model.Scene:
    """The MuJoCo scene of a scenario."""
    return scene_model.build(
        np.array(sc.robots.initial_position, float), set(sc.robots.leaders),
        timestep=sc.physics.timestep, integrator=sc.physics.integrator,
        servo_gain=sc.physics.servo_gain, mass=sc.robots.mass, radius=sc.robots.radius)


@dataclass
class RunResult:
    """What a run produced: the trajectory arrays, the scene, and loop timing."""

    arrays: dict[str, np.ndarray]
    scene: scene_model.Scene
    loop_seconds: float
    complete: bool
    error: str | None = None



def scene_key(sc: Scenario) -> str:
    """What the compiled scene and the time grid depend on: variants with equal keys can
    step together in one batch."""
    return json.dumps([to_dict(sc.robots), to_dict(sc.physics), sc.horizon], sort_keys=True)


def controller_key(sc: Scenario) -> str:
    """What a batched follower controller's parameters depend on (the actuator limit and
    ``observer.sees_attack`` are per variant in the loop, so they are left out)."""
    observer = {k: v for k, v in to_dict(sc.observer).items() if k != "sees_attack"}
    law = {k: v for k, v in to_dict(sc.controller).items() if k != "limit"}
    return json.dumps([to_dict(sc.graph), observer, to_dict(sc.network), law,
                       sc.performance.clip], sort_keys=True)


@dataclass
class _Group:
    """Variants sharing one batched controller: ``idx`` gathers them from (batch, ...)
    arrays, ``sel`` scatters into (batch, robots, ...) arrays at the followers."""

    idx: slice | np.ndarray
    sel: tuple
    controller: object
    start_at_sensed: bool = False


class _Single:
    """The single MuJoCo plant behind the batched interface (batch 1)."""

    def __init__(self, plant: MujocoPlant):
        self.plant = plant

    def reset(self) -> None:
        self.plant.reset()

    def set_velocity_state(self, robots, v) -> None:
        self.plant.set_velocity_state(robots, v[0])

    def sense(self) -> np.ndarray:
        return self.plant.sense()[None]

    def state(self):
        s0, s1 = self.plant.state()
        return s0[None], s1[None]

    def actuate(self, u: np.ndarray) -> None:
        self.plant.actuate(u[0])

    def step(self, substeps: int) -> list[list[str]]:
        return [self.plant.step(substeps)]


class StepLoop:
    """One scenario on the MuJoCo plant (batch 1), or a list of scenarios that share one
    scene stepped together on ``mujoco.batch`` (``threads`` MuJoCo threads)."""

    def __init__(self, sc: Scenario | Sequence[Scenario], scene: scene_model.Scene | None = None,
                 *, plant: str = "mujoco", threads: int = 1):
        if plant != "mujoco":
            raise ValueError(f"unknown plant {plant!r}; plants are: mujoco")
        batched = not isinstance(sc, Scenario)
        variants = list(sc) if batched else [sc]
        if not variants:
            raise ValueError("no scenario to run")
        key = scene_key(variants[0])
        if any(scene_key(v) != key for v in variants[1:]):
            raise ValueError("variants of one batch must share robots, physics and horizon")
        self.variants = variants
        self.sc = sc0 = variants[0]
        self.B = len(variants)
        self.scene = scene if scene is not None else build_scene(sc0)
        leaders, followers = robot_numbers(sc0)
        self.li, self.fi = leaders - 1, followers - 1
        R = len(sc0.robots.initial_position)
        self.R = R
        is_follower = np.zeros(R, bool)
        is_follower[self.fi] = True
        c1 = np.array([coefficients(v.nonlinearity.r1) for v in variants])
        c2 = np.array([coefficients(v.nonlinearity.r2) for v in variants])
        if batched:
            from fptfc_mj.sim.batch import BatchPlant

            self.plant = BatchPlant(self.scene, c1, c2, is_follower, threads=threads)
        else:
            self.plant = _Single(MujocoPlant(self.scene, c1[0], c2[0], is_follower))
        self.div = sc0.physics.control_divisor
        self.dt = sc0.physics.timestep * self.div
        self.K = int(round(sc0.horizon / self.dt))
        self.t = np.arange(self.K) * self.dt
        self.leader_ref = np.stack([signals.leader_reference(v, self.t) for v in variants],
                                   axis=1)                               # (K, B, 3, 2)
        self._offset_tables, self._offset_of = _shared_tables(
            variants, lambda v: json.dumps(to_dict(v.formation), sort_keys=True),
            lambda v: signals.formation_offsets(v, self.t))              # (U, K, R, 3, 2)
        rho = [rho_table(v, self.t) for v in variants]
        self.rho = np.stack([r[0] for r in rho], axis=1)                 # (K, B)
        self.rho_dot = np.stack([r[1] for r in rho], axis=1)
        self.groups = self._make_groups()
        self.actuator_attacks, self.sensor_chain, self.channel_chain = attack_lib.stages(
            variants, self.dt)
        gains = np.array([v.leader.tracking_gains for v in variants])[:, :, None, None]
        v0 = self.leader_ref[0, :, None, 1] + self.offsets(0)[:, self.li, 1]
        self.leaders = LeaderTracker(gains[:, 0], gains[:, 1], len(self.li), v0)
        limits = np.array([math.inf if v.controller.limit is None else v.controller.limit
                           for v in variants])
        self.limit = limits[:, None, None] if np.isfinite(limits).any() else None
        self.sees_attack = np.array([v.observer.sees_attack for v in variants])[:, None, None]

    def _make_groups(self) -> list[_Group]:
        keys = [controller_key(v) for v in self.variants]
        fi = self.fi
        if len(set(keys)) == 1:
            v = self.variants[0]
            c = controllers.make(v, len(fi))
            return [_Group(slice(None), (slice(None), fi), c, v.observer.start_at_sensed)]
        groups = []
        for key in dict.fromkeys(keys):
            idx = np.array([b for b, k in enumerate(keys) if k == key])
            v = self.variants[idx[0]]
            c = controllers.make(v, len(fi))
            groups.append(_Group(idx, (idx[:, None], fi[None, :]), c,
                                 v.observer.start_at_sensed))
        return groups

    @property
    def controller(self):
        """The follower controller (of the first group of a batch)."""
        return self.groups[0].controller

    def offsets(self, k: int) -> np.ndarray:
        """(batch, R, 3, 2) formation offsets l_{m,0..2}(t_k)."""
        return self._offset_tables[self._offset_of, k]

    # ------------------------------------------------------------------ stages
    def sense(self, k: int) -> np.ndarray:
        w = self.plant.sense()
        for stage in self.sensor_chain:
            w = stage.apply(k, w)
        return w

    def observe(self, w: np.ndarray, state=None, *, first: bool = False) -> None:
        wf = w[:, self.fi]
        for g in self.groups:
            c = g.controller
            if first and g.start_at_sensed:
                c.s0_hat = wf[g.idx].copy()
            if c.needs_true_state:  # the full-state oracle baseline only
                c.observe(wf[g.idx], true_state=(state[0][:, self.fi][g.idx],
                                                 state[1][:, self.fi][g.idx]))
            else:
                c.observe(wf[g.idx])

    def communicate(self, k: int):
        if not self.channel_chain:
            return None
        shape = (self.B, len(self.fi), 2)
        s0, s1 = np.empty(shape), np.empty(shape)
        for g in self.groups:
            s0[g.idx], s1[g.idx] = g.controller.broadcast()
        for stage in self.channel_chain:
            s0, s1 = stage.apply(k, s0, s1)
        return s0, s1

    def control(self, k: int, w: np.ndarray, received) -> np.ndarray:
        u = np.empty((self.B, self.R, 2))
        offsets = self.offsets(k)
        lead = self.leader_ref[k]
        rho, rho_dot = self.rho[k][:, None, None], self.rho_dot[k][:, None, None]
        off_f = offsets[:, self.fi]
        for g in self.groups:
            ref = Reference(leader=lead[g.idx], offset=off_f[g.idx], rho=rho[g.idx],
                            rho_dot=rho_dot[g.idx])
            got = None if received is None else (received[0][g.idx], received[1][g.idx])
            u[g.sel] = g.controller.command(ref, got)
        lead_target = lead[:, None] + offsets[:, self.li]
        u[:, self.li] = self.leaders.command(lead_target, w[:, self.li])
        return u

    def attack(self, k: int, u_cmd: np.ndarray) -> np.ndarray:
        omega, self._actuator_active = self.actuator_attacks.omega(k, u_cmd)
        self._omega = omega
        u = u_cmd + omega
        if self.limit is not None:
            u = np.clip(u, -self.limit, self.limit)
        return u

    def actuate(self, u_applied: np.ndarray) -> None:
        self.plant.actuate(u_applied)

    def step(self, u_cmd: np.ndarray, u_applied: np.ndarray) -> list[list[str]]:
        warnings = self.plant.step(self.div)
        u_obs = np.where(self.sees_attack, u_applied, u_cmd)[:, self.fi]
        for g in self.groups:
            g.controller.advance(u_obs[g.idx], self.dt)
        self.leaders.advance(u_applied[:, self.li], self.dt)
        return warnings

    def log(self, k: int, log: TrajectoryLog, state, u_cmd, u_applied) -> None:
        a = log.arrays
        a["t"][k] = self.t[k]
        a["pos"][k], a["vel"][k] = state
        a["u_cmd"][k] = u_cmd
        a["attack"][k] = self._omega
        a["u_applied"][k] = u_applied
        active = self._actuator_active * np.uint8(attack_lib.ACTIVE_BITS["actuator"])
        for stage in self.sensor_chain:
            a["sensor_attack"][k] += stage.delta
            active |= stage.active * np.uint8(attack_lib.ACTIVE_BITS["sensor"])
        error = a["broadcast_error"][k]
        error[:, self.fi] = 0.0
        for stage in self.channel_chain:
            error[:, self.fi] += stage.error
            active[:, self.fi] |= stage.active * np.uint8(attack_lib.ACTIVE_BITS["broadcast"])
        a["attack_active"][k] = active
        for g in self.groups:
            c = g.controller
            a["pos_hat"][k][g.sel] = c.s0_hat
            a["vel_hat"][k][g.sel] = c.s1_hat
            for key, value in c.telemetry().items():
                a[key][k][g.sel] = value
        a["rho"][k], a["rho_dot"][k] = self.rho[k], self.rho_dot[k]
        a["offset"][k] = self.offsets(k)[:, :, 0]
        a["leader"][k] = self.leader_ref[k]

    # ------------------------------------------------------------------ driver
    def run(self, *, progress=None, stop_flag=None) -> RunResult:
        """Run the horizon of a single scenario (see :meth:`run_all`)."""
        return self.run_all(progress=progress, stop_flag=stop_flag)[0]

    def run_all(self, *, progress=None, stop_flag=None) -> list[RunResult]:
        """Run the horizon for every variant; one :class:`RunResult` each.

        ``progress`` is called with the number of steps done; ``stop_flag()`` returning true
        ends the run early (interrupts). A variant that diverges (non-finite input or a
        MuJoCo warning) keeps its trajectory up to that step and its error; the others run
        on. In a batch, ``loop_seconds`` is each variant's share of the batch's loop time.
        """
        plant = self.plant
        log = TrajectoryLog(self.K, self.R, self.scene.names, self.scene.roles, batch=self.B)
        plant.reset()
        for g in self.groups:
            g.controller.reset(len(np.arange(self.B)[g.idx]))
        self.leaders.reset()
        plant.set_velocity_state(self.li, self.leaders.v_cmd)
        errors: list[str | None] = [None] * self.B
        alive = np.ones(self.B, bool)
        start = time.perf_counter()
        quiet = np.errstate(invalid="ignore", over="ignore", divide="ignore")
        with quiet if self.B > 1 else contextlib.nullcontext():
            for k in range(self.K):
                w = self.sense(k)
                state = tuple(x.copy() for x in plant.state())
                self.observe(w, state, first=k == 0)
                received = self.communicate(k)
                u_cmd = self.control(k, w, received)
                u_applied = self.attack(k, u_cmd)
                bad = alive & ~np.isfinite(u_applied).all(axis=(1, 2))
                for b in np.where(bad)[0]:
                    errors[b] = str(DivergenceError(
                        self.t[k], _nonfinite(u_applied[b], self.scene.names)))
                self.log(k, log, state, u_cmd, u_applied)
                log.steps[alive] = k + 1
                u_applied[~alive | bad] = 0.0
                alive &= ~bad
                if not alive.any():
                    break
                self.actuate(u_applied)
                warnings = self.step(u_cmd, u_applied)
                for b, names in enumerate(warnings):
                    if names and alive[b]:
                        errors[b] = str(DivergenceError(
                            self.t[k], "MuJoCo warning: " + "; ".join(names)))
                        alive[b] = False
                if not alive.any():
                    break
                if progress is not None and (k + 1) % 500 == 0:
                    progress(k + 1)
                if stop_flag is not None and stop_flag():
                    for b in np.where(alive)[0]:
                        errors[b] = f"interrupted at t = {self.t[k]:.4f} s"
                    break
        seconds = (time.perf_counter() - start) / self.B
        return [RunResult(log.finished(b), self.scene, seconds,
                          errors[b] is None and log.steps[b] == self.K, errors[b])
                for b in range(self.B)]


def _shared_tables(variants, key, make):
    """Tables that many variants share computed once: (unique tables stacked, index of
    each variant's table)."""
    keys = [key(v) for v in variants]
    unique = list(dict.fromkeys(keys))
    tables = np.stack([make(variants[keys.index(u)]) for u in unique])
    return tables, np.array([unique.index(k) for k in keys])


def _nonfinite(u: np.ndarray, names) -> str:
    bad = np.where(~np.isfinite(u).all(axis=1))[0]
    return "non-finite control for " + ", ".join(str(names[i]) for i in bad)
