"""Physics-realism validation of a scenario: how far the paper's controller falls when its
ideal plant (4.1) becomes a physical robot.

Three parts, each a function returning plain data (see :func:`validate`):

- :func:`open_loop`: the MuJoCo plant (and the ODE plant) against a tight ``solve_ivp`` of
  (4.1)/(4.2) from the scenario's initial state, with zero input and with the input
  sequence a closed-loop run recorded, at dt, dt/2, dt/4: errors and observed order;
- :func:`closed_loop`: the ideal scenario on both plants, per-robot divergence of the
  trajectories over time and every metric side by side with its delta;
- :func:`ladder`: each realism effect alone on the ideal scenario, then all together.

The ideal scenario is the given one with its ``realism`` section off and one control step
per physics step. The effects' parameters are those of the scenario's ``realism`` section
where it sets them, else the schema's defaults (a small omni base, docs/realism.md).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from fptfc_mj.errors import ScenarioError
from fptfc_mj.method.dynamics import coefficients, drift
from fptfc_mj.output import metrics
from fptfc_mj.scenario import schema
from fptfc_mj.scenario.crosscheck import cross_check
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.schema import Scenario
from fptfc_mj.sim import plants
from fptfc_mj.sim.core import Simulation, scene_key
from fptfc_mj.sim.wheeled import model as wheeled_model

#: timestep divisors of the open-loop study: dt, dt/2, dt/4.
REFINEMENTS = (1, 2, 4)
#: the control divisor of the ladder's control-rate row when the scenario has none.
DEFAULT_CONTROL_DIVISOR = 10
#: the contact rows' radius is at most this fraction of half the closest initial gap.
CONTACT_RADIUS_FIT = 0.9
#: metrics shown per ladder row (keys of metrics.json "overall"), then measured extras.
LADDER_METRICS = ("rms_pos_error_after_T_phi", "max_pos_error_after_T_phi",
                  "rms_pos_error_hat_after_T_phi", "envelope_violations_estimated",
                  "envelope_exits_true", "convergence_time_estimated",
                  "max_observer_pos_error", "peak_control")
EXTRAS = ("max_u_applied", "min_separation")


# --------------------------------------------------------------------------- scenarios


def replace(obj, **changes):
    """dataclasses.replace for the frozen scenario objects."""
    return dataclasses.replace(obj, **changes)


def ideal(sc: Scenario) -> Scenario:
    """The scenario with every realism effect off and control at the physics rate."""
    return replace(sc, realism=schema.Realism(),
                   physics=replace(sc.physics, control_divisor=1))


#: the schema class of each realism effect (its defaults are a small omni base's).
EFFECTS = {"collisions": schema.Collisions, "floor": schema.Floor,
           "actuator_limits": schema.ActuatorLimits, "servo": schema.Servo,
           "sensor": schema.SensorNoise, "delay": schema.Delay,
           "packet_loss": schema.PacketLoss, "mismatch": schema.Mismatch}


def _effect(sc: Scenario, key: str):
    """The scenario's parameters of realism effect ``key``, or the schema's defaults."""
    given = getattr(sc.realism, key)
    return given if given is not None else EFFECTS[key]()


@dataclass(frozen=True)
class Rung:
    """One row of the ladder: a label, what it switches on, and the scenario."""

    label: str
    effect: str
    scenario: Scenario
    alone: bool = True


def control_divisor(sc: Scenario) -> int:
    """The control divisor of the ladder's control-rate and all-on rows: the scenario's, or
    :data:`DEFAULT_CONTROL_DIVISOR` where it controls at the physics rate."""
    return sc.physics.control_divisor if sc.physics.control_divisor > 1 \
        else DEFAULT_CONTROL_DIVISOR


def rungs(sc: Scenario, *, horizon: float | None = None) -> list[Rung]:
    """The ladder's rows: the ideal, each effect alone, the drive's pair, all on; each
    cross-checked at ``horizon`` (s; None: the scenario's)."""
    base = ideal(sc)
    r0 = base.realism
    e = {k: _effect(sc, k) for k in EFFECTS}
    div = control_divisor(sc)
    lim, sen = e["actuator_limits"], e["sensor"]
    period = base.physics.timestep * div

    def on(**parts) -> Scenario:
        return replace(base, realism=replace(r0, **parts))

    # A bumper cannot start pressed into another robot: where the scenario's robots start
    # closer than two radii, the contact rows use the largest radius that fits (the radius
    # changes nothing else of the planar dynamics).
    gap = min_start_gap(sc)
    radius = sc.robots.radius if 2 * sc.robots.radius <= gap else CONTACT_RADIUS_FIT * gap / 2
    fitted = replace(base.robots, radius=radius)
    note = "" if radius == sc.robots.radius else f", radius {_g(radius)} m"

    rows = [
        Rung("ideal", "none", base),
        Rung(f"robot-robot collisions{note}", "realism.collisions",
             replace(on(collisions=e["collisions"]), robots=fitted)),
        Rung("floor contact, friction, gravity", "realism.floor", on(floor=e["floor"])),
        Rung(f"acceleration limit ({_g(lim.acceleration)} m/s^2, ctrlrange)",
             "realism.actuator_limits.acceleration",
             on(actuator_limits=replace(lim, speed=None, force=None))),
        Rung(f"speed limit ({_g(lim.speed)} m/s, actrange)", "realism.actuator_limits.speed",
             on(actuator_limits=replace(lim, acceleration=None, force=None))),
        Rung(f"force limit ({_g(lim.force)} N, with the speed limit)",
             "realism.actuator_limits.force",
             on(actuator_limits=replace(lim, acceleration=None))),
        Rung(f"servo bandwidth ({_g(e['servo'].bandwidth)} rad/s)", "realism.servo",
             on(servo=e["servo"])),
        Rung(f"sensor noise ({_g(sen.noise_std)} m)", "realism.sensor.noise_std",
             on(sensor=replace(sen, bias=(0.0, 0.0)))),
        Rung(f"sensor bias ({_g(sen.bias[0])}, {_g(sen.bias[1])} m)", "realism.sensor.bias",
             on(sensor=replace(sen, noise_std=0.0))),
        Rung(f"control at {_g(1.0 / period)} Hz (ZOH)", "physics.control_divisor",
             replace(base, physics=replace(base.physics, control_divisor=div))),
        Rung(f"communication delay ({_g(e['delay'].latency)} s)", "realism.delay",
             on(delay=e["delay"])),
        Rung(f"packet loss ({_g(e['packet_loss'].probability)})", "realism.packet_loss",
             on(packet_loss=e["packet_loss"])),
        Rung("drive matched (servo + floor)", "realism.servo + realism.floor",
             on(servo=e["servo"], floor=e["floor"]), alone=False),
        Rung(f"mass {_g(e['mismatch'].mass)} kg vs {_g(sc.robots.mass)} kg, friction "
             f"{_g(e['mismatch'].friction)} vs {_g(e['floor'].sliding_friction)} "
             "(on servo + floor)", "realism.mismatch",
             on(servo=e["servo"], floor=e["floor"], mismatch=e["mismatch"]), alone=False),
        Rung(f"all effects on{note}", "all",
             replace(base, physics=replace(base.physics, control_divisor=div),
                     realism=schema.Realism(**e), robots=fitted), alone=False),
    ]
    if sc.robots.model == "slide":
        # the same ideal scenario on each wheeled robot (docs/robots.md): a row per model,
        # before the all-on row
        for model in wheeled_model.WHEELS:
            row = Rung(f"robot {model} (assets/{model})", "robots.model",
                       replace(base, robots=replace(base.robots, model=model)), alone=False)
            rows.insert(len(rows) - 1, row)
    else:
        # a wheeled robot has its own floor, drive and limits: the slide robot's rows go
        rows = [row for row in rows if wheeled_model.applies(row.scenario)]
    if horizon is not None:
        rows = [replace(row, scenario=replace(row.scenario, horizon=horizon)) for row in rows]
    for row in rows:
        try:
            cross_check(row.scenario)
        except ScenarioError as err:    # the scenario passes: what the row changes does not
            raise ScenarioError(err.path, f"{err.message}, in the realism ladder's row "
                                f"'{row.label}' (fptfc-mj validate)") from None
    return rows


def min_start_gap(sc: Scenario) -> float:
    """The smallest distance between two robots' initial positions, m."""
    x = np.array(sc.robots.initial_position, float)
    gap = np.linalg.norm(x[:, None] - x[None], axis=-1)
    return float(gap[np.triu_indices(len(x), 1)].min())


# --------------------------------------------------------------------------- open loop


class Diverged(RuntimeError):
    """An open-loop replay, or its reference solution, that did not reach the horizon
    finite (the message says where)."""


def reference_solution(sc: Scenario, u: np.ndarray, dt_input: float) -> tuple:
    """Tight DOP853 solution of (4.1) (followers) / (4.2) (leaders) from the scenario's
    initial state (zero velocities) with input ``u`` (K, R, 2) held over each ``dt_input``.

    Returns:
        (s0, s1) at t = K dt_input, each (R, 2).
    """
    x0 = np.array(sc.robots.initial_position, float)
    fol = (build_roles(sc) == 1)[:, None].astype(float)
    c1, c2 = coefficients(sc.nonlinearity.r1), coefficients(sc.nonlinearity.r2)
    n = x0.size

    def rhs(t, y, uk):
        s0, s1 = y[:n].reshape(x0.shape), y[n:].reshape(x0.shape)
        d0 = s1 + fol * drift(s0, s1, c1)
        d1 = fol * drift(s0, s1, c2) + uk
        return np.concatenate([d0.ravel(), d1.ravel()])

    y = np.concatenate([x0.ravel(), np.zeros(n)])
    pieces = [0]
    for k in range(1, len(u)):  # merge runs of equal input into one solve
        if not np.array_equal(u[k], u[k - 1]):
            pieces.append(k)
    pieces.append(len(u))
    for a, b in zip(pieces[:-1], pieces[1:]):
        with np.errstate(all="ignore"):
            sol = solve_ivp(rhs, (a * dt_input, b * dt_input), y, method="DOP853",
                            rtol=1e-12, atol=1e-12, args=(u[a],))
        if not sol.success or not np.isfinite(sol.y[:, -1]).all():
            # the last point solve_ivp reached is not the state at b dt_input
            raise Diverged(f"the reference solve_ivp stopped at t = {sol.t[-1]:.4f} s "
                           f"({sol.message})" if not sol.success else
                           f"the reference solution is not finite at t = {b * dt_input:.4f} s")
        y = sol.y[:, -1]
    return y[:n].reshape(x0.shape), y[n:].reshape(x0.shape)


def build_roles(sc: Scenario) -> np.ndarray:
    """(R,) 0 leader, 1 follower (:func:`fptfc_mj.scenario.derived.derived`)."""
    return derived(sc).roles.copy()


def replay(sc: Scenario, plant_kind: str, u: np.ndarray, factor: int) -> tuple:
    """Open loop: ``u`` (K, R, 2) held over each input interval of sc's timestep, on a plant
    stepping at timestep / ``factor``. Returns (s0, s1) at the end, each (R, 2)."""
    fine = replace(sc, physics=replace(sc.physics, timestep=sc.physics.timestep / factor))
    plant = plants.factory(fine, plant_kind)([fine])
    plant.reset()
    dt = sc.physics.timestep
    with np.errstate(all="ignore"):     # a diverging ODE plant overflows: named below
        for k in range(len(u)):
            plant.sense()
            plant.actuate(u[k][None])
            warnings = plant.step(factor)[0]
            if warnings:
                raise Diverged(f"diverged at t = {(k + 1) * dt:.4f} s: MuJoCo warning: "
                               f"{warnings[0]}")
        s0, s1 = plant.state()
    if not (np.isfinite(s0).all() and np.isfinite(s1).all()):
        raise Diverged(f"diverged: the state is not finite at t = {len(u) * dt:.4f} s")
    return s0[0].copy(), s1[0].copy()


def open_loop(sc: Scenario, recorded_u: np.ndarray, *, horizon: float,
              recorded_note: str | None = None) -> dict:
    """Errors of both plants against the tight solution, per input and timestep.

    Args:
        sc: the ideal scenario.
        recorded_u: (K', R, 2) u_applied of a closed-loop run at sc's timestep; with K' <
            horizon / timestep the recorded-input case is not run (its errors None).
        recorded_note: why ``recorded_u`` is shorter (the closed-loop run that diverged).

    Returns:
        {"horizon", "cases": {input: {"dt": [...], "notes": [...], plant: {"pos": [...],
        "vel": [...], "order_pos": [...], "order_vel": [...]}}}}: max-over-robots errors
        at the horizon; an error is None where its replay diverged (or the reference did,
        or the case was not run), and ``notes`` says why.
    """
    dt = sc.physics.timestep
    K = int(round(horizon / dt))
    R = derived(sc).robots
    inputs = {"zero input": np.zeros((K, R, 2)), "recorded input": recorded_u[:K]}
    cases = {}
    for name, u in inputs.items():
        case: dict = {"dt": [dt / f for f in REFINEMENTS], "notes": []}
        reference = None
        if len(u) < K:
            case["notes"].append(
                f"not run: the recorded input covers {len(u) * dt:.4f} s of the "
                f"{K * dt:g} s horizon ({recorded_note or 'the closed-loop run stopped'})")
        else:
            try:
                reference = reference_solution(sc, u, dt)
            except Diverged as exc:
                case["notes"].append(f"not compared: {exc}")
        for kind in ("mujoco", "ode"):
            pos: list[float | None] = []
            vel: list[float | None] = []
            for f in REFINEMENTS:
                if reference is None:
                    pos.append(None)
                    vel.append(None)
                    continue
                try:
                    s0, s1 = replay(sc, kind, u, f)
                except Diverged as exc:
                    case["notes"].append(f"{kind} at dt = {dt / f:g} s: {exc}")
                    pos.append(None)
                    vel.append(None)
                    continue
                pos.append(_num(np.abs(s0 - reference[0]).max()))
                vel.append(_num(np.abs(s1 - reference[1]).max()))
            case[kind] = {"pos": pos, "vel": vel, "order_pos": _orders(pos),
                          "order_vel": _orders(vel)}
        cases[name] = case
    return {"horizon": K * dt, "cases": cases}


def _orders(errors: list[float | None]) -> list[float | None]:
    out = []
    for a, b, fa, fb in zip(errors[:-1], errors[1:], REFINEMENTS[:-1], REFINEMENTS[1:]):
        out.append(math.log(a / b) / math.log(fb / fa)
                   if a is not None and b is not None and a > 0 and b > 0 else None)
    return out


# --------------------------------------------------------------------------- closed loop


def run(sc: Scenario, plant: str = "mujoco") -> dict:
    """One closed-loop run: arrays, metrics (overall and per follower), timing, extras."""
    return run_many([sc], plant)[0]


def run_many(scenarios: list[Scenario], plant: str = "mujoco") -> list[dict]:
    """:func:`run` of each scenario; those sharing a scene (``scene_key``: the ladder's
    information-path effects share the ideal robots) step together in one batch."""
    groups: dict[str, list[int]] = {}
    for i, sc in enumerate(scenarios):
        groups.setdefault(scene_key(sc), []).append(i)
    out: list[dict] = [{}] * len(scenarios)
    for members in groups.values():
        start = time.perf_counter()
        results = Simulation([scenarios[i] for i in members], plant=plant).run()
        results = results if isinstance(results, list) else [results]
        share = (time.perf_counter() - start) / len(members)
        for i, result in zip(members, results):
            out[i] = _summary(scenarios[i], result, share)
    return out


def _summary(sc: Scenario, result, seconds: float) -> dict:
    a = result.arrays
    m = metrics.compute(a, sc, loop_seconds=result.loop_seconds, complete=result.complete,
                        error=result.error)
    pos = a["pos"]
    sep = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=-1)
    R = pos.shape[1]
    sep[:, np.arange(R), np.arange(R)] = np.inf
    extras = {"max_u_applied": _num(np.abs(a["u_applied"]).max()) if len(pos) else None,
              "min_separation": _num(sep.min()) if len(pos) else None}
    return {"arrays": a, "metrics": m, "extras": extras, "complete": result.complete,
            "error": result.error, "seconds": seconds}


def closed_loop(sc: Scenario, runs: dict | None = None) -> dict:
    """The ideal scenario on both plants: divergence per robot and metrics with deltas.

    ``runs`` may hold already computed ``run`` results keyed by plant."""
    runs = dict(runs or {})
    for kind in ("mujoco", "ode"):
        if kind not in runs:
            runs[kind] = run(sc, kind)
    a, b = runs["mujoco"]["arrays"], runs["ode"]["arrays"]
    K = min(len(a["t"]), len(b["t"]))
    d = np.linalg.norm(a["pos"][:K] - b["pos"][:K], axis=-1)          # (K, R)
    dv = np.linalg.norm(a["vel"][:K] - b["vel"][:K], axis=-1)
    names = [str(n) for n in a["names"]]
    per_robot = {n: {"rms_pos_divergence": _num(np.sqrt(np.mean(d[:, i] ** 2))),
                     "max_pos_divergence": _num(d[:, i].max()),
                     "rms_vel_divergence": _num(np.sqrt(np.mean(dv[:, i] ** 2))),
                     "max_vel_divergence": _num(dv[:, i].max())}
                 for i, n in enumerate(names)}
    ma, mb = runs["mujoco"]["metrics"], runs["ode"]["metrics"]
    side = {key: {"mujoco": ma["overall"][key], "ode": mb["overall"][key],
                  "delta": _delta(ma["overall"][key], mb["overall"][key])}
            for key in ma["overall"]}
    followers = {f: {key: {"mujoco": v, "ode": mb["followers"][f][key],
                           "delta": _delta(v, mb["followers"][f][key])}
                     for key, v in fm.items()} for f, fm in ma["followers"].items()}
    return {"per_robot": per_robot, "overall": side, "followers": followers,
            "complete": {k: r["complete"] for k, r in runs.items()},
            "error": {k: r["error"] for k, r in runs.items()},
            "compared_seconds": float(a["t"][K - 1]) if K else 0.0,
            "t": a["t"][:K], "divergence": d, "names": names,
            "us_per_step": {k: r["metrics"]["timing"]["us_per_step"] for k, r in runs.items()}}


# --------------------------------------------------------------------------- ladder


def ladder(sc: Scenario, *, horizon: float | None = None, ideal_run: dict | None = None,
           progress: Callable[[str], None] | None = None) -> dict:
    """Each effect alone, then all on: key metrics and their change against the ideal.

    Args:
        horizon: simulated time of every row, s (None: the scenario's).
        ideal_run: an already computed ``run`` of the ideal scenario at that horizon.
    """
    rows, series = [], {}
    steps = [(rung, rung.scenario) for rung in rungs(sc, horizon=horizon)]
    todo = [i for i, (rung, _) in enumerate(steps)
            if not (rung.effect == "none" and ideal_run is not None)]
    done = dict(zip(todo, run_many([steps[i][1] for i in todo])))
    for i, (rung, s) in enumerate(steps):
        r = done.get(i, ideal_run)
        o = r["metrics"]["overall"]
        values = {k: o[k] for k in LADDER_METRICS} | r["extras"]
        rows.append({"label": rung.label, "effect": rung.effect, "alone": rung.alone,
                     "values": values,
                     "complete": r["complete"], "error": r["error"],
                     "seconds": r["seconds"]})
        err = metrics.errors(r["arrays"], s)["pos_err"]
        series[rung.label] = (r["arrays"]["t"], err.max(axis=1) if err.size else err)
        if progress:
            progress(f"ladder: {rung.label}: rms position error after T_phi "
                     f"{_g(values['rms_pos_error_after_T_phi'])} m ({r['seconds']:.1f} s)")
    base = rows[0]["values"]
    for row in rows:
        row["change"] = {k: _delta(v, base[k]) for k, v in row["values"].items()}
        row["ratio"] = {k: (v / base[k] if isinstance(v, float) and base[k] else None)
                        for k, v in row["values"].items()}
    drive = next((r for r in rows if r["effect"] == "realism.servo + realism.floor"), None)
    for row in rows:
        if drive is not None and row["effect"] == "realism.mismatch":
            row["change_vs_matched_drive"] = {k: _delta(v, drive["values"][k])
                                              for k, v in row["values"].items()}
    effects = [r for r in rows[1:] if r["alone"]]
    # judged only on rows with a number: a diverged row (or one whose horizon ends at T_phi)
    # has no RMS after T_phi, and n/a is not "worst"
    judged = [r for r in effects if r["complete"]
              and isinstance(r["values"]["rms_pos_error_after_T_phi"], float)]
    worst = (max(judged, key=lambda r: r["values"]["rms_pos_error_after_T_phi"])["label"]
             if judged else None)
    unjudged = [r["label"] for r in effects if r not in judged]
    return {"horizon": horizon if horizon is not None else sc.horizon, "rows": rows,
            "worst": worst, "unjudged": unjudged,
            "worst_reason": None if judged else "no ladder row has an RMS position error "
            "after T_phi (the horizon ends at T_phi, or every row diverged)",
            "series": series}


def diverged_runs(report: dict) -> list[str]:
    """The runs of a validation report that did not complete, each named with its error:
    the ideal closed-loop pair, then the ladder's rows (the ideal row is the MuJoCo run of
    the pair where the horizons agree, named once)."""
    cl = report["closed_loop"]
    out = [f"the ideal {kind} run {cl['error'][kind]}" for kind in ("mujoco", "ode")
           if not cl["complete"][kind]]
    rows = report["ladder"]["rows"]
    shared = report["ladder"]["horizon"] == report["horizon"]
    out += [f"ladder row {row['label']!r} {row['error']}" for i, row in enumerate(rows)
            if not row["complete"] and not (i == 0 and shared)]
    return out


# --------------------------------------------------------------------------- helpers


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _delta(a, b):
    if isinstance(a, bool) or isinstance(b, bool):
        return None
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a - b
    return None


def _g(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


# --------------------------------------------------------------------------- the whole report


def validate(sc: Scenario, *, open_loop_horizon: float = 1.0,
             ladder_horizon: float | None = None,
             progress: Callable[[str], None] | None = None) -> tuple[dict, dict]:
    """All three parts for scenario ``sc``.

    Returns:
        (report, series): ``report`` plain data for validation.json; ``series`` the time
        series the plots need (closed-loop divergence, ladder error curves).
    """
    say = progress or (lambda _msg: None)
    base = ideal(sc)
    runs = {}
    for kind in ("mujoco", "ode"):
        runs[kind] = run(base, kind)
        say(f"closed loop on the {kind} plant: {runs[kind]['seconds']:.1f} s")
    pairing = closed_loop(base, runs)
    mj = runs["mujoco"]
    recorded = mj["arrays"]["u_applied"]
    if not mj["complete"]:      # its last row is the step that diverged
        recorded = recorded[:-1]
    ol = open_loop(base, recorded, horizon=open_loop_horizon,
                   recorded_note=None if mj["complete"] else
                   f"the ideal closed-loop MuJoCo run {mj['error']}")
    say("open loop: done")
    same = ladder_horizon is None or abs(ladder_horizon - base.horizon) < 1e-12
    lad = ladder(sc, horizon=ladder_horizon, ideal_run=runs["mujoco"] if same else None,
                 progress=say)
    series = {"closed_loop": {k: pairing.pop(k) for k in ("t", "divergence", "names")},
              "ladder": lad.pop("series")}
    report = {"scenario": sc.name, "horizon": base.horizon, "timestep": base.physics.timestep,
              "servo_gain": base.physics.servo_gain if base.robots.model == "slide" else None,
              "robot_model": base.robots.model, "open_loop": ol, "closed_loop": pairing,
              "ladder": lad}
    return report, series
