"""Tune files: a base scenario, the keys to search, the objective and constraints.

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
    trials: 48                       # trials in all, 1..10000 (raise it and rerun to search
                                     # further)
    batch: 8                         # trials asked of the optimiser and simulated together,
                                     # 1..256
    seed: 0
    sampler: auto                    # auto (CMA-ES when every key is a float range, else
                                     # TPE), tpe, cmaes
    penalty: 1000.0                  # weight of a constraint violation in the searched
                                     # value, a finite number in (0, 1e12]

Metric names are metrics.json's keys flattened with dots (``overall.peak_control``,
``followers.robot_3.envelope_exits_true``): the columns of a sweep's results.csv. An
objective or constraint names a numeric metric, checked on a three-step run of the base
before any work (:mod:`fptfc_mj.studies.tune.objective`).

The file is read as strictly as a scenario: every value is checked at its key path (range
ends finite, of magnitude at most 1e15; sizes bounded so that every batch is bounded in
time and memory), and every range end and choice must make a valid scenario.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fptfc_mj import paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.overrides import (
    MAX_MAGNITUDE,
    _split_path,
    check_plain,
    fixed_overrides,
    is_number,
    read_study,
    shown,
    variant_data,
)

_TOP = ("name", "base", "set", "space", "objective", "constraints", "trials", "batch", "seed",
        "sampler", "penalty")
SAMPLERS = ("auto", "tpe", "cmaes")
MAX_TRIALS = 10_000
"""Trials a tune may ask for (a sweep's limit on variants): the study, its journal and
trials.csv stay bounded."""
MAX_BATCH = 256
"""Trials asked at once. TPE's constant liar costs O(trials) per ask (measured: 256 asks
after 256 trials 17 s, 1024 after 1024 trials 135 s on this machine's cores), so a batch's
asks stay bounded; the simulation of a batch is cut by memory (engine.MEMORY_PER_TASK)."""
MAX_PENALTY = 1e12
"""Largest ``penalty``: the searched value stays a finite float for any objective."""
MAX_SEED = 2**63 - 1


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
        return _hash(self._shared())

    def fingerprints(self) -> dict[str, str]:
        """:meth:`fingerprint` part by part (a top-level key of the tune file, ``base``: the
        base scenario's content): a refused resume names the parts that changed."""
        return {key: _hash(value) for key, value in self._shared().items()}

    def _shared(self) -> dict[str, Any]:
        return {"base": self.base, "set": self.fixed, "space": [vars(k) for k in self.space],
                "objective": [self.objective, self.sign],
                "constraints": [vars(c) for c in self.constraints], "batch": self.batch,
                "seed": self.seed, "sampler": self.sampler, "penalty": self.penalty}


def load(path: str | Path) -> Tune:
    """Read and validate a tune file; ScenarioError naming the key path."""
    from fptfc_mj.scenario import from_dict
    from fptfc_mj.scenario.derived import check_horizon
    from fptfc_mj.studies.sweep.spec import step_key

    path = paths.study_file(path, "tune")   # a file, or a shipped one's name
    raw, name, base_path, base = read_study(path, "tune", _TOP, "renders/tune")
    fixed = fixed_overrides(raw)
    space = _space(raw.get("space"))
    objective, sign = _objective(raw.get("objective"))
    constraints = _constraints(raw.get("constraints", {}) or {})
    trials = _integer(raw, "trials", None, 1, MAX_TRIALS)
    batch = _integer(raw, "batch", 8, 1, MAX_BATCH)
    seed = _integer(raw, "seed", 0, 0, MAX_SEED)
    sampler = raw.get("sampler", "auto")
    if not isinstance(sampler, str) or sampler not in SAMPLERS:
        raise ScenarioError("sampler", f"unknown sampler {shown(sampler)}; samplers are: "
                            f"{', '.join(SAMPLERS)}")
    if sampler == "cmaes" and not all(k.continuous for k in space):
        bad = next(k.path for k in space if not k.continuous)
        raise ScenarioError("sampler", f"cmaes searches float ranges only; space.{bad} is not "
                            "one (use tpe)")
    penalty = raw.get("penalty", 1000.0)
    if not is_number(penalty, limit=MAX_PENALTY) or penalty <= 0:
        raise ScenarioError("penalty", f"expected a finite number in (0, {MAX_PENALTY:g}], got "
                            f"{shown(penalty)}")
    tune = Tune(name=name, path=path.resolve(), base=base, base_path=base_path,
                fixed=tuple(fixed), space=space, objective=objective, sign=sign,
                constraints=constraints, trials=trials, batch=batch, seed=seed,
                sampler=sampler, penalty=float(penalty))
    try:
        base_sc = from_dict(tune.scenario_data({}))
        if step_key(tune.keys) is None:       # a searched horizon or step: judged below
            check_horizon(base_sc)
    except ScenarioError as exc:          # a malformed item names the file's set, not --set
        raise ScenarioError("set" if exc.path == "--set" else exc.path,
                            f"{exc.message} (the base scenario with set)") from None
    for k in space:                          # each range end and each choice must be valid
        points = ([k.low, k.high] if k.choices is None else list(k.choices))
        for p in points:
            try:             # valid as run takes it: a horizon with a control step in it
                check_horizon(from_dict(tune.scenario_data(
                    {k.path: k.value(p) if k.choices is None else copy.deepcopy(p)})))
            except ScenarioError as exc:
                raise ScenarioError(f"space.{k.path}", f"{shown(p)} makes an invalid "
                                    f"scenario: {exc}") from None
    return tune


def _integer(raw: dict, key: str, default, low: int, high: int) -> int:
    if key not in raw and default is None:
        raise ScenarioError(key, "required key is missing")
    value = raw.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ScenarioError(key, f"expected an integer in {low}..{high}, got {shown(value)}")
    return value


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
            raise ScenarioError(where, f"bad key path {shown(path)}; write it as a.b[2].c") \
                from None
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
            for i, c in enumerate(choices):
                check_plain(c, f"{where}.choice[{i}]")
            keys.append(Key(path, choices=tuple(choices)))
            continue
        bounds = dist["range"]
        bad = [b for b in bounds if not is_number(b, limit=MAX_MAGNITUDE)] \
            if isinstance(bounds, list) else []
        if not isinstance(bounds, list) or len(bounds) != 2 or bad or not bounds[0] < bounds[1]:
            got = (f"{shown(bad[0])} is not a finite number of magnitude at most "
                   f"{MAX_MAGNITUDE:g}" if bad else f"got {shown(bounds)}")
            raise ScenarioError(f"{where}.range", f"expected [low, high] with low < high; {got}")
        log, integer = dist.get("log", False), dist.get("integer", False)
        for name, flag in (("log", log), ("integer", integer)):
            if not isinstance(flag, bool):
                raise ScenarioError(f"{where}.{name}", f"expected true or false, got "
                                    f"{shown(flag)}")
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
            if not is_number(v):
                raise ScenarioError(f"{where}.{k}", f"expected a finite number, got {shown(v)}")
        if "max" in bound and "min" in bound and bound["min"] > bound["max"]:
            raise ScenarioError(where, "min is above max")
        out.append(Bound(name, bound.get("min"), bound.get("max")))
    return tuple(out)


def _hash(data: Any) -> str:
    return hashlib.sha1(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]
