"""The theory's preconditions of a scenario, computed without simulating.

What ``fptfc-mj check`` reports: the robots and their roles, the graph (spanning tree rooted
at the leader, eigenvalues of F, whether the adjacency's rows are normalised) and the
conditions the paper's results rest on, each satisfied or not:

- Sec. 2.1: every follower reachable from the leader (F = L + C non-singular);
- (4.4): A_m Hurwitz;
- Theorem 4.3: alpha_{m,n} > ||N_m^T Y_m^{-1}||^2 / 2, Xi > 0;
- (4.15): K_1 > 0, with S_m = :data:`S_SCALE` I (S_m is the designer's free choice in (4.5));
- (4.27)-(4.30), (4.32): chi_1, chi_2, varrho, gamma positive;
- Theorem 4.7: |sigma_hat_{m,y}(0)| < rho(0) per follower and axis, from the initial
  estimates, the leader reference and the offsets at t = 0;
- (4.2), Remark 4.1: the given velocities and accelerations of the leader reference and the
  offsets are the time derivatives of the given positions and velocities (checked by central
  differences over the control grid, tolerance :data:`DERIVATIVE_TOL`).

A failed condition is a warning: the scenario still runs, the theorem just does not cover it.
The scenario's own validity (schema, shapes, ranges) is checked by loading it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from fptfc_mj.method import control, graph, observer, rbf
from fptfc_mj.method.dynamics import drift
from fptfc_mj.scenario import robot_numbers, signals
from fptfc_mj.scenario.crosscheck import number_list
from fptfc_mj.scenario.derived import derived, graph_matrices
from fptfc_mj.scenario.schema import Scenario
from fptfc_mj.studies import budget

S_SCALE = 10.0
"""S_m = 10 I for K_1: any S_m > 5 I makes (S_m - 5 I)/2 positive definite (Remark 4.4);
larger S_m moves the observer term of K_1 towards its bound 1 / (2 lambda_max(R(I)))."""


DERIVATIVE_TOL = 1e-3
"""Largest |finite-difference derivative - given derivative| / max(1, max |given|) accepted."""


SETTLING_FRACTION = 0.02
"""The settling time is the time the slowest mode of (4.4) takes to decay to 2 %."""

DAMPING_TOL = 0.3
"""Below this damping ratio the observer error rings for many periods: a warning."""

COVERAGE_TOL = 0.1
"""A state is covered when some feature there reaches this value."""

COVERAGE_SHARE = 0.5
"""Networks that cover less than this share of the expected states output about their
initial weights over most of the run: a warning (zeta ~ r)."""

DIAGNOSTIC_SAMPLES = 2001
"""The expected states are sampled at most this many times over the horizon."""

RHO_SAMPLES = 10001
"""rho(t) is sampled this many times over [0, T_phi) to find its smallest value."""


@dataclass(frozen=True)
class Condition:
    """One precondition: where it comes from, whether it holds, and the numbers."""

    name: str
    source: str
    satisfied: bool
    detail: str


@dataclass
class Report:
    """What :func:`analyse` found."""

    robots: list[str]
    graph: list[str]
    conditions: list[Condition] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    observer: ObserverDiagnostics | None = None
    budget: budget.Budget | None = None

    @property
    def all_satisfied(self) -> bool:
        """Every precondition of the theory holds."""
        return all(c.satisfied for c in self.conditions)

    @property
    def within_budget(self) -> bool:
        """What the scenario asks of the robots is inside their drive's limits."""
        return self.budget is None or self.budget.within


def initial_sigma(sc: Scenario) -> tuple[np.ndarray, float]:
    """sigma_hat(0) (N, 2) of (4.19) from the initial estimates, and rho(0).

    The estimates start at ``observer.initial_position`` / ``initial_velocity`` for every
    follower (as the controller's reset sets them), or, with ``observer.start_at_sensed``,
    the position estimates at the first sensed positions (the initial positions plus any
    ``realism.sensor.bias``; the sensor's noise is random and left out). The consensus
    errors (4.17) use the leader reference and the followers' offsets at t = 0 and the
    graph's F, dense or sparse (:func:`fptfc_mj.scenario.derived.graph_matrices`).
    """
    followers = derived(sc).followers
    g = graph_matrices(sc)
    t0 = np.zeros(1)
    lead = signals.leader_reference(sc, t0)[0]                          # (3, 2)
    offs = signals.formation_offsets(sc, t0)[0, followers]              # (N, 3, 2)
    s0_hat, s1_hat, _ = budget.initial_estimates(sc)
    e0 = control.consensus_error(g.F, s0_hat, lead[None, None, 0], offs[None, :, 0])
    e1 = control.consensus_error(g.F, s1_hat, lead[None, None, 1], offs[None, :, 1])
    rho0 = float(signals.rho_table(sc, t0)[0][0])
    return control.sliding_surface(e0, e1, sc.controller.gamma)[0], rho0


#: followers up to which ``check`` lists every eigenvalue of F (a dense solve).
MAX_EIGENVALUES = 300


def analyse(sc: Scenario) -> Report:
    """The summary and preconditions of a (valid) scenario (numpy quiet: an extreme
    scenario's overflows are reported as the numbers they give)."""
    with np.errstate(all="ignore"):
        return _analyse(sc)


def _analyse(sc: Scenario) -> Report:
    leaders, followers = robot_numbers(sc)
    pos = sc.robots.initial_position
    robots = [f"{len(pos)} robots: leaders {_numbers(leaders)}, followers "
              f"{_numbers(followers)} (follower m = 1..{followers.size} is robot "
              f"{_numbers(followers)})"]
    g = graph_matrices(sc)
    N = followers.size
    rows = np.asarray(g.degree, float)
    normalised = bool(np.all(np.isclose(rows, 1.0) | (rows == 0)))
    pinned = np.where(rows == 0)[0] + 1
    form = (f"graph.edges ({len(sc.graph.edges)} edges, sparse)" if sc.graph.edges
            else "adjacency")
    lines = [
        f"{form} row sums {_vec(rows) if N <= 40 else _range(rows)}: rows "
        + ("normalised" if normalised else "not normalised")
        + (f"; normalize: {str(sc.graph.normalize).lower()} "
           + ("divides each row by its sum (Sec. 2.1)" if sc.graph.normalize
              else "uses the weights as given")),
        f"pinned to the leader (no in-neighbour, c_m = 1): followers "
        f"{_numbers(pinned) if pinned.size <= 40 else f'{pinned.size} of {N}'}",
    ]
    if N <= MAX_EIGENVALUES:
        F = g.F.toarray() if hasattr(g.F, "toarray") else g.F
        eig = np.linalg.eigvals(F)
        eig = eig[np.lexsort((eig.imag, eig.real))]
        shown = eig if N <= 40 else eig[[0, -1]]
        lines.append(("eigenvalues of F = L + C: " if N <= 40 else
                      "eigenvalues of F = L + C, smallest and largest real part: ")
                     + ", ".join(_complex(z) for z in shown))
    else:
        lines.append(f"eigenvalues of F = L + C: not listed for {N} followers (more than "
                     f"{MAX_EIGENVALUES})")
    report = Report(robots, lines)
    if sc.graph.edges:
        e = np.array(sc.graph.edges, float).reshape(-1, 3) - np.array([1.0, 1.0, 0.0])
        unreached = np.where(~graph.reached_from_pinned(N, e))[0]
    else:
        unreached = graph.unreached(np.array(sc.graph.adjacency, float))
    report.conditions.append(Condition(
        "spanning tree rooted at the leader", "Sec. 2.1", unreached.size == 0,
        "every follower is reachable from a pinned follower" if unreached.size == 0
        else f"followers {_numbers(unreached + 1)} are not reachable"))
    if sc.controller.kind != "fptfc":
        report.notes.append(f"controller.kind {sc.controller.kind!r}: the paper's "
                            "preconditions below are those of the fptfc law")
    ob, net, ctl = sc.observer, sc.network, sc.controller
    A = observer.error_matrix(ob.y1, ob.y2)
    poles = np.linalg.eigvals(A)
    report.conditions.append(Condition(
        "A_m Hurwitz", "(4.4)", bool(np.all(poles.real < 0)),
        "eigenvalues " + ", ".join(_complex(z) for z in poles)))
    need = 0.5 * observer.gain_norm_sq(ob.y1, ob.y2)
    alpha = np.array(net.alpha)
    report.conditions.append(Condition(
        "alpha_{m,n} > ||N^T Y^{-1}||^2 / 2", "Theorem 4.3", bool(np.all(alpha > need)),
        f"alpha = {_vec(alpha)}, bound {need:.4g} (y1 = {ob.y1:g})"))
    k1, obs_term, w_terms = observer.rate_K1(A, S_SCALE * np.eye(2), alpha, net.xi, ob.y1,
                                             ob.y2)
    report.conditions.append(Condition(
        "K_1 > 0", "(4.15)", k1 > 0,
        f"K_1 = {k1:.4g} with S_m = {S_SCALE:g} I (observer term {obs_term:.4g}, weight terms "
        f"{_vec(w_terms)})"))
    gains = {"chi_1": ctl.chi[0], "chi_2": ctl.chi[1], "varrho": ctl.varrho,
             "gamma": ctl.gamma, "Xi": net.xi}
    report.conditions.append(Condition(
        "chi, varrho, gamma, Xi positive", "(4.27), (4.30), (4.32), Theorem 4.3",
        all(v > 0 for v in gains.values()),
        ", ".join(f"{k} = {v:g}" for k, v in gains.items())))
    sigma0, rho0 = initial_sigma(sc)
    ratio = np.abs(sigma0) / rho0
    outside = np.argwhere(ratio >= 1.0)
    _, numbers = robot_numbers(sc)
    worst_m, worst_a = np.unravel_index(ratio.argmax(), ratio.shape)
    detail = (f"max |sigma_hat(0)| / rho(0) = {ratio.max():.3g} (rho(0) = {rho0:.4g}; robot "
              f"{numbers[worst_m]}, axis {'xy'[worst_a]})")
    if 0 < len(outside) <= 10:
        detail += "; outside: " + ", ".join(f"robot {numbers[m]} {'xy'[a]}" for m, a in outside)
    elif len(outside):   # a swarm's list made a line of kilobytes
        robots = number_list({int(numbers[m]) for m, _ in outside})
        detail += f"; outside: {len(outside)} of {ratio.size} axes, robots {robots}"
    report.conditions.append(Condition(
        "|sigma_hat(0)| < rho(0) per follower and axis", "Theorem 4.7", outside.size == 0,
        detail))
    report.conditions.append(performance_condition(sc))
    report.conditions.append(derivatives_condition(sc))
    _notes(sc, report)
    report.observer = observer_diagnostics(sc)
    report.budget = budget.analyse(sc)
    return report


@dataclass
class ObserverDiagnostics:
    """Whether the guarantee on sigma_hat carries over to the true error.

    Attributes:
        poles: (2,) eigenvalues of A_m (4.4), the same for both axes (scalar gains).
        damping: damping ratio y1 / (2 sqrt(y2)) of s^2 + y1 s + y2 (>= 1: real poles).
        natural_frequency: sqrt(y2), rad/s.
        decay_rate: the slowest mode's rate, min(-Re poles), 1/s.
        settling_time: ln(1 / SETTLING_FRACTION) / decay_rate, s (inf if not Hurwitz).
        initial_error: largest |s_0(0) - s_hat_0(0)| over followers and axes, m.
        error_at_T_phi: initial_error * exp(-decay_rate T_phi), m: the start-up estimate
            error's envelope when sigma_hat must be in its final bound.
        half_spacing: half the smallest distance between two desired positions, m.
        coverage: largest RBF feature over the expected states (the followers' desired
            positions and position rates over the horizon, and their initial states).
        coverage_fraction: share of expected states whose largest feature >= COVERAGE_TOL.
        steady_position_error: largest |zeta_2| / y2 over the expected states, m: the
            observer's quasi-steady position error with the networks at their initial weights.
        sigma_shift: largest |F ((gamma + y1) / y2 zeta_2 - zeta_1)| over the expected states:
            the quasi-steady sigma - sigma_hat (networks at their initial weights).
        sigma_shift_at: (follower number, axis letter) where it is largest.
        control_step: the step the observer is advanced by (forward Euler), s.
        step_radius: max |1 + control_step * pole|, the spectral radius of the discrete error
            map I + control_step A_m: the observer as run is stable only below 1.
        warnings: one line per condition that leaves the guarantee to the estimate only.
    """

    poles: np.ndarray
    damping: float
    natural_frequency: float
    decay_rate: float
    settling_time: float
    initial_error: float
    error_at_T_phi: float
    half_spacing: float
    coverage: float
    coverage_fraction: float
    steady_position_error: float
    sigma_shift: float
    sigma_shift_at: tuple[int, str]
    control_step: float = 0.0
    step_radius: float = 0.0
    warnings: list[str] = field(default_factory=list)


def expected_states(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(s0, s1), each (K', N, 2): the followers' desired positions s_{0,0} + l_{m,0} and
    position rates s_{0,1} + l_{m,1} over the horizon (what the estimates (s_hat_0, s_hat_1)
    track once the formation holds; s_hat_1 estimates the position rate when the drift
    r_{m,1} is not learnt), then their initial states (position, 0)."""
    from fptfc_mj.scenario.load import time_grid

    _, followers = robot_numbers(sc)
    t = time_grid(sc)
    if t.size > DIAGNOSTIC_SAMPLES:
        t = np.linspace(t[0], t[-1], DIAGNOSTIC_SAMPLES)
    lead = signals.leader_reference(sc, t)                               # (K, 3, 2)
    offs = signals.formation_offsets(sc, t)[:, followers - 1]            # (K, N, 3, 2)
    s0 = lead[:, None, 0] + offs[:, :, 0]
    s1 = lead[:, None, 1] + offs[:, :, 1]
    p0 = np.array(sc.robots.initial_position, float)[followers - 1][None]
    return np.concatenate([s0, p0]), np.concatenate([s1, np.zeros_like(p0)])


def observer_diagnostics(sc: Scenario) -> ObserverDiagnostics:
    """The observer error system's modes against T_phi, the networks' coverage and the
    steady shift of the true sigma from sigma_hat (see :class:`ObserverDiagnostics`)."""
    from fptfc_mj.output.metrics import formation_spacing, plant_drifts
    from fptfc_mj.scenario.load import time_grid

    ob, net, ctl = sc.observer, sc.network, sc.controller
    T_phi = sc.performance.T_phi
    poles = np.linalg.eigvals(observer.error_matrix(ob.y1, ob.y2))
    poles = poles[np.argsort(poles.imag)]
    wn = float(np.sqrt(ob.y2))
    damping = ob.y1 / (2.0 * wn)
    rate = float(np.min(-poles.real))
    settling = np.log(1.0 / SETTLING_FRACTION) / rate if rate > 0 else float("inf")
    _, followers = robot_numbers(sc)
    start = np.array(sc.robots.initial_position, float)[followers - 1]
    e0 = 0.0 if ob.start_at_sensed else float(np.abs(start - ob.initial_position).max())
    at_T = e0 * float(np.exp(-rate * T_phi)) if rate > 0 else float("inf")
    half = 0.5 * formation_spacing(sc, time_grid(sc)[:DIAGNOSTIC_SAMPLES])
    s0, s1 = expected_states(sc)
    feats = rbf.features(s0, s1, np.array(net.centers, float), net.width)   # (K, N, 2, J)
    largest = feats.max(axis=-1)
    r_hat = net.initial_weight * feats.sum(axis=-1)
    c1, c2 = plant_drifts(sc)      # none on a wheeled robot with loop.drifts: none
    zeta1 = drift(s0, s1, c1) - r_hat
    zeta2 = drift(s0, s1, c2) - r_hat
    steady = float(np.abs(zeta2).max()) / ob.y2
    g = graph_matrices(sc)
    v = (ctl.gamma + ob.y1) / ob.y2 * zeta2 - zeta1                          # (K, N, 2)
    K, N, _ = v.shape
    shift = np.abs(np.asarray(g.F @ v.transpose(1, 0, 2).reshape(N, -1))).reshape(N, K, 2)
    m, a = np.unravel_index(int(shift.max(axis=1).argmax()), (N, 2))
    d = ObserverDiagnostics(
        poles=poles, damping=float(damping), natural_frequency=wn, decay_rate=rate,
        settling_time=float(settling), initial_error=e0, error_at_T_phi=at_T,
        half_spacing=half, coverage=float(largest.max()),
        coverage_fraction=float(np.mean(largest >= COVERAGE_TOL)),
        steady_position_error=steady, sigma_shift=float(shift.max()),
        sigma_shift_at=(int(followers[m]), "xy"[a]))
    d.control_step = derived(sc).dt
    d.step_radius = float(np.abs(1.0 + d.control_step * poles).max())
    _observer_warnings(sc, d)
    return d


def _observer_warnings(sc: Scenario, d: ObserverDiagnostics) -> None:
    from fptfc_mj.output.metrics import plant_drifts

    T_phi, theta_T = sc.performance.T_phi, sc.performance.theta_T
    net = sc.network
    if d.step_radius >= 1.0:
        if d.decay_rate > 0:
            need = float(np.min(2.0 * -d.poles.real / np.abs(d.poles) ** 2))
            bound = f"stable for dt < 2 Re(-pole) / |pole|^2 = {need:.3g} s"
        else:
            bound = "a pole of A_m at Re >= 0: stable for no dt"
        d.warnings.append(
            f"the observer, advanced by forward Euler every control step "
            f"{d.control_step:g} s, is unstable: max |1 + dt pole| = {d.step_radius:.4g} >= 1 "
            f"({bound}); the estimates diverge")
    if d.settling_time > T_phi and d.error_at_T_phi > d.half_spacing:
        d.warnings.append(
            f"the estimate error {_decays(d.decay_rate, '.3g')} (2% settling "
            f"{d.settling_time:.3g} s > T_phi = {T_phi:g} s): starting {d.initial_error:.3g} m "
            f"off, it can still be {d.error_at_T_phi:.3g} m at T_phi (> half the slot spacing "
            f"{d.half_spacing:.3g} m); sigma_hat meets its bound before the robots do "
            "(raise y1, y2, or observer.start_at_sensed)")
    if d.damping < DAMPING_TOL:
        d.warnings.append(
            f"observer damping ratio {d.damping:.3g} < {DAMPING_TOL:g}: the estimate error "
            f"rings at {d.natural_frequency:.3g} rad/s for about "
            f"{d.natural_frequency / (2 * np.pi * d.decay_rate):.3g} periods per e-fold "
            "(y1 ~ 1.4 sqrt(y2) gives 0.7)")
    if d.coverage_fraction < COVERAGE_SHARE and any(c.any() for c in plant_drifts(sc)):
        spacing = np.diff(np.sort(net.centers))
        gap = f", centres {spacing.min():g} apart" if spacing.size else ""
        d.warnings.append(
            f"the RBF networks are silent where the run goes: only "
            f"{100 * d.coverage_fraction:.3g}% of the expected states see a feature >= "
            f"{COVERAGE_TOL:g} (width {net.width:g}{gap}); r_hat stays near its initial "
            "weights, zeta ~ r")
    if d.steady_position_error > d.half_spacing:
        d.warnings.append(
            f"the unlearnt drift r_2 holds the position estimate {d.steady_position_error:.3g} m "
            f"off (|zeta_2| / y2) > half the slot spacing {d.half_spacing:.3g} m (raise y2)")
    if d.sigma_shift >= theta_T:
        m, a = d.sigma_shift_at
        d.warnings.append(
            f"the unlearnt drift shifts the true sigma from sigma_hat by up to "
            f"{d.sigma_shift:.3g} >= theta_T = {theta_T:g} (robot {m}, {a} axis): "
            "|F ((gamma + y1)/y2 zeta_2 - zeta_1)|; r_1 enters ds0/dt exactly as s1 does, so "
            "positions cannot tell them apart and no observer gain removes zeta_1: the true "
            "sigma cannot stay in its final bound")


def derivative_mismatch(sc: Scenario) -> dict[str, float]:
    """Relative mismatch of each given derivative against central differences of the signal
    it is the derivative of, over the control grid: keys like ``leader.velocity``."""
    from fptfc_mj.scenario.load import time_grid

    t = time_grid(sc)
    out: dict[str, float] = {}
    if t.size < 3:
        return out
    _, followers = robot_numbers(sc)
    tables = {"leader": signals.leader_reference(sc, t),                      # (K, 3, 2)
              "formation": signals.formation_offsets(sc, t)[:, followers - 1]}  # (K, N, 3, 2)
    names = {"leader": ("position", "velocity", "acceleration"),
             "formation": ("offset", "velocity", "acceleration")}
    for section, table in tables.items():
        for d in (1, 2):
            given = table[..., d, :]
            numeric = np.gradient(table[..., d - 1, :], t, axis=0, edge_order=2)
            scale = max(1.0, float(np.abs(given).max()))
            out[f"{section}.{names[section][d]}"] = float(np.abs(numeric - given).max() / scale)
    return out


def performance_condition(sc: Scenario) -> Condition:
    """rho(t) is a performance function (Definition 2.1): positive and non-increasing. The
    power form always is; the exponential form (theta0 - t/T) b^(1 - T/(T - t)) + theta_T
    is non-increasing only for theta0 >= 1 (below, its first factor turns negative before
    T_phi: rho dips under theta_T and rises back), and positive only while that dip stays
    under theta_T."""
    p = sc.performance
    t = np.linspace(0.0, p.T_phi, RHO_SAMPLES, endpoint=False)
    rho, _ = signals.rho_table(sc, t)
    low = int(np.argmin(rho))
    falling = p.form != "exponential" or p.theta0 >= 1.0
    detail = f"min rho = {rho[low]:.4g} at t = {t[low]:.4g} s (theta_T = {p.theta_T:g})"
    if not falling:
        detail += (f"; theta0 = {p.theta0:g} < 1: the exponential form falls below theta_T "
                   "before T_phi and rises back (raise theta0 to 1 or more)")
    return Condition("rho(t) positive and non-increasing", "Definition 2.1",
                     bool(falling and rho[low] > 0), detail)


def derivatives_condition(sc: Scenario) -> Condition:
    mismatch = derivative_mismatch(sc)
    bad = {k: v for k, v in mismatch.items() if v > DERIVATIVE_TOL}
    detail = ("too few control steps to difference" if not mismatch else
              "; ".join(f"{k} off by {v:.2g}" for k, v in bad.items()) if bad else
              f"largest relative mismatch {max(mismatch.values()):.2g}")
    return Condition("velocities and accelerations are the derivatives given",
                     "(4.2), Remark 4.1", not bad, detail)


def _notes(sc: Scenario, report: Report) -> None:
    if sc.performance.T_phi >= sc.horizon:
        report.notes.append(f"T_phi = {sc.performance.T_phi:g} s is not before the horizon "
                            f"({sc.horizon:g} s): no metric after T_phi")
    for i, a in enumerate(sc.attacks):
        if a.start >= sc.horizon:
            report.notes.append(f"attacks[{i}] starts at {a.start:g} s, after the horizon")
    realism = getattr(sc, "realism", None)
    if realism is not None:
        on = [f.name for f in dataclasses.fields(realism) if getattr(realism, f.name) is not None]
        if on:
            report.notes.append("realism effects on (outside the paper's model): "
                                + ", ".join(on))
    if sc.controller.limit is not None:
        report.notes.append(f"actuator limit {sc.controller.limit:g} m/s^2: the theory has none")


def format_report(sc: Scenario, report: Report, source: str) -> str:
    """The text ``fptfc-mj check`` prints."""
    out = [f"{source}: valid scenario {sc.name!r}, horizon {sc.horizon:g} s, physics step "
           f"{sc.physics.timestep:g} s, control every {sc.physics.control_divisor} step(s)"]
    out += ["robots:"] + [f"  {line}" for line in report.robots]
    out += ["graph:"] + [f"  {line}" for line in report.graph]
    out.append("preconditions:")
    for c in report.conditions:
        mark = "ok  " if c.satisfied else "FAIL"
        out.append(f"  [{mark}] {c.name}, {c.source}: {c.detail}")
    if report.observer is not None:
        out += ["observer (does the guarantee on sigma_hat carry to the true error?):"]
        out += [f"  {line}" for line in observer_lines(sc, report.observer)]
    if report.budget is not None:
        out += ["actuation budget (what the scenario asks of the robots' drive, before any "
                "simulation):"]
        out += [f"  {line}" for line in budget.lines(report.budget)]
    out += [f"note: {n}" for n in report.notes]
    if report.observer is not None:
        out += [f"warning: {w}" for w in report.observer.warnings]
    if report.budget is not None:
        out += [f"warning: {w}" for w in report.budget.warnings()]
    failed = [c for c in report.conditions if not c.satisfied]
    if failed:
        out.append(f"warning: {len(failed)} precondition(s) not satisfied; the scenario runs, "
                   "but the paper's guarantees do not cover it")
    return "\n".join(out)


def observer_lines(sc: Scenario, d: ObserverDiagnostics) -> list[str]:
    """The diagnostics as the lines ``check`` prints."""
    T_phi = sc.performance.T_phi
    return [
        "error system (4.4), x and y axes (same gains): poles "
        + ", ".join(_complex(z) for z in d.poles)
        + f"; natural frequency {d.natural_frequency:.4g} rad/s, damping ratio {d.damping:.3g}",
        f"estimate error {_decays(d.decay_rate, '.4g')}: 2% settling time "
        f"{d.settling_time:.3g} s vs T_phi = {T_phi:g} s; advanced every {d.control_step:g} s, "
        f"max |1 + dt pole| = {d.step_radius:.6g}; initial estimate error "
        f"{d.initial_error:.3g} m, envelope at T_phi {d.error_at_T_phi:.3g} m (half the slot "
        f"spacing {d.half_spacing:.3g} m)",
        f"RBF coverage: largest feature over the expected states {d.coverage:.3g} (the "
        f"followers' desired positions and rates over the horizon, and their starts); "
        f"{100 * d.coverage_fraction:.3g}% of them see a feature >= {COVERAGE_TOL:g}",
        f"with r_hat at its initial weights: steady position estimate error |zeta_2|/y2 up to "
        f"{d.steady_position_error:.3g} m; true sigma - sigma_hat up to {d.sigma_shift:.3g} "
        f"(robot {d.sigma_shift_at[0]}, {d.sigma_shift_at[1]} axis) vs theta_T = "
        f"{sc.performance.theta_T:g}",
    ]


def _decays(rate: float, spec: str) -> str:
    return (f"decays as exp(-{rate:{spec}} t)" if rate > 0
            else "does not decay (a pole of A_m at Re >= 0)")


def _range(values) -> str:
    values = np.asarray(values, float)
    return f"from {values.min():.4g} to {values.max():.4g}"


def _numbers(values) -> str:
    values = [int(v) for v in values]
    if not values:
        return "none"
    if len(values) > 12 and values == list(range(values[0], values[0] + len(values))):
        return f"{values[0]}..{values[-1]}"
    if len(values) > 40:
        return ", ".join(map(str, values[:20])) + f", ... ({len(values)} in all)"
    return ", ".join(map(str, values))


def _vec(values) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in np.ravel(values)) + "]"


def _complex(z: complex) -> str:
    if abs(z.imag) < 1e-12:
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.4g}i"
