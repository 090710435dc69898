"""The paper's controller: NN observer (4.7)/(4.10) and the PPC sliding-mode law (4.29).

Two forms of the network terms in the law: ``damping`` (the paper's (4.29), Young's bound
(4.27)) and ``cancel`` (the network estimates cancelled, certainty equivalence).

Two paths over the same equations: numpy on whole arrays, and compiled per-step kernels
(:func:`_step_kernel`, :func:`_advance_kernel`) that loop over batch, follower and axis and
call each equation's compiled twin (:mod:`fptfc_mj.method._compile`); only the sums over
centres and the graph products are written out in them (a sparse graph's global F^{-1}:
the compiled substitutions of :func:`fptfc_mj.method.graph.lu_solve` with SuperLU's
factors). The compiled path is taken where numba is present (``FPTFC_MJ_JIT=0`` turns it
off).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fptfc_mj.controllers.base import FollowerController, Reference
from fptfc_mj.method import _compile, control, graph, observer, rbf
from fptfc_mj.method._compile import twins
from fptfc_mj.scenario.derived import graph_matrices
from fptfc_mj.stage import Kernel


@dataclass(frozen=True)
class FptfcParams:
    """Gains of observer, networks, performance transform and law (Sec. 5 values)."""

    F: np.ndarray
    F_inv: np.ndarray
    y1: float
    y2: float
    centers: np.ndarray
    width: float
    xi: float
    alpha1: float
    alpha2: float
    gamma: float
    chi1: float
    chi2: float
    varrho: float
    clip: float
    s0_init: float = 0.0
    s1_init: float = 0.0
    beta_init: float = 0.0
    nn_terms: str = "damping"


def f_matrices(sc):
    """(F, the F^{-1} the law uses) of a scenario: ``controller.f_inverse`` global or
    diagonal (each follower divides by its own d_m + c_m). Dense arrays for
    ``graph.adjacency``; sparse operators (CSR product, sparse LU solve) for ``graph.edges``."""
    g = graph_matrices(sc)
    if sc.controller.f_inverse == "global":
        return g.F, g.F_inv
    if isinstance(g.F, graph.SparseOperator):
        import scipy.sparse  # a sparse graph: scipy.sparse is loaded already

        return g.F, graph.SparseOperator(scipy.sparse.diags_array(1.0 / g.F.diagonal()))
    return g.F, np.diag(1.0 / np.diag(g.F))


def params_from_scenario(sc, *, nn_terms: str = "damping") -> FptfcParams:
    """FptfcParams of a :class:`fptfc_mj.scenario.Scenario`."""
    F, F_inv = f_matrices(sc)
    return FptfcParams(
        F=F, F_inv=F_inv, nn_terms=nn_terms, y1=sc.observer.y1, y2=sc.observer.y2,
        centers=np.array(sc.network.centers, float), width=sc.network.width, xi=sc.network.xi,
        alpha1=sc.network.alpha[0], alpha2=sc.network.alpha[1], gamma=sc.controller.gamma,
        chi1=sc.controller.chi[0], chi2=sc.controller.chi[1], varrho=sc.controller.varrho,
        clip=sc.performance.clip, s0_init=sc.observer.initial_position,
        s1_init=sc.observer.initial_velocity, beta_init=sc.network.initial_weight)


class FptfcController(FollowerController):
    """Batched state: estimates (batch, N, 2) and weights (batch, N, 2, J).

    After :meth:`command`, the attributes ``sigma``, ``sigma_bar``, ``clipped``, ``r1_hat``,
    ``r2_hat`` hold the values of this step for logging.
    """

    def __init__(self, p: FptfcParams, followers: int, *, compiled: bool | None = None):
        """``compiled``: take the compiled kernels (default: where numba is present)."""
        if p.nn_terms not in ("damping", "cancel"):
            raise ValueError(f"nn_terms is 'damping' or 'cancel', got {p.nn_terms!r}")
        self.p = p
        self.n = followers
        self.gain = observer.weight_gain(p.y1, p.y2)
        self.compiled = _compile.enabled() if compiled is None else compiled
        if self.compiled:
            if _compile.numba is None:
                raise ValueError("the compiled path needs numba")
            self._graph = _graph_arrays(p.F, p.F_inv)
            if isinstance(p.F_inv, graph.SparseInverse):
                self._lu = p.F_inv.factors()
            self._params = Gains(*(float(x) for x in (
                p.y1, p.y2, p.width, p.xi, p.alpha1, p.alpha2, p.gamma, p.chi1, p.chi2,
                p.varrho, p.clip, self.gain)))
            self._centers = np.ascontiguousarray(p.centers, dtype=float)
            self._cancel = p.nn_terms == "cancel"

    def reset(self, batch: int) -> None:
        p, shape = self.p, (batch, self.n, 2)
        self.s0_hat = np.full(shape, p.s0_init)
        self.s1_hat = np.full(shape, p.s1_init)
        self.beta1 = np.full(shape + (p.centers.size,), p.beta_init)
        self.beta2 = np.full(shape + (p.centers.size,), p.beta_init)
        self._r_hat = np.empty(shape + (2,))        # telemetry buffers, refilled each step
        self._beta_norm = np.empty(shape + (2,))
        self._views = None
        if self.compiled:
            self._warm_up(shape)

    def _warm_up(self, shape: tuple[int, int, int]) -> None:
        """Compile (or load from the cache) the kernels for these shapes now, outside the
        step loop: one step on zero inputs, after which the state is reset."""
        _compile.announce("controller")
        state = (self.s0_hat, self.s1_hat, self.beta1, self.beta2)
        zero = np.zeros(shape)
        ref = Reference(leader=np.zeros((shape[0], 3, 2)),
                        offset=np.zeros((shape[0], shape[1], 3, 2)), rho=np.ones(shape[0]),
                        rho_dot=np.zeros(shape[0]))
        self.observe(zero)
        self.command(ref, None)
        self.advance(zero, 1e-3)
        self.s0_hat, self.s1_hat, self.beta1, self.beta2 = state

    def observe(self, w: np.ndarray) -> None:
        p = self.p
        self.w = w
        if self.compiled:  # the features are computed with the law, in one kernel
            return
        self.innovation = w - self.s0_hat
        self.feats = rbf.features(self.s0_hat, self.s1_hat, p.centers, p.width)
        self.r1_hat = rbf.output(self.beta1, self.feats)
        self.r2_hat = rbf.output(self.beta2, self.feats)

    def broadcast(self) -> tuple[np.ndarray, np.ndarray]:
        """What this follower sends its out-neighbours: its observer state (s0_hat, s1_hat)."""
        return self.s0_hat, self.s1_hat

    def command(self, ref: Reference, received=None) -> np.ndarray:
        if self.compiled:
            return self._command_compiled(ref, received)
        p = self.p
        lead, off = ref.leader, ref.offset
        r0, r1 = (None, None) if received is None else received
        e0 = control.consensus_error(p.F, self.s0_hat, lead[:, None, 0], off[:, :, 0], r0)
        e1 = control.consensus_error(p.F, self.s1_hat, lead[:, None, 1], off[:, :, 1], r1)
        h2 = control.formation_term(p.F, off[:, :, 2])
        self.sigma = control.sliding_surface(e0, e1, p.gamma)
        self.sigma_bar, eps, self.clipped = control.transform(self.sigma, ref.rho, p.clip)
        K = control.envelope_rate(ref.rho, ref.rho_dot)
        if p.nn_terms == "cancel":
            reaching = control.prescribed_reaching(self.sigma, eps, K=K, varrho=p.varrho)
            return (control.equivalent_control(
                e1=e1, h2=h2, innovation=self.innovation, s0_acc=lead[:, None, 2],
                F_inv=p.F_inv, gamma=p.gamma, y1=p.y1, y2=p.y2, reaching=reaching)
                + control.nn_cancellation(self.r1_hat, self.r2_hat, gamma=p.gamma))
        return control.control_law(
            eps=eps, e1=e1, sigma=self.sigma, h2=h2, innovation=self.innovation,
            s0_acc=lead[:, None, 2], beta1=self.beta1, beta2=self.beta2, feats=self.feats,
            F_inv=p.F_inv, gamma=p.gamma, chi1=p.chi1, chi2=p.chi2, varrho=p.varrho, K=K,
            y1=p.y1, y2=p.y2)

    def _command_compiled(self, ref: Reference, received) -> np.ndarray:
        rho = np.asarray(ref.rho, dtype=float).reshape(-1)
        rho_dot = np.asarray(ref.rho_dot, dtype=float).reshape(-1)
        has_recv = received is not None
        r0, r1 = received if has_recv else (self.s0_hat, self.s1_hat)
        c = np.ascontiguousarray   # one compiled specialisation: C-ordered arrays
        self.w = c(self.w)
        shape = self.s0_hat.shape
        mu, self.sigma, self.sigma_bar, self.innovation, feedback = (
            np.empty(shape) for _ in range(5))
        self.clipped = np.empty(shape, bool)
        self.feats = np.empty(shape + (self._centers.size,))
        _step_kernel(c(self.s0_hat), c(self.s1_hat), self.beta1, self.beta2, self.w,
                     c(ref.leader), c(ref.offset), rho, rho_dot, c(r0), c(r1), has_recv,
                     self._graph, self._centers, self._params, self._cancel,
                     StepOut(self._r_hat, self._beta_norm, mu, self.sigma, self.sigma_bar,
                             self.clipped, self.innovation, self.feats, feedback),
                     _scratch(shape), 0, shape[0])
        self.r1_hat, self.r2_hat = self._r_hat[..., 0], self._r_hat[..., 1]
        if self._graph.Gp.size == 0:  # F^{-1} only solves (a sparse LU): its own kernel
            finv = graph.lu_solve(feedback, *self._lu)
            mu = _finish_kernel(mu, finv, self.innovation, c(ref.leader), self._params)
        return mu

    def telemetry(self) -> dict[str, np.ndarray]:
        if self.compiled:  # filled by the kernel with the law
            return {"sigma_hat": self.sigma, "sigma_bar": self.sigma_bar,
                    "clipped": self.clipped, "r_hat": self._r_hat,
                    "beta_norm": self._beta_norm}
        r_hat = self._r_hat
        r_hat[..., 0], r_hat[..., 1] = self.r1_hat, self.r2_hat
        norms = self._beta_norm
        norms[..., 0] = np.vecdot(self.beta1, self.beta1)
        norms[..., 1] = np.vecdot(self.beta2, self.beta2)
        np.sqrt(norms, out=norms)
        return {"sigma_hat": self.sigma, "sigma_bar": self.sigma_bar, "clipped": self.clipped,
                "r_hat": r_hat, "beta_norm": norms}

    def kernel(self, what: str, ctx):
        """The controller's stage kernels (:mod:`fptfc_mj.stage`): ``"broadcast"``
        (its observer state into ``bus.recv0``/``recv1``), ``"command"`` (observe, command
        and log row k) and ``"advance"`` (the Euler step, in place), sharing one view per
        context; a reason string where it has none."""
        if not self.compiled:
            return "the controller steps on its numpy path"
        if self._views is None or self._views[0] is not ctx:
            self._views = (ctx, self._view(ctx))
        view = self._views[1]
        if what not in _STAGES:
            return None
        # a block at a time, but for the broadcast (the whole bus's) and a sparse graph's
        # global F^{-1} (one LU solve over every variant)
        blocks = what != "broadcast" and self._graph.Gp.size > 0
        return Kernel(_STAGES[what], view, blocks=blocks)

    def _view(self, ctx) -> FptfcView:
        B, N, J = self.s0_hat.shape[0], self.n, self.p.centers.size
        z = np.zeros
        a = ctx.log
        state = []
        for name in ("s0_hat", "s1_hat", "beta1", "beta2"):  # C order, written in place
            value = np.ascontiguousarray(getattr(self, name))
            setattr(self, name, value)
            state.append(value)
        out = StepOut(self._r_hat, self._beta_norm, mu=z((B, N, 2)), sigma=z((B, N, 2)),
                      sigma_bar=z((B, N, 2)), clipped=z((B, N, 2), bool),
                      innovation=z((B, N, 2)), feats=z((B, N, 2, J)), feedback=z((B, N, 2)))
        return FptfcView(
            *state, self._graph, self._centers, self._params, self._cancel,
            getattr(self, "_lu", _NO_LU), out, z((B, N, 2)), z((B, N, 3, 2)), z((B, 3, 2)),
            ctx.received,
            a["sigma_hat"], a["sigma_bar"], a["clipped"],
            a["r_hat"], a["beta_norm"], ctx.tables, ctx.dt, _scratch((B, N, 2)))

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        if self.compiled:
            c = np.ascontiguousarray
            new = [np.empty(x.shape) for x in (self.s0_hat, self.s1_hat, self.beta1,
                                               self.beta2)]
            _advance_kernel(c(self.s0_hat), c(self.s1_hat), self.beta1, self.beta2, self.w,
                            c(u_observer), self._r_hat, self.feats, self.innovation,
                            self._params, dt, *new, 0, self.s0_hat.shape[0])
            self.s0_hat, self.s1_hat, self.beta1, self.beta2 = new
            return
        p = self.p
        d0, d1 = observer.observer_rhs(self.s0_hat, self.s1_hat, self.w, u_observer,
                                       self.r1_hat, self.r2_hat, y1=p.y1, y2=p.y2)
        db1 = observer.weight_rhs(self.beta1, self.feats, self.innovation, xi=p.xi,
                                  alpha=p.alpha1, gain=self.gain)
        db2 = observer.weight_rhs(self.beta2, self.feats, self.innovation, xi=p.xi,
                                  alpha=p.alpha2, gain=self.gain)
        self.s0_hat = self.s0_hat + dt * d0
        self.s1_hat = self.s1_hat + dt * d1
        self.beta1 = self.beta1 + dt * db1
        self.beta2 = self.beta2 + dt * db2


# --------------------------------------------------------------------------- compiled path

class Gains(NamedTuple):
    """The kernels' gains, by name (:class:`FptfcParams`' numbers and the weight law's
    gain)."""

    y1: float
    y2: float
    width: float
    xi: float
    alpha1: float
    alpha2: float
    gamma: float
    chi1: float
    chi2: float
    varrho: float
    clip: float
    gain: float


_EMPTY_INT = np.zeros(0, np.int64)


def _graph_arrays(F, F_inv):
    """CSR arrays of F, its diagonal and row sums (c_m), and CSR arrays of the F^{-1} the
    law uses (empty where F^{-1} is a sparse LU that only solves)."""
    Fp, Fi, Fd = graph.csr_arrays(F)
    dense = F.toarray() if isinstance(F, graph.SparseOperator) else np.asarray(F, float)
    diag = np.ascontiguousarray(np.diagonal(dense), dtype=float)
    pin = np.asarray(F.sum(axis=1), dtype=float).ravel()
    inv = graph.csr_arrays(F_inv)
    if inv is None:
        inv = (_EMPTY_INT, _EMPTY_INT, np.zeros(0))
    return GraphRows(Fp, Fi, Fd, diag, pin, *inv)


class GraphRows(NamedTuple):
    """F and the F^{-1} the law uses, as the kernels read them (:func:`_graph_arrays`)."""

    Fp: np.ndarray
    """F's CSR row pointers"""
    Fi: np.ndarray
    """... column indices"""
    Fd: np.ndarray
    """... entries"""
    diag: np.ndarray
    """F's diagonal"""
    pin: np.ndarray
    """F's row sums c_m"""
    Gp: np.ndarray
    """F^{-1}'s CSR row pointers (empty where F^{-1} is a sparse LU that only solves)"""
    Gi: np.ndarray
    Gd: np.ndarray


class StepOut(NamedTuple):
    """What :func:`_step_kernel` fills, (B, N, 2) unless said."""

    r_hat: np.ndarray
    """(B, N, 2, 2) the networks' outputs"""
    beta_norm: np.ndarray
    """(B, N, 2, 2) |beta_1|, |beta_2|"""
    mu: np.ndarray
    sigma: np.ndarray
    sigma_bar: np.ndarray
    clipped: np.ndarray
    innovation: np.ndarray
    feats: np.ndarray
    """(B, N, 2, J) the features"""
    feedback: np.ndarray


class Scratch(NamedTuple):
    """:func:`_step_kernel`'s scratch: ``nn`` (B, N, 2) the network terms, ``D`` and ``E``
    (3, N, 2) what F multiplies and (e0, e1, h2), of one variant at a time."""

    nn: np.ndarray
    D: np.ndarray
    E: np.ndarray




@_compile.helper
def _differences(b, s0h, s1h, lead, off, recv0, recv1, has_recv, D):
    """What F multiplies in (4.17)/(4.18) for variant b, per follower n and axis, into
    ``D`` (3, N, 2): x_{n,tau} - s_{0,tau} - l_{n,tau} for tau = 0, 1 (from the received
    states where ``has_recv``: x_recv,n - l_{n,tau}, :func:`_received_errors` adds the
    rest) and l_{n,2}. Taken once per variant, not once per row of F that uses it; each
    entry is the expression a row sum would otherwise take in place, so the sums are the
    same numbers."""
    N = D.shape[1]
    if has_recv:
        for n in range(N):
            for a in range(2):
                D[0, n, a] = recv0[b, n, a] - off[b, n, 0, a]
                D[1, n, a] = recv1[b, n, a] - off[b, n, 1, a]
                D[2, n, a] = off[b, n, 2, a]
    else:
        for n in range(N):
            for a in range(2):
                D[0, n, a] = s0h[b, n, a] - lead[b, 0, a] - off[b, n, 0, a]
                D[1, n, a] = s1h[b, n, a] - lead[b, 1, a] - off[b, n, 1, a]
                D[2, n, a] = off[b, n, 2, a]


@_compile.helper
def _consensus_errors(b, m, D, s0h, s1h, lead, recv0, recv1, has_recv, Fp, Fi, Fd, diag,
                      pin, E):
    """(e0, e1, h2) of (4.17)/(4.18) for variant b, follower m, both axes, into E[:, m, :]:
    the row m of the graph products over :func:`_differences`, F in CSR arrays
    (:func:`_graph_arrays`), as :func:`fptfc_mj.method.control.consensus_error` and
    ``formation_term`` take them; from the received states where ``has_recv``."""
    if has_recv:
        _received_errors(b, m, D, s0h, s1h, lead, recv0, recv1, Fp, Fi, Fd, diag, pin, E)
    else:
        _own_errors(m, D, Fp, Fi, Fd, E)


@_compile.helper
def _own_errors(m, D, Fp, Fi, Fd, E):
    """:func:`_consensus_errors` from the followers' own estimates: row m of F times
    :func:`_differences`. Both axes in one row loop: six independent sums, each in the order
    of the row (the same numbers as one loop per axis, in about half the time)."""
    e00 = 0.0
    e01 = 0.0
    e10 = 0.0
    e11 = 0.0
    h20 = 0.0
    h21 = 0.0
    for i in range(Fp[m], Fp[m + 1]):
        n = Fi[i]
        f = Fd[i]
        e00 += f * D[0, n, 0]
        e01 += f * D[0, n, 1]
        e10 += f * D[1, n, 0]
        e11 += f * D[1, n, 1]
        h20 += f * D[2, n, 0]
        h21 += f * D[2, n, 1]
    E[0, m, 0] = e00
    E[0, m, 1] = e01
    E[1, m, 0] = e10
    E[1, m, 1] = e11
    E[2, m, 0] = -h20
    E[2, m, 1] = -h21


@_compile.helper
def _received_errors(b, m, D, s0h, s1h, lead, recv0, recv1, Fp, Fi, Fd, diag, pin, E):
    """:func:`_consensus_errors` from the states received from the neighbours
    (:func:`fptfc_mj.method.control.received_error`). One row loop per case, in helpers of
    their own: compiled, one helper with the branch inside its row loop cost ~6x as much
    at 1000 followers (measured)."""
    _own_errors(m, D, Fp, Fi, Fd, E)
    for a in range(2):
        E[0, m, a] = twins.received_error(E[0, m, a], diag[m], s0h[b, m, a], recv0[b, m, a],
                                          pin[m], lead[b, 0, a])
        E[1, m, a] = twins.received_error(E[1, m, a], diag[m], s1h[b, m, a], recv1[b, m, a],
                                          pin[m], lead[b, 1, a])


@_compile.helper
def _step_kernel(s0h, s1h, beta1, beta2, w, lead, off, rho, rho_dot, recv0, recv1, has_recv,
                 rows, centers, P, cancel, out, scratch, lo, hi):
    """Observe and command of one control step: features (Sec. 2.4), networks (4.8),
    consensus errors (4.17)/(4.18), surface (4.19), transform (4.21)-(4.23)
    and law (4.29) for variants lo .. hi - 1, the graph's ``rows`` a :class:`GraphRows`.
    Fills ``out`` (:class:`StepOut`); its ``mu`` lacks the F^{-1} product when ``rows.Gp``
    is empty (then :func:`_finish_kernel` completes it). ``scratch`` is a :class:`Scratch`
    (a stage kernel's view holds it, so that a step allocates nothing).

    Inlined into the command stage's kernel (a call would pass its arrays' hundreds of
    words on the stack: 0.4-0.5 us of the paper's step, measured); its calls take at most
    30 arguments, which Python passes without packing them (numba inlines no call with
    ``*args``)."""
    Fp, Fi, Fd, diag, pin = rows.Fp, rows.Fi, rows.Fd, rows.diag, rows.pin
    Gp, Gi, Gd = rows.Gp, rows.Gi, rows.Gd
    r_hat, beta_norm, mu, sigma = out.r_hat, out.beta_norm, out.mu, out.sigma
    sigma_bar, clipped, innovation = out.sigma_bar, out.clipped, out.innovation
    feats, feedback = out.feats, out.feedback
    nn, D, E = scratch.nn, scratch.D, scratch.E
    N, J = s0h.shape[1], centers.size
    y1, y2, width, gamma = P.y1, P.y2, P.width, P.gamma
    chi1, chi2, varrho, clip = P.chi1, P.chi2, P.varrho, P.clip
    for b in range(lo, hi):
        rb = rho[b if rho.size > 1 else 0]
        K = twins.envelope_rate(rb, rho_dot[b if rho_dot.size > 1 else 0])
        # the graph products first, in a loop of their own per case (a branch per follower
        # costs ~10% of this kernel at 1000 followers, measured)
        _differences(b, s0h, s1h, lead, off, recv0, recv1, has_recv, D)
        if has_recv:
            for m in range(N):
                _received_errors(b, m, D, s0h, s1h, lead, recv0, recv1, Fp, Fi, Fd, diag,
                                 pin, E)
        else:
            for m in range(N):
                _own_errors(m, D, Fp, Fi, Fd, E)
        for m in range(N):
            for a in range(2):
                innovation[b, m, a] = w[b, m, a] - s0h[b, m, a]
                r1 = 0.0
                r2 = 0.0
                f2 = 0.0
                q1 = 0.0
                q2 = 0.0
                for j in range(J):
                    f = twins.feature(s0h[b, m, a], s1h[b, m, a], centers[j], width)
                    feats[b, m, a, j] = f
                    r1 += beta1[b, m, a, j] * f
                    r2 += beta2[b, m, a, j] * f
                    f2 += f * f
                    q1 += beta1[b, m, a, j] * beta1[b, m, a, j]
                    q2 += beta2[b, m, a, j] * beta2[b, m, a, j]
                r_hat[b, m, a, 0] = r1
                r_hat[b, m, a, 1] = r2
                beta_norm[b, m, a, 0] = np.sqrt(q1)
                beta_norm[b, m, a, 1] = np.sqrt(q2)
                e0, e1, h2 = E[0, m, a], E[1, m, a], E[2, m, a]
                sg = twins.sliding_surface(e0, e1, gamma)
                sb, eps, cl = twins.transform(sg, rb, clip)
                sigma[b, m, a] = sg
                sigma_bar[b, m, a] = sb
                clipped[b, m, a] = cl
                reach = twins.prescribed_reaching(sg, eps, K, varrho)
                feedback[b, m, a] = twins.feedback(h2, e1, reach, gamma)
                if cancel:
                    nn[b, m, a] = twins.nn_cancellation(r1, r2, gamma)
                else:
                    nn[b, m, a] = twins.damping_term(eps, q1, q2, f2, gamma, chi1, chi2)
        for m in range(N):
            if Gp.size == 0:
                mu[b, m, 0] = nn[b, m, 0]
                mu[b, m, 1] = nn[b, m, 1]
                continue
            fv0 = 0.0   # both axes in one row loop, each sum in the row's order
            fv1 = 0.0
            for i in range(Gp[m], Gp[m + 1]):
                n = Gi[i]
                fv0 += Gd[i] * feedback[b, n, 0]
                fv1 += Gd[i] * feedback[b, n, 1]
            for a in range(2):
                fv = fv0 if a == 0 else fv1
                mu[b, m, a] = nn[b, m, a] + twins.equivalent_rest(fv, innovation[b, m, a],
                                                                  lead[b, 2, a], gamma, y1,
                                                                  y2)
    return 0


@_compile.kernel
def _finish_kernel(nn, finv_feedback, innovation, lead, P):
    """mu = network term + the equivalent control (4.29) from the F^{-1} product taken
    outside :func:`_step_kernel`."""
    B, N = nn.shape[0], nn.shape[1]
    gamma, y1, y2 = P.gamma, P.y1, P.y2
    mu = np.empty((B, N, 2))
    for b in range(B):
        for m in range(N):
            for a in range(2):
                mu[b, m, a] = nn[b, m, a] + twins.equivalent_rest(
                    finv_feedback[b, m, a], innovation[b, m, a], lead[b, 2, a], gamma, y1, y2)
    return mu


@_compile.helper
def _advance_kernel(s0h, s1h, beta1, beta2, w, u, r_hat, feats, innovation, P, dt, n0, n1,
                    nb1, nb2, lo, hi):
    """One explicit Euler step of the observer (4.7) and the weight law (4.10) into
    ``n0``, ``n1``, ``nb1``, ``nb2`` (new arrays on the numpy side, where the old ones may
    still be held; the state itself in a stage kernel: each entry is read before it is
    written)."""
    N, J = s0h.shape[1], feats.shape[3]
    y1, y2, xi, alpha1, alpha2, gain = P.y1, P.y2, P.xi, P.alpha1, P.alpha2, P.gain
    for b in range(lo, hi):
        for m in range(N):
            for a in range(2):
                d0, d1 = twins.observer_rhs(s0h[b, m, a], s1h[b, m, a], w[b, m, a], u[b, m, a],
                                            r_hat[b, m, a, 0], r_hat[b, m, a, 1], y1, y2)
                n0[b, m, a] = s0h[b, m, a] + dt * d0
                n1[b, m, a] = s1h[b, m, a] + dt * d1
                e = innovation[b, m, a]
                for j in range(J):
                    f = feats[b, m, a, j]
                    nb1[b, m, a, j] = beta1[b, m, a, j] + dt * twins.weight_rate(
                        beta1[b, m, a, j], f, e, xi, alpha1, gain)
                    nb2[b, m, a, j] = beta2[b, m, a, j] + dt * twins.weight_rate(
                        beta2[b, m, a, j], f, e, xi, alpha2, gain)
    return 0


# --------------------------------------------------------------------------- stage kernels

_NO_LU = (_EMPTY_INT, _EMPTY_INT, _EMPTY_INT, _EMPTY_INT, np.zeros(0), _EMPTY_INT, _EMPTY_INT,
          np.zeros(0), np.zeros(0))
"""The LU factors' place (:func:`fptfc_mj.method.graph.lu_arrays`) where F^{-1} is a
product."""


class FptfcView(NamedTuple):
    """The controller's arrays for its stage kernels (:meth:`FptfcController.kernel`)."""

    s0_hat: np.ndarray
    s1_hat: np.ndarray
    beta1: np.ndarray
    beta2: np.ndarray
    rows: GraphRows
    centers: np.ndarray
    params: Gains
    cancel: bool
    lu: tuple
    out: StepOut
    """what :func:`_step_kernel` fills"""
    w: np.ndarray
    """(B, N, 2) the followers' sensed positions of the step"""
    offset: np.ndarray
    """(B, N, 3, 2) their slots at t_k"""
    leader: np.ndarray
    """(B, 3, 2) the leader's broadcast at t_k"""
    has_recv: bool
    log_sigma_hat: np.ndarray
    log_sigma_bar: np.ndarray
    log_clipped: np.ndarray
    log_r_hat: np.ndarray
    log_beta_norm: np.ndarray
    tables: tuple
    dt: float
    scratch: Scratch
    """:func:`_step_kernel`'s scratch (:func:`_scratch`)"""


def _scratch(shape: tuple) -> Scratch:
    """:func:`_step_kernel`'s scratch for state of ``shape`` (B, N, 2)."""
    return Scratch(np.empty(shape), np.empty((3, *shape[1:])), np.empty((3, *shape[1:])))


@_compile.kernel
def _broadcast_stage(k, bus, view):
    """The followers' observer states, sent: into ``bus.recv0``/``recv1``."""
    bus.recv0[...] = view.s0_hat
    bus.recv1[...] = view.s1_hat
    return 0


@_compile.kernel
def _command_stage(k, bus, view):
    """Observe and command step k (:func:`_step_kernel`, :func:`_finish_kernel` after a
    sparse LU solve), mu into ``bus.u_cmd`` at the followers, and row k of the telemetry
    into the log."""
    T = view.tables
    fi = T.followers
    N = fi.size
    lo, hi = bus.block[0], bus.block[1]
    for b in range(lo, hi):
        off = T.offsets[T.offset_of[b], k]
        for a in range(2):
            for i in range(3):
                view.leader[b, i, a] = T.leader[k, b, i, a]
            for m in range(N):
                view.w[b, m, a] = bus.w[b, fi[m], a]
                for i in range(3):
                    view.offset[b, m, i, a] = off[fi[m], i, a]
    if view.has_recv:
        r0, r1 = bus.recv0, bus.recv1
    else:
        r0, r1 = view.s0_hat, view.s1_hat
    out = view.out
    _step_kernel(view.s0_hat, view.s1_hat, view.beta1, view.beta2, view.w, view.leader,
                 view.offset, T.rho[k], T.rho_dot[k], r0, r1, view.has_recv, view.rows,
                 view.centers, view.params, view.cancel, out, view.scratch, lo, hi)
    mu = out.mu
    if view.rows.Gp.size == 0:  # a sparse graph's global F^{-1}: its LU solve, the rest
        finv = graph.lu_solve(out.feedback, *view.lu)
        mu = _finish_kernel(mu, finv, out.innovation, view.leader, view.params)
    sigma, sigma_bar, clipped = out.sigma, out.sigma_bar, out.clipped
    for b in range(lo, hi):
        for m in range(N):
            r = fi[m]
            for a in range(2):
                bus.u_cmd[b, r, a] = mu[b, m, a]
                view.log_sigma_hat[k, b, r, a] = sigma[b, m, a]
                view.log_sigma_bar[k, b, r, a] = sigma_bar[b, m, a]
                view.log_clipped[k, b, r, a] = clipped[b, m, a]
                for n in range(2):
                    view.log_r_hat[k, b, r, a, n] = out.r_hat[b, m, a, n]
                    view.log_beta_norm[k, b, r, a, n] = out.beta_norm[b, m, a, n]
    return 0


@_compile.kernel
def _advance_stage(k, bus, view):
    """:func:`_advance_kernel` with what each observer sees (``view.u_obs`` is the core's
    ``observed input``), the state written in place."""
    return _advance_kernel(view.s0_hat, view.s1_hat, view.beta1, view.beta2, view.w,
                           bus.u_obs, view.out.r_hat, view.out.feats, view.out.innovation,
                           view.params, view.dt, view.s0_hat, view.s1_hat, view.beta1,
                           view.beta2, bus.block[0], bus.block[1])


_STAGES = {"broadcast": _broadcast_stage, "command": _command_stage, "advance": _advance_stage}
