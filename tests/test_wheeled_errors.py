"""Wheeled robots' values MuJoCo cannot compile: a ScenarioError at the key that sets the
part (never MuJoCo's multi-line error), in ``check`` as in ``run`` (check builds the model
run builds), exit 2 with one line."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fptfc_mj
from fptfc_mj import cli
from fptfc_mj.errors import ScenarioError
from fptfc_mj.sim.wheeled import model

KEYS = {"omni3": ("wheel_radius", "wheel_mass", "wheel_distance", "mass"),
        "diffdrive": ("wheel_radius", "wheel_mass", "track", "offset", "mass")}


def _scenario(kind: str, key: str, value: float):
    return fptfc_mj.load_scenario(f"paper_{kind}", ["horizon=0.05",
                                                    f"robots.{kind}.{key}={value!r}"])


@pytest.mark.parametrize("kind", ["omni3", "diffdrive"])
@pytest.mark.parametrize("key, value", [("wheel_radius", 1e-9), ("wheel_mass", 1e-12)])
def test_a_massless_wheel_is_named_at_its_key(kind, key, value):
    with pytest.raises(ScenarioError) as err:
        model.build(_scenario(kind, key, value))
    assert err.value.path == f"robots.{kind}.{key}"
    assert "\n" not in str(err.value) and "MuJoCo cannot compile the robot" in str(err.value)


@settings(max_examples=12, deadline=None)
@given(kind=st.sampled_from(sorted(KEYS)), data=st.data(),
       exponent=st.floats(min_value=-14, max_value=8))
def test_any_size_builds_or_is_a_scenario_error(kind, data, exponent):
    key = data.draw(st.sampled_from(KEYS[kind]))
    try:
        sc = _scenario(kind, key, 10.0 ** exponent)
        model.build(sc)
    except ScenarioError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("robots.")


@pytest.mark.parametrize("command", ["check", "run"])
def test_check_and_run_both_exit_2_with_one_line(command, tmp_path, capsys):
    from fptfc_mj import cli

    args = [command, "paper_omni3", "--set", "robots.omni3.wheel_radius=1e-9"]
    if command == "run":
        args += ["--horizon", "0.05", "--no-video", "--out", str(tmp_path / "out")]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].endswith("(part 'leader_1/wheel_0', set by robots.omni3.wheel_radius, "
                            "robots.omni3.wheel_mass)")
    assert not any("Traceback" in line for line in err)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("scenario, plant, theirs", [
    ("paper_diffdrive", "omni3", "diffdrive"),       # it ran the diffdrive robot, recorded
    ("paper_omni3", "diffdrive", "omni3"),           # as the plant asked for
    ("paper", "omni3", "slide"),                     # "the plant plug-in 'omni3' failed"
])
def test_a_wheeled_plant_that_is_not_the_scenarios_robot_is_refused(tmp_path, capsys,
                                                                    scenario, plant, theirs):
    out = tmp_path / "run"
    assert cli.main(["run", scenario, "--horizon", "0.05", "--no-video", "--plant", plant,
                     "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"fptfc-mj: error: --plant: {plant!r} is a robot model and the scenario's is "
        f"{theirs!r} (robots.model); set robots.model={plant}, or give --plant mujoco for "
        "the scenario's own robots\n")
    assert not out.exists()


def test_a_video_of_a_wheeled_scenario_on_the_slide_robots_is_refused_before_any_work(
        tmp_path, capsys):
    """paper_omni3 films its chase camera, which the slide robots lack: the run simulated,
    then wrote no MP4 (exit 6); without the video, or with another camera, it runs."""
    out = tmp_path / "run"
    assert cli.main(["run", "paper_omni3", "--horizon", "0.05", "--plant", "slide", "--out",
                     str(out)]) == 2
    assert capsys.readouterr().err == (
        "fptfc-mj: error: --plant: 'slide' draws the slide robots, which carry no chase "
        "camera (video.camera: chase is the wheeled robots'); add --set video.camera=follow, "
        "or give --plant mujoco for the scenario's own robots\n")
    assert not out.exists()
    assert cli.main(["run", "paper_omni3", "--horizon", "0.05", "--plant", "slide",
                     "--no-video", "--no-figures", "--no-report", "--quiet", "--out",
                     str(out)]) == 0


@pytest.mark.parametrize("kind, key", [("omni3", "wheel_radius"), ("omni3", "wheel_distance"),
                                       ("diffdrive", "track"), ("diffdrive", "wheel_radius")])
def test_a_base_part_placed_far_off_is_named_at_the_key_that_placed_it(kind, key):
    """A wheel radius or wheel distance of 1e308 places the base's geoms so far off that its
    inertia is not finite: MuJoCo names the part 'base', which the error gave to
    robots.<kind>.mass, the one key the user had not changed."""
    with pytest.raises(ScenarioError) as err:
        model.build(_scenario(kind, key, 1e308))
    assert err.value.path == f"robots.{kind}.{key}"
    assert "part 'leader_1/base'" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("command", ["check", "run"])
@pytest.mark.parametrize("kind, key, value", [("diffdrive", "offset", 1e308),
                                              ("diffdrive", "offset", 1e10),
                                              ("omni3", "wheel_radius", 1e10)])
def test_a_robot_that_does_not_stand_on_its_wheels_is_refused(command, kind, key, value,
                                                              tmp_path, capsys):
    """An offset of 1e308 was an OverflowError traceback (exit 1); 1e10 (and a 1e10 m omni
    wheel) left the wheels carrying 0 N, so check printed 'traction 2.48e-300 to 2.04e-299
    m/s^2 ... 0% of the weight on the wheels' and run diverged at t = 0."""
    out = tmp_path / "out"
    args = [command, f"paper_{kind}", "--set", f"robots.{kind}.{key}={value!r}"]
    if command == "run":
        args += ["--horizon", "0.05", "--no-video", "--quiet", "--out", str(out)]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"fptfc-mj: error: robots.{kind}: the wheels carry 0% of the "
                          "robot's weight at rest")
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("kind", ["omni3", "diffdrive"])
def test_a_physics_step_the_floor_contact_cannot_take_is_refused(kind):
    """The wheels' floor pairs have a 4 ms time constant (solref); at a 2.5 ms or 4 ms step
    MuJoCo clamped it to 2 steps, a softer floor than the model's, and nothing said so."""
    model_step = model.FLOOR_SOLREF[0] / 2
    fine = ["horizon=0.2", "realism.collisions=null"]
    assert fptfc_mj.load_scenario(f"paper_{kind}", [*fine, f"physics.timestep={model_step!r}"])
    for step in (0.0025, 0.004):
        with pytest.raises(ScenarioError) as err:
            fptfc_mj.load_scenario(f"paper_{kind}", [*fine, f"physics.timestep={step!r}"])
        assert err.value.path == "physics.timestep"
        assert str(err.value) == (
            f"physics.timestep: expected at most 0.002 s on robots.model {kind}, got {step:g}: "
            "its floor contact's time constant of 0.004 s is below 2 physics steps (MuJoCo "
            "would clamp it, a softer floor than the model's)")


@pytest.mark.parametrize("key, value", [("offset", 1e308), ("offset", 1e10)])
def test_a_robot_that_does_not_stand_on_its_wheels_is_refused_through_the_api(key, value):
    """fptfc_mj.Simulation (no budget on that path): an offset of 1e308 raised an
    OverflowError in the firmware's constants, one of 1e10 ran and diverged at t = 0. The
    model's build refuses the robot, as check and run do."""
    sc = fptfc_mj.load_scenario("paper_diffdrive", ["horizon=0.05",
                                                    f"robots.diffdrive.{key}={value!r}"])
    with pytest.raises(ScenarioError) as err:
        fptfc_mj.Simulation(sc)
    assert err.value.path == "robots.diffdrive"
    assert str(err.value).startswith("robots.diffdrive: the wheels carry 0% of the robot's "
                                     "weight at rest")
