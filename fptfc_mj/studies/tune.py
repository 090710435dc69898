"""Tuning: a seeded, resumable search over scenario keys for the best metrics.json values.

A tune file (YAML)::

    name: paper_observer             # names the default output folder renders/tune/<name>
    base: ../paper.yaml              # the base scenario, relative to this file
    set: [horizon=10.0]              # --set overrides applied to every trial (optional)
    space:                           # key path -> one distribution
      observer.y2: {range: [100.0, 3000.0], log: true}
      controller.gamma: {range: [2.0, 10.0]}
      attacks[0].robots: {choice: [[4, 7], [5]]}
      physics.control_divisor: {range: [1, 4], integer: true}
    objective: {minimize: overall.max_pos_error_after_T_phi}   # or {maximize: ...}
    constraints:                     # metric -> {max: v} and/or {min: v}
      overall.envelope_violations_estimated: {max: 0}
      overall.peak_control: {max: 200.0}
    trials: 48                       # trials in all (raise it and rerun to search further)
    batch: 8                         # trials asked of the optimiser and simulated together
    seed: 0
    sampler: auto                    # auto (CMA-ES when every key is a float range, else
                                     # TPE), tpe, cmaes
    penalty: 1000.0                  # weight of a constraint violation in the searched value

Metric names are metrics.json's keys flattened with dots (``overall.peak_control``,
``followers.robot_3.envelope_exits_true``): the columns of a sweep's results.csv.

The optimiser minimises ``value = s * objective + penalty * sum_c v_c / (1 + v_c)`` with
s = +-1 and v_c how far metric c is past its bound in units of max(1, |bound_c|) (a metric
that is missing, e.g. the convergence time of a run that never converges, violates fully:
v_c / (1 + v_c) = 1; a diverged or failed run violates every constraint so). Each violated
constraint adds less than ``penalty``, more the further it is past its bound: a constraint
no trial can meet adds nearly the same to every trial and hardly steers the search away
from the objective, while a nearly met one still pulls towards its bound. The best trial
is the feasible one with the best objective; with no feasible trial, the one with the
smallest value (fewest and smallest violations, then the objective), and tune.md names the
constraints no trial met.

Batches: the optimiser (Optuna, :func:`sampler`) is asked for ``batch`` trials at once
(TPE with a constant liar; CMA-ES with population ``batch``); the trials become variants of
a sweep and run through :mod:`fptfc_mj.studies.sweep.engine` (those that share a scene step
together on one ``mujoco.batch.Batch``; ``local`` or ``ray`` executors); then every result is
told. Determinism and resumption: the study lives in ``<out>/study.journal`` (Optuna's
journal storage, appended as each batch is told); the sampler of batch b is seeded from
(seed, b), so an interrupted run continued by a rerun asks what an uninterrupted one would
(a batch cut short is marked failed and asked again) and the same seed gives the same best
trial.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.overrides import _split_path, fixed_overrides, required, variant_data
from fptfc_mj.scenario.yamlio import read_file, read_yaml

_TOP = ("name", "base", "set", "space", "objective", "constraints", "trials", "batch", "seed",
        "sampler", "penalty")
_SAMPLERS = ("auto", "tpe", "cmaes")
STUDY_FILE = "study.journal"
OUTPUT_FILES = (STUDY_FILE, f"{STUDY_FILE}.lock", "trials.csv", "best.yaml", "tune.md",
                "history.png", "importance.png")
"""Every file tune writes into its folder (the journal's lock file comes and goes)."""


@dataclass(frozen=True)
class Key:
    """One searched key: a range (float or integer, optionally log-scaled) or a choice."""

    path: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    choices: tuple | None = None

    @property
    def continuous(self) -> bool:
        return self.choices is None and not self.integer

    def distribution(self):
        from optuna import distributions as d

        if self.choices is not None:
            return d.CategoricalDistribution(list(range(len(self.choices))))
        if self.integer:
            return d.IntDistribution(int(self.low), int(self.high), log=self.log)
        return d.FloatDistribution(float(self.low), float(self.high), log=self.log)

    def value(self, raw):
        """The scenario value of the optimiser's raw parameter."""
        if self.choices is not None:
            return copy.deepcopy(self.choices[int(raw)])
        return int(raw) if self.integer else float(raw)


@dataclass(frozen=True)
class Bound:
    metric: str
    low: float | None
    high: float | None

    def violation(self, value) -> float:
        """How far ``value`` is past the bound, in units of max(1, |bound|); inf when the
        value is missing or not finite."""
        out = 0.0
        for bound, past in ((self.high, lambda v, b: v - b), (self.low, lambda v, b: b - v)):
            if bound is None:
                continue
            scale = max(1.0, abs(bound))
            if value is None or not math.isfinite(value):
                out = math.inf
            else:
                out += max(0.0, past(value, bound)) / scale
        return out

    def text(self) -> str:
        parts = ([f">= {self.low:g}"] if self.low is not None else []) + \
                ([f"<= {self.high:g}"] if self.high is not None else [])
        return f"{self.metric} {' and '.join(parts)}"


@dataclass(frozen=True)
class Tune:
    """A parsed tune file (see the module docstring)."""

    name: str
    path: Path
    base: dict
    base_path: Path
    fixed: tuple[str, ...]
    space: tuple[Key, ...]
    objective: str
    sign: float
    constraints: tuple[Bound, ...]
    trials: int
    batch: int
    seed: int
    sampler: str
    penalty: float

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k.path for k in self.space)

    def scenario_data(self, params: dict[str, Any]) -> dict:
        """The plain scenario data of a trial: base, fixed overrides, then its params."""
        return variant_data(self.base, self.fixed, params)

    def fingerprint(self) -> str:
        """What a resumed study must share with the tune file (not ``trials``)."""
        return _hash({"base": self.base, "set": self.fixed, "space": [vars(k) for k in
                      self.space], "objective": [self.objective, self.sign],
                      "constraints": [vars(c) for c in self.constraints], "batch": self.batch,
                      "seed": self.seed, "sampler": self.sampler, "penalty": self.penalty})


def load(path: str | Path) -> Tune:
    """Read and validate a tune file; ScenarioError naming the key path."""
    from fptfc_mj.scenario import from_dict

    path = Path(path)
    raw = _read(path, "tune file")
    if not isinstance(raw, dict):
        raise ScenarioError("<top>", "a tune file is a mapping (see docs/tuning.md)")
    for key in raw:
        if key not in _TOP:
            raise ScenarioError(str(key), f"unknown key; keys here are: {', '.join(_TOP)}")
    name = required(raw, "name", str)
    if not name or "/" in name or name.startswith("."):
        raise ScenarioError("name", "expected a plain folder name")
    base_path = (path.parent / required(raw, "base", str)).resolve()
    base = _read(base_path, "scenario file", where="base")
    if not isinstance(base, dict):
        raise ScenarioError("base", f"{base_path} is not a scenario (a mapping of keys)")
    fixed = fixed_overrides(raw)
    space = _space(raw.get("space"))
    objective, sign = _objective(raw.get("objective"))
    constraints = _constraints(raw.get("constraints", {}) or {})
    trials = _integer(raw, "trials", None, 1)
    batch = _integer(raw, "batch", 8, 1)
    seed = _integer(raw, "seed", 0, 0)
    sampler = raw.get("sampler", "auto")
    if sampler not in _SAMPLERS:
        raise ScenarioError("sampler", f"unknown sampler {sampler!r}; samplers are: "
                            f"{', '.join(_SAMPLERS)}")
    if sampler == "cmaes" and not all(k.continuous for k in space):
        bad = next(k.path for k in space if not k.continuous)
        raise ScenarioError("sampler", f"cmaes searches float ranges only; space.{bad} is not "
                            "one (use tpe)")
    penalty = raw.get("penalty", 1000.0)
    if isinstance(penalty, bool) or not isinstance(penalty, (int, float)) or penalty <= 0:
        raise ScenarioError("penalty", f"expected a number > 0, got {penalty!r}")
    tune = Tune(name=name, path=path.resolve(), base=base, base_path=base_path,
                fixed=tuple(fixed), space=space, objective=objective, sign=sign,
                constraints=constraints, trials=trials, batch=batch, seed=seed,
                sampler=sampler, penalty=float(penalty))
    try:
        from_dict(tune.scenario_data({}))
    except ScenarioError as exc:
        raise ScenarioError(exc.path, f"{exc.message} (the base scenario with set)") from None
    for k in space:                          # each range end and each choice must be valid
        points = ([k.low, k.high] if k.choices is None else list(k.choices))
        for p in points:
            try:
                from_dict(tune.scenario_data({k.path: k.value(p) if k.choices is None
                                              else copy.deepcopy(p)}))
            except ScenarioError as exc:
                raise ScenarioError(f"space.{k.path}", f"{p!r} makes an invalid scenario: "
                                    f"{exc}") from None
    return tune


def _read(path: Path, what: str, where: str = "") -> Any:
    """The YAML data of a tune file or its base, read as strictly as a scenario
    (:func:`fptfc_mj.scenario.yamlio.read_file`); errors at key ``where``."""
    try:
        data = read_file(path, what.removesuffix(" file"))
    except ScenarioError as exc:
        raise ScenarioError(where, exc.message) from None
    if data is None:
        raise ScenarioError(where, f"{str(path)!r} is empty")
    return data


def _integer(raw: dict, key: str, default, low: int) -> int:
    if key not in raw and default is None:
        raise ScenarioError(key, "required key is missing")
    value = raw.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ScenarioError(key, f"expected an integer >= {low}, got {value!r}")
    return value


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _space(spec: Any) -> tuple[Key, ...]:
    if spec is None:
        raise ScenarioError("space", "required key is missing")
    if not isinstance(spec, dict) or not spec:
        raise ScenarioError("space", "expected a mapping of key path to {range: [low, high]} "
                            "or {choice: [...]}")
    keys = []
    for path, dist in spec.items():
        where = f"space.{path}"
        if not isinstance(path, str):
            raise ScenarioError(where, "a key path is a string such as controller.gamma")
        try:
            _split_path(path)
        except ScenarioError:
            raise ScenarioError(where, f"bad key path {path!r}; write it as a.b[2].c") from None
        if not isinstance(dist, dict):
            raise ScenarioError(where, "expected {range: [low, high]} or {choice: [...]}")
        kinds = [k for k in ("range", "choice") if k in dist]
        if len(kinds) != 1:
            raise ScenarioError(where, "expected exactly one of range, choice")
        allowed = ("range", "log", "integer") if kinds[0] == "range" else ("choice",)
        for k in dist:
            if k not in allowed:
                raise ScenarioError(f"{where}.{k}", f"unknown key; keys here are: "
                                    f"{', '.join(allowed)}")
        if kinds[0] == "choice":
            choices = dist["choice"]
            if not isinstance(choices, list) or len(choices) < 1:
                raise ScenarioError(f"{where}.choice", "expected a non-empty list of values")
            keys.append(Key(path, choices=tuple(choices)))
            continue
        bounds = dist["range"]
        if not isinstance(bounds, list) or len(bounds) != 2 or not all(map(_number, bounds)) \
                or not bounds[0] < bounds[1]:
            raise ScenarioError(f"{where}.range", f"expected [low, high] with low < high, got "
                                f"{bounds!r}")
        log, integer = dist.get("log", False), dist.get("integer", False)
        for name, flag in (("log", log), ("integer", integer)):
            if not isinstance(flag, bool):
                raise ScenarioError(f"{where}.{name}", f"expected true or false, got {flag!r}")
        if log and bounds[0] <= 0:
            raise ScenarioError(f"{where}.range", "a log range needs low > 0")
        if integer and not all(float(b).is_integer() for b in bounds):
            raise ScenarioError(f"{where}.range", "an integer range needs integer ends")
        keys.append(Key(path, float(bounds[0]), float(bounds[1]), log=log, integer=integer))
    return tuple(keys)


def _metric_name(where: str, name: Any) -> str:
    if not isinstance(name, str) or not name or name.startswith(".") or name.endswith("."):
        raise ScenarioError(where, "expected a metrics.json key such as "
                            "overall.max_pos_error_after_T_phi")
    return name


def _objective(spec: Any) -> tuple[str, float]:
    if spec is None:
        raise ScenarioError("objective", "required key is missing")
    if not isinstance(spec, dict) or len(spec) != 1 or \
            next(iter(spec)) not in ("minimize", "maximize"):
        raise ScenarioError("objective", "expected {minimize: METRIC} or {maximize: METRIC}")
    kind, name = next(iter(spec.items()))
    return _metric_name(f"objective.{kind}", name), (1.0 if kind == "minimize" else -1.0)


def _constraints(spec: Any) -> tuple[Bound, ...]:
    if not isinstance(spec, dict):
        raise ScenarioError("constraints", "expected a mapping of metric to {max: v} / {min: v}")
    out = []
    for name, bound in spec.items():
        where = f"constraints.{name}"
        _metric_name(where, name)
        if not isinstance(bound, dict) or not bound:
            raise ScenarioError(where, "expected {max: v}, {min: v} or both")
        for k, v in bound.items():
            if k not in ("max", "min"):
                raise ScenarioError(f"{where}.{k}", "unknown key; keys here are: max, min")
            if not _number(v):
                raise ScenarioError(f"{where}.{k}", f"expected a number, got {v!r}")
        if "max" in bound and "min" in bound and bound["min"] > bound["max"]:
            raise ScenarioError(where, "min is above max")
        out.append(Bound(name, bound.get("min"), bound.get("max")))
    return tuple(out)


def _hash(data: Any) -> str:
    return hashlib.sha1(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- metric names


def metric_names(tune: Tune) -> set[str]:
    """The flat metrics.json keys a trial will have: from a three-step run of the base."""
    from fptfc_mj.scenario import from_dict
    from fptfc_mj.studies.sweep.engine import Task, run_batch

    data = tune.scenario_data({})
    sc = from_dict(data)
    data["horizon"] = 3 * sc.physics.timestep * sc.physics.control_divisor
    rec = run_batch(Task(("names",), ({},), (data,)))[0]
    return set(rec["metrics"])


def check_metrics(tune: Tune, names: set[str]) -> None:
    """ScenarioError for an objective or constraint naming no metric."""
    wanted = [("objective", tune.objective)] + [(f"constraints.{c.metric}", c.metric)
                                                for c in tune.constraints]
    overall = sorted(n for n in names if n.startswith("overall."))
    for where, name in wanted:
        if name not in names:
            raise ScenarioError(where, f"no metric {name!r} in metrics.json; overall metrics "
                                f"are: {', '.join(overall)}")


# --------------------------------------------------------------------------- evaluation


@dataclass
class Evaluation:
    """A trial's outcome: the value searched, feasibility and the record."""

    value: float
    objective: float | None
    violations: dict[str, float]
    record: dict

    @property
    def feasible(self) -> bool:
        return self.record["status"] == "ok" and not any(self.violations.values())


def evaluate(tune: Tune, record: dict) -> Evaluation:
    """The searched value of one sweep-engine record (see the module docstring)."""
    m = record.get("metrics", {})
    ok = record["status"] == "ok"
    viol = {c.metric: c.violation(m.get(c.metric)) if ok else math.inf
            for c in tune.constraints}
    obj = m.get(tune.objective) if ok else None
    obj = None if obj is None or not math.isfinite(obj) else float(obj)
    total = sum(_share(v) for v in viol.values()) + (0.0 if ok else 1.0)
    if obj is None:
        value = tune.penalty * (1.0 + total)
    else:
        value = tune.sign * obj + tune.penalty * total
    return Evaluation(float(value), obj, viol, record)


def _share(v: float) -> float:
    """v / (1 + v), 1 for an infinite violation: each constraint adds less than penalty."""
    return 1.0 if math.isinf(v) else v / (1.0 + v)


# --------------------------------------------------------------------------- the search


def sampler(tune: Tune, batch_index: int):
    """The Optuna sampler of batch ``batch_index``, seeded from (seed, batch_index)."""
    import optuna

    seed = int(np.random.SeedSequence([tune.seed, batch_index]).generate_state(1)[0])
    kind = tune.sampler
    if kind == "auto":
        kind = "cmaes" if all(k.continuous for k in tune.space) else "tpe"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if kind == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=seed, popsize=max(2, tune.batch),
                                                n_startup_trials=0)
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                          n_startup_trials=max(tune.batch, 8))


def open_study(tune: Tune, out: Path):
    """The study in ``out`` (created, or loaded to resume); trials a cut-short batch left
    running are marked failed. ScenarioError if ``out`` holds another tune file's study."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = JournalStorage(JournalFileBackend(str(Path(out) / STUDY_FILE)))
    names = [s.study_name for s in storage.get_all_studies()]
    if names and tune.name not in names:
        raise ScenarioError("", f"{out} holds the study {names[0]!r}, not {tune.name!r}; give "
                            "another --out")
    study = optuna.create_study(study_name=tune.name, storage=storage, direction="minimize",
                                load_if_exists=True)
    mark = study.user_attrs.get("fingerprint")
    if mark is None:
        study.set_user_attr("fingerprint", tune.fingerprint())
    elif mark != tune.fingerprint():
        raise ScenarioError("", f"{out} holds the study of a different tune file (only "
                            "'trials' may change between runs); give another --out")
    for t in study.get_trials(deepcopy=False):
        if t.state == optuna.trial.TrialState.RUNNING:
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)
    return study


def completed(study) -> list:
    """The study's complete trials, in the order they were asked."""
    import optuna

    return [t for t in study.get_trials(deepcopy=False)
            if t.state == optuna.trial.TrialState.COMPLETE]


@dataclass
class Outcome:
    trials: list = field(default_factory=list)     # Optuna FrozenTrials, complete, in order
    ran: int = 0
    resumed: int = 0
    seconds: float = 0.0
    stopped: bool = False


def run(tune: Tune, out: Path, *, executor: str = "local", workers: int = 1,
        address: str | None = None, stop=lambda: False, progress=None) -> Outcome:
    """Ask, simulate and tell batches until ``tune.trials`` trials are complete.

    ``stop()`` is polled between batches; ``progress(done, total)`` after each.
    """
    import time

    from fptfc_mj.studies.sweep import engine

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    study = open_study(tune, out)
    outcome = Outcome(resumed=len(completed(study)))
    dists = {k.path: k.distribution() for k in tune.space}
    start = time.perf_counter()
    while not stop():
        done = len(completed(study))
        if done >= tune.trials:
            break
        b = done // tune.batch if done % tune.batch == 0 else done // tune.batch + 1
        study.sampler = sampler(tune, b)
        asked = [study.ask(dists) for _ in range(min(tune.batch, tune.trials - done))]
        variants = []
        for i, trial in enumerate(asked):
            params = {k.path: k.value(trial.params[k.path]) for k in tune.space}
            trial.set_user_attr("index", done + i)
            trial.set_user_attr("params", _plain(params))
            variants.append(engine.Variant(f"trial{done + i:05d}", params))
        records: dict[str, dict] = {}

        def on_done(recs: list[dict], records=records) -> None:
            for r in recs:
                records[r["id"]] = r

        tasks = engine.plan(tune, variants, workers)
        if executor == "local":
            engine._run_local(tasks, workers, on_done)
        elif executor == "ray":
            engine._run_ray(tasks, workers, on_done, address)
        else:
            raise ScenarioError("--executor", f"unknown executor {executor!r}; executors "
                                "are: local, ray")
        for trial, v in zip(asked, variants):
            ev = evaluate(tune, records[v.id])
            trial.set_user_attr("status", ev.record["status"])
            trial.set_user_attr("error", ev.record.get("error"))
            trial.set_user_attr("objective", ev.objective)
            trial.set_user_attr("violations", _plain(ev.violations))
            trial.set_user_attr("feasible", ev.feasible)
            trial.set_user_attr("metrics", _plain(ev.record.get("metrics", {})))
            study.tell(trial, ev.value)
        outcome.ran += len(asked)
        if progress is not None:
            progress(len(completed(study)), tune.trials)
    outcome.seconds = time.perf_counter() - start
    outcome.trials = sorted(completed(study), key=lambda t: t.user_attrs["index"])
    outcome.stopped = len(outcome.trials) < tune.trials
    return outcome


def _plain(x):
    """JSON-safe: non-finite floats become None."""
    return json.loads(json.dumps(x, default=str).replace("NaN", "null")
                      .replace("-Infinity", "null").replace("Infinity", "null"))


def best(trials: list):
    """The feasible trial with the smallest value, else the trial with the smallest value
    (ties: the earlier trial)."""
    if not trials:
        return None
    feasible = [t for t in trials if t.user_attrs.get("feasible")]
    pool = feasible or trials
    return min(pool, key=lambda t: (t.value, t.user_attrs["index"]))


# --------------------------------------------------------------------------- outputs


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (bool, list, dict, tuple)):
        return json.dumps(value, sort_keys=True)
    return str(value)


def _num(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else _text(value)


def write_csv(path: Path, tune: Tune, trials: list) -> None:
    """One row per complete trial: index, status, value, feasibility, the objective, the
    parameters, each constraint's violation, then every metric (sorted)."""
    import csv
    import io

    metric_keys = sorted({k for t in trials for k in t.user_attrs.get("metrics", {})})
    head = (["trial", "status", "error", "value", "feasible", "objective"] + list(tune.keys)
            + [f"violation:{c.metric}" for c in tune.constraints] + metric_keys)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for t in trials:
        u = t.user_attrs
        w.writerow([u["index"], u["status"], _text(u.get("error")), repr(t.value),
                    u.get("feasible"), _text(u.get("objective"))]
                   + [_text(u["params"].get(k)) for k in tune.keys]
                   + [_text(u["violations"].get(c.metric)) for c in tune.constraints]
                   + [_text(u["metrics"].get(k)) for k in metric_keys])
    from fptfc_mj.output import files

    files.write_text(path, buf.getvalue())


def best_scenario_text(tune: Tune, trial) -> str:
    """best.yaml: the base scenario with ``set`` and the best trial's parameters, checked to
    load; a header says where it came from."""
    import yaml

    from fptfc_mj.scenario import from_dict

    params = trial.user_attrs["params"]
    data = tune.scenario_data(params)
    from_dict(data)
    head = [f"# Best trial {trial.user_attrs['index']} of tune '{tune.name}' "
            f"({tune.path.name}), seed {tune.seed}.",
            f"# Base {tune.base_path.name}"
            + (f" with {', '.join(tune.fixed)}" if tune.fixed else "") + "; changed:"]
    head += [f"#   {k} = {_text(v)}" for k, v in params.items()]
    head.append(f"# {tune.objective} = {_num(trial.user_attrs.get('objective'))}; feasible: "
                f"{str(trial.user_attrs.get('feasible')).lower()}")
    text = "\n".join(head) + "\n" + yaml.safe_dump(data, sort_keys=False,
                                                   default_flow_style=None, width=100)
    from_dict(read_yaml(text, "best.yaml"))
    return text


def importances(study, tune: Tune) -> dict[str, float] | None:
    """PED-ANOVA importance of each key for the searched value: how much each key's
    distribution among the best 10 % of trials differs from its distribution over all trials
    (Optuna's PedAnovaImportanceEvaluator, which needs no scikit-learn); None with too few
    trials."""
    import optuna

    if len(completed(study)) < 2 or len(tune.space) < 1:
        return None
    try:
        evaluator = optuna.importance.PedAnovaImportanceEvaluator()
        return dict(optuna.importance.get_param_importances(study, evaluator=evaluator))
    except (RuntimeError, ValueError, ZeroDivisionError):
        return None


def write_plots(out: Path, tune: Tune, trials: list, imp: dict | None) -> None:
    """history.png (objective per trial, feasible filled, the best trial so far by the rule of
    :func:`best`) and
    importance.png (PED-ANOVA importance per key)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fptfc_mj.output import files

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    xs = [t.user_attrs["index"] for t in trials]
    ys = [t.user_attrs.get("objective") for t in trials]
    feas = [bool(t.user_attrs.get("feasible")) for t in trials]
    for flag, style, label in ((True, "o", "feasible"), (False, "x", "violates a constraint")):
        pts = [(x, y) for x, y, f in zip(xs, ys, feas) if f == flag and y is not None]
        if pts:
            ax.plot(*zip(*pts), style, color="tab:blue" if flag else "tab:red", label=label,
                    alpha=0.8)
    run_best = [best(trials[:i + 1]).user_attrs.get("objective") for i in range(len(trials))]
    if any(v is not None for v in run_best):
        ax.step(xs, [np.nan if v is None else v for v in run_best], where="post",
                color="black", label="best so far (feasible first, else smallest value)")
    ax.set_xlabel("trial")
    ax.set_ylabel(tune.objective.replace("overall.", ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"tune {tune.name}: {'minimise' if tune.sign > 0 else 'maximise'} "
                 f"{tune.objective}", fontsize=9)
    fig.tight_layout()
    files.write_via(Path(out) / "history.png",
                    lambda p: fig.savefig(p, format="png", dpi=110, metadata={"Software": None}))
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.4, 0.5 + 0.45 * max(1, len(tune.space))))
    if imp:
        names = list(imp)[::-1]
        ax.barh(names, [imp[n] for n in names], color="tab:blue")
        ax.set_xlabel("PED-ANOVA importance for the searched value")
    else:
        ax.text(0.5, 0.5, "too few trials for an importance estimate", ha="center",
                va="center", transform=ax.transAxes)
        ax.set_axis_off()
    ax.set_title(f"tune {tune.name}: parameter importance", fontsize=9)
    fig.tight_layout()
    files.write_via(Path(out) / "importance.png",
                    lambda p: fig.savefig(p, format="png", dpi=110, metadata={"Software": None}))
    plt.close(fig)


def summary_text(tune: Tune, trials: list, imp: dict | None, note: str) -> str:
    """tune.md: the search, the best trial and which constraints bind."""
    kind = tune.sampler if tune.sampler != "auto" else (
        "cmaes" if all(k.continuous for k in tune.space) else "tpe")
    lines = [f"# Tune `{tune.name}`", "",
             f"Base scenario `{tune.base_path.name}`"
             + (f" with {', '.join(f'`{s}`' for s in tune.fixed)}" if tune.fixed else "")
             + f"; sampler {kind}, seed {tune.seed}, {len(trials)} of {tune.trials} trials in "
             f"batches of {tune.batch}. {note}", "", "## Space", "",
             "| key | distribution |", "|---|---|"]
    for k in tune.space:
        if k.choices is not None:
            d = "choice of " + ", ".join(f"`{_text(c)}`" for c in k.choices)
        else:
            d = (f"{'integer' if k.integer else 'float'} in [{k.low:g}, {k.high:g}]"
                 + (", log scale" if k.log else ""))
        lines.append(f"| `{k.path}` | {d} |")
    lines += ["", f"Objective: {'minimise' if tune.sign > 0 else 'maximise'} "
              f"`{tune.objective}`. Constraints: "
              + (", ".join(f"`{c.text()}`" for c in tune.constraints) or "none") + ".", ""]
    top = best(trials)
    if top is None:
        return "\n".join(lines + ["No trial has finished yet.", ""])
    u = top.user_attrs
    feasible = [t for t in trials if t.user_attrs.get("feasible")]
    status = ("feasible" if u.get("feasible") else
              "no trial is feasible; this one has the smallest searched value")
    lines += ["## Best trial", "",
              f"Trial {u['index']} ({status}): `{tune.objective}` = "
              f"{_num(u.get('objective'))}. Written as `best.yaml`.", "",
              "| key | value |", "|---|---|"]
    lines += [f"| `{k}` | `{_text(u['params'].get(k))}` |" for k in tune.keys]
    lines += ["", "| constraint | best trial | trials meeting it | closest any trial came |",
              "|---|---|---|---|"]
    binding = []
    for c in tune.constraints:
        ok = [t for t in trials if t.user_attrs["status"] == "ok"
              and t.user_attrs["violations"].get(c.metric) == 0.0]
        vals = [t.user_attrs["metrics"].get(c.metric) for t in trials]
        vals = [v for v in vals if isinstance(v, (int, float)) and math.isfinite(v)]
        closest = (min(vals) if c.high is not None else max(vals)) if vals else None
        mine = u["metrics"].get(c.metric)
        lines.append(f"| `{c.text()}` | {_num(mine)} "
                     f"({'met' if u['violations'].get(c.metric) == 0.0 else 'violated'}) | "
                     f"{len(ok)} of {len(trials)} | {_num(closest)} |")
        if not ok:
            binding.append(c)
    lines.append("")
    if not feasible:
        lines += ["No trial met every constraint. "
                  + ("Never met by any trial (the binding claims): "
                     + ", ".join(f"`{c.text()}`" for c in binding) + "."
                     if binding else "Each constraint was met by some trial, never all at "
                     "once."), ""]
    if imp:
        lines += ["## Importance (PED-ANOVA, for the searched value)", "",
                  "| key | importance |", "|---|---|"]
        lines += [f"| `{k}` | {v:.3f} |" for k, v in imp.items()]
        lines.append("")
    ranked = sorted(trials, key=lambda t: (not t.user_attrs.get("feasible"), t.value,
                                           t.user_attrs["index"]))[:10]
    head = ["trial", "feasible", "objective"] + list(tune.keys)
    lines += ["## Ten best trials", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for t in ranked:
        a = t.user_attrs
        cells = [str(a["index"]), str(bool(a.get("feasible"))).lower(),
                 _num(a.get("objective"))] + [_num(a["params"].get(k)) for k in tune.keys]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Every trial with every metric: `trials.csv`; `history.png`, "
              "`importance.png`; the study itself: `study.journal` (a rerun resumes it).", ""]
    return "\n".join(lines)


def write_all(out: Path, tune: Tune, study, trials: list, note: str) -> None:
    from fptfc_mj.output import files

    out = Path(out)
    write_csv(out / "trials.csv", tune, trials)
    top = best(trials)
    if top is not None:
        files.write_text(out / "best.yaml", best_scenario_text(tune, top))
    imp = importances(study, tune)
    write_plots(out, tune, trials, imp)
    files.write_text(out / "tune.md", summary_text(tune, trials, imp, note))
