"""Pieces the baseline controllers share: the plain observer and the formation errors.

- :class:`LinearObserver`: the observer (4.7) without networks (a Luenberger observer; with
  high-gain gains, a high-gain observer), driven by the input the loop hands it.
- :class:`FormationController`: consensus errors (4.17) on the controller's estimates, the
  estimated sliding variable (4.19) and its normalisation (4.21), logged for every baseline
  (with the scenario's gamma) so that envelope metrics compare like with like.

Each has a compiled path too (where numba is present, ``FPTFC_MJ_JIT=0`` turns it off):
:func:`_formation_kernel` computes the errors, the surface, the transform and any
baseline's law in one call, with each equation's compiled twin; :func:`_observer_kernel`
integrates the plain observer.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fptfc_mj.controllers.base import FollowerController, Reference
from fptfc_mj.controllers.fptfc import _consensus_errors, _differences, _graph_arrays, f_matrices
from fptfc_mj.method import _compile, control, observer
from fptfc_mj.method._compile import twins


class LawParams(NamedTuple):
    """The gains of :func:`_formation_kernel`'s laws, by name (a law leaves the ones it does
    not use at 0)."""

    gamma: float
    clip: float
    y1: float = 0.0
    y2: float = 0.0
    k1: float = 0.0
    k2: float = 0.0
    apow: float = 0.0
    varrho: float = 0.0
    observed: float = 0.0
    """1.0 where the law has the innovation term (an observer), else 0.0"""


class LinearObserver:
    """Observer (4.7) with r_hat = 0: gains (y1, y2), estimates start at (s0_init, s1_init)."""

    def __init__(self, y1: float, y2: float, s0_init: float = 0.0, s1_init: float = 0.0):
        self.y1, self.y2 = y1, y2
        self.s0_init, self.s1_init = s0_init, s1_init
        self.compiled = False   # set by the controller that owns it

    def reset(self, shape: tuple[int, ...]) -> None:
        self.s0_hat = np.full(shape, self.s0_init)
        self.s1_hat = np.full(shape, self.s1_init)
        self._zero = np.zeros(shape)

    def observe(self, w: np.ndarray) -> None:
        self.w = w
        self.innovation = w - self.s0_hat

    def advance(self, u: np.ndarray, dt: float) -> None:
        if self.compiled:
            c = np.ascontiguousarray
            self.s0_hat, self.s1_hat = _observer_kernel(c(self.s0_hat), c(self.s1_hat),
                                                        c(self.w), c(u), self.y1, self.y2, dt)
            return
        d0, d1 = observer.observer_rhs(self.s0_hat, self.s1_hat, self.w, u, self._zero,
                                       self._zero, y1=self.y1, y2=self.y2)
        self.s0_hat = self.s0_hat + dt * d0
        self.s1_hat = self.s1_hat + dt * d1


class FormationController(FollowerController):
    """Base of the baselines: F, gamma, the envelope; subclasses set ``s0_hat``/``s1_hat``
    (through an observer or the true state) and implement :meth:`law`."""

    #: the law of :func:`_formation_kernel` (a subclass's :meth:`law`)
    LAW = -1

    def __init__(self, sc, followers: int, *, compiled: bool | None = None):
        self.n = followers
        self.F, self.F_inv = f_matrices(sc)
        self.gamma = sc.controller.gamma
        self.clip = sc.performance.clip
        self.compiled = _compile.enabled() if compiled is None else compiled
        if self.compiled:
            if _compile.numba is None:
                raise ValueError("the compiled path needs numba")
            self._graph = _graph_arrays(self.F, self.F_inv)
            self._inv_degree = 1.0 / self._graph.diag

    def law_params(self) -> LawParams:
        """The :class:`LawParams` of :func:`_formation_kernel`."""
        raise NotImplementedError

    def law_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """(w, z2) for :func:`_formation_kernel`: the sensed positions where the law has an
        innovation term, the ESO's disturbance estimate where it has one (else any
        (B, N, 2) arrays)."""
        return self.s0_hat, self.s0_hat

    def reset(self, batch: int) -> None:
        """Subclasses set their state, then call this: on the compiled path it compiles (or
        loads from the cache) the kernels now, outside the step loop, with one step on zero
        inputs after which every attribute is put back."""
        if not self.compiled:
            return
        _compile.announce("baseline")
        obs = getattr(self, "obs", None)
        saved, saved_obs = dict(vars(self)), None if obs is None else dict(vars(obs))
        zero = np.zeros((batch, self.n, 2))
        ref = Reference(leader=np.zeros((batch, 3, 2)), offset=np.zeros((batch, self.n, 3, 2)),
                        rho=np.ones(batch), rho_dot=np.zeros(batch))
        if self.needs_true_state:
            self.observe(zero, true_state=(zero, zero))
        else:
            self.observe(zero)
        self.command(ref, None)
        self.advance(zero, 1e-3)
        vars(self).clear()
        vars(self).update(saved)
        if obs is not None:
            vars(obs).clear()
            vars(obs).update(saved_obs)

    def errors(self, ref: Reference, received):
        """(e0, e1, h2) of (4.17)/(4.18) on this controller's estimates."""
        lead, off = ref.leader, ref.offset
        r0, r1 = (None, None) if received is None else received
        e0 = control.consensus_error(self.F, self.s0_hat, lead[:, None, 0], off[:, :, 0], r0)
        e1 = control.consensus_error(self.F, self.s1_hat, lead[:, None, 1], off[:, :, 1], r1)
        return e0, e1, control.formation_term(self.F, off[:, :, 2])

    def command(self, ref: Reference, received=None) -> np.ndarray:
        if self.compiled:
            return self._command_compiled(ref, received)
        e0, e1, h2 = self.errors(ref, received)
        self.sigma = control.sliding_surface(e0, e1, self.gamma)
        self.sigma_bar, self.eps, self.clipped = control.transform(self.sigma, ref.rho,
                                                                   self.clip)
        return self.law(ref, e0, e1, h2)

    def law(self, ref: Reference, e0, e1, h2) -> np.ndarray:
        raise NotImplementedError

    def _command_compiled(self, ref: Reference, received) -> np.ndarray:
        rho = np.asarray(ref.rho, dtype=float).reshape(-1)
        rho_dot = np.asarray(ref.rho_dot, dtype=float).reshape(-1)
        has_recv = received is not None
        r0, r1 = received if has_recv else (self.s0_hat, self.s1_hat)
        w, z2 = self.law_inputs()
        P = LawParams(*(float(x) for x in self.law_params()))  # one specialisation: floats
        Fp, Fi, Fd, diag, pin, Gp, Gi, Gd = self._graph
        c = np.ascontiguousarray   # one compiled specialisation: C-ordered arrays
        (mu, self.sigma, self.sigma_bar, self.eps, self.clipped, innovation,
         feedback) = _formation_kernel(self.LAW, c(self.s0_hat), c(self.s1_hat), c(w), c(z2),
                                       c(ref.leader), c(ref.offset), rho, rho_dot, c(r0),
                                       c(r1), has_recv, Fp, Fi, Fd, diag, pin, Gp, Gi, Gd,
                                       self._inv_degree, P)
        if Gp.size == 0 and self.LAW in (LAW_FTSMC, LAW_PPC):  # F^{-1} a sparse LU
            mu = control.equivalent_rest(self.F_inv @ feedback, innovation,
                                         ref.leader[:, None, 2], P.gamma, P.y1, P.y2)
        return mu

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
        self.obs.compiled = self.compiled
        self.obs.reset((batch, self.n, 2))
        super().reset(batch)

    def observe(self, w: np.ndarray) -> None:
        self.obs.observe(w)

    def law_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        return self.obs.w, self.s0_hat

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        self.obs.advance(u_observer, dt)


def luenberger(sc) -> LinearObserver:
    """The plain observer of a scenario: (4.7) without networks, the same y1, y2 and initial
    estimates as the NN observer."""
    o = sc.observer
    return LinearObserver(o.y1, o.y2, o.initial_position, o.initial_velocity)


# --------------------------------------------------------------------------- compiled path

#: laws of :func:`_formation_kernel`
LAW_FTSMC, LAW_LINEAR, LAW_PPC, LAW_ADRC = 0, 1, 2, 3



@_compile.kernel
def _formation_kernel(law, s0h, s1h, w, z2, lead, off, rho, rho_dot, recv0, recv1, has_recv,
                      Fp, Fi, Fd, diag, pin, Gp, Gi, Gd, inv_degree, P):
    """One control step of a baseline for every variant: consensus errors (4.17)/(4.18),
    surface (4.19), transform (4.21)-(4.23) and the law ``law`` (LAW_*): the equivalent
    control with the finite-time reaching law (ftsmc) or with K sigma + varrho eps (ppc),
    the linear consensus law (linear), or that law minus the ESO's estimate (adrc).

    Returns (mu, sigma, sigma_bar, eps, clipped, innovation, feedback); where the law needs
    F^{-1} and ``Gp`` is empty (a sparse LU), ``mu`` is left for the caller to complete
    from ``feedback``."""
    B, N = s0h.shape[0], s0h.shape[1]
    gamma, clip, y1, y2, k1, k2, apow, varrho = (P.gamma, P.clip, P.y1, P.y2, P.k1, P.k2,
                                                 P.apow, P.varrho)
    observed = P.observed != 0.0
    mu = np.zeros((B, N, 2))
    sigma = np.empty((B, N, 2))
    sigma_bar = np.empty((B, N, 2))
    eps_out = np.empty((B, N, 2))
    clipped = np.empty((B, N, 2), np.bool_)
    innovation = np.zeros((B, N, 2))
    feedback = np.zeros((B, N, 2))
    D = np.empty((3, N, 2))
    E = np.empty((3, N, 2))
    for b in range(B):
        rb = rho[b if rho.size > 1 else 0]
        K = twins.envelope_rate(rb, rho_dot[b if rho_dot.size > 1 else 0])
        _differences(b, s0h, s1h, lead, off, recv0, recv1, has_recv, D)
        for m in range(N):
            _consensus_errors(b, m, D, s0h, s1h, lead, recv0, recv1, has_recv, Fp, Fi, Fd,
                              diag, pin, E)
            for a in range(2):
                if observed:
                    innovation[b, m, a] = w[b, m, a] - s0h[b, m, a]
                e0, e1, h2 = E[0, m, a], E[1, m, a], E[2, m, a]
                sg = twins.sliding_surface(e0, e1, gamma)
                sb, eps, cl = twins.transform(sg, rb, clip)
                sigma[b, m, a] = sg
                sigma_bar[b, m, a] = sb
                eps_out[b, m, a] = eps
                clipped[b, m, a] = cl
                if law == 0:
                    reach = twins.reaching_law(sg, k1, k2, apow)
                    feedback[b, m, a] = twins.feedback(h2, e1, reach, gamma)
                elif law == 2:
                    reach = twins.prescribed_reaching(sg, eps, K, varrho)
                    feedback[b, m, a] = twins.feedback(h2, e1, reach, gamma)
                else:
                    mu0 = twins.linear_input(e0, e1, lead[b, 2, a], off[b, m, 2, a],
                                             inv_degree[m], k1, k2)
                    if law == 3:
                        mu0 = twins.disturbance_rejection(mu0, z2[b, m, a])
                    mu[b, m, a] = mu0
        if (law == 0 or law == 2) and Gp.size > 0:
            for m in range(N):
                for a in range(2):
                    fv = 0.0
                    for i in range(Gp[m], Gp[m + 1]):
                        fv += Gd[i] * feedback[b, Gi[i], a]
                    mu[b, m, a] = twins.equivalent_rest(fv, innovation[b, m, a], lead[b, 2, a],
                                                        gamma, y1, y2)
    return mu, sigma, sigma_bar, eps_out, clipped, innovation, feedback


@_compile.kernel
def _observer_kernel(s0h, s1h, w, u, y1, y2, dt):
    """One explicit Euler step of the observer (4.7) with r_hat = 0; new arrays."""
    B, N = s0h.shape[0], s0h.shape[1]
    n0 = np.empty((B, N, 2))
    n1 = np.empty((B, N, 2))
    for b in range(B):
        for m in range(N):
            for a in range(2):
                d0, d1 = twins.observer_rhs(s0h[b, m, a], s1h[b, m, a], w[b, m, a], u[b, m, a],
                                            0.0, 0.0, y1, y2)
                n0[b, m, a] = s0h[b, m, a] + dt * d0
                n1[b, m, a] = s1h[b, m, a] + dt * d1
    return n0, n1
