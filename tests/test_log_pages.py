"""A log's buffers are allocated without numpy's huge-page advice, and numpy's process-wide
switch is as it was afterwards (fptfc_mj/trajectory.py, _small_pages)."""

from __future__ import annotations

import numpy as np
import pytest

from fptfc_mj import trajectory
from fptfc_mj.trajectory import TrajectoryLog

switch = pytest.importorskip("numpy._core.multiarray")._set_madvise_hugepage


@pytest.mark.parametrize("before", [True, False])
def test_the_log_asks_for_small_pages_and_puts_numpys_switch_back(before, monkeypatch):
    seen = []
    real = trajectory.TrajectoryLog._allocate

    def allocate(self, *args):
        seen.append(switch(False))   # the state inside (this call sets it False, as inside)
        real(self, *args)

    monkeypatch.setattr(trajectory.TrajectoryLog, "_allocate", allocate)
    previous = switch(before)
    try:
        log = TrajectoryLog(50, 3, ["a", "b", "c"], [0, 1, 1], batch=2)
        assert seen == [False]
        assert switch(before) is before      # put back as it was
    finally:
        switch(previous)
    assert np.isnan(log.arrays["pos_hat"]).all() and log.arrays["pos"].shape == (50, 2, 3, 2)


def test_the_switch_is_put_back_when_allocating_fails(monkeypatch):
    def fail(self, *args):
        raise MemoryError("no room")

    monkeypatch.setattr(trajectory.TrajectoryLog, "_allocate", fail)
    previous = switch(True)
    try:
        with pytest.raises(MemoryError, match="no room"):
            TrajectoryLog(50, 3, ["a", "b", "c"], [0, 1, 1])
        assert switch(True) is True
    finally:
        switch(previous)
