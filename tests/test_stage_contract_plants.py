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
