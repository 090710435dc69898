"""Read a scenario file, apply ``--set`` overrides, parse and cross-check it."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import expr, swarm
from fptfc_mj.scenario.schema import ATTACK_WAVEFORMS, Scenario, parse_section

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def load(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Load and validate the scenario at ``path`` with ``key.path=value`` overrides."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError("", f"no scenario file {str(path)!r}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ScenarioError("", f"{path} is not valid YAML{where}") from None
    return from_dict(data, overrides)


def from_dict(data: Any, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Validate plain data (as read from YAML) with overrides applied."""
    data = copy.deepcopy(data)
    for item in overrides:
        data = apply_override(data, item)
    data = swarm.expand(data)
    scenario = parse_section(Scenario, data, "")
    cross_check(scenario)
    return scenario


def apply_override(data: Any, item: str) -> Any:
    """Apply one ``key.path=value`` (value in YAML syntax) to ``data``; returns it."""
    if "=" not in item:
        raise ScenarioError("--set", f"expected key.path=value, got {item!r}")
    key, _, raw = item.partition("=")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ScenarioError(key, f"cannot read value {raw!r}") from None
    return set_path(data, key.strip(), value)


def set_path(data: Any, key: str, value: Any) -> Any:
    """Set ``key`` (a path such as ``attacks[0].amplitude``) of ``data`` to ``value``
    (plain data); returns ``data``."""
    tokens = _split_path(key)
    if not isinstance(data, dict):
        raise ScenarioError("", "scenario is not a mapping")
    node = data
    for i, tok in enumerate(tokens):
        last = i == len(tokens) - 1
        where = _join(tokens[: i + 1])
        if isinstance(tok, int):
            if not isinstance(node, list) or tok >= len(node):
                raise ScenarioError(where, "no such list entry to override")
            if last:
                node[tok] = value
            else:
                node = node[tok]
        else:
            if not isinstance(node, dict):
                raise ScenarioError(where, "cannot set a key inside a non-mapping")
            if last:
                node[tok] = value
            else:
                node = node.setdefault(tok, {})
    return data


def _split_path(key: str) -> list[str | int]:
    tokens: list[str | int] = []
    pos = 0
    for part in key.split("."):
        for m in _TOKEN.finditer(part):
            tokens.append(m.group(1) if m.group(1) else int(m.group(2)))
        pos += 1
    rebuilt = _join(tokens)
    if not tokens or rebuilt != key:
        raise ScenarioError("--set", f"bad key path {key!r}; write it as a.b[2].c")
    return tokens


def _join(tokens: list[str | int]) -> str:
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out


def cross_check(sc: Scenario) -> None:
    """Checks that span several keys: counts, shapes, roles, windows, expressions."""
    count = len(sc.robots.initial_position)
    for i, number in enumerate(sc.robots.leaders):
        if not 1 <= number <= count:
            raise ScenarioError(f"robots.leaders[{i}]", f"robot {number} does not exist "
                                f"(robots are 1..{count})")
    if len(set(sc.robots.leaders)) != len(sc.robots.leaders):
        raise ScenarioError("robots.leaders", "a robot is listed twice")
    followers = count - len(sc.robots.leaders)
    if followers < 1:
        raise ScenarioError("robots.leaders", "every robot is a leader; there is no follower")
    if bool(sc.graph.adjacency) == bool(sc.graph.edges):
        raise ScenarioError("graph.adjacency", "give the graph as adjacency (dense) or as "
                            "edges (sparse), exactly one of them")
    if sc.graph.adjacency:
        _check_adjacency(sc.graph.adjacency, followers)
    else:
        _check_edges(sc.graph.edges, followers)
    follower_numbers = set(range(1, count + 1)) - set(sc.robots.leaders)
    for i, number in enumerate(sc.formation.zero_offset):
        if not 1 <= number <= count:
            raise ScenarioError(f"formation.zero_offset[{i}]", f"robot {number} does not exist")
    for a, attack in enumerate(sc.attacks):
        for i, number in enumerate(attack.robots):
            if number not in follower_numbers:
                raise ScenarioError(f"attacks[{a}].robots[{i}]", f"robot {number} is not a "
                                    f"follower; followers are {sorted(follower_numbers)}")
        if attack.stop <= attack.start:
            raise ScenarioError(f"attacks[{a}].stop", f"must be after start ({attack.start})")
        _check_attack(attack, f"attacks[{a}]")
    for key in ("position", "velocity", "acceleration"):
        for axis, source in enumerate(getattr(sc.leader, key)):
            expr.parse(source, ("t",), path=f"leader.{key}[{axis}]")
    for key in ("offset", "velocity", "acceleration"):
        for axis, source in enumerate(getattr(sc.formation, key)):
            expr.parse(source, ("t", "m"), path=f"formation.{key}[{axis}]")
    steps = sc.horizon / sc.physics.timestep
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        raise ScenarioError("horizon", f"{sc.horizon} s is not a whole number of physics steps "
                            f"of {sc.physics.timestep} s")
    if round(steps) % sc.physics.control_divisor:
        raise ScenarioError("physics.control_divisor", "must divide the number of physics steps")


def _check_adjacency(adj, followers: int) -> None:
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


def _check_edges(edges, followers: int) -> None:
    seen = set()
    for i, (m, n, w) in enumerate(edges):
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


def _check_attack(attack, where: str) -> None:
    """The keys each attack kind needs, and which targets it may act on."""
    if attack.kind in ATTACK_WAVEFORMS and attack.amplitude is None:
        raise ScenarioError(f"{where}.amplitude", f"required for kind {attack.kind}")
    if attack.kind in ("delay", "drop") and attack.target != "broadcast":
        raise ScenarioError(f"{where}.target", f"kind {attack.kind} acts on a broadcast; set "
                            "target: broadcast")
    if attack.kind == "delay" and attack.delay <= 0:
        raise ScenarioError(f"{where}.delay", "kind delay needs a delay > 0 s")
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


def robot_numbers(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """1-based numbers of the leaders and of the followers, followers in adjacency order."""
    count = len(sc.robots.initial_position)
    leaders = np.array(sc.robots.leaders, dtype=int)
    followers = np.array([n for n in range(1, count + 1) if n not in sc.robots.leaders], int)
    return leaders, followers
