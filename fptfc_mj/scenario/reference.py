"""The scenario reference (docs/scenario.md), generated from the schema dataclasses.

Every key's type, unit, default, constraints and meaning come from :mod:`.schema`; the
expression language from :mod:`.expr`; the limits from :mod:`.load`. ``fptfc-mj schema``
prints it, and a test checks that the committed docs/scenario.md equals it.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Literal

from fptfc_mj.scenario import expr, schema
from fptfc_mj.scenario.load import (
    BYTES_PER_ROBOT_SAMPLE,
    MAX_CONDITION,
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    MAX_PHYSICS_STEPS,
    MAX_ROBOT_SAMPLES,
)
from fptfc_mj.scenario.parse import type_hints

HEADER = """# Scenario reference

Generated from the schema dataclasses in `fptfc_mj/scenario/schema.py` by
`fptfc-mj schema > docs/scenario.md`; do not edit by hand (a test compares the two).

A scenario is one YAML mapping. Every key below is checked when the file is read: an unknown
key, a wrong type, a wrong number of entries, NaN or infinity, or a value out of range is an
error that names the key path (`graph.adjacency[2][5]`) and what was expected; the command
exits with status 2 and writes nothing. `--set key.path=value` overrides (YAML syntax for the
value, `a.b[2].c` for the path) go through the same checks. `fptfc-mj check SCENARIO` runs
them without simulating and reports the theory's preconditions.

`fptfc-mj schema --json` prints the same declarations as a JSON Schema
(`docs/scenario.schema.json`); every shipped scenario names it on its first line,
`# yaml-language-server: $schema=../docs/scenario.schema.json`, so editors with a YAML
language server complete and check the keys.
"""

CROSS_CHECKS = f"""## Checks across keys

- `robots.leaders`: numbers of existing robots, each once, and at least one follower is left.
- `graph.adjacency`: one row and one column per follower (followers in robot-number order),
  weights >= 0, zero diagonal, and every follower reachable from the leader (a spanning tree
  rooted at the leader, Sec. 2.1; otherwise F = L + C is singular).
- `graph.adjacency`, `graph.edges`: each follower's weights sum to a finite number, and
  F = L + C factorises in floating point with a condition number below {MAX_CONDITION:.0e}
  (2-norm for an adjacency, infinity norm for edges).
- `formation.zero_offset`, `attacks[i].robots`: existing robots; attacked robots are
  followers, each listed once (and each of `attacks[i].axes` once); `attacks[i].stop` >
  `attacks[i].start`.
- `horizon` is a whole number of physics steps, `physics.control_divisor` divides that
  number, and the run fits the limits below.
- Every expression parses and is finite at every control time (and for every robot m), and
  every sinusoid, bias and ramp attack is finite at every control time of its window.
"""


def markdown() -> str:
    """The whole reference as Markdown."""
    parts = [HEADER, "## Keys\n"]
    for cls, prefix in _sections(schema.Scenario, ""):
        parts.append(_section(cls, prefix))
    parts.append(CROSS_CHECKS)
    parts.append(_expressions())
    parts.append(_limits())
    return "\n".join(parts).rstrip() + "\n"


def _sections(cls: type, prefix: str):
    """(dataclass, key-path prefix) of ``cls`` and of every section below it, depth first."""
    yield cls, prefix
    hints = type_hints(cls)
    for f in dataclasses.fields(cls):
        inner = _dataclass_in(hints[f.name])
        if inner is not None:
            path = f"{prefix}.{f.name}" if prefix else f.name
            if typing.get_origin(hints[f.name]) is tuple:
                path += "[i]"
            yield from _sections(inner, path)


def _dataclass_in(tp: Any) -> type | None:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return _dataclass_in([a for a in typing.get_args(tp) if a is not type(None)][0])
    if dataclasses.is_dataclass(tp):
        return tp
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis and dataclasses.is_dataclass(args[0]):
            return args[0]
    return None


def _section(cls: type, prefix: str) -> str:
    title = f"`{prefix}`" if prefix else "top level"
    doc = (cls.__doc__ or "").strip().splitlines()[0]
    rows = ["| key | type | unit | default | constraints | meaning |",
            "|---|---|---|---|---|---|"]
    hints = type_hints(cls)
    for f in dataclasses.fields(cls):
        m = f.metadata
        path = f"{prefix}.{f.name}" if prefix else f.name
        kind = type_name(hints[f.name])
        if m.get("variables"):
            kind = kind.replace("strings", "expressions of " + ", ".join(m["variables"]))
        rows.append("| " + " | ".join([
            f"`{path}`", kind, m.get("unit") or "",
            _default(f), _constraints(m), (m.get("doc") or "").replace("|", "\\|"),
        ]) + " |")
    return f"### {title}\n\n{doc}\n\n" + "\n".join(rows) + "\n"


def type_name(tp: Any) -> str:
    """A schema annotation in words."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return f"{type_name(inner[0])} or null"
    if dataclasses.is_dataclass(tp):
        return "mapping"
    if origin is Literal:
        return "one of " + ", ".join(f"`{a}`" for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_plural(type_name(args[0]))}"
        if len(set(args)) == 1:
            return f"list of {len(args)} {_plural(type_name(args[0]))}"
        return "list of (" + ", ".join(type_name(a) for a in args) + ")"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}[tp]


def _plural(word: str) -> str:
    if word.startswith(("list", "one of")):
        return f"({word})"
    return word + ("es" if word.endswith("s") else "s") if word != "mapping" else "mappings"


def _default(f: dataclasses.Field) -> str:
    if f.default is dataclasses.MISSING:
        return "required"
    if dataclasses.is_dataclass(f.default):
        return "see below"
    return f"`{_yaml(f.default)}`"


def _yaml(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    return str(value) if isinstance(value, str) else f"{value!r}"


def _constraints(m: dict) -> str:
    out = []
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if m.get(key) is not None:
            out.append(f"{sym} {m[key]:g}" if isinstance(m[key], float) else f"{sym} {m[key]}")
    if m.get("length") is not None:
        out.append(f"{m['length']} entries")
    if m.get("min_length") is not None:
        n = m["min_length"]
        out.append(f"at least {n} {'entry' if n == 1 else 'entries'}")
    if m.get("pattern"):
        out.append(f"matches `{m['pattern']}`")
    return ", ".join(out)


def _expressions() -> str:
    funcs = ", ".join(f"`{name}`" + (f" ({n} arguments)" if n > 1 else "")
                      for name, (_, n) in expr.FUNCTIONS.items())
    consts = ", ".join(f"`{c}`" for c in expr.CONSTANTS)
    return f"""## Expressions

`leader.position`, `leader.velocity`, `leader.acceleration` are expressions of `t` (time, s);
`formation.offset`, `formation.velocity`, `formation.acceleration` of `t` and `m` (the robot's
1-based number). A number is an expression too. They are parsed into a syntax tree and
evaluated over numpy arrays by walking a whitelist; Python's `eval`/`exec` is never used.

- Allowed: numbers, the variables, the constants {consts}, `+ - * / ** %`, unary `+ -`,
  parentheses, and calls by name of {funcs}, positional arguments only.
- Refused: any other name, a name not in ASCII letters (Python would read the look-alikes
  `ｔ`, `𝑡`, `ℯ` as `t`, `e`), attribute access, subscripts, comparisons, boolean operators,
  conditionals, lambdas, comprehensions, strings, keyword arguments, a function name used as
  a value, a wrong number of arguments, numbers too large for a float (`1e400`).
- Size: at most {expr.MAX_LENGTH} characters, {expr.MAX_NODES} syntax-tree nodes, nesting depth
  {expr.MAX_DEPTH}.
- Every value over the time grid must be finite (`1/t` fails at t = 0, `t**1e10` overflows)
  and below {schema.MAX_COORDINATE:g} in magnitude, as must every robot's start: MuJoCo takes a
  position, velocity or control of {schema.MAX_COORDINATE:g} (mjMAXVAL) or more as diverged.
"""


def _limits() -> str:
    return f"""## Limits

- A scenario file is at most {MAX_FILE_BYTES} bytes of UTF-8 YAML, read with the safe
  loader (no tags that build Python objects). A duplicated key is an error (PyYAML alone keeps
  the last one silently). The document may expand to at most {MAX_NODES} YAML nodes,
  aliases counted at every use, and nest at most {MAX_DEPTH} levels; recursive aliases
  are refused.
- Logged samples (horizon / (timestep x control_divisor)) x robots: at most
  {MAX_ROBOT_SAMPLES:.0e}. Each robot-sample costs about {BYTES_PER_ROBOT_SAMPLE}
  bytes in memory, so the limit keeps the trajectory near
  {MAX_ROBOT_SAMPLES * BYTES_PER_ROBOT_SAMPLE / 1e9:.1f} GB (the metrics roughly double it);
  the paper scenario (9 robots, 1 ms) reaches it at a horizon of about
  {MAX_ROBOT_SAMPLES / 9 * 0.001:.0f} s.
- Physics steps (horizon / timestep): at most {MAX_PHYSICS_STEPS:.0e}.
"""
