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

A batched controller is built from the first variant of its group (the core groups variants
by :func:`fptfc_mj.sim.core.controller_key`); these controllers' factories add the seed and
``realism.delay``'s latency to that key (``batch_key`` in controllers/builtin.py), so
variants differing there get a controller each, with their own latency and odometry stream.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.controllers.base import Reference
from fptfc_mj.controllers.fptfc import FptfcController, params_from_scenario
from fptfc_mj.method import control
from fptfc_mj.method.variants import (
    measured_motion_velocity,
    predicted_broadcast,
    saturation_auxiliary_rate,
)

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
        super().reset(batch)
        # one stream per variant, each the scenario's: a variant of a batch draws what its
        # single run draws (as the realism stages do)
        self.rngs = [np.random.default_rng([self.seed, STREAM_ODOMETRY]) for _ in range(batch)]
        self.v_prev = None
        self.u_prev = None

    def odometry(self, v: np.ndarray) -> np.ndarray:
        """The measured velocity: ``v`` (batch, N, 2) plus each variant's noise draw."""
        noise = np.stack([g.standard_normal(v.shape[1:]) for g in self.rngs])
        return v + self.noise * noise

    def observe(self, w: np.ndarray, true_state=None) -> None:
        if true_state is not None:
            v = self.odometry(true_state[1])
            if self.v_prev is not None:   # the last Euler step of (4.7) on the measured motion
                self.s1_hat = measured_motion_velocity(self.s1_hat, v, self.v_prev,
                                                       self.u_prev, self.dt)
            self.v_prev = v
        super().observe(w)

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        self.u_prev, self.dt = np.array(u_observer, float), dt
        super().advance(u_observer, dt)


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
