"""Strict YAML: a scenario's (or a sweep's, a tune's) text read with PyYAML's safe loader
only (no tags that build Python objects), and more strictly than PyYAML by itself: a
duplicated key is an error (PyYAML keeps the last one silently), and a document that expands
to more than :data:`MAX_NODES` nodes (aliases of aliases: the "billion laughs") or nests
deeper than :data:`MAX_DEPTH` is refused before it is built; files are regular, bounded in
size and UTF-8 (:func:`read_file`).
"""

from __future__ import annotations

import copy
import functools
import stat
import sys
from pathlib import Path
from typing import Any

import yaml

from fptfc_mj.errors import ScenarioError

MAX_FILE_BYTES = 4 * 2**20
"""A scenario is hand-written text; 4 MiB holds a 700 x 700 adjacency."""


MAX_NODES = 200_000
"""YAML nodes a document may expand to, aliases counted at every use (the paper's has ~250)."""


MAX_DEPTH = 32
"""Nesting depth of a YAML document (the schema's deepest key is 4 levels down)."""


MAX_INT_DIGITS = getattr(sys, "get_int_max_str_digits", lambda: 4300)() or 4300
"""Decimal digits of an integer: Python refuses to convert a longer one to or from text
(sys.get_int_max_str_digits), so a longer literal is refused at its key, not in a traceback
from the constructor or from the first message that prints it."""


_SCALARS = yaml.constructor.SafeConstructor()
"""Builds single scalars that a constructor can fail on (:func:`_check_scalar`)."""


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """PyYAML's safe loader (libyaml's parser where PyYAML has it: the same nodes, ~10x
    faster); :func:`read_yaml` checks the composed node tree before constructing it."""


CACHED_TEXT_CHARS = 64 * 2**10
"""Texts up to this size :func:`read_yaml` remembers the data of (a scenario file is a few
kB): a script that loads the same file with 256 sets of overrides parses it once."""


def read_yaml(text: str, source: str) -> Any:
    """The data of one YAML document, strictly; ScenarioError naming ``source`` if not.

    Returns None for an empty document. The data of a text read before (up to
    :data:`CACHED_TEXT_CHARS`) comes back as a fresh deep copy of what that read built
    (2.2 ms to parse the paper's scenario, 0.11 ms to copy it; aliases stay shared as
    PyYAML builds them); a text that failed is read again, and fails again.
    """
    if len(text) <= CACHED_TEXT_CHARS:
        return copy.deepcopy(_read_cached(text, source))
    return _read(text, source)


@functools.lru_cache(maxsize=32)
def _read_cached(text: str, source: str) -> Any:
    return _read(text, source)


def _read(text: str, source: str) -> Any:
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_nodes(node, source)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError("", f"{source} is not valid YAML{where}: {problem}") from None
    except RecursionError:
        raise ScenarioError("", f"{source} nests too deeply") from None
    finally:
        loader.dispose()


def _check_nodes(root: yaml.Node, source: str) -> None:
    """Duplicate keys, expansion size and depth of a composed YAML node tree."""
    count = 0
    stack: list[tuple[yaml.Node, str, int, frozenset]] = [(root, "", 0, frozenset())]
    while stack:
        node, path, depth, above = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise ScenarioError(path, f"{source} expands to more than {MAX_NODES} YAML nodes "
                                "(aliases of aliases?); a scenario is much smaller")
        if depth > MAX_DEPTH:
            raise ScenarioError(path, f"nested deeper than {MAX_DEPTH} levels")
        if id(node) in above:
            raise ScenarioError(path, "an alias refers to a node that contains it (recursive "
                                "YAML)")
        inner = above | {id(node)}
        if isinstance(node, yaml.MappingNode):
            seen: dict[tuple[str, str], int] = {}
            for key, value in node.value:
                if key.tag == "tag:yaml.org,2002:merge":
                    stack.append((value, path, depth + 1, inner))
                    continue
                name = key.value if isinstance(key, yaml.ScalarNode) else "<complex key>"
                sub = f"{path}.{name}" if path else str(name)
                if isinstance(key, yaml.ScalarNode):
                    ident = (key.tag, key.value)
                    if ident in seen:
                        raise ScenarioError(sub, f"duplicate key (lines {seen[ident]} and "
                                            f"{key.start_mark.line + 1}); give each key once")
                    seen[ident] = key.start_mark.line + 1
                stack.append((key, sub, depth + 1, inner))
                stack.append((value, sub, depth + 1, inner))
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                stack.append((item, f"{path}[{i}]", depth + 1, inner))
        else:
            _check_scalar(node, path, source)


def _check_scalar(node: yaml.Node, path: str, source: str) -> None:
    """An integer too long for Python's text conversion, or a date that is no date (30
    February): ScenarioError at its key (at its line when it is the whole document)."""
    problem = None
    if node.tag == "tag:yaml.org,2002:int":
        try:      # a hex literal is read past the limit, its decimal text is not
            long = (sum(c.isalnum() for c in node.value) > 4 * MAX_INT_DIGITS
                    or abs(_SCALARS.construct_yaml_int(node)) >= 10 ** MAX_INT_DIGITS)
        except ValueError:
            long = True
        if long:
            problem = (f"an integer of more than {MAX_INT_DIGITS} digits; no scenario value "
                       "is that large")
    elif node.tag == "tag:yaml.org,2002:timestamp":
        try:
            _SCALARS.construct_yaml_timestamp(node)
        except ValueError as exc:
            problem = f"{node.value!r} is not a date: {exc}"
    if problem is not None:
        raise ScenarioError(path, problem) if path else ScenarioError(
            "", f"{source} (line {node.start_mark.line + 1}): {problem}")


def read_file(path: str | Path, what: str = "scenario") -> Any:
    """The YAML data of the ``what`` file at ``path``, read as strictly as a scenario: a
    regular file (not a folder, device or pipe) of at most :data:`MAX_FILE_BYTES`, UTF-8,
    then :func:`read_yaml`. ScenarioError naming the file otherwise; None when empty."""
    path = Path(path)
    shown = repr(str(path))
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ScenarioError("", f"no {what} file {shown}") from None
    except OSError as exc:
        raise ScenarioError("", f"cannot read {shown}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ScenarioError("", f"{shown} is a directory, not a {what} file")
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError("", f"{shown} is not a regular file (a device or a pipe?); a "
                            f"{what} file is a text file")
    if st.st_size > MAX_FILE_BYTES:
        raise ScenarioError("", f"{shown} is {st.st_size} bytes; a {what} file is at most "
                            f"{MAX_FILE_BYTES} bytes")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError("", f"cannot read {shown}: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError("", f"{shown} is over {MAX_FILE_BYTES} bytes; a {what} file is at "
                            "most that")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError("", f"{shown} is not UTF-8 text (byte {exc.start})") from None
    return read_yaml(text, str(path))
