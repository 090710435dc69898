"""Shared fixtures. Importing fptfc_mj first selects EGL before mujoco is imported."""

from __future__ import annotations

import pytest

import fptfc_mj  # noqa: F401
from fptfc_mj import paths
from fptfc_mj.scenario import load

PAPER = paths.SCENARIOS / "paper.yaml"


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
