"""The ideal plant: the paper's (4.1) for the followers and (4.2) for the leaders, integrated
in numpy with explicit Euler (:func:`fptfc_mj.method.dynamics.euler_step`), for B variants.

It has the methods of :class:`fptfc_mj.sim.plant.MujocoPlant` (the Plant protocol), so the
core, the controllers and the outputs cannot tell the two apart: the same physics step, the
same zero-order hold of the input over ``substeps`` steps (the nonlinearities re-evaluated
every physics step, as the MuJoCo plant rewrites its bias actuators), the sensed position
being the state at the start of the step.

Its stage kernels (:meth:`OdePlant.kernel`: ``sense``, ``actuate``, ``physics``) step the same
equations through their compiled twins (:func:`fptfc_mj.method.dynamics.terms`; the sum over
the terms as :func:`~fptfc_mj.method.dynamics.combine` takes it: a term enters where any
variant's coefficient is non-zero), the same operations in the same order: bit for bit the
numpy path's numbers (``tests/test_stage_contract_plants.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from fptfc_mj.method import _compile
from fptfc_mj.method._compile import twins
from fptfc_mj.method.dynamics import drift, euler_step
from fptfc_mj.sim.plant import _combine, drift_coefficients
from fptfc_mj.stage import GO, Kernel

_NO_DRIFT = np.zeros(6)


class OdePlant:
    """R robots of B variants as (B, R, 2) position and velocity states.

    Args:
        variants: the B scenarios (sharing robots and physics); their ``nonlinearity``
            gives r_{m,1}, r_{m,2}.
        scene: the slide robots' scene; it names the robots (and lets a video show the
            trajectory); nothing of it is stepped.
    """

    def __init__(self, variants: Sequence, scene):
        sc = variants[0]
        self.scene = scene
        self.batch = B = len(variants)
        self._x0 = np.broadcast_to(np.array(sc.robots.initial_position, float),
                                   (B, len(scene.names), 2)).copy()
        self.timestep = float(sc.physics.timestep)
        self._c1, self._c2 = drift_coefficients(variants)
        self._fol = np.asarray(scene.roles == 1)
        self._lead = ~self._fol
        self.compiled = _compile.enabled()
        self.s0 = self._x0.copy()
        self.s1 = np.zeros_like(self._x0)
        self.u = np.zeros_like(self._x0)
        self._time = np.zeros(1)
        self.reset()

    @property
    def time(self) -> float:
        """The plant's time, s (one Euler step of ``timestep`` at a time)."""
        return float(self._time[0])

    def reset(self) -> None:
        """Initial positions, zero velocity states, zero input, time 0 (the state arrays
        are kept: the kernels' views hold them)."""
        self.s0[...] = self._x0
        self.s1[...] = 0.0
        self.u[...] = 0.0
        self._time[0] = 0.0

    def set_velocity_state(self, robots: np.ndarray, v: np.ndarray) -> None:
        """Set the velocity state s1 of ``robots`` (indices) to ``v`` (B, len(robots), 2)."""
        self.s1[:, robots] = v

    def sense(self) -> np.ndarray:
        """(B, R, 2) positions at the current state (a copy)."""
        return self.s0.copy()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True (s0, s1), each (B, R, 2)."""
        return self.s0, self.s1

    def velocity(self) -> np.ndarray:
        """(B, R, 2) the position's rate ds0/dt of (4.1), m/s: s1 + r1(s) for followers,
        s1 for leaders (4.2)."""
        v = self.s1.copy()
        f = self._fol
        v[:, f] = self.s1[:, f] + drift(self.s0[:, f], self.s1[:, f], self._c1)
        return v

    def actuate(self, u: np.ndarray) -> None:
        """Hold the acceleration-channel input ``u`` (B, R, 2), m/s^2, until the next call."""
        self.u[...] = u

    def step(self, substeps: int = 1) -> list[list[str]]:
        """Advance ``substeps`` Euler steps of (4.1)/(4.2) with the input held; no warnings."""
        f, ld, dt = self._fol, self._lead, self.timestep
        for _ in range(substeps):
            s0, s1 = self.s0.copy(), self.s1.copy()
            s0[:, f], s1[:, f] = euler_step(self.s0[:, f], self.s1[:, f], self.u[:, f], dt,
                                            self._c1, self._c2)
            s0[:, ld], s1[:, ld] = euler_step(self.s0[:, ld], self.s1[:, ld], self.u[:, ld],
                                              dt, _NO_DRIFT, _NO_DRIFT)
            self.s0[...], self.s1[...] = s0, s1
            self._time[0] += dt
        return [[] for _ in range(self.batch)]

    # ------------------------------------------------------------------ stage kernels
    def invalidate(self) -> None:
        """Nothing is cached between steps."""

    def new_warnings(self) -> list[list[str]]:
        """The ODE raises no warnings."""
        return [[] for _ in range(self.batch)]

    def kernel(self, what: str, ctx):
        """The stage kernels (:mod:`fptfc_mj.stage`) of ``"sense"``, ``"actuate"`` and
        ``"physics"`` (``ctx.divisor`` Euler steps), sharing one view; or why not."""
        if not self.compiled:
            return "the plant steps on its numpy path"
        fn = _STAGES.get(what)
        if fn is None:
            return None
        B = self.batch
        c1, c2 = (np.ascontiguousarray(np.broadcast_to(
            np.asarray(c, float).reshape(6, -1).T, (B, 6))) for c in (self._c1, self._c2))
        used = [np.asarray(c, float).reshape(6, -1).any(axis=1) for c in (self._c1, self._c2)]
        return Kernel(fn, OdeView(self.s0, self.s1, self.u, self._time, c1, c2, *used,
                                  np.ascontiguousarray(self._fol), self.timestep,
                                  ctx.divisor))



class OdeView(NamedTuple):
    """The ODE plant's stage kernels' view (:meth:`OdePlant.kernel`)."""

    s0: np.ndarray
    s1: np.ndarray
    u: np.ndarray
    time: np.ndarray
    c1: np.ndarray
    """(B, 6) each variant's r_{m,1} coefficients"""
    c2: np.ndarray
    used1: np.ndarray
    """(6,) bool: the terms of r_{m,1} the sum takes (non-zero in some variant)"""
    used2: np.ndarray
    follower: np.ndarray
    """(R,) bool"""
    timestep: float
    divisor: int


@_compile.kernel
def _sense_stage(k, bus, view):
    """:meth:`OdePlant.sense`, ``state`` and ``velocity`` into the bus (the step's attack
    labels start at zero)."""
    B, R = view.s0.shape[0], view.s0.shape[1]
    for b in range(B):
        for r in range(R):
            for a in range(2):
                s0, s1 = view.s0[b, r, a], view.s1[b, r, a]
                bus.w[b, r, a] = s0
                bus.s0[b, r, a] = s0
                bus.s1[b, r, a] = s1
                if view.follower[r]:
                    bus.vel[b, r, a] = s1 + _combine(twins.terms(s0, s1), view.c1[b],
                                                   view.used1)
                else:
                    bus.vel[b, r, a] = s1
            bus.active[b, r] = 0
    return GO


@_compile.kernel
def _actuate_stage(k, bus, view):
    """:meth:`OdePlant.actuate` of ``bus.u``."""
    view.u[...] = bus.u
    return GO


@_compile.kernel
def _physics_stage(k, bus, view):
    """:meth:`OdePlant.step`: ``divisor`` explicit Euler steps of (4.1) for the followers,
    (4.2) for the leaders (:func:`fptfc_mj.method.dynamics.euler_step`: the drifts of the
    old state, each term evaluated per drift as :func:`~fptfc_mj.method.dynamics.drift`
    evaluates it), the input held."""
    B, R = view.s0.shape[0], view.s0.shape[1]
    dt = view.timestep
    for _ in range(view.divisor):
        for b in range(B):
            for r in range(R):
                for a in range(2):
                    s0, s1, u = view.s0[b, r, a], view.s1[b, r, a], view.u[b, r, a]
                    if view.follower[r]:
                        d0 = s1 + _combine(twins.terms(s0, s1), view.c1[b], view.used1)
                        d1 = _combine(twins.terms(s0, s1), view.c2[b], view.used2) + u
                    else:
                        d0 = s1 + 0.0
                        d1 = 0.0 + u
                    view.s0[b, r, a] = s0 + dt * d0
                    view.s1[b, r, a] = s1 + dt * d1
        view.time[0] += dt
    return GO


_STAGES = {"sense": _sense_stage, "actuate": _actuate_stage, "physics": _physics_stage}


def make(variants: Sequence, scene=None, *, threads: int = 1) -> OdePlant:
    """The ideal plant (``--plant ode``) of ``variants``; ``threads`` is unused."""
    from fptfc_mj.sim import realism
    from fptfc_mj.sim.model import build_scene

    for v in variants:
        realism.check_plant(v, "ode")
    return OdePlant(variants, scene if scene is not None else build_scene(variants[0]))
