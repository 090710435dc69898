"""The public surfaces a control researcher calls directly (load_scenario, Simulation,
run_scenario, the Gymnasium, PettingZoo and dm_env environments) fed what they should not
get: each refuses it with one line naming the argument before anything steps or is written,
and the same seed gives the same observations bit for bit on every environment."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import fptfc_mj
import fptfc_mj.envs as envs
from fptfc_mj.scenario.schema import SEED_MAX
from fptfc_mj.trajectory import load as load_npz

PAPER = "scenarios/paper.yaml"
SHORT = ["horizon=0.03", "attacks[0].start=0.0", "attacks[0].stop=0.02"]
"""30 control steps, the paper's attack on follower_4 and follower_7 over 20 of them."""
NOISY = SHORT + ["realism.sensor={noise_std: 0.01, bias: [0.0, 0.0]}"]
"""The same with sensor noise: the seed reaches the observations."""


def _one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


def _flat(obs) -> np.ndarray:
    if isinstance(obs, dict):
        return np.concatenate([_flat(obs[k]) for k in sorted(obs)])
    return np.asarray(obs, np.float64).ravel()


# ----------------------------------------------------------------------------- overrides
def test_a_dict_may_hold_numpy_numbers(paper):
    # "seed: expected an integer, got int64 np.int64(3)"; float32 was "not a number" too
    from fptfc_mj.scenario import to_dict

    data = to_dict(paper)
    data.update(seed=np.int64(3), horizon=np.float32(0.5))
    sc = fptfc_mj.load_scenario(data)
    assert (type(sc.seed), sc.seed, type(sc.horizon), sc.horizon) == (int, 3, float, 0.5)
    for key, bad in (("seed", np.bool_(True)), ("seed", np.float64(3.0)),
                     ("horizon", np.complex128(1)), ("horizon", np.float32("nan"))):
        with pytest.raises(fptfc_mj.ScenarioError, match=rf"^{key}: expected an? "):
            fptfc_mj.load_scenario({**data, key: bad})


@pytest.mark.parametrize("make", [envs.AttackerEnv, envs.FormationEnv,
                                  lambda s, overrides: envs.AttackerVectorEnv(
                                      s, overrides=overrides, num_envs=2)])
def test_an_env_refuses_one_override_string_as_load_scenario_does(make):
    # it was read character by character: "--set: expected key.path=value, got 'h'"
    for scenario in (PAPER, fptfc_mj.load_scenario(PAPER, SHORT)):
        with pytest.raises(TypeError, match=r"^overrides must be a list") as err:
            make(scenario, overrides="horizon=0.02")
        assert "pass ['horizon=0.02']" in _one_line(err)
    with pytest.raises(TypeError, match=r"^overrides must be a list"):
        make(fptfc_mj.load_scenario(PAPER, SHORT), overrides=None)


@pytest.mark.parametrize("make", [envs.AttackerEnv, lambda s, **kw: envs.AttackerVectorEnv(
    s, num_envs=2, **kw), lambda s, **kw: gymnasium.make(envs.ATTACKER_ID, scenario=s, **kw)])
def test_an_attacker_env_refuses_a_bad_plant_when_made_not_at_its_first_reset(make):
    # the core is built at the first reset: a plant that cannot be passed the constructor
    for plant, err, what in (("nope", fptfc_mj.ScenarioError, "unknown plant 'nope'"),
                             ("omni3", fptfc_mj.ScenarioError, "'omni3' is a robot model"),
                             (3, TypeError, "plant must be a plant's name, got int")):
        with pytest.raises(err, match=what):
            make(PAPER, overrides=SHORT, plant=plant)
    with pytest.raises(ValueError, match=r"^threads must be between 1 and 1024, got 2000$"):
        envs.AttackerVectorEnv(PAPER, num_envs=2, overrides=SHORT, threads=2000)


def test_run_scenario_applies_overrides_to_a_scenario_too(tmp_path):
    # the manifest recorded the overrides of a Scenario without applying them
    sc = fptfc_mj.load_scenario(PAPER, SHORT)
    out = fptfc_mj.run_scenario(sc, tmp_path / "run", overrides=["horizon=0.01"],
                                video=False, figures=False, report=False)
    assert load_npz(out.folder / "trajectory.npz")["t"].shape == (10,)


@pytest.mark.parametrize("out", [None, 5, ["x"]])
def test_run_scenario_names_an_out_that_is_not_a_path(tmp_path, monkeypatch, out):
    sc = fptfc_mj.load_scenario(PAPER, SHORT)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(TypeError, match=r"^out must be a path") as err:
        fptfc_mj.run_scenario(sc, out, video=False, figures=False, report=False)
    _one_line(err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["video", "figures", "report", "progress"])
def test_run_scenario_flags_are_bools(tmp_path, name):
    # video="no" was true: the MP4 was rendered
    sc = fptfc_mj.load_scenario(PAPER, SHORT)
    with pytest.raises(TypeError, match=rf"^{name} must be True or False, got str 'no'"):
        fptfc_mj.run_scenario(sc, tmp_path / "run", **{name: "no"})
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- Simulation
@pytest.fixture(scope="module")
def sim():
    return fptfc_mj.Simulation(fptfc_mj.load_scenario(PAPER, SHORT), compiled=False)


@pytest.mark.parametrize("dtype", [bool, complex, "U1", object])
def test_commit_refuses_arrays_that_are_not_real_numbers(sim, dtype):
    # booleans and strings were converted, a complex number lost its imaginary part and
    # None became NaN (a divergence one step later)
    for name, shape in (("mu", (sim.B, sim.N, 2)), ("omega", (sim.B, sim.R, 2))):
        sim.reset()
        value = (np.full(shape, None) if dtype is object else np.full(shape, "1")
                 if dtype == "U1" else np.zeros(shape, dtype))
        with pytest.raises(TypeError, match=rf"^{name} must be a float array of shape"):
            sim.commit(**{name: value})
        assert sim.k == 0 and sim.errors == [None]


@pytest.mark.parametrize("name", ["progress", "stop_flag"])
def test_run_refuses_a_callback_that_cannot_be_called(sim, name):
    # it was a TypeError "'int' object is not callable" from inside the loop
    sim.reset()
    sim.step(2)
    with pytest.raises(TypeError, match=rf"^{name} must be a function or None, got int 5"):
        sim.run(**{name: 5})
    assert sim.k == 2


@pytest.mark.parametrize("how", ["pickle", "deepcopy", "copy"])
def test_a_simulation_is_not_copied_or_pickled(sim, how):
    # a copy ran to the horizon, "complete", 0.9 m off the original: its plant wrote
    # controls into arrays that were no longer MuJoCo's
    import copy
    import pickle

    do = {"pickle": pickle.dumps, "deepcopy": copy.deepcopy, "copy": copy.copy}[how]
    with pytest.raises(TypeError, match=r"^a Simulation is not copied or pickled: its plant "
                                        r"holds views into MuJoCo's data"):
        do(sim)
    if how == "copy":
        return                   # a shallow copy of an env shares its Simulation
    env = envs.AttackerEnv(PAPER, overrides=SHORT)
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"^a Simulation is not copied or pickled"):
        do(env)


def test_a_horizon_without_a_control_step_is_refused_by_the_api_as_by_the_cli():
    # Simulation: IndexError; AttackerEnv: "need at least one array to stack"
    from fptfc_mj.errors import ScenarioError

    sc = fptfc_mj.load_scenario(PAPER, ["horizon=1e-9"])
    for make in (fptfc_mj.Simulation, envs.AttackerEnv, envs.FormationEnv):
        with pytest.raises(ScenarioError, match=r"^horizon: 1e-09 s holds no control step"):
            make(sc)


def test_a_bad_ctrl_warning_names_the_actuator():
    sim = fptfc_mj.Simulation(fptfc_mj.load_scenario(PAPER, SHORT), compiled=False)
    mu = np.zeros((1, sim.N, 2))
    mu[0, 1, 0] = 1e100          # follower_4's x command
    sim.commit(mu=mu)
    assert sim.errors[0].endswith("mjWARN_BADCTRL: NaN, Inf or huge value in CTRL at actuator "
                                  "18 (follower_4/cmd_x)")


# ----------------------------------------------------------------------------- envs
def test_what_needs_a_step_to_come_says_reset_first():
    # AttributeError: 'NoneType' object has no attribute 'k' / 'mu'
    attacker = envs.AttackerEnv(PAPER, overrides=SHORT)
    vector = envs.AttackerVectorEnv(PAPER, overrides=SHORT, num_envs=2)
    formation = envs.FormationEnv(PAPER, overrides=SHORT)
    for call in (attacker.scenario_action, vector.scenario_action,
                 lambda: formation.reference_action("follower_4")):
        with pytest.raises(RuntimeError, match=r"^\w+ before reset: call reset\(\) first$"):
            call()
    formation.reset(seed=0)
    while formation.agents:
        formation.step({})
    with pytest.raises(RuntimeError, match=r"^reference_action after the episode ended "
                                           r"\(truncated at the horizon\): call reset\(\)$"):
        formation.reference_action("follower_4")
    attacker.reset(seed=0)           # it returned the last step's action
    while not attacker.step(np.zeros(attacker.action_space.shape))[3]:
        pass
    with pytest.raises(RuntimeError, match=r"^scenario_action after the episode ended "
                                           r"\(truncated at the horizon\): call reset\(\)$"):
        attacker.scenario_action()


def test_a_speed_limit_does_not_clamp_the_observed_velocity_state():
    # the space bounded vel by the speed limit, which bounds the cmd activation only (s1
    # adds the integrated r2): 971 of 1000 steps observed a clamped state, no divergence
    e = envs.AttackerEnv(PAPER, overrides=["horizon=0.3", "realism.actuator_limits.speed=0.3"])
    e.reset(seed=0)
    ended = False
    while not ended:
        obs, _, terminated, truncated, info = e.step(np.zeros(e.action_space.shape))
        pos, vel = e.simulation.state()
        np.testing.assert_array_equal(obs["vel"], vel[0])
        np.testing.assert_array_equal(obs["pos"], pos[0])
        ended = terminated or truncated
    assert info["error"] is None and np.abs(vel).max() > 0.3


def test_a_formation_that_diverges_says_why_in_every_agents_info():
    # terminations were True with empty infos: the message was only in env.sim.errors
    env = envs.FormationEnv(PAPER, overrides=SHORT)
    env.reset(seed=0)
    _, rewards, terms, truncs, infos = env.step({"follower_4": np.full(2, 1e200)})
    assert all(terms.values()) and not any(truncs.values()) and not env.agents
    assert set(infos) == set(env.possible_agents)
    assert all(i["error"].startswith("diverged at t = 0.0000 s: control input of follower_4")
               for i in infos.values())


def test_to_dm_env_names_what_is_not_an_env():
    with pytest.raises(TypeError, match=r"^env: expected a Gymnasium Env or a PettingZoo "
                                        r"ParallelEnv, got int$"):
        envs.to_dm_env(5)
    # both passed the duck test and failed at their first reset or step with numpy's or
    # the adapter's own error
    from pettingzoo.utils.conversions import parallel_to_aec

    for env, what in ((envs.AttackerVectorEnv(PAPER, num_envs=2, overrides=SHORT),
                       r"a Gymnasium vector env \(wrap its single env\)"),
                      (parallel_to_aec(envs.FormationEnv(PAPER, overrides=SHORT)),
                       r"a PettingZoo AEC env \(wrap its parallel env\)")):
        with pytest.raises(TypeError, match=rf"^env: expected a Gymnasium Env or a PettingZoo "
                                            rf"ParallelEnv, got {what}$"):
            envs.to_dm_env(env)


@pytest.mark.parametrize("seed", [np.int64(3), np.uint32(3), np.int8(3)])
def test_numpy_integer_seeds_are_seeds(seed):
    # AttackerEnv: gymnasium's "Seed must be a python integer"; the vector env took it for
    # the variants but left its generator unseeded (later episodes from entropy)
    env = envs.AttackerEnv(PAPER, overrides=NOISY)
    assert env.reset(seed=seed)[1]["seed"] == 3
    assert type(env.reset(seed=seed)[1]["seed"]) is int
    a = [envs.AttackerVectorEnv(PAPER, overrides=NOISY, num_envs=2) for _ in range(2)]
    a[0].reset(seed=seed)
    a[1].reset(seed=3)
    assert np.array_equal(a[0].reset()[1]["seed"], a[1].reset()[1]["seed"])


def test_unseeded_episodes_after_the_first_draw_from_the_seeded_generator():
    # docs/envs.md: the first episode uses the scenario's seed, later ones draw from the
    # env's generator; every unseeded episode used the scenario's seed (the same noise)
    seeds = [[env.reset()[1]["seed"] for _ in range(3)]
             for env in (envs.AttackerEnv(PAPER, overrides=NOISY) for _ in range(2))]
    assert seeds[0] == seeds[1] and seeds[0][0] == 0 and len(set(seeds[0])) == 3
    env = envs.AttackerEnv(PAPER, overrides=NOISY)
    assert [env.reset(seed=0)[1]["seed"], env.reset()[1]["seed"]] == seeds[0][:2]
    vec = [envs.AttackerVectorEnv(PAPER, overrides=NOISY, num_envs=2) for _ in range(2)]
    first, later = [[v.reset()[1]["seed"].tolist() for _ in range(2)] for v in vec]
    assert first == later and first[0] == [0, 1] and first[1] != first[0]
    for v in vec:                           # a list of seeds seeds the generator too
        v.reset(seed=[4, 9])
    assert vec[0].reset()[1]["seed"].tolist() == vec[1].reset()[1]["seed"].tolist()
    assert all(0 <= s <= SEED_MAX for s in vec[0].reset()[1]["seed"].tolist())


# ----------------------------------------------------------------------------- determinism
REALISTIC = "scenarios/paper_realistic.yaml"
LONG = ["horizon=2.0"]
"""paper_realistic.yaml (sensor noise and bias, delay, packet loss) over 200 control steps."""


def _attacker_episode(seed):
    env = envs.AttackerEnv(REALISTIC, overrides=LONG)
    rng = np.random.default_rng(1)
    rows = [_flat(env.reset(seed=seed)[0])]
    for _ in range(200):
        obs, reward, term, trunc, _ = env.step(rng.uniform(-0.5, 0.5, env.action_space.shape))
        rows.append(np.append(_flat(obs), reward))
    assert trunc and not term
    return rows


def _vector_episode(seed):
    env = envs.AttackerVectorEnv(REALISTIC, overrides=LONG, num_envs=2)
    rng = np.random.default_rng(1)
    rows = [_flat(env.reset(seed=seed)[0])]
    for _ in range(200):
        obs, reward, _, trunc, _ = env.step(rng.uniform(-0.5, 0.5, env.action_space.shape))
        rows.append(np.append(_flat(obs), reward))
    assert trunc.all()
    return rows


def _formation_episode(seed):
    env = envs.FormationEnv(REALISTIC, overrides=LONG)
    rng = np.random.default_rng(1)
    rows = [_flat(env.reset(seed=seed)[0])]
    while env.agents:
        obs, rewards, *_ = env.step({a: env.reference_action(a) + rng.normal(0, 0.1, 2)
                                     for a in env.agents})
        rows.append(np.append(_flat(obs), [rewards[a] for a in sorted(rewards)]))
    assert len(rows) == 201
    return rows


def _dm_episode(seed):
    env = envs.AttackerEnv(REALISTIC, overrides=LONG)
    env.reset(seed=seed)                      # seeds the generator the dm reset draws from
    d = envs.to_dm_env(env)
    rng = np.random.default_rng(1)
    rows = [_flat(d.reset().observation)]
    for _ in range(200):
        ts = d.step(rng.uniform(-0.5, 0.5, env.action_space.shape))
        rows.append(np.append(_flat(ts.observation), ts.reward))
    assert ts.last()
    return rows


@pytest.mark.parametrize("episode", [_attacker_episode, _vector_episode, _formation_episode,
                                     _dm_episode])
def test_the_same_seed_gives_bit_identical_observations_over_200_steps(episode):
    a, b, c = episode(5), episode(5), episode(6)
    assert len(a) == 201
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))
