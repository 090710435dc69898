"""Safe expressions of time for scenario files.

A scenario may give the leader reference, the formation offsets and custom signals as
strings such as ``"0.5*cos(1.2*t + pi/4*(m - 2))"``. They are parsed with :mod:`ast` and
evaluated by walking a whitelist of node kinds over numpy arrays: numbers, the documented
variables, named constants, arithmetic and a fixed set of numpy functions. Nothing else —
no attribute access, subscripts, lambdas, comprehensions or calls of other names — gets
through, and Python's ``eval``/``exec`` is never used.
"""

from __future__ import annotations

import ast
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fptfc_mj.errors import ScenarioError

FUNCTIONS = {
    # name: (numpy function, number of arguments). The count is enforced at parse time: a
    # ufunc given one more positional argument would take it as ``out`` and write into it.
    "sin": (np.sin, 1),
    "cos": (np.cos, 1),
    "tan": (np.tan, 1),
    "arcsin": (np.arcsin, 1),
    "arccos": (np.arccos, 1),
    "arctan": (np.arctan, 1),
    "arctan2": (np.arctan2, 2),
    "sinh": (np.sinh, 1),
    "cosh": (np.cosh, 1),
    "tanh": (np.tanh, 1),
    "exp": (np.exp, 1),
    "log": (np.log, 1),
    "sqrt": (np.sqrt, 1),
    "abs": (np.abs, 1),
    "sign": (np.sign, 1),
    "floor": (np.floor, 1),
    "minimum": (np.minimum, 2),
    "maximum": (np.maximum, 2),
    "heaviside": (np.heaviside, 2),
}
CONSTANTS = {"pi": math.pi, "e": math.e}
MAX_LENGTH = 500
"""Characters of one expression."""
MAX_NODES = 200
"""Syntax-tree nodes of one expression (the paper's longest has 15)."""
MAX_DEPTH = 100
"""Nesting depth of one expression's syntax tree: evaluation recurses this deep, well inside
Python's recursion limit; a sum of n terms is n deep, so a 40-term series still fits."""

_BINOPS = {
    ast.Add: np.add,
    ast.Sub: np.subtract,
    ast.Mult: np.multiply,
    ast.Div: np.divide,
    ast.Pow: np.power,
    ast.Mod: np.mod,
}
_UNARY = {ast.UAdd: np.positive, ast.USub: np.negative}


@dataclass(frozen=True)
class Expression:
    """A parsed, validated expression. Evaluate with :meth:`__call__`."""

    source: str
    variables: tuple[str, ...]
    tree: ast.Expression

    def __call__(self, **values: np.ndarray | float) -> np.ndarray:
        """Evaluate over numpy arrays; the variables broadcast against each other."""
        missing = set(self.variables) - set(values)
        if missing:
            raise TypeError(f"expression {self.source!r} needs values for {sorted(missing)}")
        with np.errstate(all="ignore"):
            return np.asarray(_eval(self.tree.body, values), dtype=float)


def parse(source: object, variables: tuple[str, ...], *, path: str) -> Expression:
    """Parse ``source`` as an expression of ``variables``; ScenarioError at ``path`` if not.

    Only the whitelisted node kinds pass (numbers, ``variables``, :data:`CONSTANTS`,
    + - * / ** %, unary + -, and calls of :data:`FUNCTIONS` by name with their number of
    positional arguments); the size is bounded by :data:`MAX_LENGTH`, :data:`MAX_NODES` and
    :data:`MAX_DEPTH`. Values too large for a float (1e400) are refused here; results that
    overflow at run time (t**1e10) come out as inf and are refused by the scenario's check
    of every signal over its time grid.
    """
    if isinstance(source, bool) or not isinstance(source, (str, int, float)):
        raise ScenarioError(path, f"expected an expression string or a number, got "
                            f"{type(source).__name__}")
    if isinstance(source, float) and not math.isfinite(source):
        raise ScenarioError(path, f"expected a finite number, got {source}")
    text = str(source) if not isinstance(source, str) else source
    shown = _shown(text)
    if len(text) > MAX_LENGTH:
        raise ScenarioError(path, f"expression longer than {MAX_LENGTH} characters")
    try:
        with warnings.catch_warnings():       # e.g. "invalid decimal literal": stay one line
            warnings.simplefilter("ignore")
            tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ScenarioError(path, f"cannot parse expression {shown}: {exc.msg}") from None
    except (ValueError, RecursionError, MemoryError):
        # null bytes; nesting beyond the parser's own limits
        raise ScenarioError(path, f"cannot parse expression {shown}") from None
    _check_tree(tree, variables, path, shown, text.strip())
    return Expression(text, variables, tree)


def _shown(text: str) -> str:
    return repr(text) if len(text) <= 80 else repr(text[:77]) + "..."


def _check_tree(tree: ast.Expression, variables: tuple[str, ...], path: str, shown: str,
                text: str) -> None:
    """Walk ``tree`` (iteratively, with depth) and refuse anything off the whitelist;
    ``text`` is the source it was parsed from (a name is checked as written there)."""
    allowed_names = ", ".join(list(variables) + sorted(CONSTANTS))
    count = 0
    stack: list[tuple[ast.AST, int, bool]] = [(tree.body, 1, False)]
    while stack:
        node, depth, is_callee = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise ScenarioError(path, f"expression {shown} has more than {MAX_NODES} terms")
        if depth > MAX_DEPTH:
            raise ScenarioError(path, f"expression {shown} nests deeper than {MAX_DEPTH} levels")
        if isinstance(node, ast.BinOp):
            if type(node.op) not in _BINOPS:
                raise ScenarioError(path, f"operator {type(node.op).__name__} not allowed in "
                                    f"{shown}; operators are + - * / ** %")
            stack += [(node.left, depth + 1, False), (node.right, depth + 1, False)]
        elif isinstance(node, ast.UnaryOp):
            if type(node.op) not in _UNARY:
                raise ScenarioError(path, f"operator {type(node.op).__name__} not allowed in "
                                    f"{shown}")
            stack.append((node.operand, depth + 1, False))
        elif isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScenarioError(path, f"only numbers may appear as literals in {shown}")
            try:
                finite = math.isfinite(float(value))
            except OverflowError:
                finite = False
            if not finite:
                raise ScenarioError(path, f"a number in {shown} is too large for a float")
        elif isinstance(node, ast.Name):
            written = ast.get_source_segment(text, node)
            if written != node.id:      # Python reads ｔ, 𝑡, ℯ, ｓｉｎ as t, e, sin (NFKC)
                raise ScenarioError(path, f"name {written!r} in {shown} is not plain ASCII "
                                    f"(Python would read it as {node.id!r}); names are "
                                    f"{allowed_names} and the functions, in ASCII letters")
            if is_callee:
                continue
            if node.id in variables or node.id in CONSTANTS:
                continue
            if node.id in FUNCTIONS:
                raise ScenarioError(path, f"function {node.id!r} used as a value in {shown}; "
                                    f"call it: {node.id}(...)")
            raise ScenarioError(path, f"unknown name {node.id!r} in {shown}; allowed: "
                                f"{allowed_names}")
        elif isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                raise ScenarioError(path, f"call not allowed in {shown}; functions are: "
                                    f"{', '.join(sorted(FUNCTIONS))}")
            if node.keywords:
                raise ScenarioError(path, f"keyword arguments not allowed in {shown}")
            arity = FUNCTIONS[node.func.id][1]
            if len(node.args) != arity:
                raise ScenarioError(path, f"{node.func.id} takes {arity} argument"
                                    f"{'s' if arity > 1 else ''}, got {len(node.args)} in "
                                    f"{shown}")
            stack.append((node.func, depth + 1, True))
            stack += [(a, depth + 1, False) for a in node.args]
        else:
            raise ScenarioError(path, f"{type(node).__name__} not allowed in expression {shown}")


def _eval(node: ast.AST, values: Mapping[str, np.ndarray | float]):
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        return values[node.id] if node.id in values else CONSTANTS[node.id]
    if isinstance(node, ast.BinOp):
        return _BINOPS[type(node.op)](_eval(node.left, values), _eval(node.right, values))
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_eval(node.operand, values))
    if isinstance(node, ast.Call):
        return FUNCTIONS[node.func.id][0](*(_eval(a, values) for a in node.args))
    raise ValueError(f"unexpected node {type(node).__name__}")  # unreachable after parse
