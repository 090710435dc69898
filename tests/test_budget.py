"""The actuation budget of `fptfc-mj check` against hand computations and the MuJoCo robot."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fptfc_mj import cli, paths
from fptfc_mj.scenario import load
from fptfc_mj.studies import budget
from tests.conftest import paper_with

# One follower (robot 2) pinned to a leader (robot 1) that sweeps x = 2 sin(t); no drifts,
# no formation offset, the paper's gains; the leader starts 0.1 m off its reference.
ONE = ("robots.initial_position=[[0.1, 0.0], [0.7, -0.4]]", "robots.leaders=[1]",
       "graph.adjacency=[[0.0]]", "nonlinearity.r1={}", "nonlinearity.r2={}", "attacks=[]",
       'formation.offset=["0", "0"]', 'formation.velocity=["0", "0"]',
       'formation.acceleration=["0", "0"]', 'leader.position=["2*sin(t)", "0"]',
       'leader.velocity=["2*cos(t)", "0"]', 'leader.acceleration=["-2*sin(t)", "0"]',
       "horizon=4.0")


def test_law_at_t0_by_hand():
    """(4.29) at t = 0 for one pinned follower (F = 1) whose estimates start at 0:
    E0 = w(0), e0 = 0 - 0, e1 = 0 - 2, sigma = gamma e0 + e1, K = (1 + theta0) /
    (T_phi (theta0 + theta_T)) for the Sec. 5 form (rho_dot(0) = -(1 + theta0) / T_phi)."""
    sc = paper_with(*ONE)
    gamma, y1, y2, varrho, theta0, theta_T, T = 5.0, 1.0, 50.0, 1.5, 8.0, 1.0, 2.0
    w = np.array([0.7, -0.4])
    sigma = np.array([gamma * 0.0 - 2.0, 0.0])             # e1 = s1_hat - s01 = 0 - 2 cos 0
    rho = theta0 + theta_T
    K = (1 + theta0) / (T * rho)
    eps = np.log((1 + sigma / rho) / (1 - sigma / rho))
    e1 = np.array([-2.0, 0.0])
    mu = 0.0 - (K * sigma + gamma * e1 + varrho * eps) - (gamma * y1 + y2) * w
    got, terms = budget.initial_law(sc)
    np.testing.assert_allclose(got[0], mu, rtol=1e-12)
    np.testing.assert_allclose(terms["innovation"][0], -(gamma * y1 + y2) * w, rtol=1e-12)
    np.testing.assert_allclose(terms["feedback"][0], -(K * sigma + gamma * e1 + varrho * eps),
                               rtol=1e-12, atol=1e-12)


def test_slide_budget_against_its_actuator_limits_by_hand():
    """Feed-forward |a| = 2 m/s^2 (2 sin t), speed 2 m/s; the leader's tracking at t = 0:
    kp (0 - 0.1) = -40 m/s^2 (it starts at its reference velocity, a_ref(0) = 0); the limits
    are realism.actuator_limits'."""
    sc = paper_with(*ONE, "realism.actuator_limits={acceleration: 7.5, speed: 4.5, force: 6.0}")
    b = budget.analyse(sc)
    uses = {(u.demand, u.limit): u for u in b.uses}
    mu, _ = budget.initial_law(sc)
    law = uses[("law (4.29) at t = 0", "acceleration limit")]
    assert law.value == pytest.approx(np.abs(mu).max()) and law.use == pytest.approx(
        np.abs(mu).max() / 7.5)
    ref = uses[("reference and formation", "acceleration limit")]
    assert ref.value == pytest.approx(2.0, rel=1e-4) and not ref.over   # sampled grid
    speed = uses[("reference and formation", "speed limit")]
    assert speed.value == pytest.approx(2.0) and speed.use == pytest.approx(2.0 / 4.5)
    force = uses[("reference and formation", "force limit")]
    assert force.value == pytest.approx(1.0 * 2.0, rel=1e-4)               # m a, 1 kg
    lead = uses[("leaders' tracking at t = 0", "acceleration limit")]
    assert lead.value == pytest.approx(400.0 * 0.1) and lead.over
    assert not b.within
    text = " ".join(b.warnings())
    assert "leaders' tracking at t = 0 is beyond the robot's acceleration limit: 40 m/s^2" \
        in text and "5.33x the 7.5 m/s^2" in text


def test_the_paper_plant_has_no_limits():
    b = budget.analyse(paper_with(*ONE))
    assert b.within and not b.uses and "delivers any mu" in b.limits[0]


def test_slide_drifts_load_the_acceleration_channel():
    """With r2 = -s0 and r1 = 0 (4.1), holding s0 = 2 sin t needs mu = a - r2 =
    -2 sin t + 2 sin t = 0 from the channel; a constant r1 = c shifts the setpoint to
    s1 = ds0/dt - c (speed 2 + c)."""
    sc = paper_with(*ONE, "nonlinearity.r2={pos: -1.0}", "nonlinearity.r1={cos_vel: 0.0}",
                    "realism.actuator_limits={acceleration: 7.5, speed: 4.5, force: 6.0}")
    d = budget.demands(sc)[0]
    follower = np.arange(d.accel.shape[0]) % 2 == 1
    np.testing.assert_allclose(d.accel[follower], 0.0, atol=1e-9)
    sc = paper_with(*ONE, "nonlinearity.r1={pos: 0.0, cos_pos: 0.0, sin_vel: 0.0}",
                    "nonlinearity.r2={}",
                    "realism.actuator_limits={acceleration: 7.5, speed: 4.5, force: 6.0}")
    assert budget.demands(sc)[0].setpoint is not None


def test_omni3_traction_by_hand():
    """Three wheels 120 degrees apart, each carrying m g / 3, heading held: along x one wheel
    takes 2/3 of the force at zero moment, so a = mu g / 2; along y two wheels share it at
    cos 30 degrees, a = mu g / sqrt(3) (docs/robots.md)."""
    sc = load(paths.SCENARIOS / "paper_omni3.yaml", [])
    bot = budget.wheeled_robot(sc)
    g = bot.loads.sum() / bot.mass
    np.testing.assert_allclose(bot.loads, bot.mass * 9.81 / 3, rtol=1e-3)
    worst, best, _ = bot.accel_range()
    assert worst == pytest.approx(0.8 * g / 2, rel=1e-6)
    assert best == pytest.approx(0.8 * g / math.sqrt(3), rel=1e-6)
    assert bot.top_speed == pytest.approx(230.4 * 0.019)


def test_motor_torque_by_hand_and_the_back_emf():
    """Along x at rest the loaded wheel needs R (2/3) m a + I_w a / R + tau_f <= 0.118 N m;
    at the top speed no torque is left."""
    sc = load(paths.SCENARIOS / "paper_omni3.yaml", [])
    bot = budget.wheeled_robot(sc)
    R, m = bot.wheel_radius, bot.mass
    a_max = (0.118 - bot.friction) / (R * 2 / 3 * m + bot.wheel_inertia / R)
    a = np.array([[a_max, 0.0], [0.99 * a_max, 0.0]])
    f, _, speed, acc = bot.wheel_forces(a, np.zeros((2, 2)), np.zeros(2))
    use = bot.motor_use(f, speed, acc)
    assert use[0] == pytest.approx(1.0, rel=1e-9) and use[1] < 1.0
    fast = np.array([[bot.top_speed * 1.01, 0.0]])
    f, _, speed, acc = bot.wheel_forces(np.array([[0.1, 0.0]]), fast, np.zeros(1))
    assert np.isinf(bot.motor_use(f, speed, acc)[0])


def test_a_speed_where_friction_takes_the_whole_torque_is_said_so():
    """Just under the top speed the back-EMF leaves less torque than the gearbox friction:
    the motors give no acceleration there, and the warning said "33.4x the 0 m/s^2 it
    allows there"."""
    sc = load(paths.SCENARIOS / "paper_omni3.yaml", [])
    bot = budget.wheeled_robot(sc)
    v = np.array([0.999 * bot.top_speed, 0.0])
    assert bot.motor_limit(np.array([1.0, 0.0]), v, 0.0) == 0.0
    u = budget.Use("reference and formation", "motor torque", 33.4, 45.9, 0.0, "m/s^2",
                   "robot 8, t = 0.414 s, along (1.00, 0.00)")
    assert budget._beyond(u) == (
        "motor torque: 45.9 m/s^2 at robot 8, t = 0.414 s, along (1.00, 0.00) needs 33.4x "
        "the torque the motors have there, where they give no acceleration along it at all "
        "(at that wheel speed the motors' torque, the stall torque less the back-EMF and at "
        "most the current limit, is less than the gearbox friction takes)")


def test_friction_above_the_stall_torque_is_no_acceleration_from_rest():
    """Gearbox friction above the stall torque: at rest (no back-EMF) the motors give no
    acceleration either, and the warning said that the back-EMF took the torque."""
    sc = load(paths.SCENARIOS / "paper_omni3.yaml", [])
    bot = budget.wheeled_robot(sc)
    bot = dataclasses.replace(bot, friction=1.5 * bot.stall_torque)
    assert bot.motor_limit(np.array([1.0, 0.0]), np.zeros(2), 0.0) == 0.0
    u = budget.Use("law (4.29) at t = 0", "motor torque", 2.0, 178.0, 0.0, "m/s^2",
                   "robot 6, along (0.96, -0.29)")
    assert "back-EMF leaves" not in budget._beyond(u)
    assert "the stall torque less the back-EMF and at most the current limit, is less than " \
        "the gearbox friction takes" in budget._beyond(u)


@pytest.mark.parametrize("direction", [(1.0, 0.0), (0.0, 1.0)])
def test_inside_the_budget_the_mujoco_robot_delivers_the_command(direction):
    """A second path: one omni3 commanded 0.9 x the budget's worst-direction traction limit
    accelerates at the command (0.3 s of the MuJoCo plant, slope over the last 0.2 s)."""
    from fptfc_mj.sim.wheeled.plant import WheeledPlant

    sc = load(paths.SCENARIOS / "paper_omni3.yaml",
              ["robots.initial_position=[[0.0, 0.0], [0.0, 1.0]]", "robots.leaders=[1]",
               "graph.adjacency=[[0.0]]", "realism.collisions=null",
               "robots.omni3.loop.drifts=none", "attacks=[]"])
    u = 0.9 * budget.wheeled_robot(sc).accel_range()[0] * np.array(direction)
    plant = WheeledPlant([sc])
    plant.reset()
    plant.actuate(np.array([[u, u]]))
    v = []
    for _ in range(300):
        plant.sense()
        plant.step(1)
        v.append(plant.velocity()[0, 0])
    slope = (v[-1] - v[100]) / (199 * plant.timestep)
    np.testing.assert_allclose(slope, u, rtol=0, atol=0.03 * np.linalg.norm(u))


def test_diffdrive_heading_lags_the_circle_by_the_offset():
    """On a circle of radius 2 m at 1 m/s the offset point leads the axle: the heading
    settles at the tangent minus arcsin(d / radius) (d psi/dt = h_perp . pdot / d)."""
    sc = load(paths.SCENARIOS / "paper_diffdrive.yaml",
              ['leader.position=["2*sin(0.5*t)", "2*(1 - cos(0.5*t))"]',
               'leader.velocity=["cos(0.5*t)", "sin(0.5*t)"]',
               'leader.acceleration=["-0.5*sin(0.5*t)", "0.5*cos(0.5*t)"]',
               'formation.offset=["0", "0"]', 'formation.velocity=["0", "0"]',
               'formation.acceleration=["0", "0"]', "horizon=3.0"])
    t = np.linspace(0.0, 3.0, 31)
    psi = budget.path_heading(sc, t, np.zeros(9))
    tangent = 0.5 * t
    np.testing.assert_allclose(psi[-5:, 0], tangent[-5:] - np.arcsin(0.05 / 2.0), atol=1e-4)


def test_check_warns_on_the_paper_omni3_budget_and_strict_fails(capsys):
    assert cli.main(["check", str(paths.SCENARIOS / "paper_omni3.yaml")]) == 0
    out = capsys.readouterr().out
    assert "actuation budget (what the scenario asks of the robots' drive" in out
    assert "warning: actuation budget: the reference and formation is beyond the robot's " \
           "traction: " in out and "top speed: 4.6 m/s" in out
    assert "law (4.29) at t = 0: acceleration up to 157 m/s^2" in out
    assert cli.main(["check", "--strict", str(paths.SCENARIOS / "paper_omni3.yaml")]) == 3
    capsys.readouterr()
    assert cli.main(["check", "--strict", str(paths.SCENARIOS / "paper.yaml")]) == 0
    assert "actuation budget" in capsys.readouterr().out


@pytest.mark.parametrize("kind", ["omni3", "diffdrive"])
def test_no_traction_is_said_so_not_a_denormal(kind, capsys):
    """robots.<kind>.traction = 0 (valid: >= 0): the wheels have no grip. The limits read
    "traction 1.87e-300 to 2.17e-300 m/s^2" and each warning "3.39e+301x the 1.95e-300 m/s^2
    it allows there" (a 1e-300 stand-in for mu N = 0), at the first sample rather than the
    largest demand."""
    assert cli.main(["check", f"paper_{kind}", "--set", f"robots.{kind}.traction=0"]) == 0
    out = capsys.readouterr().out
    assert "e-300" not in out and "e+30" not in out
    assert f"{kind} limits: traction 0 to 0 m/s^2" in out
    assert "uses traction beyond (no grip)" in out
    assert ("law (4.29) at t = 0 is beyond the robot's traction: 178 m/s^2 at robot 6, along "
            "(0.96, -0.29), where the wheels have no grip (traction 0: the robot gives no "
            "acceleration at all)") in out
