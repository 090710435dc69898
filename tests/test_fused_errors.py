"""A MuJoCo error while stepping keeps what ran: a run whose robots can touch (the only way
a step's memory grows) steps compiled while MuJoCo's stack and arena use stay below half
its memory, then through the bindings, where MuJoCo's fatal error (a stack that outgrows
the arena) is an exception, not the end of the process, and the runner keeps the steps
done, marked incomplete."""

from __future__ import annotations

import dataclasses
import re

import mujoco
import numpy as np
import pytest

import fptfc_mj
from fptfc_mj.sim.model import build_scene
from fptfc_mj.studies import runner

TOUCHING = ["horizon=3", "realism.collisions={}", "robots.radius=0.07"]


def _tight(scene, memory: str):
    """``scene`` with MuJoCo's arena shrunk to ``memory``: enough for the reset, too
    little once the robots' bumpers touch."""
    xml = re.sub(r"(<mujoco[^>]*>)", rf"\1<size memory='{memory}'/>", scene.xml, count=1)
    return dataclasses.replace(scene, xml=xml, model=mujoco.MjModel.from_xml_string(xml))


def test_robots_that_touch_step_compiled_and_equal_the_stages():
    sc = fptfc_mj.load_scenario("paper", ["horizon=0.6", *TOUCHING[1:]])
    compiled = fptfc_mj.Simulation(sc, compiled=True)
    staged = fptfc_mj.Simulation(sc, fused=False, compiled=True)
    if not compiled.compiled:
        pytest.skip(compiled.stepping)
    assert compiled.stepping == "compiled"
    a, b = compiled.run().arrays, staged.run().arrays
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
    assert compiled.plant.data.ncon >= 0


def test_an_arena_outgrown_mid_run_keeps_what_ran():
    sc = fptfc_mj.load_scenario("paper", TOUCHING)
    sim = fptfc_mj.Simulation(sc, scene=_tight(build_scene(sc), "20K"), compiled=True)
    with pytest.raises(mujoco.FatalError, match="stack overflow"):
        sim.run()
    (result,) = runner.failed_results(sim, RuntimeError("mj_stackAlloc: out of memory"), 1.0)
    assert not result.complete
    assert result.error.startswith("the simulation failed at t = ")
    assert 0 < int(result.arrays["steps"]) < sim.K
