"""The ODE plant: one interface with the MuJoCo plant, exact replay of (4.1)/(4.2)."""

import json

import numpy as np
import pytest

from fptfc_mj.cli import main as cli_main
from fptfc_mj.errors import ScenarioError
from fptfc_mj.method import observer
from fptfc_mj.method.dynamics import coefficients, euler_step
from fptfc_mj.sim.core import Simulation
from fptfc_mj.sim.ode_plant import OdePlant
from fptfc_mj.sim.plant import MujocoPlant
from tests.conftest import PAPER, paper_with

METHODS = ("reset", "sense", "state", "velocity", "actuate", "step", "set_velocity_state",
           "timestep")


def test_both_plants_have_the_same_methods():
    sc = paper_with("horizon=0.01")
    ode, mj = Simulation(sc, plant="ode").plant, Simulation(sc).plant
    assert isinstance(ode, OdePlant) and isinstance(mj, MujocoPlant)
    for name in METHODS:
        assert hasattr(ode, name) and hasattr(mj, name), name
    assert ode.timestep == mj.timestep
    ode.reset()
    mj.reset()
    np.testing.assert_array_equal(ode.sense(), mj.sense())


def _replay_error(arrays, sc, div: int) -> float:
    """Max |logged state(k+1) - div Euler steps of u_applied(k) from logged state(k)|."""
    roles = arrays["roles"]
    c1, c2 = coefficients(sc.nonlinearity.r1), coefficients(sc.nonlinearity.r2)
    zero = np.zeros(6)
    dt = sc.physics.timestep
    worst = 0.0
    for role, (a, b) in ((1, (c1, c2)), (0, (zero, zero))):
        sel = roles == role
        s0, s1 = arrays["pos"][:-1, sel], arrays["s1"][:-1, sel]
        u = arrays["u_applied"][:-1, sel]
        for _ in range(div):
            s0, s1 = euler_step(s0, s1, u, dt, a, b)
        worst = max(worst, np.abs(s0 - arrays["pos"][1:, sel]).max(),
                    np.abs(s1 - arrays["s1"][1:, sel]).max())
    return worst


@pytest.mark.parametrize("div", [1, 5])
def test_one_step_replay_error_is_round_off(div):
    """u_applied through method.dynamics.euler_step reproduces the ODE plant's next state;
    with a control divisor the input is held (ZOH) over the divisor's physics steps."""
    sc = paper_with("horizon=0.5", f"physics.control_divisor={div}")
    arrays = Simulation(sc, plant="ode").run().arrays
    scale = max(1.0, np.abs(arrays["s1"]).max())
    assert _replay_error(arrays, sc, div) <= 1e-12 * scale


def test_observer_integrates_over_the_control_period():
    """With control_divisor 5 the observer's first step is dt_control x (4.7)."""
    sc = paper_with("horizon=0.1", "physics.control_divisor=5")
    loop = Simulation(sc, plant="ode")
    assert loop.dt == pytest.approx(5 * sc.physics.timestep)
    a = loop.run().arrays
    fi = a["roles"] == 1
    d0, d1 = observer.observer_rhs(a["pos_hat"][0, fi], a["vel_hat"][0, fi], a["pos"][0, fi],
                                   a["u_applied"][0, fi], a["r_hat"][0, fi][..., 0],
                                   a["r_hat"][0, fi][..., 1], y1=sc.observer.y1,
                                   y2=sc.observer.y2)
    np.testing.assert_allclose(a["pos_hat"][1, fi], a["pos_hat"][0, fi] + loop.dt * d0,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(a["vel_hat"][1, fi], a["vel_hat"][0, fi] + loop.dt * d1,
                               rtol=0, atol=1e-12)


def test_ode_and_mujoco_plants_agree_in_closed_loop_at_short_horizon():
    sc = paper_with("horizon=0.3")
    a = Simulation(sc).run().arrays
    b = Simulation(sc, plant="ode").run().arrays
    assert np.abs(a["pos"] - b["pos"]).max() < 1e-3


def test_ode_plant_refuses_physical_effects():
    sc = paper_with("horizon=0.1", "realism.floor={}")
    with pytest.raises(ScenarioError, match="realism.floor"):
        Simulation(sc, plant="ode")
    sc = paper_with("horizon=0.1", "realism.actuator_limits={acceleration: 3.0, speed: null}")
    with pytest.raises(ScenarioError, match="actuator_limits.force"):
        Simulation(sc, plant="ode")
    # an acceleration limit alone is the loop's: both plants honour it
    sc = paper_with("horizon=0.1",
                    "realism.actuator_limits={acceleration: 3.0, speed: null, force: null}")
    a = Simulation(sc, plant="ode").run().arrays
    assert np.abs(a["u_applied"]).max() <= 3.0


def test_run_command_plant_ode_writes_plant_in_manifest(tmp_path, capsys):
    out = tmp_path / "ode"
    rc = cli_main(["run", str(PAPER), "--horizon", "0.2", "--no-video", "--no-figures",
                   "--no-report", "--quiet",
                   "--plant", "ode", "--out", str(out)])
    assert rc == 0
    assert json.loads((out / "manifest.json").read_text())["plant"] == "ode"
    assert (out / "trajectory.npz").is_file() and (out / "metrics.json").is_file()
    rc = cli_main(["run", str(PAPER), "--horizon", "0.1", "--no-video", "--quiet",
                   "--plant", "ode", "--set", "realism.collisions={}", "--set",
                   "robots.radius=0.07", "--out",
                   str(tmp_path / "bad")])
    assert rc == 2
    assert "realism.collisions" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_a_realism_key_the_ode_plant_cannot_realise_is_one_line_before_any_work(tmp_path,
                                                                                capsys):
    """Not quiet: the refusal came after the 'simulating ... into' line, two lines."""
    rc = cli_main(["run", str(PAPER), "--horizon", "0.1", "--no-video", "--plant", "ode",
                   "--set", "realism.floor={}", "--out", str(tmp_path / "bad")])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("fptfc-mj: error: realism.floor: ") and err.count("\n") == 1, err
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("plant", ["ode", "mujoco"])
def test_logged_velocity_is_the_rate_of_the_position(plant):
    """``vel`` is the robots' physical velocity: the rate of ``pos``. Explicit Euler (the
    ODE plant) moves pos by dt vel(k); MuJoCo's semi-implicit step by dt vel(k + 1). The
    velocity state ``s1`` differs from it by the drift r1 (4.1) on the followers."""
    sc = paper_with("horizon=0.3")
    a = Simulation(sc, plant=plant).run().arrays
    dt = sc.physics.timestep
    rate = np.diff(a["pos"], axis=0) / dt
    vel = a["vel"][:-1] if plant == "ode" else a["vel"][1:]
    np.testing.assert_allclose(rate, vel, rtol=0, atol=1e-10)   # round-off of pos / dt
    fi = a["roles"] == 1
    assert np.abs(a["vel"][:, fi] - a["s1"][:, fi]).max() > 0.1  # the drift r1 between them


@pytest.mark.parametrize("plant", ["ode", "slide"])
def test_a_wheeled_scenario_without_drifts_has_none_on_the_ideal_plants(plant):
    """``robots.<model>.loop.drifts: none`` takes r1, r2 out of the robots, and the metrics
    and checks evaluate none (metrics.plant_drifts). The ODE and slide plants stepped the
    scenario's nonlinearity all the same: a plant with r1 whose metrics said r1 = 0 and
    the NN's error zeta = 0. Now it runs as the scenario without a nonlinearity does."""
    from fptfc_mj.output.metrics import plant_drifts
    from fptfc_mj.scenario import load
    from fptfc_mj.scenario.derived import plant_drifts as derived_drifts

    base = ["horizon=0.05", "realism.collisions=null"]
    sc = load("paper_omni3", base + ["robots.omni3.loop.drifts=none"])
    assert all(not c.any() for c in plant_drifts(sc))
    assert plant_drifts is derived_drifts                       # one home
    a = Simulation(sc, plant=plant).run().arrays
    none = load("paper_omni3", base + ["nonlinearity={r1: {}, r2: {}}"])
    np.testing.assert_array_equal(a["pos"], Simulation(none, plant=plant).run().arrays["pos"])
    b = Simulation(load("paper_omni3", base), plant=plant).run().arrays   # forces: r1, r2
    assert np.abs(a["pos"] - b["pos"]).max() > 0.01
