"""The baseline controllers of Table 1 (see docs/baselines.md for each one's equations and
information constraints).

- :class:`FtsmcController` (``ftsmc``): the paper's benchmark, a finite-time sliding-mode
  controller without prescribed performance and without the NN observer, on the plain
  Luenberger observer (4.7) with r_hat = 0 and the same y1, y2.
- :class:`LinearController` (``linear``): Ren & Beard linear consensus tracking, local gains.
- :class:`PpcController` (``ppc_oracle``, ``ppc_hgo``): the PPC law (4.29) without networks,
  on the true state (oracle) or on a high-gain observer.
- :class:`AdrcController` (``adrc``): extended state observer and linear consensus with the
  estimated total disturbance cancelled.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.controllers.base import Reference
from fptfc_mj.controllers.observed import (
    LAW_ADRC,
    LAW_FTSMC,
    LAW_LINEAR,
    LAW_PPC,
    FormationController,
    LawParams,
    LinearObserver,
    ObserverFormationController,
    luenberger,
)
from fptfc_mj.method import _compile, consensus, control, eso, observer, sliding_mode
from fptfc_mj.method._compile import twins


class _ObservedBaseline(ObserverFormationController):
    """A baseline on a :class:`LinearObserver` whose position estimate the loop may set:
    ``observer.start_at_sensed`` puts the first sensed positions there before the first
    step."""

    @property
    def s0_hat(self) -> np.ndarray:
        return self.obs.s0_hat

    @s0_hat.setter
    def s0_hat(self, value: np.ndarray) -> None:
        self.obs.s0_hat = np.array(value, float)


class FtsmcController(_ObservedBaseline):
    """mu = equivalent control with the reaching law k1 sig(sigma)^a + k2 sigma."""

    LAW = LAW_FTSMC

    def __init__(self, sc, followers: int):
        super().__init__(sc, followers, luenberger(sc))
        c = sc.controller
        self.k1, self.k2 = c.smc_gains
        self.a = c.smc_power

    def law_params(self) -> LawParams:
        return LawParams(self.gamma, self.clip, y1=self.obs.y1, y2=self.obs.y2, k1=self.k1,
                         k2=self.k2, apow=self.a, observed=1.0)

    def law(self, ref: Reference, e0, e1, h2) -> np.ndarray:
        reaching = sliding_mode.reaching_law(self.sigma, k1=self.k1, k2=self.k2, a=self.a)
        return control.equivalent_control(
            e1=e1, h2=h2, innovation=self.obs.innovation, s0_acc=ref.leader[:, None, 2],
            F_inv=self.F_inv, gamma=self.gamma, y1=self.obs.y1, y2=self.obs.y2,
            reaching=reaching)


class LinearController(_ObservedBaseline):
    """mu_m = s_{0,2} + l_{m,2} - (k1 e_{m,0} + k2 e_{m,1}) / (d_m + c_m)."""

    LAW = LAW_LINEAR

    def __init__(self, sc, followers: int):
        super().__init__(sc, followers, luenberger(sc))
        self.k1, self.k2 = sc.controller.linear_gains
        self.inv_degree = consensus.local_gain(self.F)

    def law_params(self) -> LawParams:
        return LawParams(self.gamma, self.clip, k1=self.k1, k2=self.k2)

    def law(self, ref: Reference, e0, e1, h2) -> np.ndarray:
        return consensus.linear_law(e0, e1, s0_acc=ref.leader[:, None, 2],
                                    offset_acc=ref.offset[:, :, 2], inv_degree=self.inv_degree,
                                    k1=self.k1, k2=self.k2)


class PpcController(_ObservedBaseline):
    """The PPC law (4.29) without networks: equivalent control with K sigma + varrho eps.

    With ``obs`` None it is the full-state oracle: :attr:`needs_true_state` is set and the
    estimates are the true state handed over by the loop (no innovation term).
    """

    LAW = LAW_PPC

    def __init__(self, sc, followers: int, obs: LinearObserver | None):
        super().__init__(sc, followers, obs)
        self.needs_true_state = obs is None
        self.varrho = sc.controller.varrho
        self._s = None

    def law_params(self) -> LawParams:
        if self.obs is None:  # the oracle: no innovation term
            return LawParams(self.gamma, self.clip, varrho=self.varrho)
        return LawParams(self.gamma, self.clip, y1=self.obs.y1, y2=self.obs.y2,
                         varrho=self.varrho, observed=1.0)

    def law_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        return (self.s0_hat, self.s0_hat) if self.obs is None else super().law_inputs()

    @property
    def s0_hat(self) -> np.ndarray:
        return self._s[0] if self.obs is None else self.obs.s0_hat

    @s0_hat.setter
    def s0_hat(self, value: np.ndarray) -> None:
        """The observer's position estimate; the oracle's stand-in for the true position
        until :meth:`observe` hands it over (its estimates are the true state)."""
        if self.obs is None:
            self._s = (np.array(value, float), self._s[1])
        else:
            self.obs.s0_hat = np.array(value, float)

    @property
    def s1_hat(self) -> np.ndarray:
        return self._s[1] if self.obs is None else self.obs.s1_hat

    def reset(self, batch: int) -> None:
        if self.obs is not None:
            self.obs.compiled = self.compiled
            self.obs.reset((batch, self.n, 2))
        else:   # the true state is handed over at each observe; zero until the first
            self._s = (np.zeros((batch, self.n, 2)), np.zeros((batch, self.n, 2)))
        FormationController.reset(self, batch)

    def observe(self, w: np.ndarray, true_state=None) -> None:
        if self.obs is None:
            if true_state is None:
                raise ValueError("the oracle controller needs the true state")
            self._s = (np.array(true_state[0], float), np.array(true_state[1], float))
        else:
            self.obs.observe(w)

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        if self.obs is not None:
            self.obs.advance(u_observer, dt)

    def law(self, ref: Reference, e0, e1, h2) -> np.ndarray:
        K = control.envelope_rate(ref.rho, ref.rho_dot)
        reaching = control.prescribed_reaching(self.sigma, self.eps, K=K, varrho=self.varrho)
        if self.obs is None:
            innovation, y1, y2 = 0.0, 0.0, 0.0
        else:
            innovation, y1, y2 = self.obs.innovation, self.obs.y1, self.obs.y2
        return control.equivalent_control(
            e1=e1, h2=h2, innovation=innovation, s0_acc=ref.leader[:, None, 2],
            F_inv=self.F_inv, gamma=self.gamma, y1=y1, y2=y2, reaching=reaching)


def high_gain_observer(sc) -> LinearObserver:
    """The high-gain observer of a scenario: (4.7) without networks, gains from
    ``controller.hgo_epsilon`` and ``controller.hgo_coefficients``."""
    c, o = sc.controller, sc.observer
    y1, y2 = observer.high_gain(*c.hgo_coefficients, c.hgo_epsilon)
    return LinearObserver(y1, y2, o.initial_position, o.initial_velocity)


class AdrcController(FormationController):
    """ESO per follower and axis; mu = linear consensus law on (z0, z1) minus z2.

    The ESO is driven by the command it issued (it cannot see omega: estimating it is its
    job), whatever ``observer.sees_attack`` says; ``advance``'s argument is not used.
    """

    LAW = LAW_ADRC

    def __init__(self, sc, followers: int):
        super().__init__(sc, followers)
        c, o = sc.controller, sc.observer
        self.k1, self.k2 = c.linear_gains
        self.l1, self.l2, self.l3 = eso.bandwidth_gains(c.eso_bandwidth)
        self.inv_degree = consensus.local_gain(self.F)
        self.init = (o.initial_position, o.initial_velocity)

    def law_params(self) -> LawParams:
        return LawParams(self.gamma, self.clip, k1=self.k1, k2=self.k2)

    def law_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        return self.s0_hat, self.z2

    def reset(self, batch: int) -> None:
        shape = (batch, self.n, 2)
        self.s0_hat = np.full(shape, self.init[0])
        self.s1_hat = np.full(shape, self.init[1])
        self.z2 = np.zeros(shape)
        self.mu = np.zeros(shape)
        super().reset(batch)

    def command(self, ref: Reference, received=None) -> np.ndarray:
        mu = super().command(ref, received)
        if self.compiled:   # the law's mu is what the ESO is driven by
            self.mu = mu
        return mu

    def observe(self, w: np.ndarray) -> None:
        self.w = w

    def law(self, ref: Reference, e0, e1, h2) -> np.ndarray:
        mu0 = consensus.linear_law(e0, e1, s0_acc=ref.leader[:, None, 2],
                                   offset_acc=ref.offset[:, :, 2], inv_degree=self.inv_degree,
                                   k1=self.k1, k2=self.k2)
        self.mu = eso.disturbance_rejection(mu0, self.z2)
        return self.mu

    def telemetry(self) -> dict[str, np.ndarray]:
        out = super().telemetry()
        out["disturbance_hat"] = self.z2
        return out

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        if self.compiled:
            c = np.ascontiguousarray
            self.s0_hat, self.s1_hat, self.z2 = _eso_kernel(
                c(self.s0_hat), c(self.s1_hat), c(self.z2), c(self.w), c(self.mu), self.l1,
                self.l2, self.l3, dt)
            return
        d0, d1, d2 = eso.eso_rhs(self.s0_hat, self.s1_hat, self.z2, self.w, self.mu,
                                 l1=self.l1, l2=self.l2, l3=self.l3)
        self.s0_hat = self.s0_hat + dt * d0
        self.s1_hat = self.s1_hat + dt * d1
        self.z2 = self.z2 + dt * d2




@_compile.kernel
def _eso_kernel(z0, z1, z2, w, u, l1, l2, l3, dt):
    """One explicit Euler step of the extended state observer; new arrays."""
    B, N = z0.shape[0], z0.shape[1]
    n0 = np.empty((B, N, 2))
    n1 = np.empty((B, N, 2))
    n2 = np.empty((B, N, 2))
    for b in range(B):
        for m in range(N):
            for a in range(2):
                d0, d1, d2 = twins.eso_rhs(z0[b, m, a], z1[b, m, a], z2[b, m, a], w[b, m, a],
                                           u[b, m, a], l1, l2, l3)
                n0[b, m, a] = z0[b, m, a] + dt * d0
                n1[b, m, a] = z1[b, m, a] + dt * d1
                n2[b, m, a] = z2[b, m, a] + dt * d2
    return n0, n1, n2
