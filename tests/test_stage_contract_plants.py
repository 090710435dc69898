"""The stage contract (fptfc_mj/stage.py) for the plants' and the variant controllers'
kernels: each kernel against the numpy stage it mirrors on random states, bit for bit, and
every shipped wheeled scenario stepped staged (``fused=False``) against compiled over a
short horizon, every logged array bit-identical."""

from __future__ import annotations

import numpy as np
import pytest

import fptfc_mj
from fptfc_mj import paths
from fptfc_mj.method import _compile
from fptfc_mj.sim.core import Simulation
from fptfc_mj.stage import GO, RERUN, STOP

pytestmark = pytest.mark.skipif(not _compile.enabled(), reason="the compiled path is off")

WHEELED = ["paper_omni3", "paper_diffdrive", "omni3_feasible", "diffdrive_feasible",
           "omni3_realistic"]


def scenario(name: str, *overrides: str):
    return fptfc_mj.load_scenario(paths.SCENARIOS / f"{name}.yaml", list(overrides))


def same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.shape == y.shape, key
        assert np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"), key


def staged_and_compiled(sc, **kw):
    """(staged arrays, compiled arrays) of one scenario, each run asserted complete."""
    out = []
    for fused in (False, True):
        sim = Simulation(sc, fused=fused, **kw)
        assert sim.stepping == ("compiled" if fused else "staged: fused=False")
        result = sim.run()
        results = result if isinstance(result, list) else [result]
        for r in results:
            assert r.complete, r.error
        out.append(sim.arrays())
    return out


# --------------------------------------------------------------------------- wheeled runs

#: short horizons that take each scenario through its start-up (contacts, saturation)
HORIZON = {"paper_omni3": 0.4, "paper_diffdrive": 0.4, "omni3_feasible": 0.4,
           "diffdrive_feasible": 0.4, "omni3_realistic": 0.6}


@pytest.mark.parametrize("name", WHEELED)
def test_a_wheeled_scenario_compiled_equals_its_stages_bit_for_bit(name):
    """Each shipped wheeled scenario: the compiled driver (the plant's kernels: the
    firmware's substep loop through MuJoCo's C entry points, the sensors, the joint
    positions logged) against the stages' apply, every logged array bit-identical."""
    sc = scenario(name, f"horizon={HORIZON[name]}")
    staged, compiled = staged_and_compiled(sc)
    same(staged, compiled)
    assert np.isfinite(compiled["joint_pos"]).all()


def test_a_wheeled_batch_with_a_warning_stops_that_variant_alone_either_way():
    """Two omni3 variants, one with a wheel of robot 5 spun to 1e30 rad/s (a MuJoCo warning
    at its first step, naming the wheel's joint): staged and compiled, that variant stops with the same error naming the
    joint, the other runs to the end, every array bit-identical."""
    sc = scenario("paper_omni3", "horizon=0.1")
    out, errors = [], []
    for fused in (False, True):
        sim = Simulation(sc, batch=2, fused=fused)
        p = sim.plant
        p.data[1].qvel[p.v_wheel[4, 0]] = 1e30
        results = sim.run()
        errors.append([r.error for r in results])
        assert results[0].complete and not results[1].complete
        out.append(sim.arrays())
    assert errors[0] == errors[1]
    assert "MuJoCo warning: mjWARN_BADQ" in errors[0][1], errors
    assert "(joint follower_5/wheel_0)" in errors[0][1], errors
    same(*out)


# --------------------------------------------------------------------------- ODE plant

@pytest.mark.parametrize("overrides", [
    (), ("physics.control_divisor=5",),
    ("nonlinearity.r1={pos: 0.2, sin_vel: -0.4}", "nonlinearity.r2={}")])
def test_the_ode_plant_compiled_equals_its_stages_bit_for_bit(overrides):
    """The paper on the ODE plant (with a control divisor, with other drifts): its kernels
    against the numpy Euler steps, every logged array bit-identical."""
    sc = scenario("paper", "horizon=0.5", *overrides)
    staged, compiled = staged_and_compiled(sc, plant="ode")
    same(staged, compiled)


def test_an_ode_batch_of_different_drifts_compiled_equals_its_stages():
    """Variants whose nonlinearities differ (a term zero in one and not the other: the sum
    takes it in both, as the numpy path's combine does)."""
    a = scenario("paper", "horizon=0.3")
    b = scenario("paper", "horizon=0.3", "nonlinearity.r1={pos: 0.5}",
                 "nonlinearity.r2={sin_vel: 0.7, pos: -1.0}")
    staged, compiled = staged_and_compiled([a, b], plant="ode")
    same(staged, compiled)
    assert not np.array_equal(compiled["pos"][0], compiled["pos"][1])
