"""The leader robots' own tracking loop: feed-forward of the reference acceleration with a
PD correction on the sensed position and the robot's own commanded velocity (4.2)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fptfc_mj.method import _compile
from fptfc_mj.method._compile import scalar, twins
from fptfc_mj.stage import Kernel


@scalar
def tracking(a_ref, p_ref, p, v_ref, v_cmd, kp, kd):
    """The leader's tracking input u = a_ref + kp (p_ref - p) + kd (v_ref - v_cmd), per
    leader and axis (scalar form)."""
    return a_ref + kp * (p_ref - p) + kd * (v_ref - v_cmd)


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
        self.compiled = _compile.enabled() and self.v0.ndim == 3
        if self.compiled:  # per variant gains for the kernel, compiled (or loaded) now
            B = self.v0.shape[0]
            self._gains = (np.broadcast_to(np.asarray(kp, float).reshape(-1), (B,)).copy(),
                           np.broadcast_to(np.asarray(kd, float).reshape(-1), (B,)).copy())
            self.command(np.zeros(self.v0.shape[:-1] + (3, 2)), np.zeros_like(self.v0))

    def reset(self) -> None:
        self.v_cmd = self.v0.copy()

    def command(self, ref: np.ndarray, p: np.ndarray) -> np.ndarray:
        """ref: (..., L, 3, 2) the leaders' targets (position, velocity, acceleration);
        p: (..., L, 2) their sensed positions."""
        if self.compiled:
            c = np.ascontiguousarray
            u = np.empty(self.v_cmd.shape)
            _tracking_kernel(c(ref), c(p), self.v_cmd, *self._gains, u, 0, u.shape[0])
            return u
        return tracking(ref[..., 2, :], ref[..., 0, :], p, ref[..., 1, :], self.v_cmd,
                        self.kp, self.kd)

    def advance(self, u: np.ndarray, dt: float) -> None:
        self.v_cmd = self.v_cmd + dt * u

    def kernel(self, what: str, ctx):
        """The stage kernels (:mod:`fptfc_mj.stage`): ``"command"`` (the tracking input
        into ``bus.u_cmd`` at the leaders) and ``"advance"`` (v_cmd integrated in place)."""
        if not self.compiled:
            return "the leaders step on the numpy path"
        self.v_cmd = np.ascontiguousarray(self.v_cmd)
        B, L = self.v_cmd.shape[0], self.v_cmd.shape[1]
        view = LeaderView(self.v_cmd, *self._gains, np.zeros((B, L, 3, 2)),
                          np.zeros((B, L, 2)), np.zeros((B, L, 2)), ctx.tables, ctx.dt)
        return Kernel(_command_stage if what == "command" else _advance_stage, view,
                      blocks=True)


class LeaderView(NamedTuple):
    v_cmd: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    target: np.ndarray
    """(B, L, 3, 2) the leaders' slots at t_k: the reference plus their offsets"""
    p: np.ndarray
    """(B, L, 2) their sensed positions"""
    u: np.ndarray
    """(B, L, 2) their tracking commands"""
    tables: tuple
    dt: float


@_compile.kernel
def _command_stage(k, bus, view):
    """:func:`_tracking_kernel` of step k into ``bus.u_cmd`` at the leaders."""
    T = view.tables
    li = T.leaders
    L = li.size
    lo, hi = bus.block[0], bus.block[1]
    for b in range(lo, hi):
        off = T.offsets[T.offset_of[b], k]
        for m in range(L):
            for a in range(2):
                view.p[b, m, a] = bus.w[b, li[m], a]
                for i in range(3):
                    view.target[b, m, i, a] = T.leader[k, b, i, a] + off[li[m], i, a]
    u = view.u
    _tracking_kernel(view.target, view.p, view.v_cmd, view.kp, view.kd, u, lo, hi)
    for b in range(lo, hi):
        for m in range(L):
            for a in range(2):
                bus.u_cmd[b, li[m], a] = u[b, m, a]
    return 0


@_compile.kernel
def _advance_stage(k, bus, view):
    """v_cmd + dt u of the leaders, in place."""
    li = view.tables.leaders
    for b in range(bus.block[0], bus.block[1]):
        for m in range(li.size):
            for a in range(2):
                view.v_cmd[b, m, a] = view.v_cmd[b, m, a] + view.dt * bus.u[b, li[m], a]
    return 0


@_compile.helper
def _tracking_kernel(ref, p, v_cmd, kp, kd, u, lo, hi):
    """:func:`tracking` for variants lo .. hi - 1, every leader and axis, into ``u``
    (B, L, 2)."""
    L = p.shape[1]
    for b in range(lo, hi):
        for m in range(L):
            for a in range(2):
                u[b, m, a] = twins.tracking(ref[b, m, 2, a], ref[b, m, 0, a], p[b, m, a],
                                            ref[b, m, 1, a], v_cmd[b, m, a], kp[b], kd[b])
