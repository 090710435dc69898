"""The schema's parser: walks the dataclasses of :mod:`fptfc_mj.scenario.schema` and turns
plain YAML data into them, checking every key, type and constraint a field declares, with
errors naming the key path; and back (:func:`to_dict`)."""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import re
import types
import typing
from typing import Any, Literal

from fptfc_mj.errors import ScenarioError

_YAML11_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)[eE][+-]?\d+$")
"""PyYAML reads 1.0e4 (no exponent sign) as a string: such strings are numbers here."""


@functools.cache
def type_hints(cls: type) -> types.MappingProxyType:
    """``typing.get_type_hints(cls)``, once per class (the schema's annotations are strings,
    which ``get_type_hints`` compiles and evaluates on every call: about a quarter of a
    scenario's load, measured), read-only."""
    return types.MappingProxyType(typing.get_type_hints(cls))


def parse_section(cls: type, data: Any, path: str):
    """Build dataclass ``cls`` from mapping ``data``; ScenarioError naming the key path."""
    if not isinstance(data, dict):
        raise ScenarioError(path or "<top>", f"expected a mapping, got {_kind(data)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if not isinstance(k, str):
            where = f"{path}[{k!r}]" if path else f"[{k!r}]"
            raise ScenarioError(where, f"keys are names, got {_kind(k)}; keys here are: "
                                f"{', '.join(fields)}")
    unknown = [k for k in data if k not in fields]
    if unknown:
        key = unknown[0] if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", unknown[0]) else repr(
            unknown[0])[:60]
        where = f"{path}.{key}" if path else key
        raise ScenarioError(where, f"unknown key; keys here are: {', '.join(fields)}")
    hints = type_hints(cls)
    values = {}
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name not in data:
            if f.default is dataclasses.MISSING:
                raise ScenarioError(sub, f"required key is missing ({f.metadata.get('doc', '')})")
            continue
        values[name] = convert(hints[name], data[name], sub, f.metadata)
    return cls(**values)


def convert(tp: Any, value: Any, path: str, meta: dict | None = None) -> Any:
    """Convert ``value`` to type ``tp`` (a schema annotation), checking ``meta`` constraints."""
    meta = meta or {}
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return convert(inner[0], value, path, meta)
    if dataclasses.is_dataclass(tp):
        return parse_section(tp, value, path)
    if origin is Literal:
        if value not in args:
            choices = ", ".join(map(repr, args))
            raise ScenarioError(path, f"expected one of {choices}, got {_short(value)}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(path, f"expected a list, got {_kind(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            items = [convert(args[0], v, f"{path}[{i}]", _item_meta(meta))
                     for i, v in enumerate(value)]
        else:
            if len(value) != len(args):
                raise ScenarioError(path, f"expected a list of {len(args)}, got {len(value)}")
            items = [convert(a, v, f"{path}[{i}]", _item_meta(meta))
                     for i, (a, v) in enumerate(zip(args, value))]
        _check_length(items, path, meta)
        return tuple(items)
    if tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(path, f"expected true or false, got {_kind(value)}")
        return value
    if tp is int:  # numbers.Integral: numpy's integers too (a dict built in Python)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ScenarioError(path, f"expected an integer, got {_kind(value)}")
        value = int(value)
        _check_range(value, path, meta)
        return value
    if tp is float:
        if isinstance(value, str) and _YAML11_FLOAT.match(value.strip()):
            value = float(value)  # PyYAML reads 1.0e4 (no exponent sign) as a string
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ScenarioError(path, f"expected a number, got {_kind(value)}")
        try:
            value = float(value)
        except OverflowError:
            raise ScenarioError(path, "expected a finite number, got an integer too large for "
                                "a float") from None
        if not math.isfinite(value):
            raise ScenarioError(path, f"expected a finite number, got {value}")
        _check_range(value, path, meta)
        return value
    if tp is str:
        if not isinstance(value, str) and not (
            isinstance(value, (int, float)) and not isinstance(value, bool)
        ):
            raise ScenarioError(path, f"expected a string, got {_kind(value)}")
        value = str(value)
        if meta.get("pattern") and not re.fullmatch(meta["pattern"], value):
            raise ScenarioError(path, f"expected a string matching {meta['pattern']}, got "
                                f"{_short(value)}")
        return value
    raise TypeError(f"schema type {tp!r} at {path} has no converter")  # a schema bug


def _item_meta(meta: dict) -> dict:
    return {k: meta.get(k) for k in ("gt", "ge", "le", "lt")}


def _check_length(items: list, path: str, meta: dict) -> None:
    if meta.get("length") is not None and len(items) != meta["length"]:
        raise ScenarioError(path, f"expected {meta['length']} entries, got {len(items)}")
    if meta.get("min_length") is not None and len(items) < meta["min_length"]:
        raise ScenarioError(path, f"expected at least {meta['min_length']} entries, got "
                            f"{len(items)}")


def _check_range(value: float, path: str, meta: dict) -> None:
    checks = (("gt", lambda a, b: a > b, ">"), ("ge", lambda a, b: a >= b, ">="),
              ("lt", lambda a, b: a < b, "<"), ("le", lambda a, b: a <= b, "<="))
    for key, ok, sym in checks:
        bound = meta.get(key)
        if bound is not None and not ok(value, bound):
            got = str(value) if len(str(value)) <= 60 else f"{str(value)[:57]}..."
            raise ScenarioError(path, f"expected a value {sym} {bound}, got {got}")


def _short(value: Any, limit: int = 60) -> str:
    """repr of ``value`` cut to ``limit`` characters (messages stay on one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return "a list"
    return f"{type(value).__name__} {_short(value)}"


def to_dict(obj: Any) -> Any:
    """The resolved scenario as plain data (for manifests and overrides)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(v) for v in obj]
    return obj
