"""Observation and action spaces of the environments, with their units, and what the
scenario fixes for them: the attacker's channels and bounds, each follower's neighbours,
the bounds of every observation, and the checks every action goes through.

Every observation space is float64: the core computes in float64 and an episode driven
through an environment reproduces the core's own run to the last bit. Actions are float64
in the physical unit, or, with ``normalize_actions=True``, float32 in [-1, 1] scaled by the
channel's bound (what RL libraries expect).

Bounds (all finite):

- quantities the scenario fixes in advance over its time grid: the time, the leader's
  broadcast, the formation offsets and rho(t), rho_dot(t): their least and greatest values
  over the grid (:func:`grid_bounds`);
- every state, estimate and error: +-:data:`STATE_BOUND`, the largest magnitude the
  core lets a step have: it stops a variant as diverged once the sum of the squares of its
  states, estimates and inputs overflows a float. After a divergence the last observation
  is clamped into the space (NaN as 0), and so is a follower's observation prepared from a
  sensed position or a broadcast past the bound (a sensor or broadcast attack that large).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from gymnasium import spaces

from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import robot_numbers, signals
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.load import override_list, time_grid
from fptfc_mj.scenario.schema import AXES, Scenario

STATE_BOUND = math.sqrt(np.finfo(np.float64).max)
"""About 1.34e154: no state, estimate or input of a step the core accepts is larger in
magnitude (:meth:`fptfc_mj.sim.core.Simulation.nonfinite` stops the variant when the sum of
their squares overflows)."""

UNITS = {
    "attacker": {
        "action": "omega per attacked (robot, axis) channel, m/s^2, within +-bound (with "
                  "normalize_actions: float32 in [-1, 1], times the bound)",
        "pos": "true robot positions (R, 2), m",
        "vel": "true velocity states s1 (R, 2), m/s",
        "formation_error": "true formation error s0_m - s0_leader - l_m of each follower "
                           "(N, 2), m",
        "time": "t_k of the next control step (1,), s",
    },
    "formation": {
        "action": "mu of this follower (2,), m/s^2 (with normalize_actions: float32 in "
                  "[-1, 1], times action_bound)",
        "sensed": "its sensed position after the sensor chain (2,), m",
        "estimate": "its own observer state [position, velocity state] (2, 2), m and m/s",
        "offset": "its formation offset l_m and derivatives (3, 2), m, m/s, m/s^2",
        "neighbours": "the broadcasts received from its in-neighbours (n_in, 2, 2): "
                      "[position, velocity state], m and m/s",
        "neighbour_offset": "its in-neighbours' offsets (n_in, 3, 2), m, m/s, m/s^2",
        "leader": "the leader's broadcast: position, velocity, acceleration (3, 2), m, m/s, "
                  "m/s^2",
        "rho": "the performance function [rho(t), rho_dot(t)] (2,), m and m/s",
    },
}
"""What every entry of every space holds, and its unit (also in docs/envs.md)."""


def box(shape, low=-STATE_BOUND, high=STATE_BOUND) -> spaces.Box:
    """A float64 Box of ``shape``; ``low``/``high`` scalars or arrays of that shape."""
    shape = tuple(shape)
    return spaces.Box(low=np.broadcast_to(np.asarray(low, np.float64), shape).copy(),
                      high=np.broadcast_to(np.asarray(high, np.float64), shape).copy(),
                      dtype=np.float64)


@dataclass(frozen=True)
class GridBounds:
    """Least and greatest values over the scenario's control times of what it fixes in
    advance: ``leader`` (3, 2) pairs, ``offset`` (R, 3, 2) pairs, ``rho`` (2,) pairs (rho,
    rho_dot) and ``time`` (lo, hi). A slide robot's velocity state has no bound of the
    scenario's: ``realism.actuator_limits.speed`` bounds the ``cmd`` activation, and s1 adds
    the integrated r_2 to it (the leaders start at their reference's speed)."""

    leader: tuple[np.ndarray, np.ndarray]
    offset: tuple[np.ndarray, np.ndarray]
    rho: tuple[np.ndarray, np.ndarray]
    time: tuple[float, float]


def grid_bounds(sc: Scenario) -> GridBounds:
    """The bounds of :class:`GridBounds` for scenario ``sc``."""
    t = time_grid(sc)
    dt = float(derived(sc).dt)
    grid = np.append(t, t[-1] + dt) if t.size else np.array([0.0])      # t_k and t_{k+1}
    lead = signals.leader_reference(sc, grid)
    offs = signals.formation_offsets(sc, grid)
    rho, rho_dot = signals.rho_table(sc, grid)
    both = np.stack([np.broadcast_to(rho, grid.shape), np.broadcast_to(rho_dot, grid.shape)],
                    axis=-1)
    return GridBounds(leader=_widen(lead), offset=_widen(offs), rho=_widen(both),
                      time=(0.0, float(grid[-1]) * (1 + GRID_MARGIN)))


GRID_MARGIN = 1e-9
"""Relative margin on the bounds taken over the grid: the core evaluates the same
expressions over arrays of another length, which may round differently in the last bit."""


def _widen(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = values.min(axis=0), values.max(axis=0)
    pad = GRID_MARGIN * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    return lo - pad, hi + pad


def clamp(obs: dict, space: spaces.Dict) -> dict:
    """``obs`` inside ``space`` (a diverged step's last observation, or a follower's built
    from a reading past :data:`STATE_BOUND`): NaN as 0, the rest clipped to each Box's
    bounds."""
    return {k: np.clip(np.nan_to_num(v, nan=0.0), space[k].low, space[k].high)
            for k, v in obs.items()}


def check_action(action, space: spaces.Box, *, name: str = "action",
                 labels: tuple[str, ...] | None = None) -> np.ndarray:
    """``action`` as a float64 array of ``space``'s shape, clipped to its bounds.

    Raises:
        ValueError: naming ``name``: not real numbers (a ragged sequence included), a wrong
            shape (no broadcasting: a scalar, a transposed or a flattened array is refused),
            or a NaN (which no bound can clip); ``labels`` name the entries of a 1-D action.
    """
    try:
        raw = np.asarray(action) if not isinstance(action, np.ndarray) else action
    except ValueError:                                  # a ragged sequence
        raise ValueError(f"{name}: expected real numbers of shape {space.shape}, got a "
                         f"ragged {type(action).__name__} (rows of different lengths)"
                         ) from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{name}: expected real numbers of shape {space.shape}, got "
                         f"{_what(action, raw)}")
    a = raw.astype(np.float64)
    if a.shape != space.shape:
        raise ValueError(f"{name}: expected shape {space.shape} ({_shape_words(space)}), got "
                         f"shape {a.shape}")
    nan = np.argwhere(np.isnan(a))
    if nan.size:
        at = tuple(int(i) for i in nan[0])
        where = (f" ({labels[at[-1]]})" if labels is not None and len(at) >= 1
                 and at[-1] < len(labels) else "")
        raise ValueError(f"{name}: NaN at index {at if len(at) > 1 else at[0]}{where}; "
                         "an action must be a number (values beyond the bounds are clipped)")
    return np.minimum(np.maximum(a, space.low), space.high)


def _what(action, raw: np.ndarray) -> str:
    if raw.dtype.kind == "b":
        return "booleans"
    if raw.dtype.kind == "c":
        return "complex numbers"
    return f"{type(action).__name__} of dtype {raw.dtype}" if raw.dtype != object else \
        f"{type(action).__name__}"


def _shape_words(space: spaces.Box) -> str:
    return {1: "one value per channel", 2: "one row per sub-environment"}.get(
        len(space.shape), "as the space") if space.shape else "a number"


def action_bound(value, sc: Scenario) -> float:
    """The |mu| that a normalised follower action of 1 stands for, m/s^2: ``value``, else
    the scenario's ``controller.limit``; ValueError naming ``action_bound`` when neither
    gives a positive finite number."""
    if value is None:
        value = sc.controller.limit
        if value is None:
            raise ValueError("action_bound: required with normalize_actions=True when the "
                             "scenario sets no controller.limit (the |mu| an action of 1 "
                             "means, m/s^2)")
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                         np.floating)) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"action_bound: must be a positive number of m/s^2, got {value!r}")
    return float(value)


def positive_int(value, name: str) -> int:
    """``value`` as a positive int; ValueError naming ``name`` otherwise (a bool, a float,
    a string or 0 included)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}: must be a positive integer, got {value!r}")
    return int(value)


def flag(value, name: str) -> bool:
    """``value`` as a bool; ValueError naming ``name`` when it is not one."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: must be true or false, got {value!r}")
    return bool(value)


def seed(value, name: str = "seed") -> int:
    """A seed of the scenario's random stages: an int in [0, SEED_MAX]; ValueError naming
    ``name`` otherwise."""
    from fptfc_mj.scenario.schema import SEED_MAX

    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
            0 <= value <= SEED_MAX):
        raise ValueError(f"{name}: must be an integer in [0, 2**63 - 1], got {value!r}")
    return int(value)


def normalized(space: spaces.Box) -> spaces.Box:
    """The float32 [-1, 1] Box of ``space``'s shape (``normalize_actions=True``)."""
    return spaces.Box(-1.0, 1.0, shape=space.shape, dtype=np.float32)


def load(scenario, overrides=()) -> Scenario:
    """A scenario from a path, a mapping or a :class:`Scenario` (with ``overrides``), with
    at least one control step in its horizon (a ScenarioError naming ``horizon``)."""
    from fptfc_mj import scenario as sc_mod
    from fptfc_mj.scenario.derived import check_horizon

    overrides = override_list(overrides)              # one string is refused, not split
    if isinstance(scenario, Scenario):
        found = (sc_mod.from_dict(sc_mod.to_dict(scenario), overrides) if overrides
                 else scenario)
    elif isinstance(scenario, (str, Path)):
        found = sc_mod.load(scenario, overrides)
    else:
        found = sc_mod.from_dict(scenario, overrides)
    check_horizon(found)
    return found


@dataclass(frozen=True)
class AttackChannels:
    """The (robot, axis) channels an attack agent drives, in order.

    Attributes:
        robot: (C,) robot index (0-based into R).
        follower: (C,) the same robot's index among the N followers (rows of
            ``formation_error``).
        axis: (C,) 0 for x, 1 for y.
        bound: (C,) the largest |omega| on the channel, m/s^2 (the sum of the bounds of the
            attacks naming it; an attack without ``bound``: its |amplitude|, a ramp's peak).
        windows: per channel, the [start, stop) windows, s, in which the agent's omega is
            applied; outside them the channel carries no attack.
        labels: per channel, "<robot name> <axis>" (e.g. ``follower_4 x``).
    """

    robot: np.ndarray
    follower: np.ndarray
    axis: np.ndarray
    bound: np.ndarray
    windows: tuple[tuple[tuple[float, float], ...], ...]
    labels: tuple[str, ...]

    def active(self, t: float) -> np.ndarray:
        """(C,) bool: the channels whose window covers ``t``."""
        return np.array([any(a <= t < b for a, b in w) for w in self.windows])


def attack_channels(sc: Scenario) -> AttackChannels:
    """The channels of the scenario's actuator attacks; ScenarioError where one has no bound."""
    found: dict[tuple[int, int], list] = {}
    for i, a in enumerate(sc.attacks):
        if a.target != "actuator":
            continue
        bound = a.bound if a.bound is not None else _peak(a, sc.horizon)
        if bound is None:
            raise ScenarioError(f"attacks[{i}].bound", "required for an attack agent (the "
                                f"{a.kind!r} attack has no amplitude to take it from)")
        for r in a.robots:
            for ax in a.axes:
                found.setdefault((r, AXES.index(ax)), []).append((bound, (a.start, a.stop)))
    if not found:
        raise ScenarioError("attacks", "an attack agent needs at least one actuator attack "
                            "(its robots and axes are the channels it drives)")
    keys = sorted(found)
    _, followers = robot_numbers(sc)
    return AttackChannels(
        robot=np.array([r - 1 for r, _ in keys]),
        follower=np.searchsorted(followers, [r for r, _ in keys]),
        axis=np.array([ax for _, ax in keys]),
        bound=np.array([sum(b for b, _ in found[k]) for k in keys], float),
        windows=tuple(tuple(w for _, w in found[k]) for k in keys),
        labels=tuple(f"{robot_name(sc, r)} {AXES[ax]}" for r, ax in keys))


def _peak(a, horizon: float) -> float | None:
    """The largest |omega| of attack entry ``a`` over the run, m/s^2, from its amplitude (its
    default bound): a ramp's amplitude is its rate, so its peak is that times the window's
    length within the horizon; None without an amplitude."""
    if a.amplitude is None:
        return None
    if a.kind == "ramp":
        return abs(a.amplitude) * max(0.0, min(a.stop, horizon) - a.start)
    return abs(a.amplitude)


def attacker_spaces(sc: Scenario, channels: AttackChannels):
    """(observation space, action space) of :class:`fptfc_mj.envs.AttackerEnv` (the action
    in m/s^2; see :func:`normalized`)."""
    R = derived(sc).robots
    N = R - len(sc.robots.leaders)
    g = grid_bounds(sc)
    obs = spaces.Dict({"pos": box((R, 2)), "vel": box((R, 2)),
                       "formation_error": box((N, 2)),
                       "time": box((1,), *g.time)})
    return obs, spaces.Box(-channels.bound, channels.bound, dtype=np.float64)


def state_space(sc: Scenario) -> spaces.Box:
    """The PettingZoo global state of :class:`fptfc_mj.envs.FormationEnv`: every robot's
    true position (R, 2), m, and velocity state (R, 2), m/s, then t, s, flattened to
    (4 R + 1,)."""
    R = derived(sc).robots
    g = grid_bounds(sc)
    low = np.concatenate([np.full(4 * R, -STATE_BOUND), [g.time[0]]])
    high = np.concatenate([np.full(4 * R, STATE_BOUND), [g.time[1]]])
    return box(low.shape, low, high)


@dataclass(frozen=True)
class Neighbourhood:
    """Follower ``index``'s (0-based among the N followers) in-neighbours over the graph."""

    index: int
    neighbours: np.ndarray


def neighbourhoods(sc: Scenario) -> list[Neighbourhood]:
    """Per follower, its in-neighbours: the followers n with a_mn != 0 (Sec. 2.1)."""
    from fptfc_mj.scenario.swarm import graph_matrices

    w = graph_matrices(sc).weights
    w = w.toarray() if hasattr(w, "toarray") else np.asarray(w)
    return [Neighbourhood(m, np.nonzero(w[m])[0]) for m in range(w.shape[0])]


def follower_space(hood: Neighbourhood, bounds: GridBounds, followers: np.ndarray
                   ) -> spaces.Dict:
    """Observation space of one follower agent of :class:`fptfc_mj.envs.FormationEnv`;
    ``followers``: the followers' robot indices (0-based), for their offsets' bounds."""
    lo, hi = bounds.offset
    mine, nb = followers[hood.index], followers[hood.neighbours]
    entries = {"sensed": box((2,)), "estimate": box((2, 2)),
               "offset": box((3, 2), lo[mine], hi[mine]),
               "leader": box((3, 2), *bounds.leader), "rho": box((2,), *bounds.rho)}
    if hood.neighbours.size:
        entries["neighbours"] = box((hood.neighbours.size, 2, 2))
        entries["neighbour_offset"] = box((hood.neighbours.size, 3, 2), lo[nb], hi[nb])
    return spaces.Dict(entries)


def follower_names(sc: Scenario) -> list[str]:
    """Agent names: the scene's robot names, ``follower_<robot number>``."""
    _, followers = robot_numbers(sc)
    return [robot_name(sc, int(n)) for n in followers]


def robot_name(sc: Scenario, number: int) -> str:
    """The scene's name of robot ``number`` (1-based): ``leader_1``, ``follower_4``."""
    from fptfc_mj.sim.model import robot_name as name

    return name(number, number in sc.robots.leaders)
