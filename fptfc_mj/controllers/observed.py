"""Pieces the baseline controllers share: the plain observer and the formation errors.

- :class:`LinearObserver`: the observer (4.7) without networks (a Luenberger observer; with
  high-gain gains, a high-gain observer), driven by the input the loop hands it.
- :class:`FormationController`: consensus errors (4.17) on the controller's estimates, the
  estimated sliding variable (4.19) and its normalisation (4.21), logged for every baseline
  (with the scenario's gamma) so that envelope metrics compare like with like.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.controllers.base import FollowerController, Reference
from fptfc_mj.controllers.fptfc import f_matrices
from fptfc_mj.method import control, observer


class LinearObserver:
    """Observer (4.7) with r_hat = 0: gains (y1, y2), estimates start at (s0_init, s1_init)."""

    def __init__(self, y1: float, y2: float, s0_init: float = 0.0, s1_init: float = 0.0):
        self.y1, self.y2 = y1, y2
        self.s0_init, self.s1_init = s0_init, s1_init

    def reset(self, shape: tuple[int, ...]) -> None:
        self.s0_hat = np.full(shape, self.s0_init)
        self.s1_hat = np.full(shape, self.s1_init)
        self._zero = np.zeros(shape)

    def observe(self, w: np.ndarray) -> None:
        self.w = w
        self.innovation = w - self.s0_hat

    def advance(self, u: np.ndarray, dt: float) -> None:
        d0, d1 = observer.observer_rhs(self.s0_hat, self.s1_hat, self.w, u, self._zero,
                                       self._zero, y1=self.y1, y2=self.y2)
        self.s0_hat = self.s0_hat + dt * d0
        self.s1_hat = self.s1_hat + dt * d1


class FormationController(FollowerController):
    """Base of the baselines: F, gamma, the envelope; subclasses set ``s0_hat``/``s1_hat``
    (through an observer or the true state) and implement :meth:`law`."""

    def __init__(self, sc, followers: int):
        self.n = followers
        self.F, self.F_inv = f_matrices(sc)
        self.gamma = sc.controller.gamma
        self.clip = sc.performance.clip

    def errors(self, ref: Reference, received):
        """(e0, e1, h2) of (4.17)/(4.18) on this controller's estimates."""
        lead, off = ref.leader, ref.offset
        r0, r1 = (None, None) if received is None else received
        e0 = control.consensus_error(self.F, self.s0_hat, lead[:, None, 0], off[:, :, 0], r0)
        e1 = control.consensus_error(self.F, self.s1_hat, lead[:, None, 1], off[:, :, 1], r1)
        return e0, e1, control.formation_term(self.F, off[:, :, 2])

    def command(self, ref: Reference, received=None) -> np.ndarray:
        e0, e1, h2 = self.errors(ref, received)
        self.sigma = control.sliding_surface(e0, e1, self.gamma)
        self.sigma_bar, self.eps, self.clipped = control.transform(self.sigma, ref.rho,
                                                                   self.clip)
        return self.law(ref, e0, e1, h2)

    def law(self, ref: Reference, e0, e1, h2) -> np.ndarray:
        raise NotImplementedError

    def broadcast(self) -> tuple[np.ndarray, np.ndarray]:
        return self.s0_hat, self.s1_hat

    def telemetry(self) -> dict[str, np.ndarray]:
        return {"sigma_hat": self.sigma, "sigma_bar": self.sigma_bar, "clipped": self.clipped}


class ObserverFormationController(FormationController):
    """A :class:`FormationController` whose estimates come from a :class:`LinearObserver`."""

    def __init__(self, sc, followers: int, obs: LinearObserver):
        super().__init__(sc, followers)
        self.obs = obs

    @property
    def s0_hat(self) -> np.ndarray:
        return self.obs.s0_hat

    @property
    def s1_hat(self) -> np.ndarray:
        return self.obs.s1_hat

    def reset(self, batch: int) -> None:
        self.obs.reset((batch, self.n, 2))

    def observe(self, w: np.ndarray) -> None:
        self.obs.observe(w)

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        self.obs.advance(u_observer, dt)


def luenberger(sc) -> LinearObserver:
    """The plain observer of a scenario: (4.7) without networks, the same y1, y2 and initial
    estimates as the NN observer."""
    o = sc.observer
    return LinearObserver(o.y1, o.y2, o.initial_position, o.initial_velocity)
