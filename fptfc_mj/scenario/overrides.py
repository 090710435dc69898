"""``--set key.path=value`` overrides: a dotted key path with list indices, its value read
as YAML, applied to plain scenario data before it is parsed."""

from __future__ import annotations

import copy
import re
from typing import Any

from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.parse import _kind
from fptfc_mj.scenario.yamlio import read_yaml

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def apply_override(data: Any, item: str) -> Any:
    """Apply one ``key.path=value`` (value in YAML syntax) to ``data``; returns it."""
    if "=" not in item:
        raise ScenarioError("--set", f"expected key.path=value, got {item!r}")
    key, _, raw = item.partition("=")
    _split_path(key.strip())
    try:
        value = read_yaml(raw, f"--set {key.strip()}=")
    except ScenarioError as exc:
        inner = f"{key.strip()}.{exc.path}" if exc.path else key.strip()
        raise ScenarioError(inner, f"cannot read the value: {exc.message}") from None
    return set_path(data, key.strip(), value)


def set_path(data: Any, key: str, value: Any) -> Any:
    """Set ``key`` (a path such as ``attacks[0].amplitude``) of ``data`` to ``value``
    (plain data); returns ``data``."""
    tokens = _split_path(key)
    if not isinstance(data, dict):
        raise ScenarioError("", f"a scenario is a mapping of keys, got {_kind(data)}")
    node = data
    for i, tok in enumerate(tokens):
        last = i == len(tokens) - 1
        where = _join(tokens[: i + 1])
        if isinstance(tok, int):
            if not isinstance(node, list):
                raise ScenarioError(where, f"not a list here (got {_kind(node)}); cannot "
                                    "index it")
            if tok >= len(node):
                raise ScenarioError(where, f"no such list entry to override: the list has "
                                    f"{len(node)} entries (0..{len(node) - 1})")
            if last:
                node[tok] = value
            else:
                node = node[tok]
        else:
            if not isinstance(node, dict):
                raise ScenarioError(where, f"cannot set a key inside {_kind(node)}")
            if last:
                node[tok] = value
            else:
                node = node.setdefault(tok, {})
    return data


def _split_path(key: str) -> list[str | int]:
    tokens: list[str | int] = []
    for part in key.split("."):
        for m in _TOKEN.finditer(part):
            tokens.append(m.group(1) if m.group(1) else int(m.group(2)))
    rebuilt = _join(tokens)
    if not tokens or rebuilt != key:
        raise ScenarioError("--set", f"bad key path {key[:80]!r}; write it as a.b[2].c")
    return tokens


def _join(tokens: list[str | int]) -> str:
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out


def required(raw: dict, key: str, tp: type):
    """``raw[key]`` of a study file (a sweep's or a tune's), which must be there and a
    ``tp``; the error names ``key``."""
    if key not in raw:
        raise ScenarioError(key, "required key is missing")
    if not isinstance(raw[key], tp):
        raise ScenarioError(key, f"expected a {tp.__name__}")
    return raw[key]


def fixed_overrides(raw: dict) -> list[str]:
    """A study file's ``set:`` list of ``key.path=value`` strings (empty where absent)."""
    fixed = raw.get("set", []) or []
    if not isinstance(fixed, list) or not all(isinstance(x, str) for x in fixed):
        raise ScenarioError("set", "expected a list of key.path=value strings")
    return list(fixed)


def variant_data(base: dict, fixed, params: dict) -> dict:
    """Plain scenario data of one variant of ``base`` (a sweep's or a tune's): a copy with
    the ``fixed`` ``key.path=value`` overrides applied, then each ``params`` key set to its
    value (copied). ``base`` is left as it was."""
    data = copy.deepcopy(base)
    for item in fixed:
        data = apply_override(data, item)
    for key, value in params.items():
        data = set_path(data, key, copy.deepcopy(value))
    return data
