"""Each realism effect does what it claims, at short horizons."""

import mujoco
import numpy as np
import pytest

from fptfc_mj.errors import ScenarioError
from fptfc_mj.sim import realism
from fptfc_mj.sim.core import Simulation
from fptfc_mj.sim.model import build_scene
from tests.conftest import paper_with

NO_LIMITS = "speed: null, force: null"


class Recorder:
    """A chain stage that keeps a copy of what passes through it."""

    def __init__(self):
        self.seen = []

    def apply(self, k, *values):
        self.seen.append(tuple(np.array(v) for v in values))
        return values[0] if len(values) == 1 else values


def _probe_plant(loop, fn):
    """Call ``fn(data)`` after every physics step of the MuJoCo plant of ``loop``."""
    plant, step = loop.plant, loop.plant.step

    def stepped(n=1):
        out = step(n)
        fn(plant.data)
        return out

    plant.step = stepped


def test_default_scene_has_no_realism_elements(paper):
    xml = build_scene(paper).xml
    for word in ("bumper", "actuatorfrcrange", "ctrlrange", "actrange", "ff_x", "yaw",
                 "priority"):
        assert word not in xml, word
    assert realism.sensor_chain([paper]) == [] and realism.channel_chain([paper]) == []


# ----------------------------------------------------------------- actuator limits


def test_acceleration_limit_bounds_u_applied():
    sc = paper_with("horizon=0.2", f"realism.actuator_limits={{acceleration: 5.0, {NO_LIMITS}}}")
    loop = Simulation(sc)
    a = loop.run().arrays
    assert np.abs(a["u_applied"]).max() <= 5.0
    assert np.abs(a["u_cmd"]).max() > 5.0                     # the limit was active
    np.testing.assert_array_equal(a["u_applied"], np.clip(a["u_cmd"] + a["attack"], -5, 5))
    m = loop.scene.model
    np.testing.assert_array_equal(m.actuator("follower_3/cmd_x").ctrlrange, [-5.0, 5.0])


def test_speed_and_force_limits_bound_the_drive():
    sc = paper_with("horizon=0.2",
                    "realism.actuator_limits={acceleration: null, speed: 2.0, force: 3.0}")
    loop = Simulation(sc, fused=False)   # the probe wraps the plant's Python step
    m = loop.scene.model
    cmd = [m.actuator(f"{n}/cmd_{ax}").actadr[0] for n in loop.scene.names for ax in "xy"]
    dofs = [m.joint(f"{n}/{ax}").dofadr[0] for n in loop.scene.names for ax in "xy"]
    peak = {"act": 0.0, "force": 0.0}

    def probe(d):
        peak["act"] = max(peak["act"], np.abs(d.act[cmd]).max())
        peak["force"] = max(peak["force"], np.abs(d.qfrc_actuator[dofs]).max())

    _probe_plant(loop, probe)
    loop.run()
    assert peak["act"] == pytest.approx(2.0)                  # reached and clamped
    assert peak["force"] == pytest.approx(3.0)


# ----------------------------------------------------------------- servo, mass, friction


def _robot_step_response(sc, *, setpoint=1.0, seconds=0.1):
    """Velocity of robot 1 after its velocity setpoint jumps to ``setpoint`` (no input)."""
    scene = build_scene(sc)
    m, d = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.act[m.actuator("leader_1/cmd_x").actadr[0]] = setpoint
    qv = m.joint("leader_1/x").dofadr[0]
    out = []
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
        out.append(d.qvel[qv])
    return np.array(out), m


def test_servo_bandwidth_sets_the_velocity_time_constant():
    sc = paper_with("realism.servo={bandwidth: 40.0}")
    v, m = _robot_step_response(sc)
    assert m.actuator("leader_1/cmd_x").gainprm[0] == pytest.approx(40.0 * sc.robots.mass)
    k = int(round((1 / 40.0) / m.opt.timestep)) - 1              # t = one time constant
    assert v[k] == pytest.approx(1 - np.exp(-1), abs=0.03)
    stiff, _ = _robot_step_response(paper_with())
    assert stiff[k] == pytest.approx(1.0, abs=1e-3)


def test_mass_mismatch_slows_the_servo_and_sets_the_plant():
    sc = paper_with("realism.servo={bandwidth: 40.0}", "realism.mismatch={mass: 2.0, "
                    "friction: null}")
    v, m = _robot_step_response(sc)
    assert m.body("leader_1/base").mass[0] == pytest.approx(2.0)
    assert m.actuator("leader_1/cmd_x").gainprm[0] == pytest.approx(40.0)   # assumed 1 kg
    k = int(round((2.0 / 40.0) / m.opt.timestep)) - 1            # true tau = m / kv
    assert v[k] == pytest.approx(1 - np.exp(-1), abs=0.03)


def test_floor_friction_decelerates_a_free_robot_by_mu_g():
    sc = paper_with("realism.floor={sliding_friction: 0.4, torsional_friction: 0.0}")
    v, w = _free_slide(sc, 1.0, 0.0)
    assert v == pytest.approx(1.0 - 0.4 * 9.81 * 0.1, rel=0.05)
    # torsional friction alone (no sliding friction): torque mu_t N against the spin,
    # I = m r^2 / 2 (the chassis)
    sc = paper_with("realism.floor={sliding_friction: 0.0, torsional_friction: 0.002}")
    v, w = _free_slide(sc, 0.0, 5.0)
    r = sc.robots.radius
    alpha = 0.002 * sc.robots.mass * 9.81 / (0.5 * sc.robots.mass * r**2)
    assert w == pytest.approx(5.0 - alpha * 0.1, rel=0.02)
    assert 5.0 - w > 0.5 * alpha * 0.1                          # it did decelerate


def _free_slide(sc, v0: float, w0: float):
    """Robot 1 with its drive off, on the floor: (x velocity, yaw rate) 0.1 s after being
    launched at ``v0`` m/s and ``w0`` rad/s."""
    scene = build_scene(sc)
    m, d = scene.model, mujoco.MjData(scene.model)
    m.actuator_gainprm[:, 0] = 0.0                             # drive off: a free body
    m.actuator_biasprm[:, :] = 0.0
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for _ in range(200):                                       # settle on the floor
        mujoco.mj_step(m, d)
    z = d.qpos[m.joint("leader_1/z").qposadr[0]]
    assert abs(z) < 1e-3                                       # rests at its half height
    qv = m.joint("leader_1/x").dofadr[0]
    yaw = m.joint("leader_1/yaw").dofadr[0]
    d.qvel[qv], d.qvel[yaw] = v0, w0
    for _ in range(int(round(0.1 / m.opt.timestep))):
        mujoco.mj_step(m, d)
    return d.qvel[qv], d.qvel[yaw]


def test_drive_compensates_the_friction_it_assumes():
    sc = paper_with("horizon=0.05", "realism.floor={sliding_friction: 0.2}",
                    "realism.mismatch={mass: 1.5, friction: 0.3}")
    loop = Simulation(sc)
    m = loop.scene.model
    assert loop.plant.friction_force == pytest.approx(0.2 * 1.0 * 9.81)   # assumed mu, m
    assert m.geom("floor").friction[0] == pytest.approx(0.3)             # true mu
    loop.run()
    ff = loop.plant.data.ctrl[[m.actuator(f"follower_3/ff_{a}").id for a in "xy"]]
    s0, s1 = loop.plant.state()
    assert np.all(np.abs(ff) <= 0.2 * 9.81 + 1e-12) and np.abs(ff).max() > 0.0


def test_mismatch_friction_needs_a_floor():
    with pytest.raises(ScenarioError, match="realism.mismatch.friction"):
        paper_with("realism.mismatch={mass: 1.2}")
    paper_with("realism.mismatch={mass: 1.2, friction: null}")


# ----------------------------------------------------------------- collisions


def _push(sc, seconds=0.5):
    """Robot 5 (x = 1.8) driven at a 1 m/s setpoint into robot 3 (x = 2.1), whose own servo
    holds it at rest; returns the separation of their centres over time (m) and robot 5's
    final servo force (N)."""
    scene = build_scene(sc)
    m, d = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.act[m.actuator("follower_5/cmd_x").actadr[0]] = 1.0
    x3, x5 = (m.joint(f"follower_{n}/x").qposadr[0] for n in (3, 5))
    dof5 = m.joint("follower_5/x").dofadr[0]
    out = []
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
        out.append(d.qpos[x3] - d.qpos[x5])
    return np.array(out), d.qfrc_actuator[dof5]


def test_collisions_keep_robots_apart():
    diameter = 2 * 0.07
    servo, radius = "realism.servo={bandwidth: 50.0}", "robots.radius=0.07"
    free, _ = _push(paper_with(servo, radius))
    assert free.min() < 0.0                                    # passed through
    hit, force = _push(paper_with(servo, radius, "realism.collisions={}"))
    assert diameter - 5e-3 < hit.min() < diameter              # touching, not passing
    assert force > 10.0                                        # pushing against it
    # the ideal plant's servo (kv = 1e5 N s/m) has no force bound: it pushes through
    stiff, _ = _push(paper_with(radius, "realism.collisions={}"))
    assert stiff.min() < diameter - 0.01 < hit.min()


def test_collisions_need_robots_apart_at_start_and_a_stable_timeconst():
    with pytest.raises(ScenarioError, match="robots.radius"):
        paper_with("realism.collisions={}")
    with pytest.raises(ScenarioError, match="realism.collisions.timeconst"):
        paper_with("robots.radius=0.07", "realism.collisions={timeconst: 0.001}")


# ----------------------------------------------------------------- sensor


def _sensed(*overrides):
    sc = paper_with("horizon=0.2", *overrides)
    loop = Simulation(sc)
    rec = Recorder()
    loop.sensor_chain.append(rec)
    a = loop.run().arrays
    return np.array([s[0][0] for s in rec.seen]), a


def test_sensor_noise_reproducible_from_seed_and_different_for_another():
    w1, a1 = _sensed("realism.sensor={noise_std: 0.01, bias: [0, 0]}")
    w2, a2 = _sensed("realism.sensor={noise_std: 0.01, bias: [0, 0]}")
    w3, _ = _sensed("realism.sensor={noise_std: 0.01, bias: [0, 0]}", "seed=1")
    np.testing.assert_array_equal(w1, w2)
    np.testing.assert_array_equal(a1["pos"], a2["pos"])
    assert np.abs(w1 - w3).max() > 1e-3
    err = w1 - a1["pos"]
    assert err.std() == pytest.approx(0.01, rel=0.05)
    assert abs(err.mean()) < 5e-4


def test_sensor_bias_shifts_every_reading_exactly():
    w, a = _sensed("realism.sensor={noise_std: 0.0, bias: [0.02, -0.03]}")
    np.testing.assert_allclose(w - a["pos"], np.broadcast_to([0.02, -0.03], w.shape),
                               rtol=0, atol=1e-12)


# ----------------------------------------------------------------- channel


def _channel(*overrides):
    sc = paper_with("horizon=0.1", *overrides)
    loop = Simulation(sc)
    before, after = Recorder(), Recorder()
    loop.channel_chain = [before, *loop.channel_chain, after]
    loop.run()
    return before.seen, after.seen, loop


@pytest.mark.parametrize("steps", [1, 3])
def test_delay_of_k_steps_delivers_the_broadcast_of_k_steps_earlier(steps):
    sent, got, loop = _channel(f"realism.delay={{latency: {steps * 0.001}}}")
    assert realism.delay_steps(loop.sc) == steps
    assert len(got) == len(sent) == loop.K
    for k in range(loop.K):
        for n in range(2):
            np.testing.assert_array_equal(got[k][n], sent[max(0, k - steps)][n])
    assert not np.array_equal(sent[steps][0], sent[0][0])   # states did change


def test_delay_must_be_whole_control_periods():
    with pytest.raises(ScenarioError, match="realism.delay.latency"):
        paper_with("realism.delay={latency: 0.0015}")


def test_packet_loss_holds_the_last_received_state():
    sent, got, loop = _channel("realism.packet_loss={probability: 0.3}")
    stage = loop.channel_chain[1]
    lost = 0
    for k in range(1, loop.K):
        now, prev, fresh = got[k][0], got[k - 1][0], sent[k][0]
        same_as_fresh = np.all(now == fresh, axis=-1)
        same_as_prev = np.all(now == prev, axis=-1)
        assert np.all(same_as_fresh | same_as_prev)
        lost += int((~same_as_fresh).sum())
    assert lost == stage.lost
    total = (loop.K - 1) * len(loop.fi)
    assert stage.lost / total == pytest.approx(0.3, abs=0.05)
    _, again, _ = _channel("realism.packet_loss={probability: 0.3}")
    for a, b in zip(got, again):
        np.testing.assert_array_equal(a[0], b[0])


# ----------------------------------------------------------------- all on


def test_all_effects_run_together():
    sc = paper_with("horizon=0.2", "physics.control_divisor=10", "robots.radius=0.07",
                    "realism.collisions={}",
                    "realism.floor={}", "realism.actuator_limits={}", "realism.servo={}",
                    "realism.sensor={}", "realism.delay={}", "realism.packet_loss={}",
                    "realism.mismatch={}")
    result = Simulation(sc).run()
    assert result.complete, result.error
    assert np.abs(result.arrays["u_applied"]).max() <= 7.5
