"""``--set key.path=value`` overrides: a dotted key path with list indices, its value read
as YAML, applied to plain scenario data before it is parsed."""

from __future__ import annotations

import copy
import math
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
    try:
        item.encode("utf-8")
    except UnicodeEncodeError as exc:   # a command line's bytes that are not UTF-8
        raise ScenarioError("--set", f"{item!r} is not UTF-8 text (character {exc.start + 1})") \
            from None
    _split_path(key.strip())
    try:
        value = read_yaml(raw, f"--set {key.strip()}=")
    except ScenarioError as exc:
        sep = "" if exc.path.startswith("[") else "."      # attacks[4][3], video.width
        inner = f"{key.strip()}{sep}{exc.path}" if exc.path else key.strip()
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
                raise ScenarioError(where, "no such list entry to override: the list is "
                                    "empty" if not node else "no such list entry to override: "
                                    f"the list has {len(node)} entries (0..{len(node) - 1})")
            if last:
                node[tok] = value
            else:
                node = node[tok]
        else:
            if not isinstance(node, dict):
                raise ScenarioError(where, f"cannot set a key inside {_kind(node)}")
            if last:
                node[tok] = value
            elif tok not in node and isinstance(tokens[i + 1], int):
                # an empty mapping made here was then "not a list here (got a mapping)"
                raise ScenarioError(_join(tokens[: i + 2]), f"no list to index: the scenario "
                                    f"has no {where} (set the whole of it: {where}=[...])")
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


MAX_MAGNITUDE = 1e15
"""Largest magnitude of a range end in a study file (a sweep's sample, a tune's space): every
integer up to it is exact as a float, so a range is the same whichever type reads it."""


def is_number(value: Any, *, integer: bool = False, limit: float | None = None) -> bool:
    """Whether ``value`` is a finite number of a study file (int or float, not bool), with
    ``integer`` a whole one, with ``limit`` of magnitude at most ``limit``. Integers too
    large for a float are not finite numbers here (no OverflowError, no TypeError)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        x = float(value)
    except OverflowError:
        return False
    if not math.isfinite(x) or (limit is not None and abs(x) > limit):
        return False
    return not integer or x.is_integer()


def shown(value: Any, limit: int = 40) -> str:
    """``value`` for an error message: its repr, cut to ``limit`` characters; text that
    reads as a number says so (YAML 1.1 reads ``1e30`` as text: a float needs a dot and a
    signed exponent, ``1.0e+30``)."""
    text = repr(value)
    text = text if len(text) <= limit else text[: limit - 3] + "..."
    if isinstance(value, str):
        try:
            reads = math.isfinite(float(value))
        except ValueError:
            reads = False
        if reads:
            return f"{text} (text, not a number: YAML wants a float as 1.0e+30)"
    return text


def check_plain(value: Any, where: str) -> None:
    """ScenarioError at ``where`` unless ``value`` is plain scenario data of a study file (a
    swept or searched value): numbers finite, mapping keys text, nested as deep as YAML
    allows."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(where, f"expected a finite number, got {value}")
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise ScenarioError(where, f"a mapping's keys are text, got {shown(k)}")
            check_plain(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            check_plain(v, f"{where}[{i}]")


def read_study(path, what: str, top: tuple[str, ...], folder: str) -> tuple[dict, str, Any, dict]:
    """A study file (``what``: "sweep", "tune") read as strictly as a scenario
    (:func:`fptfc_mj.scenario.yamlio.read_file`): (its mapping, its ``name``, the base's
    resolved path, the base's plain data). ScenarioError naming the key: the file is not a
    mapping of the ``top`` keys, ``name`` is not one folder name (it names a folder under
    ``folder``), ``base`` (relative to the file, or a shipped scenario's name such as
    ``paper``, as ``fptfc-mj run`` takes them: :func:`fptfc_mj.paths.scenario_file`) is
    not a scenario file (a sweep or tune file is not one)."""

    from fptfc_mj import paths
    from fptfc_mj.scenario.schema import NAME_PATTERN
    from fptfc_mj.scenario.yamlio import read_file

    path = paths.study_file(path, what)     # a file, or a shipped one's name such as tphi
    raw = read_file(path, what)
    if not isinstance(raw, dict):
        raise ScenarioError("<top>", f"a {what} file is a mapping of {', '.join(top)}")
    for key in raw:
        if key not in top:
            raise ScenarioError(str(key)[:60], f"unknown key; keys here are: {', '.join(top)}")
    name = required(raw, "name", str)
    if not re.fullmatch(NAME_PATTERN, name):
        raise ScenarioError("name", f"expected letters, digits, '.', '_', '-' (starting with a "
                            f"letter or digit, at most 64): it names a folder under "
                            f"{folder}/; got {shown(name)}")
    given = required(raw, "base", str)
    try:
        base_path = (path.parent / given).resolve()
    except (OSError, RuntimeError):   # a link loop (Python 3.11's resolve raises on it)
        base_path = path.parent / given   # read_file names it in one line
    try:
        if not base_path.exists() and paths.NAME.fullmatch(given):
            base_path = paths.scenario_file(given)      # a shipped scenario, by name
        base = read_file(base_path, "scenario")
    except ScenarioError as exc:       # the key inside the base, and which file it is
        raise ScenarioError("base", f"{exc.message} ({exc.path} in {str(base_path)!r})"
                            if exc.path else exc.message) from None
    if not isinstance(base, dict):
        raise ScenarioError("base", f"{str(base_path)!r} is not a scenario (a mapping of keys)")
    if "base" in base:                  # no scenario key: a sweep's or a tune's file
        raise ScenarioError("base", f"{str(base_path)!r} is a sweep or tune file (it has a "
                            "base), not a scenario; give the scenario it names")
    return raw, name, base_path, base
