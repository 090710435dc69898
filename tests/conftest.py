"""Shared fixtures. Importing fptfc_mj first selects EGL before mujoco is imported."""

from __future__ import annotations

import pytest

import fptfc_mj  # noqa: F401
from fptfc_mj import paths
from fptfc_mj.scenario import load

PAPER = paths.SCENARIOS / "paper.yaml"
REALISTIC = paths.SCENARIOS / "paper_realistic.yaml"


@pytest.fixture(scope="session")
def paper():
    """The paper scenario as shipped."""
    return load(PAPER)


def paper_with(*overrides: str):
    return load(PAPER, list(overrides))


@pytest.fixture
def restore_signals():
    """Commands run in-process install SIGINT/SIGTERM handlers; put pytest's back after."""
    import signal

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


@pytest.fixture(scope="session")
def every_key():
    """Plain data of a scenario with every section present (paper_realistic.yaml has every
    realism effect on), all defaults written out: what the schema walks mutate."""
    from fptfc_mj.scenario import to_dict

    return to_dict(load(REALISTIC))


def error_lines(err: str) -> list[str]:
    """stderr's lines less the ones a run prints whatever it meets: the note that the
    installed versions differ from the lock (a drift job's) and a first run's "compiling the
    ... kernels" line (an empty kernel cache)."""
    from fptfc_mj.output.manifest import LOCK_NOTE

    return [x for x in err.strip().splitlines()
            if not x.startswith((LOCK_NOTE, "fptfc-mj: compiling the "))]


def compiled_simulation(*args, **kwargs):
    """:class:`fptfc_mj.sim.core.Simulation` on the compiled path (``compiled=True`` unless
    given): the tests that hold the compiled driver to the staged one, whatever the
    horizon (the library's default, "auto", steps a short run on the numpy path)."""
    from fptfc_mj.sim.core import Simulation

    kwargs.setdefault("compiled", True)
    return Simulation(*args, **kwargs)


def signal_inside(target: str, signame: str, dropped: bool, argv: list, cwd, *,
                  prelude: str = ""):
    """``fptfc-mj argv`` in a fresh interpreter (the command's own signal handlers) with
    ``target`` (``module.function``) patched to send the process ``signame`` first; with
    ``dropped`` the exception the signal raises there is swallowed, as Python drops one
    raised inside a weakref callback. ``prelude`` runs before anything. The
    CompletedProcess."""
    import os
    import subprocess
    import sys

    module, _, name = target.rpartition(".")
    script = f"""{prelude}
import os, signal, sys
from fptfc_mj import cli
import {module} as target
real = target.{name}
def patched(*args, **kwargs):
    try:
        os.kill(os.getpid(), signal.{signame})
    except BaseException:
        if not {dropped}:
            raise
    return real(*args, **kwargs)
target.{name} = patched
sys.exit(cli.main({[str(a) for a in argv]!r}))
"""
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, cwd=cwd, env=dict(os.environ, PYTHONPATH=str(paths.ROOT)))
