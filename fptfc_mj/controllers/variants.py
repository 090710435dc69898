"""Variants of the paper's controller for a physical robot: named departures from the paper.

Each is the paper's NN observer and law (:class:`fptfc_mj.controllers.fptfc.FptfcController`,
damping form, compiled where numba is present) with one piece changed by an equation of
:mod:`fptfc_mj.method.variants`, registered under its own ``controller.kind``:

- ``fptfc_predict``: the neighbours' broadcasts carried forward over the channel's known
  latency (``realism.delay.latency``) before the consensus errors (4.17)
  (:func:`fptfc_mj.method.variants.predicted_broadcast`);
- ``fptfc_odometry``: the observer's velocity line driven by the robot's measured motion
  instead of the input (:func:`fptfc_mj.method.variants.measured_motion_velocity`); the
  measured velocity is the body's velocity (odometry) with white noise of
  :data:`ODOMETRY_NOISE` per control sample, drawn from the scenario's seed;
- ``fptfc_odometry_predict``: both;
- ``fptfc_saturation``: both, and the law's transform and reaching term on sigma_hat minus an
  auxiliary state driven by what the actuator bound ``controller.limit`` cuts from mu
  (:func:`fptfc_mj.method.variants.saturation_auxiliary_rate`; numpy path).

docs/method.md, "Departures from the paper", says why; docs/robots.md has the measurements.

Their stage kernels (:mod:`fptfc_mj.stage`, ``kernel(what, ctx)``) are the paper
controller's (:meth:`FptfcController.kernel`) with each departure's own kernel before them,
calling the same equations' twins: the prediction writes the carried-forward broadcasts
where the law reads the received ones; the odometry is drawn a chunk of steps ahead (each
variant's stream in step order, the draws the stage methods take) and corrects the velocity
estimate from the state the last Euler step left (so that running a step again gives the
same estimate), the last step's input and measured velocity kept by the advance kernel.

A batched controller is built from the first variant of its group (the core groups variants
by :func:`fptfc_mj.sim.core.controller_key`); these controllers' factories add the seed and
``realism.delay``'s latency to that key (``batch_key`` in controllers/builtin.py), so
variants differing there get a controller each, with their own latency and odometry stream.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fptfc_mj.controllers import fptfc
from fptfc_mj.controllers.base import Reference
from fptfc_mj.controllers.fptfc import FptfcController, params_from_scenario
from fptfc_mj.method import _compile, control
from fptfc_mj.method._compile import twins
from fptfc_mj.method.variants import (
    measured_motion_velocity,
    predicted_broadcast,
    saturation_auxiliary_rate,
)
from fptfc_mj.stage import GO, Kernel

ODOMETRY_NOISE = 0.02
"""Standard deviation of the measured velocity, m/s per axis and control sample: wheel
odometry from 2 mm-resolution encoder counts over a 10 ms period, or an IMU's integrated
acceleration, are of this order (an assumption; the plant has no encoder model)."""

AUX_RATE = 5.0
"""kappa of the saturation auxiliary system, 1/s: lambda forgets a saturation in ~0.2 s."""

STREAM_ODOMETRY = 101
"""The odometry noise's random stream of the scenario's seed (the realism stages use 1, 2)."""


def channel_latency(sc) -> float:
    """The latency the neighbours' broadcasts arrive with, s (``realism.delay``; 0 without
    it): what a receiver knows from the packets' time stamps."""
    d = sc.realism.delay
    return 0.0 if d is None else float(d.latency)


class PredictedBroadcast(FptfcController):
    """The paper's controller with every received neighbour state carried forward over the
    channel's latency (:func:`predicted_broadcast`) with its desired acceleration
    (``predict``; False keeps the received states as they are, the paper's (4.17))."""

    def __init__(self, sc, followers: int, *, predict: bool = True, **kwargs):
        super().__init__(params_from_scenario(sc), followers, **kwargs)
        self.delay = channel_latency(sc) if predict else 0.0

    def predicted(self, ref: Reference, received):
        """``received`` (s0, s1) carried forward over the latency with each neighbour's
        desired acceleration; as it is without a latency or a broadcast."""
        if received is None or self.delay <= 0.0:
            return received
        acc = ref.leader[:, None, 2] + ref.offset[:, :, 2]
        return predicted_broadcast(received[0], received[1], acc, self.delay)

    def command(self, ref: Reference, received=None) -> np.ndarray:
        return super().command(ref, self.predicted(ref, received))

    def kernel(self, what: str, ctx):
        """The paper controller's stage kernels; ``"command"`` with the received broadcasts
        carried forward first (where a channel delivers them and the latency is positive):
        the law then reads the predicted states where it reads the received ones."""
        found = super().kernel(what, ctx)
        if what != "command" or not isinstance(found, Kernel) or not ctx.received \
                or self.delay <= 0.0:
            return found
        bus = ctx.bus
        shape = bus.recv0.shape
        p0, p1 = np.zeros(shape), np.zeros(shape)
        return Kernel(_predicted_command, PredictView(
            self.delay, p0, p1, bus._replace(recv0=p0, recv1=p1), found.view, ctx.tables))


class MeasuredMotionObserver(PredictedBroadcast):
    """The paper's controller whose observer integrates the robot's measured acceleration
    (the change of its measured velocity) instead of the input
    (:func:`measured_motion_velocity`).

    The loop hands it the robots' state (``needs_true_state``); it reads the velocity only,
    adds the odometry noise and keeps the previous sample and input to correct the last
    step of (4.7). Positions still come from the sensors alone (with their noise and bias).
    ``predict``: the received broadcasts carried forward too (:class:`PredictedBroadcast`).
    """

    needs_true_state = True

    def __init__(self, sc, followers: int, *, predict: bool = False, **kwargs):
        super().__init__(sc, followers, predict=predict, **kwargs)
        self.noise = ODOMETRY_NOISE
        self.seed = sc.seed

    def reset(self, batch: int) -> None:
        self._measured_state(batch)
        super().reset(batch)       # (the compiled path's warm-up steps once: anew after it)
        self._measured_state(batch)

    def _measured_state(self, batch: int) -> None:
        # one stream per variant, each the scenario's: a variant of a batch draws what its
        # single run draws (as the realism stages do)
        self.rngs = [np.random.default_rng([self.seed, STREAM_ODOMETRY]) for _ in range(batch)]
        shape = (batch, self.n, 2)
        #: the steps observed so far (the row of the next one's odometry noise)
        self.steps = np.zeros(1, np.int64)
        #: the measured velocity of this step and the last, the last step's input, and the
        #: velocity estimate its Euler step left (before this step's correction)
        self.v_now, self.v_prev, self.u_prev, self.s1_free = (np.zeros(shape)
                                                              for _ in range(4))
        self._table = np.zeros((0, *shape))   # noise rows _base .. _base + len - 1
        self._base = 0
        self._mm_views = None

    def noise_rows(self, k0: int, k1: int) -> np.ndarray:
        """(rows, B, N, 2) the odometry noise of steps k0 .. (at least) k1 - 1 (row 0 is step
        k0): each variant's stream drawn in step order, once, a chunk at a time."""
        drawn = self._base + len(self._table)
        if k1 > drawn:
            new = np.stack([g.standard_normal((k1 - drawn, self.n, 2)) for g in self.rngs],
                           axis=1)
            self._table = np.concatenate([self._table[k0 - self._base:], new])
            self._base = k0
        return self._table[k0 - self._base:]

    def odometry(self, v: np.ndarray, k: int) -> np.ndarray:
        """The measured velocity of step k: ``v`` (batch, N, 2) plus each variant's noise."""
        return v + self.noise * self.noise_rows(k, k + 1)[0]

    def observe(self, w: np.ndarray, true_state=None) -> None:
        if true_state is not None:
            k = int(self.steps[0])
            self.v_now[...] = self.odometry(true_state[1], k)
            if k > 0:   # the last Euler step of (4.7) on the measured motion
                self.s1_hat = measured_motion_velocity(self.s1_free, self.v_now, self.v_prev,
                                                       self.u_prev, self.dt)
        super().observe(w)

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        self.dt = dt
        super().advance(u_observer, dt)
        self.u_prev[...] = u_observer
        self.s1_free[...] = self.s1_hat
        self.v_prev[...] = self.v_now
        self.steps[0] += 1

    def kernel(self, what: str, ctx):
        """The kernels of :class:`PredictedBroadcast`, with the odometry and the velocity
        estimate's correction first in the step's first of them (``"broadcast"`` where a
        channel delivers the broadcasts: they send the corrected estimate, as
        :meth:`observe` precedes them; else ``"command"``), and ``"advance"`` with what the
        next step's correction needs after."""
        found = super().kernel(what, ctx)
        if what not in ("broadcast", "command", "advance") or not isinstance(found, Kernel):
            return found
        if self._mm_views is None or self._mm_views[0] is not ctx:
            self._mm_views = (ctx, MeasuredView(
                self.noise, self.noise_rows(ctx.k0, ctx.k1), ctx.k0, self.v_now, self.v_prev,
                self.u_prev, self.s1_free, self.s1_hat, self.steps, ctx.dt,
                ctx.tables.followers))
        view = self._mm_views[1]
        if what == "broadcast":
            return Kernel(_observed_broadcast, ObservedBroadcast(view, found.view))
        if what == "command":
            return found if ctx.received else [Kernel(_odometry_stage, view), found]
        return [found, Kernel(_measured_advance_stage, view)]


class SaturationAware(MeasuredMotionObserver):
    """``fptfc_odometry_predict`` whose law (4.29) takes its transform (4.21)-(4.23) and
    reaching term on z = sigma_hat - lambda, lambda the auxiliary state of
    :func:`saturation_auxiliary_rate` driven by F (sat(mu) - mu) at the bound
    ``controller.limit`` (which the loop also applies; without it lambda stays 0 and this is
    ``fptfc_odometry_predict``). sigma_hat itself is what is logged and judged. The numpy
    path (the compiled kernel computes the transform inside)."""

    def __init__(self, sc, followers: int):
        super().__init__(sc, followers, predict=True, compiled=False)
        limit = sc.controller.limit
        self.limit = np.inf if limit is None else float(limit)   # none: lambda stays 0
        self.kappa = AUX_RATE

    def reset(self, batch: int) -> None:
        super().reset(batch)
        self.lam = np.zeros((batch, self.n, 2))
        self.excess = np.zeros((batch, self.n, 2))

    def command(self, ref: Reference, received=None) -> np.ndarray:
        p, lead, off = self.p, ref.leader, ref.offset
        received = self.predicted(ref, received)
        r0, r1 = (None, None) if received is None else received
        e0 = control.consensus_error(p.F, self.s0_hat, lead[:, None, 0], off[:, :, 0], r0)
        e1 = control.consensus_error(p.F, self.s1_hat, lead[:, None, 1], off[:, :, 1], r1)
        h2 = control.formation_term(p.F, off[:, :, 2])
        self.sigma = control.sliding_surface(e0, e1, p.gamma)
        self.sigma_bar, _, self.clipped = control.transform(self.sigma, ref.rho, p.clip)
        z = self.sigma - self.lam
        _, eps, _ = control.transform(z, ref.rho, p.clip)
        mu = control.control_law(
            eps=eps, e1=e1, sigma=z, h2=h2, innovation=self.innovation,
            s0_acc=lead[:, None, 2], beta1=self.beta1, beta2=self.beta2, feats=self.feats,
            F_inv=p.F_inv, gamma=p.gamma, chi1=p.chi1, chi2=p.chi2, varrho=p.varrho,
            K=control.envelope_rate(ref.rho, ref.rho_dot), y1=p.y1, y2=p.y2)
        self.excess = p.F @ (np.minimum(np.maximum(mu, -self.limit), self.limit) - mu)
        return mu

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        super().advance(u_observer, dt)
        self.lam = self.lam + dt * saturation_auxiliary_rate(self.lam, self.excess, self.kappa)


def make(kind: str, sc, followers: int) -> FptfcController:
    """The variant ``kind`` (one of :data:`KINDS`) for scenario ``sc``."""
    if kind == "fptfc_predict":
        return PredictedBroadcast(sc, followers)
    if kind == "fptfc_odometry":
        return MeasuredMotionObserver(sc, followers)
    if kind == "fptfc_odometry_predict":
        return MeasuredMotionObserver(sc, followers, predict=True)
    if kind == "fptfc_saturation":
        return SaturationAware(sc, followers)
    raise ValueError(f"unknown variant {kind!r}; variants are: {', '.join(KINDS)}")


KINDS = ("fptfc_predict", "fptfc_odometry", "fptfc_odometry_predict", "fptfc_saturation")
"""The variants' ``controller.kind`` names."""


# --------------------------------------------------------------------------- stage kernels

class PredictView(NamedTuple):
    """:class:`PredictedBroadcast`'s command kernel's view."""

    delay: float
    p0: np.ndarray
    """(B, N, 2) the received position estimates carried forward"""
    p1: np.ndarray
    bus: tuple
    """the step's bus with ``p0``, ``p1`` where the received states are"""
    law: tuple
    """the paper controller's view (:class:`fptfc_mj.controllers.fptfc.FptfcView`)"""
    tables: tuple


@_compile.kernel
def _predicted_command(k, bus, view):
    """:meth:`PredictedBroadcast.predicted` of the received broadcasts (each neighbour's
    desired acceleration: the leader's broadcast plus its slot's), then the paper's command
    on them."""
    T = view.tables
    fi = T.followers
    for b in range(bus.recv0.shape[0]):
        off = T.offsets[T.offset_of[b], k]
        for m in range(fi.size):
            for a in range(2):
                acc = T.leader[k, b, 2, a] + off[fi[m], 2, a]
                view.p0[b, m, a], view.p1[b, m, a] = twins.predicted_broadcast(
                    bus.recv0[b, m, a], bus.recv1[b, m, a], acc, view.delay)
    return fptfc._command_stage(k, view.bus, view.law)


class MeasuredView(NamedTuple):
    """:class:`MeasuredMotionObserver`'s kernels' view."""

    noise: float
    table: np.ndarray
    """(rows, B, N, 2) odometry noise from step ``base`` on"""
    base: int
    v_now: np.ndarray
    v_prev: np.ndarray
    u_prev: np.ndarray
    s1_free: np.ndarray
    s1_hat: np.ndarray
    steps: np.ndarray
    dt: float
    followers: np.ndarray


@_compile.kernel
def _odometry_stage(k, bus, view):
    """:meth:`MeasuredMotionObserver.observe`'s part: the measured velocity of step k (the
    followers' true velocity state plus the noise) and, after the first step, the velocity
    estimate from the one the last Euler step left (:func:`measured_motion_velocity`)."""
    fi = view.followers
    row = view.table[k - view.base]
    for b in range(row.shape[0]):
        for m in range(fi.size):
            for a in range(2):
                v = bus.s1[b, fi[m], a] + view.noise * row[b, m, a]
                view.v_now[b, m, a] = v
                if view.steps[0] > 0:
                    view.s1_hat[b, m, a] = twins.measured_motion_velocity(
                        view.s1_free[b, m, a], v, view.v_prev[b, m, a], view.u_prev[b, m, a],
                        view.dt)
    return GO


class ObservedBroadcast(NamedTuple):
    """:class:`MeasuredMotionObserver`'s broadcast kernel's view."""

    measured: MeasuredView
    law: tuple
    """the paper controller's view"""


@_compile.kernel
def _observed_broadcast(k, bus, view):
    """:func:`_odometry_stage`, then the broadcast of the corrected estimates."""
    _odometry_stage(k, bus, view.measured)
    return fptfc._broadcast_stage(k, bus, view.law)


@_compile.kernel
def _measured_advance_stage(k, bus, view):
    """:meth:`MeasuredMotionObserver.advance`'s part after the paper's Euler step: what the
    next step's correction reads (this step's input, the estimate its Euler step left, its
    measured velocity); one more step observed."""
    view.u_prev[...] = bus.u_obs
    view.s1_free[...] = view.s1_hat
    view.v_prev[...] = view.v_now
    view.steps[0] += 1
    return GO
