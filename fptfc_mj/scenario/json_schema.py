"""A JSON Schema (draft 2020-12) of the scenario file, generated from the schema dataclasses
of :mod:`.schema` (the declarations docs/scenario.md is built from): every key's type,
default, unit and meaning, its bounds, lengths and patterns, unknown keys refused.

``fptfc-mj schema --json`` prints it; docs/scenario.schema.json is that output (a test
compares them), and every shipped scenario names it on its first line the way YAML language
servers read it (``# yaml-language-server: $schema=../docs/scenario.schema.json``), so an
editor completes and checks the keys.

What the JSON Schema cannot say, the parser still checks: the checks across keys
(docs/scenario.md, "Checks across keys"), expressions (a string of the right form is
accepted here), and the limits on the run's size. A number may also be written as PyYAML
reads ``1.0e4`` (a string; the parser takes it as the number), so number keys accept such
strings; their bounds then apply in the parser only.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from typing import Any, Literal

from fptfc_mj.scenario import schema, swarm
from fptfc_mj.scenario.parse import _YAML11_FLOAT, type_hints

SCHEMA_PATH = "docs/scenario.schema.json"
"""Where the schema is committed, from the repository's root."""
DIALECT = "https://json-schema.org/draft/2020-12/schema"
MODELINE = "# yaml-language-server: $schema="
"""How a YAML file names its schema for YAML language servers (first line)."""


def document() -> dict:
    """The JSON Schema of a scenario file."""
    top = _section(schema.Scenario)
    # a swarm generates these keys: with one, they are not required (and must be absent)
    top["allOf"] = [{
        "if": {"required": ["swarm"], "properties": {"swarm": {"type": "object"}}},
        "then": {"properties": {sec: {"not": {"anyOf": [{"required": [k]} for k in keys]}}
                                for sec, keys in swarm.GENERATED.items()}},
        "else": {"required": sorted(swarm.GENERATED),
                 "properties": {sec: {"required": _required(cls, swarm.GENERATED[sec])}
                                for sec, cls in (("robots", schema.Robots),
                                                 ("formation", schema.Formation))}},
    }]
    top["required"] = [k for k in top.get("required", []) if k not in swarm.GENERATED]
    return {"$schema": DIALECT, "title": "fptfc-mj scenario", **top}


def _required(cls: type, keys) -> list[str]:
    """The keys of ``keys`` that section ``cls`` requires when no swarm generates them."""
    return [f.name for f in dataclasses.fields(cls)
            if f.name in keys and f.default is dataclasses.MISSING]


def text() -> str:
    """:func:`document` as the committed file's text."""
    return json.dumps(document(), indent=2, ensure_ascii=False) + "\n"


def _section(cls: type) -> dict:
    hints = type_hints(cls)
    props, required = {}, []
    for f in dataclasses.fields(cls):
        entry = _type(hints[f.name], f.metadata)
        doc = f.metadata.get("doc") or ""
        unit = f.metadata.get("unit") or ""
        entry["description"] = doc + (f" [{unit}]" if unit else "")
        if f.default is dataclasses.MISSING:
            required.append(f.name)
        elif not dataclasses.is_dataclass(f.default):
            entry["default"] = _plain(f.default)
        props[f.name] = entry
    out = {"type": "object", "description": (cls.__doc__ or "").strip().splitlines()[0],
           "properties": props, "additionalProperties": False}
    if cls is schema.Robots:
        out["description"] += " (initial_position and leaders: generated under swarm)"
        required = [r for r in required if r not in swarm.GENERATED["robots"]]
    if cls is schema.Formation:
        required = [r for r in required if r not in swarm.GENERATED["formation"]]
    if required:
        out["required"] = required
    return out


def _type(tp: Any, meta: dict) -> dict:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)][0]
        return {"anyOf": [_type(inner, meta), {"type": "null"}]}
    if dataclasses.is_dataclass(tp):
        return _section(tp)
    if origin is Literal:
        return {"enum": list(args)}
    if origin is tuple:
        item = {k: meta.get(k) for k in ("gt", "ge", "lt", "le", "pattern")}
        if len(args) == 2 and args[1] is Ellipsis:
            out = {"type": "array", "items": _type(args[0], item)}
        else:
            out = {"type": "array", "prefixItems": [_type(a, item) for a in args],
                   "minItems": len(args), "maxItems": len(args)}
        if meta.get("length") is not None:
            out["minItems"] = out["maxItems"] = meta["length"]
        if meta.get("min_length") is not None:
            out["minItems"] = meta["min_length"]
        return out
    if tp is bool:
        return {"type": "boolean"}
    if tp is int:
        return {"type": "integer", **_bounds(meta)}
    if tp is float:
        return {"type": ["number", "string"], "pattern": _YAML11_FLOAT.pattern,
                **_bounds(meta)}
    if tp is str:
        out: dict = {"type": ["string", "number"]}
        if meta.get("pattern"):
            out["pattern"] = f"^(?:{meta['pattern']})$"
        return out
    raise TypeError(f"schema type {tp!r} has no JSON Schema")  # a schema bug


def _bounds(meta: dict) -> dict:
    names = {"gt": "exclusiveMinimum", "ge": "minimum", "lt": "exclusiveMaximum",
             "le": "maximum"}
    return {names[k]: meta[k] for k in names if meta.get(k) is not None}


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value
