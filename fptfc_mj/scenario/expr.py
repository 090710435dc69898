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
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fptfc_mj.errors import ScenarioError

FUNCTIONS = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "arcsin": np.arcsin,
    "arccos": np.arccos,
    "arctan": np.arctan,
    "arctan2": np.arctan2,
    "sinh": np.sinh,
    "cosh": np.cosh,
    "tanh": np.tanh,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "abs": np.abs,
    "sign": np.sign,
    "floor": np.floor,
    "minimum": np.minimum,
    "maximum": np.maximum,
    "heaviside": np.heaviside,
}
CONSTANTS = {"pi": math.pi, "e": math.e}
MAX_LENGTH = 500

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
    """Parse ``source`` as an expression of ``variables``; ScenarioError at ``path`` if not."""
    if isinstance(source, bool) or not isinstance(source, (str, int, float)):
        raise ScenarioError(path, f"expected an expression string or a number, got {source!r}")
    text = str(source) if not isinstance(source, str) else source
    if len(text) > MAX_LENGTH:
        raise ScenarioError(path, f"expression longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ScenarioError(path, f"cannot parse expression {text!r}: {exc.msg}") from None
    for node in ast.walk(tree):
        _check(node, variables, path, text)
    return Expression(text, variables, tree)


def _check(node: ast.AST, variables: tuple[str, ...], path: str, text: str) -> None:
    allowed_names = ", ".join(list(variables) + sorted(CONSTANTS))
    if isinstance(node, (ast.Expression, ast.Load)) or type(node) in _BINOPS or type(
        node
    ) in _UNARY:
        return
    if isinstance(node, (ast.BinOp, ast.UnaryOp)):
        op = node.op
        if type(op) not in _BINOPS and type(op) not in _UNARY:
            raise ScenarioError(path, f"operator {type(op).__name__} not allowed in {text!r}")
        return
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ScenarioError(path, f"only numbers may appear as literals in {text!r}")
        return
    if isinstance(node, ast.Name):
        if node.id in variables or node.id in CONSTANTS or node.id in FUNCTIONS:
            return
        raise ScenarioError(path, f"unknown name {node.id!r} in {text!r}; allowed: {allowed_names}")
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            raise ScenarioError(
                path,
                f"call not allowed in {text!r}; functions are: {', '.join(sorted(FUNCTIONS))}",
            )
        if node.keywords:
            raise ScenarioError(path, f"keyword arguments not allowed in {text!r}")
        return
    raise ScenarioError(path, f"{type(node).__name__} not allowed in expression {text!r}")


def _eval(node: ast.AST, values: Mapping[str, np.ndarray | float]):
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        if node.id in values:
            return values[node.id]
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        raise ValueError(f"function {node.id!r} used as a value")
    if isinstance(node, ast.BinOp):
        return _BINOPS[type(node.op)](_eval(node.left, values), _eval(node.right, values))
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_eval(node.operand, values))
    if isinstance(node, ast.Call):
        return FUNCTIONS[node.func.id](*(_eval(a, values) for a in node.args))
    raise ValueError(f"unexpected node {type(node).__name__}")  # unreachable after _check
