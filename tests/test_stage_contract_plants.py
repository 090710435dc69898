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
from fptfc_mj.stage import GO, RERUN, STOP, Context
from tests.conftest import compiled_simulation as Simulation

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
    positions logged; omni3_realistic's variant controller and realism chains) against
    the stages' apply, every logged array bit-identical."""
    sc = scenario(name, f"horizon={HORIZON[name]}")
    sim = Simulation(sc)
    chains = sim.sensor_chain + sim.channel_chain
    if not all(callable(getattr(e, "kernel", None)) for e in chains):
        pytest.skip("the realism chain offers no kernels in this tree (sim/realism.py)")
    staged, compiled = staged_and_compiled(sc)
    same(staged, compiled)
    assert np.isfinite(compiled["joint_pos"]).all()


def test_a_wheeled_batch_with_a_warning_stops_that_variant_alone_either_way():
    """Two omni3 variants, one with a wheel of robot 5 spun to 1e30 rad/s (a MuJoCo warning
    at its first step): staged and compiled, that variant stops with the same error naming
    the wheel's joint, the other runs to the end, every array bit-identical."""
    sc = scenario("paper_omni3", "horizon=0.1")
    out, errors = [], []
    for fused in (False, True):
        sim = Simulation(sc, batch=2, fused=fused)
        assert sim.stepping == ("compiled" if fused else "staged: fused=False")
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


# --------------------------------------------------------------------------- kernels vs apply

def context(sim, k: int):
    """The context the compiled driver gives the kernels of step k (one step)."""
    return Context(sim.bus, sim.tables, sim.log.arrays, sim.log.steps, float(sim.dt),
                   int(sim.div), bool(sim.channel_chain), k, k + 1)


def stage(sim, name: str):
    return next(s for s in sim.pipeline if s.name == name)


def run_kernels(kernels, k, bus) -> list[int]:
    kernels = kernels if isinstance(kernels, list) else [kernels]
    return [int(kern.fn(k, bus, kern.view)) for kern in kernels]


def actuate_and_step(kernel_sim, stage_sim, k: int, rng) -> None:
    """A random command into both buses; the plant's actuate and physics kernels step the
    first, their stages' apply the second."""
    u = rng.normal(0.0, 3.0, kernel_sim.bus.u.shape)
    for sim in (kernel_sim, stage_sim):
        sim.bus.u[...] = u
    assert run_kernels([kernel_sim.plant.kernel(w, context(kernel_sim, k))
                        for w in ("actuate", "physics")], k, kernel_sim.bus) == [GO, GO]
    for what in ("plant.actuate", "plant.physics"):
        stage(stage_sim, what).apply(k, stage_sim.bus)


def plant_state(plant) -> dict:
    if hasattr(plant, "data"):
        out = {f"{f}{b}": np.array(getattr(d, f)) for b, d in enumerate(plant.data)
               for f in ("qpos", "qvel", "act", "ctrl", "qfrc_applied", "sensordata",
                         "actuator_force")}
        out.update({f: np.array(getattr(plant, f)) for f in ("u", "v_ref", "integral",
                                                             "peak_torque", "peak_slip")})
        return out
    return {"s0": plant.s0.copy(), "s1": plant.s1.copy(), "u": plant.u.copy(),
            "time": np.array(plant.time)}


def randomize(plant, rng) -> None:
    """A random state near the plant's own (the same draws for two plants of one
    scenario)."""
    if hasattr(plant, "data"):
        for d in plant.data:
            d.qpos[:] += rng.normal(0.0, 0.01, d.qpos.shape)
            d.qvel[:] = rng.normal(0.0, 0.5, d.qvel.shape)
        for field in ("u", "v_ref", "integral"):
            getattr(plant, field)[...] = rng.normal(0.0, 0.5, getattr(plant, field).shape)
        plant._fresh[:] = False
    else:
        plant.s0[...] = rng.normal(0.0, 2.0, plant.s0.shape)
        plant.s1[...] = rng.normal(0.0, 2.0, plant.s1.shape)


PLANT_CASES = [("paper_omni3", "mujoco", ()), ("paper_diffdrive", "mujoco", ()),
               ("paper", "ode", ("physics.control_divisor=5",))]


@pytest.mark.parametrize("name, plant, overrides", PLANT_CASES)
def test_plant_kernels_equal_their_stages_on_random_states(name, plant, overrides):
    """From random states, two variants with different drifts, 30 steps of random
    commands: the plant's sense kernel writes the bus (and the wheeled robots' joint
    positions row) the sense stage writes, and its actuate and physics kernels leave the
    state its stages leave, bit for bit."""
    a = scenario(name, "horizon=0.1", *overrides)
    b = scenario(name, "horizon=0.1", "nonlinearity.r2={pos: -2.0, cos_vel: 0.4}", *overrides)
    sims = [Simulation([a, b], plant=plant) for _ in range(2)]
    kernel_sim, stage_sim = sims
    for sim in sims:
        randomize(sim.plant, np.random.default_rng(3))
    rng = np.random.default_rng(4)
    for k in range(30):
        ctx = context(kernel_sim, k)
        assert run_kernels(kernel_sim.plant.kernel("sense", ctx), k, kernel_sim.bus) == [GO]
        stage(stage_sim, "plant.sense").apply(k, stage_sim.bus)
        for field in ("w", "s0", "s1", "vel", "active"):
            assert np.array_equal(getattr(kernel_sim.bus, field),
                                  getattr(stage_sim.bus, field)), (k, field)
        telemetry = getattr(stage_sim.plant, "telemetry", None)
        if telemetry is not None:
            assert np.array_equal(kernel_sim.log.arrays["joint_pos"][k],
                                  telemetry()["joint_pos"])
        actuate_and_step(kernel_sim, stage_sim, k, rng)
        same(plant_state(kernel_sim.plant), plant_state(stage_sim.plant))
        assert stage_sim.alive.all()


def test_the_wheeled_physics_kernel_reruns_past_the_arena_headroom(monkeypatch):
    """A variant past the arena's headroom: the physics kernel returns RERUN before any
    variant moves (the step then goes through the stages)."""
    from fptfc_mj.sim.wheeled import plant as wplant

    sim = Simulation(scenario("paper_omni3", "horizon=0.1"), batch=2)
    ctx = context(sim, 0)
    run_kernels(sim.plant.kernel("sense", ctx), 0, sim.bus)
    before = plant_state(sim.plant)
    monkeypatch.setattr(wplant, "ARENA_HEADROOM", 0.0)
    assert run_kernels(sim.plant.kernel("physics", ctx), 0, sim.bus) == [RERUN]
    same(before, plant_state(sim.plant))
    monkeypatch.undo()
    assert run_kernels(sim.plant.kernel("physics", ctx), 0, sim.bus) == [GO]
    p = sim.plant
    p.data[1].qvel[p.v_wheel[4, 0]] = 1e30
    run_kernels(sim.plant.kernel("sense", ctx), 1, sim.bus)
    assert run_kernels(sim.plant.kernel("physics", ctx), 1, sim.bus) == [STOP]
    warned = p.new_warnings()
    assert not warned[0] and "(joint follower_5/wheel_0)" in warned[1][0], warned


# --------------------------------------------------------------------------- variant controllers

def _randomize_controller(c, rng) -> None:
    for name in ("s0_hat", "s1_hat", "beta1", "beta2"):
        getattr(c, name)[...] = rng.normal(0.0, 0.5, getattr(c, name).shape)


def _reference(sim, k: int):
    from fptfc_mj.controllers.base import Reference

    return Reference(leader=sim.leader_ref[k], offset=np.array(sim.offsets(k)[:, sim.fi]),
                     rho=sim.rho[k][:, None, None], rho_dot=sim.rho_dot[k][:, None, None])


def test_the_prediction_kernel_equals_the_numpy_prediction_on_random_states():
    """fptfc_predict's command kernel (the received broadcasts carried forward over the
    20 ms latency, then the paper's command) against :meth:`PredictedBroadcast.command` on
    random estimates, weights, readings and received states: mu bit for bit, and the
    bus's received states untouched."""
    sc = scenario("omni3_realistic", "horizon=0.5", "controller.kind=fptfc_predict")
    sim = Simulation(sc, batch=2)
    c, bus, fi = sim.controller, sim.bus, sim.fi
    assert c.delay == 0.02 and sim.channel_chain
    rng = np.random.default_rng(5)
    for k in (0, 7, 31):
        _randomize_controller(c, rng)
        for field in ("w", "recv0", "recv1"):
            getattr(bus, field)[...] = rng.normal(0.0, 1.0, getattr(bus, field).shape)
        received = (bus.recv0.copy(), bus.recv1.copy())
        c.observe(bus.w[:, fi].copy())
        mu = c.command(_reference(sim, k), received)
        assert run_kernels(c.kernel("command", context(sim, k)), k, bus) == [GO]
        assert np.array_equal(bus.u_cmd[:, fi], mu), k
        assert np.array_equal(bus.recv0, received[0]) and np.array_equal(bus.recv1, received[1])
        assert not np.array_equal(mu, sim.controller.command(_reference(sim, k), None))


@pytest.mark.parametrize("kind, channel", [("fptfc_odometry", False),
                                           ("fptfc_odometry_predict", True)])
def test_the_odometry_kernels_equal_the_observer_methods_on_random_states(kind, channel):
    """The odometry observer's kernels (with the broadcast where a channel delivers it,
    else with the command; the advance after the paper's) against observe, command and
    advance of a second controller, 12 steps from random estimates and weights, random
    true velocities, inputs and readings: the estimates, the odometry state and mu bit
    for bit; a step's kernels run twice give the same values (idempotent in k)."""
    name = "omni3_realistic" if channel else "paper_omni3"
    sc = scenario(name, "horizon=0.5", f"controller.kind={kind}")
    ks, ns = (Simulation(sc, batch=2) for _ in range(2))
    kc, nc = ks.controller, ns.controller
    fi = ks.fi
    rng = np.random.default_rng(6)
    estimates = rng.normal(0.0, 0.5, (2, *kc.s0_hat.shape))
    weights = rng.normal(0.0, 0.5, (2, *kc.beta1.shape))
    for c in (kc, nc):
        c.s0_hat[...], c.s1_hat[...] = estimates
        c.beta1[...], c.beta2[...] = weights
    for k in range(12):
        fields = {f: rng.normal(0.0, 1.0, getattr(ks.bus, f).shape)
                  for f in ("w", "s0", "s1", "recv0", "recv1", "u_obs")}
        for sim in (ks, ns):
            for f, value in fields.items():
                getattr(sim.bus, f)[...] = value
        ctx = context(ks, k)
        nc.observe(ns.bus.w[:, fi].copy(), true_state=(ns.bus.s0[:, fi].copy(),
                                                       ns.bus.s1[:, fi].copy()))
        if channel:
            for _ in range(2):   # twice: the same values (idempotent in k)
                assert run_kernels(kc.kernel("broadcast", ctx), k, ks.bus) == [GO]
                assert np.array_equal(ks.bus.recv1, nc.s1_hat)   # the corrected estimate
            ks.bus.recv0[...], ks.bus.recv1[...] = fields["recv0"], fields["recv1"]
        for _ in range(2):
            assert set(run_kernels(kc.kernel("command", ctx), k, ks.bus)) == {GO}
            mu = ks.bus.u_cmd[:, fi].copy()
            for name_ in ("s1_hat", "v_now"):
                assert np.array_equal(getattr(kc, name_), getattr(nc, name_)), (k, name_)
        want = nc.command(_reference(ns, k), (fields["recv0"], fields["recv1"])
                          if channel else None)
        assert np.array_equal(mu, want), k
        assert run_kernels(kc.kernel("advance", ctx), k, ks.bus) == [GO, GO]
        nc.advance(fields["u_obs"], ns.dt)
        for name_ in ("s0_hat", "s1_hat", "beta1", "beta2", "v_prev", "u_prev", "s1_free",
                      "steps"):
            assert np.array_equal(getattr(kc, name_), getattr(nc, name_)), (k, name_)
    assert int(kc.steps[0]) == 12
