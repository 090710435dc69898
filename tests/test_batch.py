"""The batched loop on mujoco.batch against one StepLoop per variant."""

from __future__ import annotations

import numpy as np

from fptfc_mj.sim.batch import BatchLoop
from fptfc_mj.sim.loop import StepLoop
from tests.conftest import paper_with

SHORT = "horizon=0.1"
COMPARED = ("pos", "vel", "pos_hat", "vel_hat", "u_cmd", "u_applied", "attack", "sigma_hat",
            "sensor_attack", "broadcast_error", "attack_active", "rho", "leader")


def _variants():
    noise = ("attacks=[{kind: noise, robots: [5], amplitude: 0.4, start: 0.02, stop: 0.08, "
             "seed: 4}]")
    sensor = "attacks=[{kind: sinusoid, target: sensor, robots: [6], amplitude: 0.1, " \
             "frequency: 30, start: 0.0, stop: 0.1}]"
    delay = "attacks=[{kind: delay, target: broadcast, robots: [3], delay: 0.01, " \
            "start: 0.03, stop: 0.1}]"
    return [paper_with(SHORT, "performance.T_phi=1.0"),
            paper_with(SHORT, "performance.T_phi=3.0", noise),
            paper_with(SHORT, "controller.gamma=3.0", sensor),        # a second controller
            paper_with(SHORT, "nonlinearity.r2.pos=-2.0", "controller.limit=40.0", delay),
            paper_with(SHORT, "observer.sees_attack=false")]


def test_batch_matches_single_runs():
    variants = _variants()
    batched = BatchLoop(variants).run_all()
    assert len(BatchLoop(variants).groups) == 2
    for sc, got in zip(variants, batched):
        want = StepLoop(sc).run()
        assert got.complete and want.complete
        for name in COMPARED:
            np.testing.assert_allclose(got.arrays[name], want.arrays[name], rtol=0, atol=1e-10,
                                       err_msg=name)


def test_a_diverging_variant_stops_alone():
    bad = paper_with(SHORT, "attacks=[{kind: bias, robots: [4], amplitude: 1.0e308, "
                     "start: 0.0, stop: 0.1}]")
    good = paper_with(SHORT)
    runs = BatchLoop([good, bad, good]).run_all()
    assert runs[0].complete and runs[2].complete
    assert not runs[1].complete and "diverged" in runs[1].error
    assert int(runs[1].arrays["steps"]) < int(runs[0].arrays["steps"])
    np.testing.assert_array_equal(runs[0].arrays["pos"], runs[2].arrays["pos"])
