"""The wheeled robots' firmware (fptfc_mj/sim/wheeled/firmware.py): its kernel and the whole
compiled substep loop against the numpy path, bit for bit, on random states, with a
saturating command, through warnings, and through the stepping core."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fptfc_mj
from fptfc_mj import paths
from fptfc_mj.method import _compile
from fptfc_mj.sim.wheeled import firmware as fw
from fptfc_mj.sim.wheeled.plant import WheeledPlant

pytestmark = pytest.mark.skipif(not _compile.enabled(), reason="the compiled path is off")

KINDS = ["omni3", "diffdrive"]


def paper(kind: str, *overrides: str):
    return fptfc_mj.load_scenario(paths.SCENARIOS / f"paper_{kind}.yaml", list(overrides))


def pair(kind: str, *overrides: str, batch: int = 1):
    """Two plants of one scenario: the numpy path and the compiled one."""
    plants = [WheeledPlant([paper(kind, *overrides)] * batch) for _ in range(2)]
    plants[0].compiled = False
    for p in plants:
        p.reset()
    assert plants[1].compiled
    return plants


def same_state(a: WheeledPlant, b: WheeledPlant) -> None:
    for da, db in zip(a.data, b.data):
        for field in ("qpos", "qvel", "act", "ctrl", "qfrc_applied", "sensordata",
                      "actuator_force"):
            assert np.array_equal(getattr(da, field), getattr(db, field), equal_nan=True), field
    for field in ("v_ref", "integral", "peak_torque", "peak_slip"):
        assert np.array_equal(getattr(a, field), getattr(b, field), equal_nan=True), field


def test_smooth_sign_is_tanh():
    """The friction feed-forward's tanh through expm1, against math.tanh: within 2 ulp of 1
    (4.5e-16) absolute and 1e-15 relative, +-1 far out."""
    x = np.concatenate([np.random.default_rng(0).normal(0.0, 4.0, 20000),
                        np.logspace(-300, 3, 500), -np.logspace(-300, 3, 500), [0.0]])
    got = fw.smooth_sign(x)
    want = np.array([math.tanh(v) for v in x])
    assert np.abs(got - want).max() <= 4.5e-16
    assert (np.abs(got - want) <= 1e-15 * np.abs(want) + 1e-300).all()
    assert fw.smooth_sign(np.array([25.0, -1e300]))[0] == 1.0


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("deadband", [0.0, 0.08])
def test_kernel_equals_numpy_path_on_random_states(kind, deadband):
    """One firmware step from 200 random states (sensors, velocities, forces, setpoints,
    integrals, commands; saturated and not): duties, drift forces, setpoints, integrals
    and peaks bit-identical between the kernel and the numpy path."""
    a, b = pair(kind, f"robots.{kind}.motor.deadband={deadband}")
    rng = np.random.default_rng(1)
    for _ in range(200):
        scale = 10.0 ** rng.uniform(-3, 2)
        for field in ("sensordata", "qpos", "qvel", "actuator_force"):
            value = rng.normal(0.0, scale, getattr(a.data[0], field).shape)
            for p in (a, b):
                getattr(p.data[0], field)[:] = value
        for field in ("u", "v_ref", "integral", "yaw_rate"):
            value = rng.normal(0.0, scale, getattr(a, field).shape)
            for p in (a, b):
                getattr(p, field)[:] = value
        for p in (a, b):
            p._low_level(0, p.data[0])
        same_state(a, b)
    assert a.drifts_on and (a.data[0].qfrc_applied != 0.0).any()


@pytest.mark.parametrize("kind", KINDS)
def test_compiled_substeps_equal_the_python_loop(kind):
    """400 control steps of 3 physics steps each under random (saturating) commands, two
    variants with different drifts: the compiled substep loop (MuJoCo through its C entry
    points) and the numpy path's Python loop reach bit-identical MuJoCo states."""
    a, b = pair(kind, batch=2)
    for p in (a, b):
        p.c2[1] = -p.c2[1]
    rng = np.random.default_rng(2)
    for _ in range(400):
        u = rng.normal(0.0, 3.0, (2, a.R, 2))
        assert np.array_equal(a.sense(), b.sense())
        for p in (a, b):
            p.actuate(u)
            assert p.step(3) == [[], []]
        same_state(a, b)
    assert not np.array_equal(a.data[0].qpos, a.data[1].qpos)


@pytest.mark.parametrize("kind", KINDS)
def test_warning_stops_both_paths_at_the_same_step(kind):
    """A NaN command, held over a step of one physics step and one of five: both paths
    report the warning in the step that raised it, with the same lines, stop the variant's
    substeps there, and the other variant steps on."""
    a, b = pair(kind, batch=2)
    u = np.zeros((2, a.R, 2))
    u[0, 1, 0] = np.nan
    for p in (a, b):
        p.sense()
        p.actuate(u)
    for substeps in (1, 5):
        found = [p.step(substeps) for p in (a, b)]
        assert found[0] == found[1]
        assert found[0][0] and not found[0][1], found[0]
        same_state(a, b)


@pytest.mark.parametrize("kind", KINDS)
def test_run_through_the_core_is_bit_identical_either_way(kind):
    """A short paper scenario through the stepping core with the plant's compiled path on
    and off (the controller compiled in both): every logged array bit-identical."""
    out = []
    for compiled in (True, False):   # the staged driver: the plant's own paths compared
        sim = fptfc_mj.Simulation(paper(kind, "horizon=0.3"), compiled=True, fused=False)
        sim.plant.compiled = compiled
        result = sim.run()
        assert result.complete, result.error
        out.append(result.arrays)
    assert set(out[0]) == set(out[1])
    for key in out[0]:
        x, y = out[0][key], out[1][key]
        assert (np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f"
                else np.array_equal(x, y)), key


def test_past_the_arena_headroom_a_variant_steps_through_the_bindings(monkeypatch):
    """A variant that has used more than ARENA_HEADROOM of MuJoCo's arena leaves the compiled
    substep loop (where MuJoCo's fatal error would end the process) for the bindings' steps,
    with the same numbers: staged, the plant's step takes the bindings' loop; compiled, the
    physics kernel sends every such step to the stages (RERUN)."""
    from fptfc_mj.sim.core import Simulation
    from fptfc_mj.sim.wheeled import plant as wplant

    calls, staged = [], []
    # counted at the plant's method: a kernel compiled after a patch of fw._substeps itself
    # would meet the Python stand-in (where no earlier test had cached the physics kernel)
    real, real_step = wplant.WheeledPlant._substeps, Simulation.staged_step
    monkeypatch.setattr(wplant.WheeledPlant, "_substeps",
                        lambda self, *a: calls.append(1) or real(self, *a))
    monkeypatch.setattr(Simulation, "staged_step",
                        lambda self: staged.append(self.k) or real_step(self))
    out = []
    for fused in (False, True):
        for headroom in (wplant.ARENA_HEADROOM, 0.0):
            monkeypatch.setattr(wplant, "ARENA_HEADROOM", headroom)
            sim = Simulation(paper("omni3", "horizon=0.05"), fused=fused, compiled=True)
            assert sim.stepping == ("compiled" if fused else "staged: fused=False")
            calls.clear()                       # the plant's warm-up call at construction
            staged.clear()
            result = sim.run()
            assert result.complete, result.error
            assert bool(calls) == (headroom > 0.0 and not fused)
            if fused:
                assert staged == (list(range(sim.K)) if headroom == 0.0 else [])
            out.append(result.arrays)
    for other in out[1:]:
        for key in out[0]:
            x, y = out[0][key], other[key]
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), key
