"""MuJoCo's profiling timers are off while a simulation steps (fptfc_mj.mjsetup.untimed) and
as the bindings left them afterwards."""

from __future__ import annotations

import mujoco
import pytest

from fptfc_mj import mjsetup, paths
from fptfc_mj.scenario import load
from fptfc_mj.sim.core import Simulation

STEP = mujoco.mjtTimer.mjTIMER_STEP
POSITION = mujoco.mjtTimer.mjTIMER_POSITION


def _slot():
    slot = mjsetup._timer_slot()
    if slot is None:
        pytest.skip("libmujoco's mjcb_time is not reachable here")
    return slot


def test_the_bindings_time_a_step_by_default_and_untimed_does_not():
    slot = _slot()
    before = slot.value
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='slide'/><geom size='.1'/></body>"
        "</worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=50)
    assert data.timer[STEP].number == 50 and data.timer[STEP].duration > 0.0
    mujoco.mj_resetData(model, data)
    with mjsetup.untimed():
        assert slot.value is None
        mujoco.mj_step(model, data, nstep=50)
    assert data.timer[STEP].number == 50 and data.timer[STEP].duration == 0.0
    assert slot.value == before


def test_untimed_puts_the_clock_back_when_the_body_raises():
    slot = _slot()
    before = slot.value
    with pytest.raises(RuntimeError, match="inside"), mjsetup.untimed():
        raise RuntimeError("inside")
    assert slot.value == before


@pytest.mark.parametrize("compiled", [True, False])
def test_a_run_steps_untimed_and_leaves_the_clock_as_it_found_it(compiled):
    slot = _slot()
    before = slot.value
    sim = Simulation(load(paths.SCENARIOS / "paper.yaml", ["horizon=0.05"]), compiled=compiled)
    sim.step(1)                           # warmed up (its forward calls are timed)
    timer = sim.plant.data.timer[POSITION]
    number, duration = timer.number, timer.duration
    sim.step(30)
    assert timer.number >= number + 30 and timer.duration == duration
    assert slot.value == before
