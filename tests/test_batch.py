"""The stepping core over a batch (mujoco.batch) against one Simulation per variant (batch 1
on MjData: a second physics back end and a second controller batch shape)."""

from __future__ import annotations

import numpy as np

from fptfc_mj.sim.core import Simulation
from tests.conftest import paper_with

SHORT = "horizon=0.1"
COMPARED = ("pos", "vel", "s1", "pos_hat", "vel_hat", "u_cmd", "u_applied", "attack", "sigma_hat",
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


def _same_as_alone(variants, batched, atol=1e-10):
    """Each batched variant against its own run at batch 1."""
    for sc, got in zip(variants, batched):
        want = Simulation(sc).run()
        assert got.complete and want.complete
        for name in COMPARED:
            np.testing.assert_allclose(got.arrays[name], want.arrays[name], rtol=0, atol=atol,
                                       err_msg=name)


def test_batch_matches_single_runs():
    variants = _variants()
    assert len(Simulation(variants).groups) == 2
    _same_as_alone(variants, Simulation(variants).run())


def test_a_diverging_variant_stops_alone():
    bad = paper_with(SHORT, "attacks=[{kind: bias, robots: [4], amplitude: 1.0e308, "
                     "start: 0.0, stop: 0.1}]")
    good = paper_with(SHORT)
    runs = Simulation([good, bad, good]).run()
    assert runs[0].complete and runs[2].complete
    assert not runs[1].complete and runs[1].error.startswith("diverged at t = ")
    assert "follower_4" in runs[1].error
    assert int(runs[1].arrays["steps"]) < int(runs[0].arrays["steps"])
    np.testing.assert_array_equal(runs[0].arrays["pos"], runs[2].arrays["pos"])


def test_B_equal_variants_are_B_copies_of_the_single_run():
    sc = paper_with(SHORT)
    want = Simulation(sc).run().arrays
    for got in Simulation(sc, batch=3).run():
        for name in COMPARED:
            np.testing.assert_allclose(got.arrays[name], want[name], rtol=0, atol=1e-12,
                                       err_msg=name)


def test_realism_variants_batch_like_single_runs():
    """Sensor noise, delay and packet loss differ per variant (each its own stream); the
    MJCF-side effects (floor, collisions, servo) are shared by the batch."""
    from fptfc_mj import paths
    from fptfc_mj.scenario import load

    base = paths.SCENARIOS / "paper_realistic.yaml"
    variants = [load(base, ["horizon=0.2"]), load(base, ["horizon=0.2", "seed=7"]),
                load(base, ["horizon=0.2", "realism.sensor=null", "realism.delay=null"]),
                load(base, ["horizon=0.2", "realism.packet_loss.probability=0.5"])]
    batched = Simulation(variants).run()
    _same_as_alone(variants, batched)
    assert not np.array_equal(batched[0].arrays["pos_hat"], batched[1].arrays["pos_hat"])


def test_ode_plant_batches_like_single_runs():
    variants = [paper_with(SHORT), paper_with(SHORT, "nonlinearity.r2.pos=-2.0")]
    for sc, got in zip(variants, Simulation(variants, plant="ode").run()):
        want = Simulation(sc, plant="ode").run().arrays
        for name in COMPARED:
            np.testing.assert_allclose(got.arrays[name], want[name], rtol=0, atol=1e-12,
                                       err_msg=name)
