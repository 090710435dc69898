"""Exceptions with messages a user can act on."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario value is wrong. ``path`` is the key path, e.g. ``graph.adjacency[2][5]``."""

    def __init__(self, path: str, message: str):
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)


class DivergenceError(RuntimeError):
    """The closed loop produced a non-finite value or MuJoCo raised a warning."""

    def __init__(self, t: float, message: str):
        self.t = t
        super().__init__(f"diverged at t = {t:.4f} s: {message}")
