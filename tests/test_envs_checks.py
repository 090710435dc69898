"""The environments' promises at their edges: every action checked (property tests over
shapes, NaN and infinities: the error names the argument, nothing is stepped), clipping to
the bounds as documented, steps before reset and after the end, ``num_envs``, normalised
actions, finite bounds (no checker warns about infinite ones), PettingZoo's state, and
rendering (frames from the video painter, RecordVideo's MP4)."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import fptfc_mj.envs as envs
from fptfc_mj.envs import spaces as sp
from tests.test_viewer import xvfb  # noqa: F401,F811  (the X server fixture)

PAPER = "scenarios/paper.yaml"
SHORT = ["horizon=0.03", "attacks[0].start=0.0", "attacks[0].stop=0.02"]
"""30 control steps, the paper's attack on follower_4 and follower_7 over 20 of them."""
C = 4
"""Channels of the paper's attack: follower_4 and follower_7, x and y."""
BOUND = 0.5
"""The paper's attack amplitude, m/s^2: the channels' bound."""


@pytest.fixture(scope="module")
def env():
    e = envs.AttackerEnv(PAPER, overrides=SHORT)
    e.reset(seed=0)
    return e


@pytest.fixture(scope="module")
def formation():
    e = envs.FormationEnv(PAPER, overrides=SHORT)
    e.reset(seed=0)
    return e


numbers = st.floats(allow_nan=True, allow_infinity=True, width=64)


# ----------------------------------------------------------------------------- actions
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(a=hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=5),
                    elements=st.floats(-10, 10)))
def test_a_wrong_shape_is_refused_naming_action(env, a):
    k = env.simulation.k
    if a.shape == (C,):
        return
    with pytest.raises(ValueError, match=r"^action: expected shape \(4,\)"):
        env.step(a)
    assert env.simulation.k == k                               # nothing stepped


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(a=hnp.arrays(np.float64, (C,), elements=numbers))
def test_actions_are_clipped_to_the_bound_and_nan_is_refused(env, a):
    game = env.game
    if np.isnan(a).any():
        i = int(np.flatnonzero(np.isnan(a))[0])
        k = env.simulation.k
        with pytest.raises(ValueError, match=rf"^action: NaN at index {i} "
                           rf"\({env.channels.labels[i]}\)"):
            env.step(a)
        assert env.simulation.k == k                           # nothing stepped
        return
    omega = game.omega(a[None])[0]                             # inside the window (k < 20)
    got = omega[game.channels.robot, game.channels.axis]
    np.testing.assert_array_equal(got, np.clip(a, -BOUND, BOUND))   # +-inf clipped too


@pytest.mark.parametrize("bad, why", [
    ("0.1", "expected real numbers"), ([True] * C, "expected real numbers of shape"),
    ([1j] * C, "expected real numbers"), (None, "expected real numbers"),
    (0.1, r"expected shape \(4,\)"), (np.zeros((C, 1)), r"expected shape \(4,\)")])
def test_non_numbers_and_broadcastable_actions_are_refused(env, bad, why):
    with pytest.raises(ValueError, match=rf"^action: {why}"):
        env.step(bad)


def test_a_nan_action_does_not_end_the_episode_as_divergence():
    e = envs.AttackerEnv(PAPER, overrides=SHORT)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        e.step(np.array([0.0, np.nan, 0.0, 0.0]))
    _, _, terminated, truncated, info = e.step(np.zeros(C))       # the episode goes on
    assert not terminated and not truncated and info["error"] is None


def test_step_before_reset_and_after_the_end_say_so():
    e = envs.AttackerEnv(PAPER, overrides=["horizon=0.003"])
    with pytest.raises(RuntimeError, match=r"^step before reset: call reset\(\) first$"):
        e.step(np.zeros(C))
    e.reset(seed=0)
    for _ in range(3):
        *_, truncated, _ = e.step(np.zeros(C))
    assert truncated
    with pytest.raises(RuntimeError, match=r"^step after the episode ended \(truncated at the "
                       r"horizon\): call reset\(\)$"):
        e.step(np.zeros(C))
    e.reset(seed=0)
    e.step(np.zeros(C))                                          # a new episode steps again


def test_vector_actions_are_one_row_per_sub_environment():
    vec = envs.AttackerVectorEnv(PAPER, num_envs=2, overrides=SHORT)
    with pytest.raises(RuntimeError, match="^step before reset"):
        vec.step(np.zeros((2, C)))
    vec.reset(seed=0)
    for bad in (np.zeros(C), np.zeros((C, 2)), 0.0, np.zeros((1, C))):
        with pytest.raises(ValueError, match=r"^actions: expected shape \(2, 4\)"):
            vec.step(bad)
    with pytest.raises(ValueError, match=r"^actions: NaN at index \(1, 2\) \(follower_7 x\)"):
        vec.step(np.array([[0.0] * C, [0.0, 0.0, np.nan, 0.0]]))
    vec.step(np.zeros((2, C)))


def test_a_ragged_action_is_refused_naming_it(env, formation):
    vec = envs.AttackerVectorEnv(PAPER, num_envs=2, overrides=SHORT)
    vec.reset(seed=0)
    agent, k = formation.agents[0], (env.simulation.k, formation.sim.k)
    for step, bad, name in ((env.step, [0.1, [0.2], 0.3, 0.4], "action"),
                            (vec.step, [[0.1] * C, [0.1] * (C - 1)], "actions"),
                            (lambda a: formation.step({agent: a}), [0.1, [0.2]],
                             rf"actions\['{agent}'\]")):
        with pytest.raises(ValueError, match=rf"^{name}: expected real numbers of shape "
                           r"\(\d.*\), got a ragged list \(rows of different lengths\)$"):
            step(bad)
    assert (env.simulation.k, formation.sim.k, vec.game.sim.k) == (*k, 0)   # none stepped


def test_a_vector_variant_that_diverges_says_why_in_info_as_the_single_env():
    over = SHORT + ["attacks[0].bound=1e300"]
    acts = np.array([[1e300] * C, [0.0] * C])
    vec = envs.AttackerVectorEnv(PAPER, num_envs=2, overrides=over)
    vec.reset(seed=0)
    _, _, terminated, _, info = vec.step(acts)
    single = envs.AttackerEnv(PAPER, overrides=over)
    single.reset(seed=0)
    *_, info0 = single.step(acts[0])
    assert terminated.tolist() == [True, False] and info0["error"].startswith("diverged at")
    assert info["error"].tolist() == [info0["error"], None]
    assert vec.step(np.zeros((2, C)))[4]["error"].tolist() == [info0["error"], None]  # held


@pytest.mark.parametrize("n", [0, -1, 2.0, True, "2"])
def test_make_vec_num_envs_must_be_a_positive_integer(n):
    with pytest.raises(ValueError, match=rf"^num_envs: must be a positive integer, got "
                       rf"{n!r}$".replace("(", r"\(").replace(")", r"\)")):
        gymnasium.make_vec(envs.ATTACKER_ID, num_envs=n, vectorization_mode="vector_entry_point",
                           scenario=PAPER, overrides=SHORT)


def test_seed_out_of_range_names_seed(env):
    with pytest.raises(ValueError, match=r"^seed: must be an integer in \[0, 2\*\*63 - 1\]"):
        env.reset(seed=2**70)


def test_formation_actions_are_checked(formation):
    agent = formation.agents[0]
    k = formation.sim.k
    for bad, why in (({agent: np.array([np.nan, 0.0])}, "NaN at index 0"),
                     ({agent: np.array([np.inf, 0.0])}, "mu must be finite"),
                     ({agent: 0.5}, r"expected shape \(2,\)"),
                     ({agent: np.zeros((2, 1))}, r"expected shape \(2,\)")):
        with pytest.raises(ValueError, match=rf"^actions\['{agent}'\]: {why}"):
            formation.step(bad)
    with pytest.raises(ValueError, match=r"^actions: no agent 'follower_1'; agents are "
                       r"follower_3, "):
        formation.step({"follower_1": np.zeros(2)})
    with pytest.raises(ValueError, match=r"^actions: expected a mapping"):
        formation.step([np.zeros(2)])
    assert formation.sim.k == k
    for space in (formation.observation_space, formation.action_space):
        with pytest.raises(ValueError, match=r"^agent: no agent 'follower_1'; agents are "
                           r"follower_3, "):        # a KeyError, and any name's action space
            space("follower_1")


# ----------------------------------------------------------------------------- normalised
def test_a_formation_agent_left_out_of_the_actions_takes_its_reference_action():
    # docs/envs.md: step({}) is the scenario's own closed loop (it was not said)
    a, b = (envs.FormationEnv(PAPER, overrides=SHORT) for _ in range(2))
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(3):
        mine = {"follower_4": np.array([0.1, -0.2])}
        oa, ra, *_ = a.step(mine)
        ob, rb, *_ = b.step({**{g: b.reference_action(g) for g in b.agents}, **mine})
        assert ra == rb and all(np.array_equal(oa[g][k], ob[g][k]) for g in oa for k in oa[g])


def test_normalised_actions_scale_by_the_bound():
    e = envs.AttackerEnv(PAPER, overrides=SHORT, normalize_actions=True)
    assert e.action_space == gymnasium.spaces.Box(-1, 1, (C,), np.float32)
    e.reset(seed=0)
    a = np.array([0.5, -1.0, 3.0, -np.inf], np.float32)
    _, _, _, _, info = e.step(a)
    ch = e.channels
    np.testing.assert_array_equal(info["omega"][ch.robot, ch.axis],
                                  BOUND * np.clip(a.astype(float), -1, 1))
    # the scenario's own attack, normalised, still reproduces it
    np.testing.assert_allclose(e.scenario_action() * BOUND,
                               e.game.scenario_actions()[e.simulation.k], rtol=0, atol=1e-15)


def test_formation_normalised_actions_need_a_bound():
    with pytest.raises(ValueError, match=r"^action_bound: required with normalize_actions"):
        envs.FormationEnv(PAPER, overrides=SHORT, normalize_actions=True)
    with pytest.raises(ValueError, match=r"^action_bound: must be a positive number"):
        envs.FormationEnv(PAPER, overrides=SHORT, normalize_actions=True, action_bound=-1)
    e = envs.FormationEnv(PAPER, overrides=SHORT + ["controller.limit=20.0"],
                          normalize_actions=True)
    assert e.bound == 20.0 and e.action_space(e.possible_agents[0]).dtype == np.float32
    e.reset(seed=0)
    ref = {a: e.reference_action(a) for a in e.agents}
    mu = e._prepared.mu[0]
    np.testing.assert_allclose(ref[e.agents[0]], np.clip(mu[0] / 20.0, -1, 1), rtol=1e-6)


def _no_infinite_bound_warnings(record) -> None:
    msgs = [str(w.message) for w in record]
    bad = [m for m in msgs if "infinity" in m.lower() or "infinite" in m.lower()
           or "normalized" in m.lower() or "normalised" in m.lower() or "float32" in m]
    assert not bad, bad


def test_gymnasium_check_env_has_no_bound_warnings_with_normalised_actions():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        check_env(envs.AttackerEnv(PAPER, overrides=SHORT, normalize_actions=True),
                  skip_render_check=True)
    _no_infinite_bound_warnings(record)


def test_stable_baselines3_check_env_with_normalised_actions():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker",
                              reason="stable-baselines3 is not installed")
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        sb3.check_env(envs.AttackerEnv(PAPER, overrides=SHORT, normalize_actions=True))
    _no_infinite_bound_warnings(record)


def test_pettingzoo_state_and_api_tests_with_normalised_actions():
    from pettingzoo.test import parallel_api_test, state_test
    from pettingzoo.utils.conversions import parallel_to_aec

    def make():
        return envs.FormationEnv(PAPER, overrides=SHORT + ["controller.limit=20.0"],
                                 normalize_actions=True)

    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        parallel_api_test(make(), num_cycles=40)
        state_test(parallel_to_aec(make()), make(), num_cycles=10)
    _no_infinite_bound_warnings(record)


def test_state_is_the_true_positions_velocities_and_time(formation):
    s = formation.state()
    pos, vel = formation.sim.state()
    np.testing.assert_array_equal(s, np.concatenate([pos[0].ravel(), vel[0].ravel(),
                                                     [formation.sim.time]]))
    assert formation.state_space.contains(s)


def test_observation_bounds_hold_the_grid_quantities(formation):
    sc = formation.scenario
    g = sp.grid_bounds(sc)
    # rho starts at theta0 + theta_T = 9 and decreases towards theta_T = 1 (Sec. 5)
    p = sc.performance
    assert g.rho[1][0] == pytest.approx(p.theta0 + p.theta_T, rel=1e-8)
    assert p.theta_T <= g.rho[0][0] < p.theta0 + p.theta_T
    assert g.time == (0.0, pytest.approx(sc.horizon, rel=1e-6))
    for agent, ob in formation._obs.items():
        assert formation.observation_space(agent).contains(ob), agent
    assert np.isfinite(formation.state_space.low).all()


@pytest.mark.parametrize("target, key", [("sensor", "sensed"), ("broadcast", "neighbours")])
def test_a_reading_past_the_bound_is_clamped_into_the_formation_space(target, key):
    e = envs.FormationEnv(PAPER, overrides=["horizon=0.003", f"attacks[0].target={target}",
                                            "attacks[0].kind=bias", "attacks[0].amplitude=1e200",
                                            "attacks[0].start=0.0"])
    seen = [e.reset(seed=0)[0]]
    while e.agents:
        seen.append(e.step({})[0])
    assert len(seen) == 2 and all(                     # the core stops it at the first step
        e.observation_space(a).contains(obs[a]) for obs in seen for a in e.possible_agents)
    assert any((obs[a][key] == sp.STATE_BOUND).any() for obs in seen for a in obs
               if key in obs[a])


def test_a_diverged_observation_is_clamped_into_the_space():
    e = envs.AttackerEnv(PAPER, overrides=SHORT)
    obs = e.game._obs(np.full((1, 9, 2), np.inf), np.full((1, 9, 2), np.nan),
                      np.zeros((7, 2)), 0.0)
    assert e.observation_space.contains({k: v[0] for k, v in obs.items()})


# ----------------------------------------------------------------------------- rendering
def test_rgb_array_frames_come_from_the_video_painter():
    from fptfc_mj.output.video import render_still

    e = envs.AttackerEnv(PAPER, overrides=SHORT + ["video.width=160", "video.height=120"],
                         render_mode="rgb_array")
    assert e.metadata["render_fps"] == pytest.approx(1000.0)
    e.reset(seed=0)
    first = e.render()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    for _ in range(10):
        e.step(np.zeros(C))
    frame = e.render()
    a = e.simulation.arrays()
    v = e.game.scenario.video
    want = render_still(e.simulation.scene.xml, a, float(a["t"][-1]), width=160, height=120,
                        camera=v.camera, trail=v.trail, horizon=e.game.scenario.horizon,
                        fps=v.fps, inset=v.inset)
    np.testing.assert_array_equal(frame, want)
    assert frame.std() > 5.0


def test_record_video_writes_an_mp4_of_the_attacker_env(tmp_path):
    pytest.importorskip("moviepy", reason="RecordVideo needs moviepy")
    import imageio.v2 as imageio
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make(envs.ATTACKER_ID, scenario=PAPER, overrides=SHORT + [
        "video.width=160", "video.height=120"], render_mode="rgb_array")
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda i: True,
                      disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(C))
        done = term or trunc
    env.close()
    mp4 = sorted((tmp_path / "videos").glob("*.mp4"))
    assert len(mp4) == 1, mp4
    reader = imageio.get_reader(mp4[0])
    try:
        assert reader.count_frames() == 31                     # the reset and 30 steps
        assert reader.get_data(0).shape[:2] == (120, 160)
    finally:
        reader.close()


def test_vector_env_renders_every_variant():
    vec = envs.AttackerVectorEnv(PAPER, num_envs=2, overrides=SHORT + [
        "video.width=64", "video.height=48"], render_mode="rgb_array")
    vec.reset(seed=0)
    vec.step(np.zeros((2, C)))
    vec.step(np.zeros((2, C)))
    frames = vec.render()
    assert len(frames) == 2 and all(f.shape == (48, 64, 3) for f in frames)


def test_formation_renders_and_a_wrong_mode_is_refused():
    with pytest.raises(ValueError, match=r"^render_mode: expected one of rgb_array, human"):
        envs.FormationEnv(PAPER, overrides=SHORT, render_mode="ansi")
    e = envs.FormationEnv(PAPER, overrides=SHORT + ["video.width=64", "video.height=48"],
                          render_mode="rgb_array")
    e.reset(seed=0)
    e.step({a: e.reference_action(a) for a in e.agents})
    assert e.render().shape == (48, 64, 3)


HUMAN = """
import sys, time
import numpy as np
from PIL import ImageGrab
import fptfc_mj.envs as envs
env = envs.AttackerEnv("scenarios/paper.yaml", overrides=["horizon=0.05", "video.trail=0",
                                                         "attacks[0].start=0.0"],
                       render_mode="human")
env.reset(seed=0)
for _ in range(20):
    env.step(np.full(4, 0.5))
for _ in range(6):                     # the window's thread draws what sync() handed it
    env.render()
    time.sleep(0.5)
ImageGrab.grab(xdisplay=sys.argv[2]).save(sys.argv[1])
env.close()
"""


def test_human_mode_opens_the_viewer_window(xvfb, tmp_path):  # noqa: F811
    import os
    import subprocess
    import sys

    from tests.test_viewer import ROOT, colours

    shot = tmp_path / "human.png"
    env = {**os.environ, "DISPLAY": xvfb}
    out = subprocess.run([sys.executable, "-c", HUMAN, str(shot), xvfb], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    c = colours(shot)
    # the robots in their colours, follower_4 and follower_7 red under the attack
    assert c["std"] > 20.0 and c["follower"] > 5 * 20 and c["leader"] > 2 * 20, c
    assert c["attacked"] > 2 * 20, c


HUMAN_AGAIN = """
import numpy as np
import fptfc_mj.envs as envs
def human():
    e = envs.AttackerEnv("scenarios/paper.yaml", overrides=["horizon=0.01"], render_mode="human")
    e.reset(seed=0)
    e.step(np.zeros(4))
    return e
first = human()
try:                                   # two windows at once crashed in GLFW (4 of 5 tries)
    human()
    raise SystemExit("a second window opened")
except ValueError as e:
    assert str(e).startswith("render_mode: 'human' opens the viewer, but another "
                             "environment's window is open in this process"), e
first.step(np.zeros(4))
first.close()
second = human()                       # made after the first closed
second.close()
human().close()
print("three windows")
"""


def _on_display(script: str, display: str):
    """``script`` run by ``python -c`` in the repository, on the X display ``display``."""
    import os
    import subprocess
    import sys

    from tests.test_viewer import ROOT

    return subprocess.run([sys.executable, "-c", script], cwd=ROOT, timeout=240,
                          env={**os.environ, "DISPLAY": display}, capture_output=True,
                          text=True)


def test_human_mode_opens_a_window_after_another_one(xvfb):  # noqa: F811
    # each constructor's display check terminated GLFW under the viewer: the next window's
    # launch aborted the process (glfwGetVideoMode: Assertion `monitor != NULL' failed); a
    # second window while one is open is refused (two at once segfaulted in GLFW)
    out = _on_display(HUMAN_AGAIN, xvfb)
    assert out.returncode == 0 and out.stdout == "three windows\n", out.stderr


HUMAN_RESEED = """
import numpy as np
import fptfc_mj.envs as envs
e = envs.AttackerEnv("scenarios/paper.yaml", overrides=["horizon=0.01"], render_mode="human")
v = envs.AttackerVectorEnv("scenarios/paper.yaml", num_envs=2, overrides=["horizon=0.01"],
                           render_mode="human")
for env, zeros, reset in ((e, np.zeros(4), e.reset), (v, np.zeros((2, 4)), v.reset)):
    reset(seed=0)
    for _ in range(5):
        env.step(zeros)
    env.render()
    reset(seed=1)                          # another seed: the env builds another core
    env.step(zeros)
    env.render()
    assert env._window.sim is env.game.sim, "the window shows the first episode's core"
    env.close()
print("follows")
"""


def test_human_window_follows_an_episode_with_another_seed(xvfb):  # noqa: F811
    # the window kept the first episode's core: after reset(seed=1) (or any unseeded reset
    # after the first, which draws a new seed) it showed the old episode, frozen
    out = _on_display(HUMAN_RESEED, xvfb)
    assert out.returncode == 0 and out.stdout == "follows\n", out.stderr


HUMAN_VECTOR = """
import numpy as np
import fptfc_mj.envs as envs
v = envs.AttackerVectorEnv("scenarios/paper.yaml", num_envs=2, overrides=["horizon=0.01"],
                           render_mode="human")
v.reset(seed=0)
assert v._window is not None and v._window.viewer is not None, "no window after reset"
v.step(np.zeros((2, 4)))
assert v._window.viewer.is_running()
v.close()
print("shown")
"""


def test_vector_human_mode_draws_at_every_reset_and_step(xvfb):  # noqa: F811
    # as the single env (Gymnasium's human mode): the window opened only on render()
    out = _on_display(HUMAN_VECTOR, xvfb)
    assert out.returncode == 0 and out.stdout == "shown\n", out.stderr


def test_human_mode_without_a_display_is_refused(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ValueError, match=r"^render_mode: 'human' opens the viewer, but no "
                       r"display: DISPLAY is not set"):
        envs.AttackerEnv(PAPER, overrides=SHORT, render_mode="human")


@pytest.mark.parametrize("plant", ["slide", "ode"])
def test_frames_of_a_wheeled_scenario_on_the_slide_robots_are_refused_when_made(plant):
    """paper_omni3 films its chase camera, which the slide robots (and the ODE plant's
    scene) lack: render() raised "no camera 'leader_1/chase'" after the episode had begun;
    without a render mode the env is made as before."""
    from fptfc_mj.errors import ScenarioError

    overrides = ["realism.collisions=null"] if plant == "ode" else []
    said = (f"--plant: {plant!r} draws the slide robots, which carry no chase camera "
            "(video.camera: chase is the wheeled robots'); add --set video.camera=follow, or "
            "give --plant mujoco for the scenario's own robots")
    for env in (envs.AttackerEnv, lambda *a, **kw: envs.AttackerVectorEnv(*a, num_envs=2,
                                                                          **kw),
                envs.FormationEnv):
        with pytest.raises(ScenarioError) as err:
            env("paper_omni3", overrides=overrides, plant=plant, render_mode="rgb_array")
        assert str(err.value) == said
        env("paper_omni3", overrides=overrides, plant=plant).close()
        env("paper_omni3", overrides=[*overrides, "video.camera=follow"], plant=plant,
            render_mode="rgb_array").close()
