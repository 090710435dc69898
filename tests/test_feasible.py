"""The wheeled scenarios where the method holds (scenarios/omni3_feasible.yaml,
diffdrive_feasible.yaml): inside the actuation budget, and the claims on the robots'
physical motion hold, recomputed from the run folder by plain numpy (tests/physical_audit.py).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from fptfc_mj import cli, paths
from fptfc_mj.output import metrics
from fptfc_mj.scenario import load
from fptfc_mj.sim.core import Simulation
from fptfc_mj.studies import budget

FEASIBLE = ("omni3_feasible", "diffdrive_feasible")


@pytest.mark.parametrize("name", FEASIBLE)
def test_feasible_scenarios_are_inside_the_actuation_budget(name, capsys):
    sc = load(paths.SCENARIOS / f"{name}.yaml", [])
    b = budget.analyse(sc)
    assert b.within, b.warnings()
    assert cli.main(["check", "--strict", str(paths.SCENARIOS / f"{name}.yaml")]) == 0
    assert "warning: actuation budget" not in capsys.readouterr().out


@pytest.mark.parametrize("name", FEASIBLE)
def test_feasible_scenarios_start_up_inside_the_envelope(name):
    """1.5 s with physical collisions (omni3's robots first touch at ~1.1 s): the true sigma on
    the physical motion never leaves rho(t), sigma_hat is never clipped, the estimates stay
    on the robots, no MuJoCo warning."""
    sc = load(paths.SCENARIOS / f"{name}.yaml", ["horizon=1.5"])
    assert sc.realism.collisions is not None
    res = Simulation(sc).run()
    assert res.complete, res.error
    m = metrics.compute(res.arrays, sc)
    o = m["overall"]
    assert o["envelope_exits_true"] == 0 and o["envelope_violations_estimated"] == 0
    assert o["max_observer_pos_error"] < 0.5 * o["formation_spacing"]


@pytest.mark.slow
@pytest.mark.parametrize("name", FEASIBLE)
def test_feasible_scenarios_hold_every_claim_on_the_physical_motion(name, tmp_path,
                                                                     restore_signals):
    from tests.physical_audit import audit

    out = tmp_path / name
    assert cli.main(["run", str(paths.SCENARIOS / f"{name}.yaml"), "--no-video",
                     "--no-figures", "--quiet", "--out", str(out)]) == 0
    text = (out / "REPORT.md").read_text()
    assert "3 of 3 hold" in text
    cell = r"(?:[^|\\]|\\.)+"                     # a table cell, escaped bars included
    verdicts = re.findall(rf"^\| {cell} \| {cell} \| \*\*([a-z ]+)\*\* \|", text, re.M)
    assert len(verdicts) == 8 and set(verdicts) <= {"holds", "not measured"}, verdicts
    m = json.loads((out / "metrics.json").read_text())
    sc = load(paths.SCENARIOS / f"{name}.yaml", [])
    independent = audit(out, paths.SCENARIOS / f"{name}.yaml")
    T_phi = sc.performance.T_phi
    assert independent["physical"]["exits"] == 0
    assert all(t is not None and t <= T_phi
               for t in independent["physical"]["into_theta_T"].values())
    assert independent["max_b0_after_T_phi"] <= 0.5 * m["overall"]["formation_spacing"]
    assert np.isclose(independent["max_b0_after_T_phi"],
                      m["overall"]["max_pos_error_after_T_phi"])
