"""Facts derived from a scenario, with one home: roles, the time grid, the control step and
the graph matrices (dense from ``graph.adjacency`` or sparse from ``graph.edges``).

Every layer that needs them (the core, attacks, checks, figures, validation) asks
:func:`derived`, which computes them once per scenario.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.schema import Scenario


@dataclass(frozen=True)
class Derived:
    """What a scenario implies.

    Attributes:
        robots: R.
        leaders, followers: 0-based robot indices; followers in adjacency order (follower
            m of the graph is robot ``followers[m]``).
        roles: (R,) int8, 0 leader, 1 follower.
        dt: control step dt_c = timestep x control_divisor, s.
        t: (K,) control times t_k = k dt_c, s.
        K: control steps to the horizon.
    """

    robots: int
    leaders: np.ndarray
    followers: np.ndarray
    roles: np.ndarray
    dt: float
    t: np.ndarray
    K: int

    def graph(self, sc: Scenario):
        """The graph matrices of Sec. 2.1 (``method.graph.GraphMatrices``; sparse operators
        when the scenario gives ``graph.edges``)."""
        return graph_matrices(sc)


@functools.lru_cache(maxsize=32)
def derived(sc: Scenario) -> Derived:
    """The derived facts of ``sc`` (cached: scenarios are frozen)."""
    count = len(sc.robots.initial_position)
    leaders = np.array([n - 1 for n in sc.robots.leaders], dtype=int)
    lead = set(sc.robots.leaders)
    followers = np.array([n - 1 for n in range(1, count + 1) if n not in lead], dtype=int)
    roles = np.ones(count, dtype=np.int8)
    roles[leaders] = 0
    dt = sc.physics.timestep * sc.physics.control_divisor
    K = int(round(sc.horizon / dt))
    t = np.arange(K) * dt
    for a in (leaders, followers, roles, t):
        a.setflags(write=False)
    return Derived(count, leaders, followers, roles, dt, t, K)


def check_horizon(sc: Scenario) -> None:
    """ScenarioError naming ``horizon`` when it holds no control step (nothing to run)."""
    facts = derived(sc)
    if facts.K == 0:
        raise ScenarioError("horizon", f"{sc.horizon:g} s holds no control step of "
                            f"{facts.dt:g} s: nothing to simulate (give at least "
                            f"{facts.dt:g})")


@functools.lru_cache(maxsize=8)
def graph_matrices(sc: Scenario):
    """L, C, F = L + C and F^-1 of Sec. 2.1 for ``sc``: dense from ``graph.adjacency``,
    sparse from ``graph.edges`` (cached)."""
    from fptfc_mj.method import graph

    g = sc.graph
    count = len(sc.robots.initial_position) - len(sc.robots.leaders)
    if g.edges:
        e = np.array(g.edges, float).reshape(-1, 3) - np.array([1.0, 1.0, 0.0])
        return graph.sparse_matrices(count, e, normalize=g.normalize)
    dense = graph.matrices(np.array(g.adjacency, float), normalize=g.normalize)
    for a in vars(dense).values():      # cached and shared, as derived's arrays are
        a.setflags(write=False)
    return dense


# ------------------------------------------------- the plant's physical facts (realism)


def plant_mass(sc: Scenario) -> float:
    """The robots' true mass, kg: ``realism.mismatch.mass`` if given, else ``robots.mass``."""
    mm = sc.realism.mismatch
    return mm.mass if mm is not None else sc.robots.mass


def plant_friction(sc: Scenario) -> float | None:
    """The floor's true sliding friction coefficient, or None without a floor."""
    fl, mm = sc.realism.floor, sc.realism.mismatch
    if fl is None:
        return None
    if mm is not None and mm.friction is not None:
        return mm.friction
    return fl.sliding_friction


def plant_drifts(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(6,) coefficients of the r_{m,1}, r_{m,2} the followers' plant has: the scenario's
    ``nonlinearity``, or none on a wheeled robot whose ``loop.drifts`` is ``none`` (on any
    plant that runs it: its own, the slide robots', the ODE). The plants step these and
    the metrics and checks evaluate them."""
    from fptfc_mj.method.dynamics import coefficients

    model = sc.robots.model
    if model != "slide" and getattr(sc.robots, model).loop.drifts == "none":
        return np.zeros(6), np.zeros(6)
    return coefficients(sc.nonlinearity.r1), coefficients(sc.nonlinearity.r2)


def accel_limit(sc: Scenario) -> float | None:
    """The bound on the applied |mu + omega| per axis, m/s^2: the tighter of the
    controller's own saturation (controller.limit) and the drive's ctrlrange
    (realism.actuator_limits.acceleration); None for none."""
    limits = [sc.controller.limit]
    if sc.realism.actuator_limits is not None:
        limits.append(sc.realism.actuator_limits.acceleration)
    limits = [x for x in limits if x is not None]
    return min(limits) if limits else None
