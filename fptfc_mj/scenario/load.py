"""A scenario from a file or plain data: read strictly (:mod:`.yamlio`), ``--set``
overrides applied (:mod:`.overrides`), swarms expanded (:mod:`.swarm`), parsed against the
schema (:mod:`.parse`) and cross-checked (:mod:`.crosscheck`). The four jobs have their own
modules; this one joins them, and re-exports their names for the modules that import them
from here.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np

from fptfc_mj import paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import swarm
from fptfc_mj.scenario.crosscheck import (  # noqa: F401  (re-exported)
    BYTES_PER_ROBOT_SAMPLE,
    MAX_CONDITION,
    MAX_PHYSICS_STEPS,
    MAX_ROBOT_SAMPLES,
    MIN_INERTIA,
    cross_check,
)
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.overrides import apply_override, set_path  # noqa: F401
from fptfc_mj.scenario.parse import _kind, parse_section
from fptfc_mj.scenario.schema import Scenario
from fptfc_mj.scenario.yamlio import (  # noqa: F401  (re-exported)
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    read_file,
    read_yaml,
)


def load(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Load and validate the scenario at ``path`` (a file, or a shipped scenario's name such as
    ``"paper"``: :func:`fptfc_mj.paths.scenario_file`) with ``key.path=value`` overrides."""
    overrides = override_list(overrides)
    path = paths.scenario_file(path)
    data = read_file(path)
    if data is None:
        raise ScenarioError("", f"{str(path)!r} is empty; a scenario is a mapping of keys "
                            "(docs/scenario.md)")
    if not isinstance(data, dict):   # a model.xml, a YAML list: the file named, not only what
        raise ScenarioError("", f"{str(path)!r} is not a scenario: a scenario is a mapping "
                            f"of keys (docs/scenario.md), got {_kind(data)}")
    return from_dict(data, overrides)


def override_list(overrides) -> list[str]:
    """``overrides`` as a list of ``key.path=value`` strings: a sequence of str only (one
    string is refused, not read character by character)."""
    if isinstance(overrides, (str, bytes)):
        raise TypeError(f"overrides must be a list of 'key=value' strings, got the string "
                        f"{overrides!r}; pass [{overrides!r}]")
    try:
        items = list(overrides)
    except TypeError:
        raise TypeError("overrides must be a list of 'key=value' strings, got "
                        f"{type(overrides).__name__}") from None
    for i, item in enumerate(items):
        if not isinstance(item, str):
            raise TypeError(f"overrides[{i}] must be a 'key=value' string, got "
                            f"{type(item).__name__} {item!r}")
    return items


def from_dict(data: Any, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Validate plain data (as read from YAML) with overrides applied."""
    overrides = override_list(overrides)
    if not isinstance(data, dict):
        raise ScenarioError("", f"a scenario is a mapping of keys, got {_kind(data)}")
    data = copy.deepcopy(data)
    for item in overrides:
        data = apply_override(data, item)
    data = swarm.expand(data)
    scenario = parse_section(Scenario, data, "")
    cross_check(scenario)
    return scenario


def time_grid(sc: Scenario) -> np.ndarray:
    """(K,) control times t_k = k dt_c, dt_c = timestep x control_divisor, s
    (:func:`fptfc_mj.scenario.derived.derived`)."""
    return derived(sc).t


def robot_numbers(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """1-based numbers of the leaders and of the followers, followers in adjacency order
    (:func:`fptfc_mj.scenario.derived.derived`)."""
    d = derived(sc)
    return d.leaders + 1, d.followers + 1
