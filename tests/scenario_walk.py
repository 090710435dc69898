"""Walk the scenario schema: every key of every dataclass, with its path and type.

Shared by the schema tests (wrong type / deletion / unknown sibling for every key) and the
injection tests (every string-valued key). The walk follows the dataclasses themselves, so
a key added to schema.py is covered without touching a test.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass
from typing import Any, Literal

from fptfc_mj.scenario import schema


@dataclass(frozen=True)
class Leaf:
    """One place in a scenario document.

    Attributes:
        tokens: the key path as tokens (str keys, int list indices).
        tp: the schema type at that place.
        required: whether deleting it is an error (a dataclass field without default).
        is_field: whether it is a dataclass field (deletable), not a list entry.
        owner: (dataclass, field name) for fields.
    """

    tokens: tuple
    tp: Any
    required: bool
    is_field: bool
    owner: tuple | None


def path_of(tokens) -> str:
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out


def get(data, tokens):
    for t in tokens:
        data = data[t]
    return data


def present(data, tokens) -> bool:
    """Whether ``tokens`` leads somewhere in ``data``."""
    try:
        get(data, tokens)
        return True
    except (KeyError, IndexError, TypeError):
        return False


def walk(cls: type, data: dict, tokens: tuple = ()):
    """Yield a Leaf for every field of ``cls`` present in ``data`` (or required), and for the
    first entry of every list, recursing into mappings and lists of mappings."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        here = tokens + (f.name,)
        yield Leaf(here, tp, f.default is dataclasses.MISSING, True, (cls, f.name))
        if f.name in data:
            yield from _inner(tp, data[f.name], here)


def _inner(tp, value, tokens):
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is not None:
            yield from _inner([a for a in args if a is not type(None)][0], value, tokens)
    elif dataclasses.is_dataclass(tp):
        yield from walk(tp, value, tokens)
    elif origin is tuple and isinstance(value, list) and value:
        item_tp = args[0]
        yield Leaf(tokens + (0,), item_tp, False, False, None)
        yield from _inner(item_tp, value[0], tokens + (0,))


def dataclasses_of(cls: type, seen=None) -> set[type]:
    """Every dataclass reachable from ``cls`` through field types."""
    seen = set() if seen is None else seen
    seen.add(cls)
    for tp in typing.get_type_hints(cls).values():
        for inner in _types_in(tp):
            if dataclasses.is_dataclass(inner) and inner not in seen:
                dataclasses_of(inner, seen)
    return seen


def _types_in(tp):
    yield tp
    for a in typing.get_args(tp):
        if a is not Ellipsis:
            yield from _types_in(a)


def wrong_value(tp) -> Any:
    """A value of the wrong type for schema type ``tp``."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return wrong_value([a for a in args if a is not type(None)][0])
    if dataclasses.is_dataclass(tp):
        return [1, 2]
    if origin is Literal:
        return "no-such-choice"
    if origin is tuple:
        return {"not": "a list"}
    return {float: "abc", int: 1.5, bool: "maybe", str: {"not": "a string"}}[tp]


def is_stringy(tp) -> bool:
    """A string place: str, or a Literal of strings (an injection target)."""
    if tp is str:
        return True
    return typing.get_origin(tp) is Literal and all(isinstance(a, str) for a in typing.get_args(tp))


SCHEMA_ROOT = schema.Scenario
