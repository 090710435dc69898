"""The MuJoCo plant against the paper's ODE (4.1)."""

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fptfc_mj import mjsetup as mj_warnings
from fptfc_mj.method.dynamics import coefficients, euler_step, follower_rhs
from fptfc_mj.sim.core import Simulation
from fptfc_mj.sim.model import build_scene
from fptfc_mj.sim.plant import MujocoPlant
from tests.conftest import paper_with


def _open_loop(sc, u_of_t, horizon):
    """MuJoCo plant with input u(t_k) held over each step; returns positions at horizon."""
    scene = build_scene(sc)
    fol = scene.roles == 1
    c1, c2 = coefficients(sc.nonlinearity.r1), coefficients(sc.nonlinearity.r2)
    plant = MujocoPlant([sc], scene)
    plant.reset()
    dt = sc.physics.timestep
    for k in range(int(round(horizon / dt))):
        plant.sense()
        plant.actuate(np.broadcast_to(u_of_t(k * dt), (1, len(fol), 2)).copy())
        assert plant.step() == [[]]
    s0, s1 = plant.state()
    return s0[0, fol], s1[0, fol], c1, c2, np.array(sc.robots.initial_position)[fol]


def _reference(x0, c1, c2, u_of_t, horizon):
    def rhs(t, y):
        s0, s1 = y[: y.size // 2], y[y.size // 2:]
        d0, d1 = follower_rhs(s0, s1, u_of_t(t), c1, c2)
        return np.concatenate([d0, d1])

    y0 = np.concatenate([x0.ravel(), np.zeros(x0.size)])
    sol = solve_ivp(rhs, (0, horizon), y0, method="DOP853", rtol=1e-12, atol=1e-12)
    y = sol.y[:, -1]
    return y[: x0.size].reshape(x0.shape), y[x0.size:].reshape(x0.shape)


@pytest.mark.parametrize("u_of_t", [lambda t: 0.0 * t, lambda t: 2.0 * np.sin(3.0 * t)],
                         ids=["zero-input", "sinusoid-input"])
def test_open_loop_fidelity_first_order(u_of_t):
    errors = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        sc = paper_with(f"physics.timestep={dt}", "physics.servo_gain=1.0e5")
        s0, s1, c1, c2, x0 = _open_loop(sc, u_of_t, 1.0)
        r0, r1 = _reference(x0, c1, c2, u_of_t, 1.0)
        errors.append(np.abs(s0 - r0).max())
        assert np.abs(s1 - r1).max() < 5e-3
    assert errors[0] < 5e-3
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.6) & (ratios < 2.4)), (errors, ratios)


def test_replay_of_logged_input_reproduces_positions():
    """u_applied pushed through (4.1) from the logged state: one step and 1 s windows."""
    sc = paper_with("horizon=1.0")
    loop = Simulation(sc)
    a = loop.run().arrays
    fi = a["roles"] == 1
    c1, c2 = coefficients(sc.nonlinearity.r1), coefficients(sc.nonlinearity.r2)
    dt = sc.physics.timestep
    pos, vel, u = a["pos"][:, fi], a["s1"][:, fi], a["u_applied"][:, fi]
    p1, _ = euler_step(pos[:-1], vel[:-1], u[:-1], dt, c1, c2)
    one_step = np.abs(p1 - pos[1:]).max()
    assert one_step <= 1e-3
    s0, s1 = pos[0], vel[0]
    for k in range(len(u) - 1):
        s0, s1 = euler_step(s0, s1, u[k], dt, c1, c2)
    assert np.abs(s0 - pos[-1]).max() <= 5e-2


def test_assets_step_one_second_of_random_ctrl_without_warnings(paper):
    scene = build_scene(paper)
    data = mujoco.MjData(scene.model)
    rng = np.random.default_rng(0)
    mj_warnings.pop()
    for _ in range(1000):
        data.ctrl[:] = rng.uniform(-5, 5, size=scene.model.nu)
        mujoco.mj_step(scene.model, data)
    assert mj_warnings.pop() == []
    assert all(w.number == 0 for w in data.warning)
    assert np.isfinite(data.qpos).all()


def test_model_xml_reloads_to_the_same_model(tmp_path, paper):
    scene = build_scene(paper)
    path = tmp_path / "model.xml"
    path.write_text(scene.xml)
    m = mujoco.MjModel.from_xml_path(str(path))
    assert (m.nu, m.na, m.nq, m.nsensor) == (scene.model.nu, scene.model.na, scene.model.nq,
                                            scene.model.nsensor)
    np.testing.assert_array_equal(m.key_qpos, scene.model.key_qpos)


def test_step_split_matches_mj_step(paper):
    """Sensing between mj_step1 and mj_step2 changes nothing against a plain mj_step."""
    scene = build_scene(paper)
    d1, d2 = mujoco.MjData(scene.model), mujoco.MjData(scene.model)
    for d in (d1, d2):
        mujoco.mj_resetDataKeyframe(scene.model, d, 0)
    rng = np.random.default_rng(1)
    for _ in range(200):
        ctrl = rng.uniform(-3, 3, scene.model.nu)
        d1.ctrl[:] = ctrl
        mujoco.mj_step(scene.model, d1)
        mujoco.mj_step1(scene.model, d2)
        d2.ctrl[:] = ctrl
        mujoco.mj_step2(scene.model, d2)
    np.testing.assert_array_equal(d1.qpos, d2.qpos)
    np.testing.assert_array_equal(d1.act, d2.act)


@pytest.mark.parametrize(("index", "regular"), [
    ([[0, 1], [2, 3], [4, 5]], True), ([[1, 3], [5, 7]], True), ([[7, 8]], True),
    ([[0, 1], [3, 4]], False), ([[2, 0], [4, 6]], False), ([[3, 3], [3, 3]], False)])
def test_state_addresses_read_as_slices_where_regular(index, regular):
    """plant._as_slice: the same entries, in the same order, as the indexed read."""
    from fptfc_mj.sim.plant import _as_slice

    index = np.array(index)
    data = np.arange(3 * 12.0).reshape(3, 12)
    got = _as_slice(index)
    assert isinstance(got, slice) == regular
    np.testing.assert_array_equal(data[:, got].reshape(3, *index.shape), data[:, index])


def test_state_reads_the_joints_and_activations(paper):
    """plant.state against the model's own addresses, read one robot at a time."""
    scene = build_scene(paper)
    plant = MujocoPlant([paper], scene)
    plant.reset()
    plant.actuate(np.random.default_rng(0).uniform(-1, 1, (1, len(scene.names), 2)))
    plant.step(5)
    s0, s1 = plant.state()
    m, d = scene.model, plant.data
    for r, name in enumerate(scene.names):
        for a, axis in enumerate("xy"):
            assert s0[0, r, a] == d.qpos[m.jnt_qposadr[m.joint(f"{name}/{axis}").id]]
            act = [d.act[m.actuator_actadr[m.actuator(f"{name}/{kind}_{axis}").id]]
                   for kind in ("cmd", "bias2")]
            assert s1[0, r, a] == act[0] + act[1]
