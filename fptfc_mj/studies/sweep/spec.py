"""Sweep files: a base scenario and the variants to run, as a grid or a seeded sample.

A sweep file (YAML)::

    name: tphi                    # names the default output folder renders/sweeps/<name>
    base: ../paper.yaml           # the base scenario, relative to this file
    set: [horizon=6.0]            # --set overrides applied to every variant (optional)
    grid:                         # key path -> values; the variants are the product
      performance.T_phi: [0.5, 1.0, 2.0, 3.0, 4.0]
    sample:                       # optional: a seeded random sample, crossed with the grid
      count: 8
      seed: 0
      keys:
        controller.gamma: {uniform: [2.0, 8.0]}
        attacks[0].kind: {choice: [sinusoid, bias]}
        seed: {integers: [0, 1000]}      # [low, high) integers
    batch: 16                     # most variants stepping together in one Simulation
    plot: [overall.max_pos_error_after_T_phi]   # metrics drawn against each swept key

Key paths are those of ``--set`` (``fptfc_mj.scenario.load``): ``a.b[2].c``.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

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

DEFAULT_PLOTS = ("overall.max_pos_error_after_T_phi", "overall.rms_pos_error_after_T_phi",
                 "overall.max_pos_error_hat_after_T_phi", "overall.envelope_violations_estimated",
                 "overall.peak_control")
_TOP = ("name", "base", "set", "grid", "sample", "batch", "plot")
_DISTRIBUTIONS = ("uniform", "integers", "choice")


@dataclass(frozen=True)
class Variant:
    """One variant: its id (a hash of base, fixed overrides and params) and params."""

    id: str
    params: dict[str, Any]


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file.

    Attributes:
        name: the sweep's name.
        base: the base scenario as plain data (YAML read), before overrides.
        base_path: where it was read from.
        fixed: overrides applied to every variant.
        keys: the swept key paths, in file order (grid keys, then sample keys).
        variants: every variant, in order.
        batch: the most variants stepping together.
        plot: metric columns to plot against each key.
        grid_keys: the keys of ``grid`` (the rest of ``keys`` are sampled).
    """

    name: str
    base: dict
    base_path: Path
    fixed: tuple[str, ...]
    keys: tuple[str, ...]
    variants: tuple[Variant, ...]
    batch: int
    plot: tuple[str, ...]
    grid_keys: tuple[str, ...] = ()

    def scenario_data(self, params: dict[str, Any]) -> dict:
        """The plain scenario data of a variant (base, fixed overrides, then params)."""
        return variant_data(self.base, self.fixed, params)


MAX_VARIANTS = 10_000
"""Variants a sweep may have (grid points x sample count), checked before any is built."""


def load(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Sweep:
    """Read and validate a sweep file; ScenarioError naming the key path.

    The sweep file and its base are read like scenario files (fptfc_mj.scenario.load.
    read_file: size limit, UTF-8, no duplicate keys, no alias bombs); ``overrides`` (the
    command's ``--set``) are applied to every variant after the file's ``set``. The number
    of variants is checked against :data:`MAX_VARIANTS` before any is built; every variant
    is then resolved and validated (:func:`resolve`) before the first one runs.
    """
    import re

    path = paths.study_file(path, "sweep")   # a file, or a shipped one's name
    raw, name, base_path, base = read_study(path, "sweep", _TOP, "renders/sweeps")
    fixed = fixed_overrides(raw) + list(overrides)
    grid = raw.get("grid", {}) or {}
    if not isinstance(grid, dict):
        raise ScenarioError("grid", "expected a mapping of key path to a list of values")
    size = 1
    for key, values in grid.items():
        _check_path(f"grid.{key}", key)
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"grid.{key}", "expected a non-empty list of values")
        for i, v in enumerate(values):
            check_plain(v, f"grid.{key}[{i}]")
        size *= len(values)
        if size > MAX_VARIANTS:
            raise ScenarioError(f"grid.{key}", f"the grid has more than {MAX_VARIANTS} points "
                                "(the product of its lists' lengths); split the sweep")
    count = _sample_count(raw.get("sample"))
    if size * max(1, count) > MAX_VARIANTS:
        raise ScenarioError("sample.count", f"{size} grid points x {count} samples = "
                            f"{size * count} variants; the limit is {MAX_VARIANTS}")
    samples = _sample(raw.get("sample"))
    if not grid and not samples:
        raise ScenarioError("grid", "a sweep needs a grid or a sample")
    batch = raw.get("batch", 16)
    if isinstance(batch, bool) or not isinstance(batch, int) or not 1 <= batch <= 4096:
        raise ScenarioError("batch", f"expected an integer in 1..4096, got {shown(batch)}")
    plot = raw.get("plot", list(DEFAULT_PLOTS))
    if not isinstance(plot, list) or not plot:
        raise ScenarioError("plot", "expected a non-empty list of metric names such as "
                            "overall.max_pos_error_after_T_phi")
    for i, x in enumerate(plot):
        if not (isinstance(x, str) and re.fullmatch(r"(overall|followers)\.[A-Za-z0-9._-]+", x)):
            raise ScenarioError(f"plot[{i}]", f"expected a metric name overall.NAME or "
                                f"followers.FOLLOWER.NAME (timing.* measures the machine, "
                                f"not the variant), got {shown(x)}")
    grid_points = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]
    sample_keys = list(samples[0]) if samples else []
    keys = tuple(list(grid) + [k for k in sample_keys if k not in grid])
    fingerprint = _hash({"base": base, "set": fixed})
    variants = []
    for point in grid_points:
        for drawn in samples or [{}]:
            params = {**point, **drawn}
            variants.append(Variant(_hash({"at": fingerprint, "params": params}), params))
    ids = [v.id for v in variants]
    if len(set(ids)) != len(ids):
        if len({_hash(p) for p in grid_points}) != len(grid_points):
            raise ScenarioError("grid", "two variants are the same; remove repeated values")
        raise ScenarioError("sample", "two drawn variants are the same (a choice or an "
                            "integers range with fewer values than count?); draw fewer or "
                            "widen the ranges")
    return Sweep(name=name, base=base, base_path=base_path, fixed=tuple(fixed), keys=keys,
                 variants=tuple(variants), batch=batch, plot=tuple(plot), grid_keys=tuple(grid))


def resolve(sweep: Sweep) -> list:
    """Every variant's validated Scenario, in order; ScenarioError naming the sweep key
    (``set``, ``grid.KEY``, ``sample.keys.KEY``) and the variant when one is invalid.

    Valid means what ``run`` accepts: a horizon that holds no control step is refused here
    too (``check_horizon``), or the sweep would write a folder of failed variants."""
    from fptfc_mj.scenario import from_dict
    from fptfc_mj.scenario.derived import check_horizon

    try:
        base = from_dict(sweep.base, list(sweep.fixed))
    except ScenarioError as exc:
        raise ScenarioError("set" if sweep.fixed else "base", f"the base scenario with the "
                            f"fixed overrides is invalid: {exc}") from None
    del base
    out = []
    seen: dict[str, tuple[Variant, Any]] = {}
    for v in sweep.variants:
        try:
            sc = from_dict(sweep.scenario_data(v.params))
        except ScenarioError as exc:
            _refuse(sweep, v, exc, _culprit(exc.path, v.params))
        try:
            check_horizon(sc)
        except ScenarioError as exc:
            key = step_key(v.params)
            if key is None:          # the horizon of the base with set: every variant's
                raise ScenarioError("set" if sweep.fixed else "base", f"the base scenario "
                                    f"with the fixed overrides is invalid: {exc}") from None
            _refuse(sweep, v, exc, key)
        first = seen.setdefault(repr(sc), (v, sc))
        if first[0] is not v and first[1] == sc:   # 1 and 1.0 of a float key: one scenario
            _same(sweep, first[0], v)
        out.append(sc)
    return out


def _same(sweep: Sweep, a: Variant, b: Variant) -> NoReturn:
    """ScenarioError naming ``grid`` (or ``sample``) and two variants that resolve to one
    scenario: their ids differ (1 and 1.0 hash apart), their runs would not."""
    keys = [k for k in a.params if a.params[k] != b.params.get(k) or
            type(a.params[k]) is not type(b.params.get(k))]
    where = "grid" if all(k in sweep.grid_keys for k in keys) else "sample"
    text = "; ".join(", ".join(f"{k}={shown(v.params[k])}" for k in keys) for v in (a, b))
    raise ScenarioError(where, f"two variants are the same scenario ({text}); remove "
                        "repeated values")


def _refuse(sweep: Sweep, v: Variant, exc: ScenarioError, key: str | None) -> NoReturn:
    """ScenarioError naming the swept ``key`` (``grid`` when none is to blame) and the
    variant ``v``."""
    where = (f"grid.{key}" if key in sweep.grid_keys else f"sample.keys.{key}") \
        if key else "grid"
    text = ", ".join(f"{k}={shown(p)}" for k, p in v.params.items())
    raise ScenarioError(where, f"variant {text} is invalid: {exc}") from None


def step_key(keys) -> str | None:
    """The first of the key paths ``keys`` that sets the horizon or the control step (what
    ``check_horizon`` judges), if any: else the horizon is the base's with ``set``."""
    for key in keys:
        for part in ("horizon", "physics.timestep", "physics.control_divisor"):
            if part == key or part.startswith(key + "."):
                return key
    return None


def _culprit(path: str, params: dict) -> str | None:
    """The swept key an error's path belongs to (the longest prefix match), if any."""
    best = None
    for key in params:
        if path == key or path.startswith(key + ".") or path.startswith(key + "["):
            if best is None or len(key) > len(best):
                best = key
    return best or (next(iter(params)) if len(params) == 1 else None)


def _sample_count(spec: Any) -> int:
    if not isinstance(spec, dict):
        return 0
    count = spec.get("count")
    return count if isinstance(count, int) and not isinstance(count, bool) and count > 0 else 0


def _check_path(where: str, key: Any) -> None:
    if not isinstance(key, str):
        raise ScenarioError(where, "a key path is a string such as attacks[0].amplitude")
    try:
        _split_path(key)
    except ScenarioError:
        raise ScenarioError(where, f"bad key path {key!r}; write it as a.b[2].c") from None


def _sample(spec: Any) -> list[dict]:
    """The drawn parameter sets of a ``sample`` section (empty without one)."""
    if spec is None:
        return []
    if not isinstance(spec, dict):
        raise ScenarioError("sample", "expected a mapping with count, seed, keys")
    for key in spec:
        if key not in ("count", "seed", "keys"):
            raise ScenarioError(f"sample.{key}", "unknown key; keys here are: count, seed, keys")
    count, seed = spec.get("count"), spec.get("seed")
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_VARIANTS:
        raise ScenarioError("sample.count", f"expected an integer in 1..{MAX_VARIANTS}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ScenarioError("sample.seed", "expected an integer >= 0 (every sample is seeded)")
    keys = spec.get("keys")
    if not isinstance(keys, dict) or not keys:
        raise ScenarioError("sample.keys", "expected a mapping of key path to a distribution")
    rng = np.random.default_rng(seed)
    columns = {}
    for key, dist in keys.items():
        where = f"sample.keys.{key}"
        _check_path(where, key)
        if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in _DISTRIBUTIONS:
            raise ScenarioError(where, f"expected one of {{{', '.join(_DISTRIBUTIONS)}: ...}}")
        kind, args = next(iter(dist.items()))
        if not isinstance(args, list) or not args:
            raise ScenarioError(f"{where}.{kind}", "expected a list")
        if kind == "choice":
            for i, v in enumerate(args):
                check_plain(v, f"{where}.{kind}[{i}]")
            picks = rng.integers(0, len(args), size=count)
            columns[key] = [copy.deepcopy(args[i]) for i in picks]
            continue
        whole = kind == "integers"
        bad = [a for a in args if not is_number(a, integer=whole, limit=MAX_MAGNITUDE)]
        if len(args) != 2 or bad or args[1] <= args[0]:
            got = f"{shown(bad[0])} is not one" if bad else f"got {shown(args)}"
            raise ScenarioError(f"{where}.{kind}", f"expected [low, high], "
                                f"{'whole' if whole else 'finite'} numbers of magnitude at "
                                f"most {MAX_MAGNITUDE:g}, with low < high; {got}")
        if kind == "uniform":
            columns[key] = [float(x) for x in rng.uniform(args[0], args[1], size=count)]
        else:
            columns[key] = [int(x) for x in rng.integers(int(args[0]), int(args[1]), size=count)]
    return [{k: columns[k][i] for k in columns} for i in range(count)]


def _hash(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]
