"""The wheeled robots (fptfc_mj/sim/wheeled) against independent references: the omni
wheel Jacobian in closed form, the DC motor's torque-speed line, Coulomb coasting, the
double integrator the point-offset transform promises; divergence and collisions."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fptfc_mj import paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import from_dict
from fptfc_mj.scenario.load import read_yaml
from fptfc_mj.sim.wheeled import model as wmodel
from fptfc_mj.sim.wheeled.plant import WheeledPlant

PAPER = paths.SCENARIOS / "paper.yaml"


def scenario(kind: str, positions=((0.0, 0.0), (1.0, 0.0)), *overrides: str):
    """A two-robot (one leader, one follower) scenario on ``kind``, paper gains."""
    data = read_yaml(PAPER.read_text(), str(PAPER))
    data["robots"]["initial_position"] = [list(p) for p in positions]
    data["robots"]["leaders"] = [1]
    data["robots"]["radius"] = 0.07
    data["robots"]["model"] = kind
    data["graph"]["adjacency"] = [[0.0] * (len(positions) - 1)] * (len(positions) - 1)
    data["attacks"] = []
    data["formation"]["zero_offset"] = [1]
    return from_dict(data, list(overrides))


def plant(kind: str, *overrides: str, positions=((0.0, 0.0), (1.0, 0.0)), batch: int = 1):
    sc = scenario(kind, positions, *overrides)
    p = WheeledPlant([sc] * batch)
    p.reset()
    return p


def run(p: WheeledPlant, steps: int, u=None) -> list[list[str]]:
    warnings: list[list[str]] = []
    for _ in range(steps):
        p.sense()
        p.actuate(np.zeros((p.batch, p.R, 2)) if u is None else u)
        warnings = p.step(1)
        if any(warnings):
            break
    return warnings


def body_twist(p: WheeledPlant, b: int = 0) -> np.ndarray:
    """(R, 3) achieved body twist (vx, vy, omega) from the true joint velocities."""
    d = p.data[b]
    psi = d.qpos[p.q_yaw]
    v = d.qvel[p.v_xy]
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1],
                     d.qvel[p.v_yaw]], axis=1)


# --------------------------------------------------------------------------- kinematics


@pytest.mark.parametrize("twist", [(0.4, 0.0, 0.0), (0.0, -0.3, 0.0), (0.25, 0.25, 0.0),
                                   (0.0, 0.0, 2.0)])
def test_omni_twist_is_achieved_without_slip(twist):
    """Commanded body twist vs achieved on a flat floor: within 1 % of the command plus
    2 mm/s (2 mrad/s) after 0.4 s (the loop's time constant is 25 ms), and the wheels
    turn as the closed-form Jacobian R phidot_i = t_i . v + L omega says, within 1 mm/s."""
    p = plant("omni3", "robots.omni3.heading_gain=0.0", "robots.omni3.loop.drifts=none")
    cmd = np.array(twist)
    p.v_ref[0, :] = cmd[:2]               # heading starts at 0: body = world
    p.yaw_rate[0, :] = cmd[2]
    assert run(p, 400) == [[]]
    if cmd[2] == 0.0:
        achieved = body_twist(p)
    else:                                 # a pure rotation: compare yaw rate, no drift
        achieved = body_twist(p)
        assert np.abs(p.data[0].qvel[p.v_xy]).max() < 2e-3
    assert np.abs(achieved - cmd).max() <= 0.01 * np.abs(cmd).max() + 2e-3
    R, L = p.p.wheel_radius, p.p.wheel_distance
    theta = np.deg2rad([90.0, 210.0, 330.0])
    jac = np.stack([-np.sin(theta), np.cos(theta), np.full(3, L)], axis=1)  # (3, 3)
    d = p.data[0]
    for r in range(p.R):
        wheel = d.qvel[p.v_wheel[r]]
        assert np.abs(R * wheel - jac @ achieved[r]).max() < 1e-3


def test_point_offset_makes_a_double_integrator():
    """diffdrive: from rest, a constant command u moves the offset point as p0 + u t^2 / 2
    (the transform is exact while the motors do not saturate), within 5 mm over 0.5 s."""
    p = plant("diffdrive", "robots.diffdrive.loop.drifts=none")
    u = np.zeros((1, 2, 2))
    u[0, :] = (0.6, 0.4)
    p0 = p.state()[0].copy()
    assert run(p, 500, u) == [[]]
    t = 500 * p.timestep
    expected = p0 + 0.5 * u * t**2
    assert np.abs(p.state()[0] - expected).max() < 5e-3


# --------------------------------------------------------------------------- motors


@pytest.mark.parametrize("kind", ["omni3", "diffdrive"])
def test_motor_torque_follows_the_dc_motor_line(kind):
    """Actuator torque = stall (duty - speed / free_speed), clamped to the current limit,
    against the formula at duties and speeds on both sides of the free speed."""
    sc = scenario(kind)
    scene = wmodel.build(sc)
    m, d = scene.model, mujoco.MjData(scene.model)
    motor = wmodel.params(sc).motor
    act = m.actuator(f"{scene.names[0]}/motor_{'0' if kind == 'omni3' else 'left'}")
    dof = m.jnt_dofadr[act.trnid[0]]
    for duty in (1.0, 0.5, -0.7, 0.0):
        for speed in (0.0, 50.0, 115.2, 230.4, 300.0, -100.0, -400.0):
            mujoco.mj_resetData(m, d)
            d.ctrl[act.id] = duty
            d.qvel[dof] = speed
            mujoco.mj_forward(m, d)
            tau = 0.118 * (duty - speed / 230.4)
            tau = min(max(tau, -0.118), 0.118)
            assert d.actuator_force[act.id] == pytest.approx(tau, abs=1e-12)
    assert motor.stall_torque == 0.118 and motor.free_speed == 230.4


# --------------------------------------------------------------------------- coasting


@pytest.mark.parametrize("kind", ["omni3", "diffdrive"])
def test_coasting_robot_stops_as_coulomb_friction_predicts(kind):
    """Motors disconnected (the driver's coast mode), a robot rolling at v0 decelerates at
    the constant rate the gearboxes' Coulomb friction tau_f predicts: omni3 moving along y
    (wheels 1 and 2 roll at 0.866 v / R, wheel 0 slides on its rollers): force
    sqrt(3) tau_f / R on an effective mass m + 1.5 I_w / R^2; diffdrive straight: 2 tau_f / R
    on m + 2 I_w / R^2. While the speed falls from 0.8 to 0.2 v0 it is a straight line in
    time (residual < 0.5 % v0) whose slope is the prediction within 1 %; the robot is at rest
    (< 1 % v0) by 1.15 t_stop (MuJoCo's friction loss is a soft constraint: its last few
    mm/s take a little longer than ideal Coulomb friction)."""
    over = [f"robots.{kind}.loop.drifts=none"]
    if kind == "omni3":
        over.append("robots.omni3.roller_friction=0.0001")
    p = plant(kind, *over)
    p.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    v0 = 0.5
    direction = np.array([0.0, 1.0]) if kind == "omni3" else np.array([1.0, 0.0])
    p.set_velocity_state(np.array([1]), (v0 * direction)[None, None])
    g = p.geo
    tau_f = p.p.motor.friction
    R = g.wheel_radius
    if kind == "omni3":
        force, m_eff = math.sqrt(3) * tau_f / R, g.mass + 1.5 * g.wheel_inertia / R**2
    else:
        force, m_eff = 2 * tau_f / R, g.mass + 2 * g.wheel_inertia / R**2
    t_stop = v0 * m_eff / force
    speeds = []
    for _ in range(int(1.15 * t_stop / p.timestep)):
        p.sense()
        p.actuate(np.zeros((1, 2, 2)))
        assert p.step(1) == [[]]
        speeds.append(float(np.linalg.norm(p.state()[1][0, 1])))
    speeds = np.array(speeds)
    t = np.arange(1, len(speeds) + 1) * p.timestep
    mid = (speeds < 0.8 * v0) & (speeds > 0.2 * v0)
    slope, intercept = np.polyfit(t[mid], speeds[mid], 1)
    residual = np.abs(speeds[mid] - (slope * t[mid] + intercept)).max()
    assert -slope == pytest.approx(force / m_eff, rel=0.01)
    assert residual < 0.005 * v0
    assert speeds[-1] < 0.01 * v0


# --------------------------------------------------------------------------- failures


def test_nonfinite_command_is_a_warning_naming_robot_and_actuator():
    p = plant("omni3")
    u = np.zeros((1, 2, 2))
    u[0, 1, 0] = np.nan
    warnings = run(p, 3, u)
    assert warnings[0], "a NaN command must raise a warning"
    assert any("follower_2/" in w for w in warnings[0]), warnings


def test_blown_up_state_is_a_warning_naming_the_joint():
    p = plant("diffdrive")
    p.data[0].qvel[p.v_wheel[1, 0]] = 1e30
    warnings = run(p, 2)
    assert warnings[0]
    assert any("follower_2/" in w for w in warnings[0]), warnings


def test_batch_variant_equals_single_run():
    """A batch of two variants (different nonlinearities) steps each as a single run does."""
    a = scenario("omni3")
    b = scenario("omni3", ((0.0, 0.0), (1.0, 0.0)), "nonlinearity.r2.pos=-2.0")
    batch = WheeledPlant([a, b])
    single = WheeledPlant([b])
    for p in (batch, single):
        p.reset()
    u = np.zeros((2, 2, 2))
    u[:, 1] = (0.5, -0.2)
    for _ in range(50):
        batch.sense(), single.sense()
        batch.actuate(u), single.actuate(u[1:])
        batch.step(1), single.step(1)
    assert np.array_equal(batch.state()[0][1], single.state()[0][0])
    assert not np.array_equal(batch.state()[0][0], batch.state()[0][1])


@pytest.mark.parametrize("kind", ["omni3", "diffdrive"])
def test_colliding_robots_do_not_pass_through(kind):
    """Two robots driven at each other with realism.collisions stop at their bumpers:
    centres no closer than two radii minus 5 mm, no MuJoCo warning."""
    positions = ((0.0, 0.0), (0.3, 0.0))
    p = plant(kind, "realism.collisions={}", f"robots.{kind}.loop.drifts=none",
              positions=positions)
    centre = 0.0 if kind == "omni3" else -p.p.offset
    u = np.zeros((1, 2, 2))
    u[0, 0, 0], u[0, 1, 0] = 2.0, -2.0
    if kind == "diffdrive":        # face each other
        p.data[0].qpos[p.q_yaw[1]] = math.pi
        mujoco.mj_forward(p.model, p.data[0])
    closest = np.inf
    for _ in range(600):
        p.sense()
        p.actuate(u)
        assert p.step(1) == [[]]
        d = p.data[0]
        c = [d.qpos[p.q_xy[r]] + centre * np.array([math.cos(d.qpos[p.q_yaw[r]]),
                                                    math.sin(d.qpos[p.q_yaw[r]])])
             for r in range(2)]
        closest = min(closest, float(np.linalg.norm(c[0] - c[1])))
    assert closest >= 2 * 0.07 - 5e-3
    assert closest < 2 * 0.07 + 0.02, "they never met"


# --------------------------------------------------------------------------- scenario


def test_robots_model_is_checked():
    with pytest.raises(ScenarioError, match="robots.model"):
        scenario("tracked")
    with pytest.raises(ScenarioError, match="realism.floor"):
        scenario("omni3", ((0.0, 0.0), (1.0, 0.0)), "realism.floor={}")
    with pytest.raises(ScenarioError, match="realism.actuator_limits.speed"):
        scenario("diffdrive", ((0.0, 0.0), (1.0, 0.0)), "realism.actuator_limits={}")
    sc = scenario("diffdrive", ((0.0, 0.0), (1.0, 0.0)), "robots.diffdrive.mass=0.2")
    with pytest.raises(ScenarioError, match="robots.diffdrive.mass"):
        wmodel.build(sc)


def test_model_xml_reloads_to_the_same_initial_state():
    for kind in ("omni3", "diffdrive"):
        scene = wmodel.build(scenario(kind))
        again = mujoco.MjModel.from_xml_string(scene.xml)
        assert np.array_equal(again.key_qpos, scene.model.key_qpos)


def test_chase_camera_needs_a_wheeled_robot():
    with pytest.raises(ScenarioError, match="video.camera"):
        scenario("slide", ((0.0, 0.0), (1.0, 0.0)), "video.camera=chase")
    assert scenario("omni3", ((0.0, 0.0), (1.0, 0.0)), "video.camera=chase").video.camera == "chase"


def test_the_model_table_of_docs_robots_md_is_the_compiled_model():
    """docs/robots.md's inertias, top speeds and traction range are what the MuJoCo models
    give (the omni3 wheel's read 9.6e-6 kg m^2; the model has 9.37e-6)."""
    import fptfc_mj
    from fptfc_mj.studies import budget

    text = (paths.ROOT / "docs" / "robots.md").read_text()
    omni = budget.wheeled_robot(fptfc_mj.load_scenario("paper_omni3"))
    diff = budget.wheeled_robot(fptfc_mj.load_scenario("paper_diffdrive"))
    wheels = (f"| wheel inertia with armature | {omni.wheel_inertia * 1e6:.1f}×10⁻⁶ kg m² | "
              f"{diff.wheel_inertia * 1e5:.1f}×10⁻⁵ kg m² | MuJoCo |")
    assert wheels in text
    yaw = f"| yaw inertia | {omni.yaw_inertia_axle * 1e3:.2f}×10⁻³ kg m² (about the centre) | "
    assert yaw in text
    assert f"| top speed (rim at ω0) | {omni.top_speed:.1f} m/s | {diff.top_speed:.1f} m/s |" \
        in text
