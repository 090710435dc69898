"""Exceptions with messages a user can act on."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario value is wrong. ``path`` is the key path, e.g. ``graph.adjacency[2][5]``."""

    def __init__(self, path: str, message: str):
        path, message = _one_line(path), _one_line(message)
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)


class OutputError(ValueError):
    """An output destination cannot be used (it would overwrite something that is not a run)."""

    def __init__(self, message: str):
        super().__init__(_one_line(message))


class DivergenceError(RuntimeError):
    """The closed loop produced a non-finite value or MuJoCo raised a warning."""

    def __init__(self, t: float, message: str):
        self.t = t
        super().__init__(f"diverged at t = {t:.4f} s: {message}")


def raised_in(exc: BaseException, where: str) -> BaseException:
    """Mark ``exc``, raised inside a user's plug-in code, with where: ``where`` (e.g. "the
    controller plug-in 'mine' raised in command()") as a note of its traceback and as
    ``exc.raised_in``, which the one-line message of the run it ends names. The first mark
    stays. Returns ``exc``."""
    if getattr(exc, "raised_in", None) is None:
        try:
            exc.raised_in = where
        except AttributeError:   # an exception type without a __dict__
            return exc
        exc.add_note(where)
    return exc


def _one_line(text: str) -> str:
    """Messages are one line: control characters (from a scenario's text) are escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


class ClusterError(RuntimeError):
    """A Ray cluster named by ``--address`` could not be reached within the bounded wait."""

    def __init__(self, message: str):
        super().__init__(_one_line(message))


class InstallationError(RuntimeError):
    """A file the installation ships (an asset, a shipped scenario, the lock) is missing: the
    package is installed incompletely, not the user's input or output at fault."""

    def __init__(self, message: str):
        super().__init__(_one_line(message))
