"""Checks that span several keys of a parsed scenario: counts, shapes, roles, windows, the
graph, expressions, bodies, realism sections, sizes and the registered names. Each failure
is a ScenarioError at the key that has to change."""

from __future__ import annotations

import numpy as np

from fptfc_mj.errors import ScenarioError
from fptfc_mj.method import graph
from fptfc_mj.scenario import signals
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.schema import (
    ATTACK_KINDS,
    ATTACK_WAVEFORMS,
    BEYOND_MAXVAL,
    MAX_COORDINATE,
    WHEEL_FLOOR_TIMECONST,
    Scenario,
    wheeled_conflict,
)

BYTES_PER_ROBOT_SAMPLE = 380
"""Memory one robot costs per logged sample: the trajectory log's arrays (output/log.py,
307 bytes per robot and sample now) and the loop's precomputed offset and attack tables (64
more), rounded up; a test keeps this within 10% of the log's actual layout."""


MAX_ROBOT_SAMPLES = 5_000_000
"""Logged samples x robots a run may hold: 5e6 x 380 B = 1.9 GB for the trajectory alone,
which the metrics' error signals roughly double; the paper scenario (9 robots, 1 ms) reaches
it at a horizon of 556 s. Raise ``physics.control_divisor`` to log less often."""


MAX_CONDITION = 1e12
"""Largest condition number of F = L + C accepted: past it F^-1 loses most of its digits."""


MAX_PHYSICS_STEPS = 10**9
"""Physics steps a run may take (about an hour of MuJoCo stepping alone on these machines)."""



def cross_check(sc: Scenario) -> None:
    """Checks that span several keys: counts, shapes, roles, windows, expressions, and the
    registered names (controller kind, attack kinds)."""
    from fptfc_mj import registry  # plug-in names: the registry imports no upper layer

    registry.controllers.get(sc.controller.kind, key="controller.kind")
    count = len(sc.robots.initial_position)
    for i, number in enumerate(sc.robots.leaders):
        if not 1 <= number <= count:
            raise ScenarioError(f"robots.leaders[{i}]", f"robot {number} does not exist "
                                f"(robots are 1..{count})")
    if len(set(sc.robots.leaders)) != len(sc.robots.leaders):
        raise ScenarioError("robots.leaders", "a robot is listed twice")
    _check_starts(sc)
    followers = count - len(sc.robots.leaders)
    if followers < 1:
        raise ScenarioError("robots.leaders", "every robot is a leader; there is no follower")
    if bool(sc.graph.adjacency) == bool(sc.graph.edges):
        raise ScenarioError("graph.adjacency", "give the graph as adjacency (dense) or as "
                            "edges (sparse), exactly one of them")
    if sc.graph.adjacency:
        _check_adjacency(sc, followers)
    else:
        _check_edges(sc, followers)
    follower_numbers = set(range(1, count + 1)) - set(sc.robots.leaders)
    for i, number in enumerate(sc.formation.zero_offset):
        if not 1 <= number <= count:
            raise ScenarioError(f"formation.zero_offset[{i}]", f"robot {number} does not exist")
    for a, attack in enumerate(sc.attacks):
        for i, number in enumerate(attack.robots):
            if number not in follower_numbers:
                raise ScenarioError(f"attacks[{a}].robots[{i}]", f"robot {number} is not a "
                                    f"follower; followers are {number_list(follower_numbers)}")
            if number in attack.robots[:i]:
                raise ScenarioError(f"attacks[{a}].robots[{i}]", f"robot {number} is listed "
                                    "twice (an attack acts once on each robot it names)")
        for i, axis in enumerate(attack.axes):
            if axis in attack.axes[:i]:
                raise ScenarioError(f"attacks[{a}].axes[{i}]", f"axis {axis} is listed twice "
                                    "(an attack acts once on each axis it names)")
        if attack.kind == "noise" and attack.amplitude is not None and attack.amplitude < 0:
            raise ScenarioError(f"attacks[{a}].amplitude", f"kind noise takes a standard "
                                f"deviation, >= 0; got {attack.amplitude}")
        if attack.stop <= attack.start:
            raise ScenarioError(f"attacks[{a}].stop", f"must be after start ({attack.start})")
        _check_attack(attack, f"attacks[{a}]", _control_period(sc))
    _check_horizon(sc, count)
    _check_bodies(sc)
    _check_realism(sc)
    _check_signals(sc)  # parses every expression (signals.py) and evaluates it
    _check_waveforms(sc)


def _check_adjacency(sc: Scenario, followers: int) -> None:
    adj = sc.graph.adjacency
    if len(adj) != followers:
        raise ScenarioError("graph.adjacency", f"expected {followers} rows (one per follower), "
                            f"got {len(adj)}")
    for i, row in enumerate(adj):
        if len(row) != followers:
            raise ScenarioError(f"graph.adjacency[{i}]", f"expected {followers} entries, got "
                                f"{len(row)}")
        for j, v in enumerate(row):
            if v < 0:
                raise ScenarioError(f"graph.adjacency[{i}][{j}]", f"weights are >= 0, got {v}")
        if row[i] != 0:
            raise ScenarioError(f"graph.adjacency[{i}][{i}]", "self-loops are not allowed")
        _check_row_sum(float(sum(row)), f"graph.adjacency[{i}]", i)
    lost = graph.unreached(np.array(adj, dtype=float))
    if lost.size:
        numbers = derived(sc).followers + 1
        names = ", ".join(f"{i + 1} (robot {numbers[i]})" for i in lost)
        if lost.size == followers:
            raise ScenarioError("graph.adjacency", "no follower has an empty row, so none "
                                "hears the leader (Sec. 2.1 pins followers without "
                                "in-neighbours); F = L + C is singular")
        raise ScenarioError("graph.adjacency", f"followers {names} are not reachable from the "
                            "leader: no spanning tree rooted at the leader (Sec. 2.1), so "
                            "F = L + C is singular; give each a path from a follower with an "
                            "empty row")
    try:
        cond = np.linalg.cond(graph.matrices(np.array(adj, float), normalize=sc.graph.normalize).F)
    except np.linalg.LinAlgError:
        cond = np.inf
    if not cond < MAX_CONDITION:
        raise ScenarioError("graph.adjacency", f"F = L + C is numerically singular (condition "
                            f"number {cond:.3g} > {MAX_CONDITION:.0e}): its weights span too many "
                            "orders of magnitude for F^-1 of (4.17) to mean anything")


def _check_edges(sc: Scenario, followers: int) -> None:
    seen = set()
    for i, (m, n, w) in enumerate(sc.graph.edges):
        for j, v in enumerate((m, n)):
            if not 1 <= v <= followers:
                raise ScenarioError(f"graph.edges[{i}][{j}]", f"follower {v} does not exist "
                                    f"(followers are 1..{followers})")
        if m == n:
            raise ScenarioError(f"graph.edges[{i}]", "self-loops are not allowed")
        if w <= 0:
            raise ScenarioError(f"graph.edges[{i}][2]", f"weights are > 0, got {w}")
        if (m, n) in seen:
            raise ScenarioError(f"graph.edges[{i}]", f"edge ({m}, {n}) is listed twice")
        seen.add((m, n))
    e = np.array(sc.graph.edges, float).reshape(-1, 3) - np.array([1.0, 1.0, 0.0])
    sums = np.bincount(e[:, 0].astype(int), weights=e[:, 2], minlength=followers)
    for m in np.where(~np.isfinite(sums))[0]:
        _check_row_sum(float(sums[m]), "graph.edges", int(m))
    lost = np.where(~graph.reached_from_pinned(followers, e))[0]
    if lost.size:
        raise ScenarioError("graph.edges", f"{lost.size} followers (first: {lost[0] + 1}) are "
                            "not reachable from the leader: no spanning tree rooted at the "
                            "leader (Sec. 2.1), so F = L + C is singular")
    _check_sparse_condition(sc)


def _check_row_sum(total: float, where: str, m: int) -> None:
    """Follower m's (0-based) in-weights sum to a finite number: d_m of Sec. 2.1 (an
    infinite one normalised its row to zeros, so the follower heard no one, unpinned)."""
    if not np.isfinite(total):
        raise ScenarioError(where, f"follower {m + 1}'s weights sum to {total}, beyond a "
                            "float: d_m of Sec. 2.1 (and the normalised row) cannot be "
                            "computed; use smaller weights")


def _check_sparse_condition(sc: Scenario) -> None:
    """F = L + C of a graph.edges graph factorises and is as well conditioned as a dense
    one must be (:data:`MAX_CONDITION`). F is a non-singular M-matrix here (every follower
    reached), so F^-1 >= 0 and ||F^-1||_inf = max(F^-1 1): one solve gives the infinity-norm
    condition number exactly."""
    from fptfc_mj.scenario.derived import graph_matrices

    said = ("F = L + C cannot be factorised in floating point: weights too small (or "
            "spanning too many orders of magnitude) for F^-1 of (4.17) to mean anything")
    with np.errstate(all="ignore"):     # 1 / a subnormal row sum: inf, refused below
        try:
            g = graph_matrices(sc)
        except RuntimeError:            # SuperLU: "Factor is exactly singular"
            raise ScenarioError("graph.edges", said) from None
        F = g.F.matrix
        if not np.isfinite(F.data).all():
            raise ScenarioError("graph.edges", said)
        inverse = np.abs(g.F_inv.lu.solve(np.ones(F.shape[0]))).max()
        cond = float(abs(F).sum(axis=1).max() * inverse)
    if not cond < MAX_CONDITION:
        raise ScenarioError("graph.edges", f"F = L + C is numerically singular (condition "
                            f"number {cond:.3g} > {MAX_CONDITION:.0e}, infinity norm): its "
                            "weights span too many orders of magnitude for F^-1 of (4.17) to "
                            "mean anything")


def _control_period(sc: Scenario) -> float:
    return sc.physics.timestep * sc.physics.control_divisor


def whole_steps(seconds: float, step: float) -> bool:
    """Whether ``seconds`` is a whole number of steps of ``step`` s (to 1e-6 of a step,
    relative beyond one: the decimal times of a scenario are not exact in binary)."""
    steps = seconds / step
    return abs(steps - round(steps)) <= 1e-6 * max(1.0, steps)


def _whole_periods(seconds: float, period: float, where: str) -> None:
    """A delay is buffered per control step, a bernoulli draw held for whole steps: one
    between steps would be rounded (a delay to none below half a step, a hold of 2.5 steps
    to 2 and of 1.5 to 2), so it is refused at ``where``."""
    if not whole_steps(seconds, period):
        raise ScenarioError(where, f"{seconds} s is not a whole number of control periods of "
                            f"{period} s")


def _check_attack(attack, where: str, period: float) -> None:
    """The keys each attack kind needs, which targets it may act on, and a delay or a
    bernoulli hold of whole control periods (``period``, s)."""
    if attack.kind not in ATTACK_KINDS:
        from fptfc_mj import registry  # plug-in kinds: the registry imports no upper layer

        if attack.kind not in registry.attacks:
            raise ScenarioError(f"{where}.kind", f"unknown attack kind {attack.kind!r}; kinds "
                                f"are: {', '.join(ATTACK_KINDS + registry.attacks.names())}")
        registry.attacks.get(attack.kind, key=f"{where}.kind")
    if attack.kind in ATTACK_WAVEFORMS and attack.amplitude is None:
        raise ScenarioError(f"{where}.amplitude", f"required for kind {attack.kind}")
    if attack.kind in ("delay", "drop") and attack.target != "broadcast":
        raise ScenarioError(f"{where}.target", f"kind {attack.kind} acts on a broadcast; set "
                            "target: broadcast")
    if attack.kind == "delay" and attack.delay <= 0:
        raise ScenarioError(f"{where}.delay", "kind delay needs a delay > 0 s")
    if attack.kind == "delay":
        _whole_periods(attack.delay, period, f"{where}.delay")
    if attack.kind == "bernoulli" and attack.period > 0:
        _whole_periods(attack.period, period, f"{where}.period")
    if attack.kind == "replay":
        if attack.target == "broadcast":
            raise ScenarioError(f"{where}.target", "replay acts on actuator or sensor")
        for key in ("record_start", "record_stop"):
            if getattr(attack, key) is None:
                raise ScenarioError(f"{where}.{key}", "required for kind replay")
        if attack.record_stop <= attack.record_start:
            raise ScenarioError(f"{where}.record_stop", "must be after record_start")
        if attack.record_stop > attack.start:
            raise ScenarioError(f"{where}.record_stop", f"the recording must end by the "
                                f"replay's start ({attack.start})")


def number_list(numbers: set[int]) -> str:
    """Robot numbers for a message: the list, or its runs (``2..401``) where it is long (a
    swarm's followers made a line of kilobytes)."""
    found = sorted(numbers)
    if len(found) <= 20:
        return str(found)
    runs, start = [], found[0]
    for prev, n in zip(found, found[1:] + [None]):
        if n != prev + 1:
            runs.append(str(start) if start == prev else f"{start}..{prev}")
            start = n
    if len(runs) <= 20:
        return ", ".join(runs)
    return f"{len(found)} robots from {found[0]} to {found[-1]}"


def _check_horizon(sc: Scenario, robots: int) -> None:
    """Whole physics and control steps, within the memory and time limits."""
    p = sc.physics
    steps = sc.horizon / p.timestep
    if steps > MAX_PHYSICS_STEPS:
        raise ScenarioError("horizon", f"{sc.horizon:g} s at a timestep of {p.timestep:g} s is "
                            f"{steps:.3g} physics steps; the limit is {MAX_PHYSICS_STEPS:.0e}")
    if not whole_steps(sc.horizon, p.timestep):
        raise ScenarioError("horizon", f"{sc.horizon} s is not a whole number of physics steps "
                            f"of {p.timestep} s")
    steps = round(steps)
    if steps % p.control_divisor:
        raise ScenarioError("physics.control_divisor", f"{p.control_divisor} does not divide "
                            f"the {steps} physics steps of the horizon")
    samples = steps // p.control_divisor
    if samples * robots > MAX_ROBOT_SAMPLES:
        longest = MAX_ROBOT_SAMPLES // robots * p.timestep * p.control_divisor
        raise ScenarioError("horizon", f"{sc.horizon:g} s logs {samples} samples of {robots} "
                            f"robots, about {samples * robots * BYTES_PER_ROBOT_SAMPLE / 1e9:.3g}"
                            f" GB; the limit is {MAX_ROBOT_SAMPLES:.0e} robot-samples (a horizon "
                            f"of {longest:g} s here); raise physics.control_divisor or shorten "
                            "the horizon")


def _check_signals(sc: Scenario) -> None:
    """Every expression is finite at every control time (and for every robot m)."""
    t = derived(sc).t
    checks = (("leader", ("position", "velocity", "acceleration"), signals.leader_reference),
              ("formation", ("offset", "velocity", "acceleration"), signals.formation_offsets))
    for section, keys, table in checks:
        values = table(sc, t)                             # (K, 3, 2) or (K, R, 3, 2)
        bad = ~(np.abs(values) < MAX_COORDINATE)
        if not bad.any():
            continue
        where = np.argwhere(bad)[0]
        k, d, axis = where[0], where[-2], where[-1]
        robot = f", robot m = {where[1] + 1}" if values.ndim == 4 else ""
        value = values[tuple(where)]
        said = (f"not finite at t = {t[k]:g} s{robot} (value {value})" if not np.isfinite(value)
                else f"reaches {value:.3g} at t = {t[k]:g} s{robot}; {BEYOND_MAXVAL}")
        key = f"{section}.{keys[d]}[{axis}]"
        if section == "formation" and sc.swarm is not None:   # generated: name what made it
            from fptfc_mj.scenario.swarm import _size_key

            said = f"the generated {key} {said}"
            key = "swarm.rate" if d else _size_key(sc.swarm)[0]
        raise ScenarioError(key, said)


def _check_waveforms(sc: Scenario) -> None:
    """Every sinusoid, bias and ramp attack is finite at every control time of its window
    (a frequency of 1e308 makes w t overflow to inf, sin(inf) NaN: the run diverged there)."""
    from fptfc_mj.scenario.waveforms import from_scenario

    t = derived(sc).t
    for a, attack in enumerate(sc.attacks):
        if attack.kind not in ("sinusoid", "bias", "ramp"):
            continue
        times = t[(t >= attack.start) & (t < attack.stop)]
        with np.errstate(all="ignore"):
            wave = from_scenario(attack).waveform(times)
        bad = np.where(~np.isfinite(wave))[0]
        if bad.size:
            k = bad[0]
            # a finite amplitude times a sine is finite: a sinusoid overflows in its angle
            key = "frequency" if attack.kind == "sinusoid" else "amplitude"
            raise ScenarioError(f"attacks[{a}].{key}", f"the {attack.kind} is not finite at "
                                f"t = {times[k]:g} s (value {wave[k]}): its numbers overflow a "
                                "float there; use a smaller value")


def _check_starts(sc: Scenario) -> None:
    """Every robot starts within :data:`MAX_COORDINATE` of the origin."""
    x = np.array(sc.robots.initial_position, float)
    bad = np.argwhere(~(np.abs(x) < MAX_COORDINATE))
    if bad.size:
        i, a = bad[0]
        raise ScenarioError(f"robots.initial_position[{i}][{a}]",
                            f"{x[i, a]:.3g} m; {BEYOND_MAXVAL}")


MIN_INERTIA = 1e-12
"""Smallest rotational inertia of a robot's body accepted, kg m^2: MuJoCo refuses a moving
body whose mass or inertia is below mjMINVAL (1e-15); 1e-12 leaves a margin."""


def _check_bodies(sc: Scenario) -> None:
    """Every robot body is one MuJoCo accepts: a cylinder of robots.mass (or the true
    realism.mismatch.mass) and robots.radius has inertia m r^2 / 2 about its axis."""
    masses = [("robots.mass", sc.robots.mass)]
    if sc.realism.mismatch is not None:
        masses.append(("realism.mismatch.mass", sc.realism.mismatch.mass))
    r = sc.robots.radius
    for where, m in masses:
        inertia = m * r * r / 2
        if not inertia >= MIN_INERTIA:
            raise ScenarioError(where, f"a robot of {m:g} kg and radius {r:g} m has a "
                                f"rotational inertia of {inertia:.3g} kg m^2 (m r^2 / 2), "
                                f"below {MIN_INERTIA:g}: MuJoCo refuses bodies whose mass or "
                                "inertia is below mjMINVAL (1e-15); raise robots.mass or "
                                "robots.radius")


def _check_realism(sc: Scenario) -> None:
    """Checks of the realism section that span several keys."""
    r = sc.realism
    if r.delay is not None:
        _whole_periods(r.delay.latency, _control_period(sc), "realism.delay.latency")
    if r.collisions is not None and r.collisions.timeconst < 2 * sc.physics.timestep - 1e-15:
        raise ScenarioError("realism.collisions.timeconst", f"expected at least 2 physics "
                            f"steps ({2 * sc.physics.timestep} s), got {r.collisions.timeconst}"
                            " (MuJoCo would clamp it; shorter is unstable)")
    if r.collisions is not None:
        x = np.array(sc.robots.initial_position, float)
        gap = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.diag(np.full(len(x), np.inf))
        i, j = np.unravel_index(np.argmin(gap), gap.shape)
        if gap[i, j] == 0:   # no radius separates them
            raise ScenarioError(f"robots.initial_position[{j}]", f"robot {j + 1} starts where "
                                f"robot {i + 1} does, at {tuple(x[i].tolist())}: with "
                                "realism.collisions their bumpers would start inside each "
                                "other; give them separate starts")
        if gap[i, j] < 2 * sc.robots.radius:
            raise ScenarioError("robots.radius", f"robots {i + 1} and {j + 1} start "
                                f"{gap[i, j]:.3g} m apart, closer than two radii "
                                f"({2 * sc.robots.radius:.3g} m): with realism.collisions "
                                f"their bumpers would start pressed together; use a radius "
                                f"below {gap[i, j] / 2:.3g} m")
    conflict = wheeled_conflict(sc)
    if conflict is not None:
        raise ScenarioError(*conflict)
    step = sc.physics.timestep
    if sc.robots.model != "slide" and step > WHEEL_FLOOR_TIMECONST / 2 + 1e-15:
        raise ScenarioError("physics.timestep", f"expected at most "
                            f"{WHEEL_FLOOR_TIMECONST / 2:g} s on robots.model "
                            f"{sc.robots.model}, got {step:g}: its floor contact's time "
                            f"constant of {WHEEL_FLOOR_TIMECONST:g} s is below 2 physics steps "
                            "(MuJoCo would clamp it, a softer floor than the model's)")
    if sc.video.camera == "chase" and sc.robots.model == "slide":
        raise ScenarioError("video.camera", "chase is the wheeled robots' camera; robots.model "
                            "slide has none (use overhead or oblique)")
    if r.mismatch is not None and r.mismatch.friction is not None and r.floor is None:
        raise ScenarioError("realism.mismatch.friction", "needs realism.floor (there is no "
                            "friction without a floor); set it to null or add realism.floor")
