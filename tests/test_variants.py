"""The departures from the paper (fptfc_mj/method/variants.py, controllers/variants.py):
each equation against a closed form, each registered variant on a short run of
scenarios/omni3_realistic.yaml."""

from __future__ import annotations

import numpy as np
import pytest

from fptfc_mj import paths, registry
from fptfc_mj.method import observer
from fptfc_mj.method.variants import (
    measured_motion_velocity,
    predicted_broadcast,
    saturation_auxiliary_rate,
)
from fptfc_mj.scenario import load
from fptfc_mj.sim.core import Simulation

REALISTIC = paths.SCENARIOS / "omni3_realistic.yaml"
VARIANTS = ("fptfc_predict", "fptfc_odometry", "fptfc_odometry_predict", "fptfc_saturation")


def test_prediction_is_exact_for_a_neighbour_at_constant_acceleration():
    """A body at constant acceleration a: from its state at t - d the prediction is its
    state at t, p + v t + a t^2 / 2 and v + a t written out here."""
    rng = np.random.default_rng(3)
    p, v, a = rng.normal(size=(3, 2, 5, 2))
    t, d = 0.7, 0.02
    s0_then = p + v * (t - d) + 0.5 * a * (t - d) ** 2
    s1_then = v + a * (t - d)
    s0, s1 = predicted_broadcast(s0_then, s1_then, a, d)
    np.testing.assert_allclose(s0, p + v * t + 0.5 * a * t**2, rtol=0, atol=1e-14)
    np.testing.assert_allclose(s1, v + a * t, rtol=0, atol=1e-14)
    # no latency: the received states unchanged
    same = predicted_broadcast(s0_then, s1_then, a, 0.0)
    assert np.array_equal(same[0], s0_then) and np.array_equal(same[1], s1_then)


def test_measured_motion_velocity_by_hand():
    # 1 - 0.01 x 10 + (2 - 1.5)
    assert measured_motion_velocity(1.0, 2.0, 1.5, 10.0, 0.01) == pytest.approx(1.4, abs=1e-15)


def test_measured_motion_replaces_the_input_in_the_observer_step():
    """The corrected step equals the Euler step of (4.7) driven by the measured acceleration
    (v_now - v_prev) / dt in place of u."""
    rng = np.random.default_rng(4)
    s0, s1, w, u, v_prev, v_now, r1, r2 = rng.normal(size=(8, 1, 3, 2))
    y1, y2, dt = 1.0, 50.0, 0.01
    d0, d1 = observer.observer_rhs(s0, s1, w, u, r1, r2, y1=y1, y2=y2)
    got = measured_motion_velocity(s1 + dt * d1, v_now, v_prev, u, dt)
    a_meas = (v_now - v_prev) / dt
    want = s1 + dt * observer.observer_rhs(s0, s1, w, a_meas, r1, r2, y1=y1, y2=y2)[1]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_measured_motion_follows_a_saturated_robot_the_command_does_not_describe():
    """A double integrator that delivers at most 1 m/s^2 of a 5 m/s^2 command, for 1 s from
    rest, estimates started on the robot: the observer on the command (the paper's slow,
    ringing gains) is 0.35 m/s off at the end; on the measured motion it stays on the robot
    (exactly, without noise: the robot's Euler step is the observer's)."""
    y1, y2, dt = 1.0, 50.0, 0.01
    p = v = 0.0
    paper = [0.0, 0.0]
    moved = [0.0, 0.0]
    u = 5.0
    for _ in range(100):
        a = min(u, 1.0)
        p_next, v_next = p + dt * v, v + dt * a
        for est, measured in ((paper, False), (moved, True)):
            d0, d1 = observer.observer_rhs(est[0], est[1], p, u, 0.0, 0.0, y1=y1, y2=y2)
            est[0], est[1] = est[0] + dt * d0, est[1] + dt * d1
            if measured:
                est[1] = measured_motion_velocity(est[1], v_next, v, u, dt)
        p, v = p_next, v_next
    assert abs(paper[1] - v) > 0.3
    assert abs(moved[0] - p) < 1e-12 and abs(moved[1] - v) < 1e-12


def test_the_variants_are_registered_names():
    for kind in VARIANTS:
        assert kind in registry.controllers


def _run(kind: str, *extra: str):
    sc = load(REALISTIC, ["horizon=0.3", f"controller.kind={kind}", *extra])
    res = Simulation(sc).run()
    assert res.complete, res.error
    return res.arrays


def test_prediction_without_a_latency_is_the_paper_controller():
    """With no delay on the channel there is nothing to carry forward: fptfc_predict's run is
    fptfc's, bit for bit."""
    a = _run("fptfc_predict", "realism.delay=null")
    b = _run("fptfc", "realism.delay=null")
    for key in ("pos", "pos_hat", "vel_hat", "u_cmd"):
        assert np.array_equal(a[key], b[key], equal_nan=True), key


@pytest.mark.parametrize("kind", VARIANTS)
def test_each_variant_runs_the_realistic_scenario_reproducibly(kind):
    """0.3 s of omni3_realistic (noise, latency, loss, collisions on): complete, finite,
    the same arrays from a second run (the odometry noise is seeded), and not the paper
    controller's arrays (the departure acts)."""
    a = _run(kind)
    b = _run(kind)
    for key in ("pos", "pos_hat", "vel_hat", "u_cmd"):
        assert np.isfinite(a[key][:, a["roles"] == 1]).all(), key
        assert np.array_equal(a[key], b[key], equal_nan=True), key
    paper = _run("fptfc")
    assert not np.array_equal(a["u_cmd"], paper["u_cmd"])


def test_the_odometry_observer_follows_the_measured_velocity():
    """3 s of omni3_realistic (the paper's observer gains; the robots saturate and bump from
    ~1.5 s): the measured-motion observer's velocity estimate stays within a few noise levels
    of the robots' velocity (measured: 0.105 m/s), the paper's observer on the command runs
    away from them (1.86 m/s)."""
    errs = {}
    for kind in ("fptfc", "fptfc_odometry"):
        sc = load(REALISTIC, ["horizon=3.0", f"controller.kind={kind}"])
        res = Simulation(sc, compiled=False).run()   # (the compiled path: the contract tests)
        assert res.complete, res.error
        a = res.arrays
        f = a["roles"] == 1    # the followers
        errs[kind] = float(np.abs(a["vel_hat"][:, f] - a["vel"][:, f]).max())
    assert errs["fptfc_odometry"] < 0.2 < 1.0 < errs["fptfc"]


def test_a_batch_of_the_odometry_variant_equals_its_single_run():
    """Two equal variants stepped together draw the odometry noise the single run draws."""
    sc = load(REALISTIC, ["horizon=0.2", "controller.kind=fptfc_odometry_predict"])
    single = Simulation(sc).run().arrays
    batch = Simulation([sc, sc])
    batch.run()
    arrays = batch.arrays()
    for b in range(2):
        for key in ("pos", "vel_hat", "u_cmd"):
            assert np.array_equal(arrays[key][b], single[key], equal_nan=True), (b, key)


def test_the_shipped_search_reads_and_searches_the_variants():
    """scenarios/tune/omni3_realistic.yaml reads (every range end and choice a valid
    scenario) and its controller choice names the paper's controller and every variant but
    the saturation-aware one (searched apart: docs/robots.md)."""
    from fptfc_mj.studies.tune import spec as tune_spec

    tune = tune_spec.load(paths.SCENARIOS / "tune" / "omni3_realistic.yaml")
    assert tune.base_path == REALISTIC
    kinds = {k.path: k for k in tune.space}["controller.kind"]
    assert set(kinds.choices) == {"fptfc", *VARIANTS} - {"fptfc_saturation"}


def test_saturation_auxiliary_state_under_a_constant_excess():
    """Euler steps of d lambda/dt = -kappa lambda + E from 0: lambda_k = E / kappa
    (1 - (1 - kappa dt)^k), and E / kappa in the limit (written out here)."""
    E, kappa, dt = -2.5, 5.0, 0.01
    lam = 0.0
    for k in range(1, 301):
        lam = lam + dt * saturation_auxiliary_rate(lam, E, kappa)
        assert lam == pytest.approx(E / kappa * (1 - (1 - kappa * dt) ** k), abs=1e-12)
    assert lam == pytest.approx(E / kappa, abs=1e-6)


def test_saturation_variant_without_a_bound_is_the_odometry_predict_variant(monkeypatch):
    """No controller.limit: nothing is cut from mu, lambda stays 0, and the run is
    fptfc_odometry_predict's bit for bit (both on the numpy path, which this one takes)."""
    from fptfc_mj.method import _compile

    monkeypatch.setenv(_compile.ENV, "0")
    a = _run("fptfc_saturation")
    b = _run("fptfc_odometry_predict")
    for key in ("pos", "vel_hat", "u_cmd"):
        assert np.array_equal(a[key], b[key], equal_nan=True), key


def test_saturation_variant_acts_at_the_bound():
    """With a bound the robots reach at the start (2 m/s^2), the auxiliary state changes the
    command; sigma_hat is still what is logged (its clipped count is of sigma_hat)."""
    a = _run("fptfc_saturation", "controller.limit=2.0")
    b = _run("fptfc_odometry_predict", "controller.limit=2.0")
    assert not np.allclose(a["u_cmd"], b["u_cmd"], atol=1e-6, equal_nan=True)
    f = a["roles"] == 1
    assert np.isfinite(a["sigma_hat"][:, f]).all()


def test_variants_differing_in_seed_or_latency_step_as_their_single_runs():
    """A batch whose variants differ only in the seed (the odometry stream) or the channel's
    latency (the prediction's horizon): each variant equals its own single run, not the
    first variant's."""
    base = ["horizon=0.2", "controller.kind=fptfc_odometry_predict"]
    variants = [load(REALISTIC, base), load(REALISTIC, [*base, "seed=7"]),
                load(REALISTIC, [*base, "realism.delay.latency=0.04"])]
    batch = Simulation(variants)
    batch.run()
    arrays = batch.arrays()
    for b, sc in enumerate(variants):
        single = Simulation(sc).run().arrays
        for key in ("pos", "vel_hat", "u_cmd"):
            assert np.array_equal(arrays[key][b], single[key], equal_nan=True), (b, key)
    assert not np.array_equal(arrays["u_cmd"][0], arrays["u_cmd"][1], equal_nan=True)
