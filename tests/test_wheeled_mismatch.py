"""A mass mismatch on the wheeled robots (realism.mismatch.mass): the model carries the
true mass (a payload on the plate), the loop keeps the mass robots.<model>.mass it is tuned
for; the floor friction stays robots.<model>.traction."""

from __future__ import annotations

import numpy as np
import pytest

import fptfc_mj
from fptfc_mj import paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.sim.wheeled import model as wmodel
from fptfc_mj.sim.wheeled.plant import WheeledPlant


def omni(*overrides: str):
    return fptfc_mj.load_scenario(paths.SCENARIOS / "paper_omni3.yaml",
                                  ["horizon=0.2", *overrides])


def test_the_model_weighs_the_true_mass_and_the_loop_the_assumed_one():
    sc = omni("realism.mismatch.mass=1.04", "realism.mismatch.friction=null")
    plant = WheeledPlant([sc])
    m = plant.model
    body = m.body(f"{plant.scene.names[0]}/base").id
    total = float(m.body_subtreemass[body])
    assert total == pytest.approx(1.04, abs=1e-9)          # 0.8 kg assumed + 0.24 payload
    assert plant.fw.mass == sc.robots.omni3.mass == 0.8
    ideal = WheeledPlant([omni()])
    assert float(ideal.model.body_subtreemass[body]) == pytest.approx(0.8, abs=1e-9)
    assert plant.fw.k_wheel == ideal.fw.k_wheel              # tuned for the assumed mass


def test_a_heavier_robot_lags_the_command_the_loop_was_tuned_for():
    """The same command on the heavier plant accelerates it less over the first 0.1 s."""
    speeds = []
    for extra in ([], ["realism.mismatch.mass=1.2", "realism.mismatch.friction=null"]):
        res = fptfc_mj.Simulation(omni("horizon=0.1", *extra)).run()
        assert res.complete, res.error
        speeds.append(np.abs(res.arrays["vel"][-1]).max())
    assert speeds[1] < speeds[0]


def test_friction_mismatch_is_refused_on_wheeled_robots():
    with pytest.raises(ScenarioError, match=r"realism\.mismatch\.friction.*traction"):
        omni("realism.mismatch.mass=1.04")          # friction defaults to 0.1
    with pytest.raises(ScenarioError, match=r"realism\.mismatch\.mass"):
        wmodel.build(omni("realism.mismatch.mass=0.05", "realism.mismatch.friction=null"))
