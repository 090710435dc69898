"""A batch's run stepped a block of variants at a time (fptfc_mj/sim/compiled.py's
``Driver._blocked``, ``Simulation.block``) against the same run stepping every variant in
every call and against the stages' apply: the same arrays and errors, bit for bit, with
attacks, limits and differing variants; a MuJoCo warning stops its variant alone, where
it comes; a diverging variant starts the run again unblocked (told once to ``progress``);
a kernel that does not offer blocks keeps the run unblocked."""

from __future__ import annotations

import numpy as np
import pytest

from fptfc_mj.method import _compile
from fptfc_mj.sim.compiled import compose
from fptfc_mj.sim.datas import Datas
from tests.conftest import compiled_simulation as Simulation
from tests.conftest import paper_with
from tests.test_stage_contract import _randomise, _state

pytestmark = pytest.mark.skipif(not _compile.enabled(), reason="the kernels are compiled")

ATTACKS = ("attacks=[{kind: sinusoid, robots: [4, 7], axes: [x, y], amplitude: 0.5, "
           "frequency: 2.0, start: 0.1, stop: 0.4}, {kind: ramp, robots: [7, 9], axes: [y], "
           "amplitude: -3.0, start: 0.2, stop: 0.6}]")
WARNS = ("attacks=[{kind: bias, robots: [6], amplitude: 1.0e150, start: 0.05, "
         "stop: 0.2}]")
"""a velocity command far beyond what the solver integrates: MuJoCo flags bad QACC/QVEL"""
DIVERGES = ("attacks=[{kind: bias, robots: [4], amplitude: 1.0e308, start: 0.15, "
            "stop: 0.3}]")


def _variants(n: int, horizon: float, odd: dict | None = None) -> list:
    """n differing variants of the paper (T_phi, attacks, a limit, the observer's view),
    ``odd`` {index: override} among them."""
    out = []
    for i in range(n):
        sets = [f"horizon={horizon}", f"performance.T_phi={0.3 + 0.1 * i:.1f}"]
        if i % 3 == 0:
            sets.append(ATTACKS)
        if i % 4 == 1:
            sets.append("controller.limit=25.0")
        if i % 5 == 2:
            sets.append("observer.sees_attack=false")
        if odd and i in odd:
            sets.append(odd[i])
        out.append(paper_with(*sets))
    return out


def _run(variants, block, **kw):
    sim = Simulation(variants, **kw)
    sim.block = block
    results = sim.run()
    return sim, {k: v.copy() for k, v in sim.log.arrays.items()}, [r.error for r in results]


def _same(a, b) -> None:
    assert a[1].keys() == b[1].keys()
    for key in a[1]:
        assert a[1][key].tobytes() == b[1][key].tobytes(), key
    assert np.array_equal(a[0].log.steps, b[0].log.steps)
    assert a[2] == b[2]


def test_blocks_give_the_numbers_of_every_variant_in_every_call():
    variants = _variants(37, 0.45)
    whole = _run(variants, None)
    assert not whole[0].blocked and whole[0].stepping == "compiled"
    for block in (16, 7):    # blocks of 16, 16, 5 and of 7 (5 of them), 2
        blocked = _run(variants, block)
        assert blocked[0].blocked
        _same(blocked, whole)
    _same(_run(variants, 16, fused=False), whole)    # and the stages' apply
    assert np.abs(whole[1]["attack"]).max() > 0.5      # the attacks acted


def test_a_mujoco_warning_stops_its_variant_alone_in_its_block():
    variants = _variants(20, 0.2, {3: WARNS, 19: WARNS})
    whole, blocked = _run(variants, None), _run(variants, 8)
    assert blocked[0].blocked                          # handled where it came, no restart
    _same(blocked, whole)
    assert [i for i, e in enumerate(blocked[2]) if e is not None] == [3, 19]
    assert all("MuJoCo warning" in blocked[2][i] for i in (3, 19))


def test_a_diverging_variant_starts_the_run_again_unblocked():
    variants = _variants(20, 0.6, {11: DIVERGES})
    told: list[int] = []
    sim = Simulation(variants)
    sim.block = 8
    assert sim.chunk < 600 and 150 < sim.chunk      # the divergence comes after a chunk
    results = sim.run(progress=told.append)
    assert not sim.blocked
    whole = _run(variants, None)
    _same((sim, {k: v.copy() for k, v in sim.log.arrays.items()},
           [r.error for r in results]), whole)
    assert "follower_4" in results[11].error and results[0].complete
    assert told == sorted(set(told))                  # each step told once
    assert sim.loop_seconds > 0


def test_a_kernel_without_blocks_keeps_the_run_whole():
    variants = [paper_with("horizon=0.1", f"performance.T_phi={0.5 + 0.1 * i:.1f}",
                           "realism.sensor={noise_std: 0.01}", f"seed={i}") for i in range(20)]
    sim, arrays, errors = _run(variants, 8)
    assert sim.stepping == "compiled" and not sim.blocked
    _same((sim, arrays, errors), _run(variants, None))


def test_block_is_checked():
    sim = Simulation(_variants(3, 0.01))
    sim.block = 0
    with pytest.raises(ValueError, match="block"):
        sim.run()


def _rows(name: str, value: np.ndarray, B: int):
    """Where variant b's rows of ``value`` lie: axis 0 or 1 (a log's (K, B, ...)), or None
    (not one row per variant: a log's t, a data's own arrays)."""
    if name.startswith("log.") and value.ndim >= 2 and value.shape[1] == B:
        return 1
    if name.startswith("mj") or value.ndim == 0 or value.shape[0] != B:
        return None
    return 0


def test_each_kernel_that_offers_blocks_steps_its_block_alone():
    """Each stage's kernels on a block (lo .. hi - 1) of random inputs: the block's rows of
    everything a stage may change as the same kernels leave them on the whole batch, every
    other row untouched (each variant's MjData alike)."""

    B, lo, hi = 5, 1, 3
    variants = _variants(B, 0.05)
    whole, part = Simulation(variants), Simulation(variants)
    assert isinstance(part.plant.sim, Datas)     # _state reads its rows and each MjData
    rng = np.random.default_rng(11)
    offered = 0
    for k in range(3):
        for sim in (whole, part):
            for stage in sim.pipeline:
                stage.ready(k, k + 1)
        for a, b in zip(whole.pipeline, part.pipeline):
            draw: dict = {}
            _randomise(whole, rng, draw, {"alive"})
            _randomise(part, rng, draw, {"alive"})
            found = [s.kernel_for(sim._driver.context(k, k + 1)) if s is stage else []
                     for sim, stage in ((whole, a), (part, b)) for s in sim.pipeline]
            ka, kb = found[:len(whole.pipeline)], found[len(whole.pipeline):]
            mine = kb[[s is b for s in part.pipeline].index(True)]
            if not mine or not all(x.blocks for x in mine):
                continue
            offered += 1
            before = {n: np.array(v, copy=True) for n, v in _state(part).items()}
            for sim, only in ((whole, ka), (part, kb)):
                program = compose(only, set())
                if sim is part:
                    sim.bus.block[:] = lo, hi
                program.call(0, k, k + 1, sim.bus, program.views(only))
                sim.bus.block[:] = 0, B
            got, want = _state(part), _state(whole)
            for name, value in got.items():
                where = f"step {k}, stage {b.name}: {name}"
                axis = _rows(name, np.asarray(value), B)
                if axis is None:
                    continue
                x, y, z = (np.moveaxis(np.asarray(v), axis, 0) for v in
                           (value, want[name], before[name]))
                assert np.array_equal(x[lo:hi], y[lo:hi], equal_nan=True), where
                outside = np.r_[0:lo, hi:B]
                assert np.array_equal(x[outside], z[outside], equal_nan=True), where
            for j in range(B):        # each variant's own MjData
                for field in ("qpos", "qvel", "act", "ctrl", "sensordata"):
                    key = f"mj{j}.{field}"
                    if key in got:
                        ref = want[key] if lo <= j < hi else before[key]
                        assert np.array_equal(got[key], ref, equal_nan=True), \
                            f"step {k}, stage {b.name}: {key}"
    assert offered >= 3 * 10      # sense, controller, leaders, attacks, limit, log, check, ...
