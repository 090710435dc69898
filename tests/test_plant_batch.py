"""The slide robots' batch in its own MjData (fptfc_mj/sim/datas.py, stepped by the plant's
physics kernel) against ``mujoco.batch.Batch`` (MuJoCo's own batch, the store with more than
one thread): the same physics, bit for bit; the kernel against the plant's staged step; the
arena's headroom and a variant's warnings."""

from __future__ import annotations

import mujoco.batch
import numpy as np
import pytest

import fptfc_mj
from fptfc_mj import paths
from fptfc_mj.method import _compile
from fptfc_mj.sim.datas import Datas
from fptfc_mj.stage import GO, RERUN, STOP
from tests.conftest import compiled_simulation as Simulation
from tests.test_stage_contract_plants import actuate_and_step, context, run_kernels, same

pytestmark = pytest.mark.skipif(not _compile.enabled(), reason="the compiled path is off")


def scenario(name: str, *overrides: str):
    return fptfc_mj.load_scenario(paths.SCENARIOS / f"{name}.yaml", list(overrides))


NOISE = ("attacks=[{kind: noise, robots: [5], amplitude: 0.4, start: 0.02, stop: 0.3, "
         "seed: 4}]")

CASES = {
    "paper": [scenario("paper", "horizon=0.3", f"performance.T_phi={v}") for v in (1.0, 3.0)]
    + [scenario("paper", "horizon=0.3", NOISE)],
    # ten physics steps a control step, friction fed forward, sensor noise and delay
    "paper_realistic": [scenario("paper_realistic", "horizon=0.2", f"seed={s}")
                        for s in (0, 1)],
}


@pytest.mark.parametrize("name", CASES)
def test_a_batch_in_its_mjdata_equals_mujoco_batch_bit_for_bit(name):
    """One thread: the plant's MjData stepped by its kernel; two: ``mujoco.batch.Batch``
    (its C++ loop and its copies of each simulation's state). Every logged array equal."""
    got = {}
    for threads in (1, 2):
        sim = Simulation(CASES[name], threads=threads)
        store = Datas if threads == 1 else mujoco.batch.Batch
        assert isinstance(sim.plant.sim, store)
        assert sim.stepping == "compiled"
        for r in sim.run():
            assert r.complete, r.error
        got[threads] = sim.arrays()
    same(got[1], got[2])


def rows(plant) -> dict:
    store = plant.sim
    out = {f: np.array(getattr(store.rows, f)) for f in store.rows._fields}
    out.update({f"{f}{b}": np.array(getattr(d, f)) for b, d in enumerate(store.datas)
                for f in ("qpos", "qvel", "act", "ctrl", "sensordata", "qacc_warmstart",
                          "time")})
    return out


def randomize(plant, rng) -> None:
    """A random state near the plant's own, the velocity states among it."""
    r = plant.sim.rows
    r.qpos[...] += rng.normal(0.0, 0.5, r.qpos.shape)
    r.qvel[...] = rng.normal(0.0, 0.5, r.qvel.shape)
    r.act[...] = rng.normal(0.0, 0.5, r.act.shape)
    plant.sim.forward()
    plant.invalidate()


@pytest.mark.parametrize("name, divisor", [("paper", 1), ("paper_realistic", 10)])
def test_the_batch_physics_kernel_equals_the_plants_staged_step(name, divisor):
    """From random states, two variants with different drifts, 20 steps of random
    commands: sense, actuate and physics kernels against the stages' apply (the plant's
    step: every variant through ``Datas.step``, the biases rewritten between substeps
    over the whole batch), every row and every MjData field they touch equal."""
    a = scenario(name, "horizon=0.1")
    b = scenario(name, "horizon=0.1", "nonlinearity.r2={pos: -2.0, cos_vel: 0.4}")
    sims = [Simulation([a, b]) for _ in range(2)]
    kernel_sim, stage_sim = sims
    assert kernel_sim.div == divisor
    for sim in sims:
        randomize(sim.plant, np.random.default_rng(3))
    same(rows(kernel_sim.plant), rows(stage_sim.plant))
    rng = np.random.default_rng(4)
    stages = {s.name: s for s in stage_sim.pipeline}
    for k in range(20):
        ctx = context(kernel_sim, k)
        assert run_kernels(kernel_sim.plant.kernel("sense", ctx), k, kernel_sim.bus) == [GO]
        stages["plant.sense"].apply(k, stage_sim.bus)
        for field in ("w", "s0", "s1", "vel"):
            assert np.array_equal(getattr(kernel_sim.bus, field),
                                  getattr(stage_sim.bus, field)), (k, field)
        actuate_and_step(kernel_sim, stage_sim, k, rng)
        same(rows(kernel_sim.plant), rows(stage_sim.plant))
        assert stage_sim.alive.all()


def test_past_the_arena_headroom_the_kernel_reruns_and_the_step_takes_the_bindings():
    """A batch whose arena use is past the limit: the physics kernel returns RERUN before
    any variant moves; ``Datas.step`` then steps through the bindings, to the numbers of
    its compiled step."""
    sims = [Simulation([scenario("paper", "horizon=0.1")] * 2) for _ in range(2)]
    over, under = (s.plant for s in sims)
    ctx = context(sims[0], 0)
    run_kernels(over.kernel("sense", ctx), 0, sims[0].bus)
    before = rows(over)
    over.sim.memory_limit = 0
    assert run_kernels(over.kernel("physics", ctx), 0, sims[0].bus) == [RERUN]
    same(before, rows(over))
    for p in (over, under):
        p.sim.rows.ctrl[...] = np.random.default_rng(5).normal(0.0, 1.0, p.sim.rows.ctrl.shape)
        for _ in range(3):
            p.sim.step(None, stage=mujoco.mjtStage.mjSTAGE_VEL)
    same(rows(over), rows(under))


def test_a_variants_warning_stops_the_physics_kernel_and_names_that_variant():
    sim = Simulation([scenario("paper", "horizon=0.1")] * 3)
    p = sim.plant
    ctx = context(sim, 0)
    run_kernels(p.kernel("sense", ctx), 0, sim.bus)
    assert run_kernels(p.kernel("physics", ctx), 0, sim.bus) == [GO]
    p.sim.rows.qvel[1, p.ix.dofs[4, 0]] = 1e30
    assert run_kernels(p.kernel("physics", ctx), 1, sim.bus) == [STOP]
    warned = p.new_warnings()
    assert not warned[0] and not warned[2], warned
    # the velocity moves the position past MuJoCo's bound in the same step: BADQPOS
    assert warned[1][0].startswith("mjWARN_BADQ") and "(joint follower_5/x)" in warned[1][0]
    assert run_kernels(p.kernel("physics", ctx), 2, sim.bus) == [GO]
