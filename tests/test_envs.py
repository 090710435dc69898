"""The environments: the three API checkers, the reference policy against the core's own run
and `fptfc-mj run`, the vector env against single envs, seeding, rewards against the log."""

from __future__ import annotations

import unittest

import gymnasium
import numpy as np
import pytest
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import fptfc_mj.envs as envs
from fptfc_mj import scenario as scenario_mod
from fptfc_mj.cli import main as cli_main
from fptfc_mj.errors import ScenarioError
from fptfc_mj.sim.core import Simulation
from fptfc_mj.trajectory import load as load_npz

PAPER = "scenarios/paper.yaml"
SHORT = ["horizon=0.03", "attacks[0].start=0.0", "attacks[0].stop=0.02"]
"""30 control steps, the paper's attack on robots 4 and 7 over the first 20 of them."""
NOISY = SHORT + ["realism.sensor={noise_std: 0.01, bias: [0.0, 0.0]}"]


def attacker(overrides=SHORT):
    return envs.AttackerEnv(PAPER, overrides=overrides)


def test_attacker_passes_gymnasium_check_env():
    check_env(attacker(), skip_render_check=True)


def test_attacker_is_registered_with_gymnasium():
    gymnasium.make(f"fptfc_mj.envs:{envs.ATTACKER_ID}", scenario=PAPER, overrides=SHORT)
    env = gymnasium.make(envs.ATTACKER_ID, scenario=PAPER, overrides=SHORT)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.unwrapped.channels.labels == ("follower_4 x", "follower_4 y", "follower_7 x",
                                              "follower_7 y")


def test_formation_passes_pettingzoo_parallel_api_test():
    parallel_api_test(envs.FormationEnv(PAPER, overrides=SHORT), num_cycles=40)


class AttackerDmEnvTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return envs.to_dm_env(attacker(["horizon=0.01"]))

    def make_action_sequence(self):            # past the 10-step horizon: LAST, then reset
        for i in range(25):
            yield np.full(4, 0.1 * (-1) ** i)


class FormationDmEnvTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return envs.to_dm_env(envs.FormationEnv(PAPER, overrides=["horizon=0.01"]))

    def make_action_sequence(self):
        env = self.object_under_test
        for _ in range(25):
            yield {a: np.zeros(2) for a in env.agents}


def test_dm_env_specs_come_from_the_spaces():
    env = attacker()
    d = envs.to_dm_env(env)
    spec = d.action_spec()
    np.testing.assert_array_equal(spec.minimum, -env.channels.bound)
    np.testing.assert_array_equal(spec.maximum, env.channels.bound)
    assert set(d.observation_spec()) == set(env.observation_space.spaces)
    for key, s in d.observation_spec().items():
        assert s.shape == env.observation_space[key].shape and s.dtype == np.float64
    ts = d.reset()
    for key, s in d.observation_spec().items():
        s.validate(ts.observation[key])


def _reference_rollout(overrides):
    env = envs.FormationEnv(PAPER, overrides=overrides)
    env.reset()
    while env.agents:
        env.step({a: env.reference_action(a) for a in env.agents})
    return env.arrays()


def _assert_same(a: dict, b: dict, tol: float = 1e-12) -> None:
    assert set(a) == set(b)
    for key in b:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.shape == y.shape, key
        if x.dtype.kind == "f":
            assert np.array_equal(np.isnan(x), np.isnan(y)), key
            assert np.nanmax(np.abs(x - y), initial=0.0) <= tol, key
        else:
            assert np.array_equal(x, y), key


def test_reference_policy_reproduces_the_cores_run():
    a = _reference_rollout(SHORT)
    ref = Simulation(scenario_mod.load(PAPER, SHORT)).run().arrays
    _assert_same(a, ref)
    assert np.abs(a["attack"]).max() > 0.0           # the scenario's attack did act


def test_reference_policy_reproduces_fptfc_mj_run(tmp_path):
    out = tmp_path / "run"
    sets = [x for o in SHORT[1:] for x in ("--set", o)]
    code = cli_main(["run", PAPER, "--out", str(out), "--horizon", "0.03", "--no-video",
                     "--no-figures", "--no-report", "--quiet", *sets])
    assert code == 0
    ref = load_npz(out / "trajectory.npz")
    a = _reference_rollout(SHORT)
    _assert_same({k: a[k] for k in ref}, ref)


def test_formation_rewards_are_each_followers_consensus_error():
    env = envs.FormationEnv(PAPER, overrides=SHORT)
    env.reset()
    got = []
    while env.agents:
        _, r, _, _, _ = env.step({a: env.reference_action(a) for a in env.agents})
        got.append([r[a] for a in env.possible_agents])
    arr = env.arrays()
    sc = env.scenario
    # by hand: sum_n a_mn (x_m - l_m - x_n + l_n) + c_m (x_m - x_0 - l_m), from the log
    from fptfc_mj.scenario.swarm import graph_matrices

    g = graph_matrices(sc)
    fi = np.where(arr["roles"] == 1)[0]
    for k in range(1, arr["t"].size):
        x = arr["pos"][k, fi] - arr["offset"][k, fi] - arr["leader"][k, 0]
        e = np.diag(g.F).reshape(-1, 1) * x - g.weights @ x   # (L + C) x with L = D - A
        np.testing.assert_allclose(got[k - 1], -sc.physics.timestep * np.linalg.norm(e, axis=1),
                                   rtol=1e-12, atol=1e-15)


def test_attacker_reward_and_omega_against_the_log():
    env = attacker()
    env.reset(seed=0)
    rng = np.random.default_rng(3)
    rewards, omegas = [], []
    for _ in range(30):
        action = rng.uniform(-2, 2, 4)                       # beyond the 0.5 bound: clipped
        _, r, term, trunc, info = env.step(action)
        rewards.append(r)
        omegas.append(info["omega"])
    assert trunc and not term
    a = env.simulation.arrays()
    fi = np.where(a["roles"] == 1)[0]
    slots = a["leader"][:, None, 0] + a["offset"][:, fi]
    err = np.linalg.norm(a["pos"][:, fi] - slots, axis=-1).mean(axis=1)
    np.testing.assert_allclose(rewards[:-1], 1e-3 * err[1:], rtol=1e-12)
    np.testing.assert_array_equal(a["attack"], np.array(omegas))
    att = np.array(omegas)
    assert np.abs(att).max() == 0.5                         # the paper's amplitude as bound
    assert np.all(att[20:] == 0.0)                           # outside [0, 0.02) s: none
    assert set(np.nonzero(att.any(axis=(0, 2)))[0]) == {3, 6}   # robots 4 and 7 only


def _episode(env, seed, actions):
    out = [env.reset(seed=seed)[0]]
    for act in actions:
        out.append(env.step(act)[:2])
    return out


def test_reset_seed_reproduces_an_episode_bit_for_bit():
    env = attacker(NOISY)
    acts = np.random.default_rng(0).uniform(-0.5, 0.5, (30, 4))
    a, b = _episode(env, 5, acts), _episode(env, 5, acts)
    c = _episode(env, 6, acts)
    flat = lambda ep: np.concatenate([np.ravel(o["pos"]) for o in ep[:1]] + [  # noqa: E731
        np.ravel(s[0]["pos"]) for s in ep[1:]] + [[s[1] for s in ep[1:]]])
    assert np.array_equal(flat(a), flat(b))
    assert not np.array_equal(flat(a), flat(c))          # the seed reaches the sensor noise


def test_vector_env_equals_single_envs():
    B = 3
    vec = envs.AttackerVectorEnv(PAPER, num_envs=B, overrides=NOISY)
    singles = [attacker(NOISY) for _ in range(B)]
    obs, _ = vec.reset(seed=11)
    first = [s.reset(seed=11 + b)[0] for b, s in enumerate(singles)]
    for b in range(B):
        for key in obs:
            assert np.array_equal(obs[key][b], first[b][key])
    acts = np.random.default_rng(1).uniform(-0.5, 0.5, (30, B, 4))
    for k in range(30):
        o, r, te, tr, _ = vec.step(acts[k])
        for b, s in enumerate(singles):
            so, sr, ste, s_tr, _ = s.step(acts[k, b])
            assert sr == r[b] and ste == te[b] and s_tr == tr[b]
            for key in o:
                assert np.array_equal(o[key][b], so[key])
    assert tr.all()
    # autoreset (next step): the first observations of the next episode, reward 0
    o, r, te, tr, _ = vec.step(acts[0])
    assert not te.any() and not tr.any() and np.all(r == 0.0)
    assert np.all(o["time"] == 0.0)


def test_vector_env_through_gymnasium_make_vec():
    vec = gymnasium.make_vec(envs.ATTACKER_ID, num_envs=2, vectorization_mode="vector_entry_point",
                             scenario=PAPER, overrides=SHORT)
    obs, _ = vec.reset(seed=0)
    assert obs["pos"].shape == (2, 9, 2)
    assert vec.action_space.shape == (2, 4)


def test_an_attack_without_a_bound_is_refused_naming_the_key():
    with pytest.raises(ScenarioError, match=r"^attacks: "):
        attacker(["horizon=0.03", "attacks=[]"])
    with pytest.raises(ScenarioError, match=r"attacks\[0\]\.bound"):
        attacker(["horizon=0.03", "attacks[0].bound=-1"])


def test_bound_key_sets_the_action_space():
    env = attacker(SHORT + ["attacks[0].bound=0.2"])
    np.testing.assert_array_equal(env.action_space.high, np.full(4, 0.2))


def test_a_ramps_bound_is_its_peak_and_its_playback_reproduces_the_run():
    # a ramp's amplitude is its rate (m/s^3): taken as the bound (m/s^2), the playback was
    # clipped to 0.5 from t = 1 s on and the robots ran 3 cm from the scenario's run
    over = ["horizon=1.2", "attacks[0].kind=ramp", "attacks[0].start=0.0"]
    env = attacker(over)
    np.testing.assert_allclose(env.action_space.high, np.full(4, 0.5 * 1.2))   # stop: 10 s
    env.reset()
    while not env.step(env.scenario_action())[3]:
        pass
    ref = Simulation(scenario_mod.load(PAPER, over)).run().arrays
    _assert_same({k: v for k, v in env.simulation.arrays().items() if k != "attack_active"},
                 {k: v for k, v in ref.items() if k != "attack_active"})


def test_scenario_action_reproduces_the_scenarios_own_attack():
    env = attacker()
    env.reset()
    while True:
        _, _, term, trunc, _ = env.step(env.scenario_action())
        if term or trunc:
            break
    ref = Simulation(scenario_mod.load(PAPER, SHORT)).run().arrays
    got = env.simulation.arrays()
    # attack_active: the core marks the scenario's window, a replaced omega where it is
    # non-zero (sin 0 = 0 at t = 0 is the one sample apart)
    _assert_same({k: v for k, v in got.items() if k != "attack_active"},
                 {k: v for k, v in ref.items() if k != "attack_active"})


def test_scenario_action_makes_the_waveform_once_and_hands_out_copies(monkeypatch):
    # it made the whole horizon's (K, C) waveform at every call: more than a step costs
    from fptfc_mj import attacks

    made = []
    signal = attacks.total_signal
    monkeypatch.setattr(attacks, "total_signal", lambda *a: made.append(1) or signal(*a))
    env = attacker()
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.scenario_action())
    before, mine = env.scenario_action(), env.scenario_action()
    mine[:] = 99.0                                    # the caller's own array
    np.testing.assert_array_equal(env.scenario_action(), before)
    assert len(made) == 1
    noisy = attacker(SHORT + ["attacks[0].kind=noise"])
    noisy.reset(seed=0)
    with pytest.raises(ValueError, match=r"^scenario_action: attack kind 'noise' has no "
                                         r"deterministic waveform to play back$"):
        noisy.scenario_action()


def test_formation_agents_see_the_broadcasts_as_delivered():
    # follower 4 hears followers 3 and 5 (row 2 of the adjacency); follower 3's broadcast
    # position is corrupted by +0.1 m on both axes
    attack = ("attacks=[{kind: bias, target: broadcast, robots: [3], amplitude: 0.1, "
              "start: 0.0, stop: 1.0}]")
    env = envs.FormationEnv(PAPER, overrides=["horizon=0.01", attack])
    obs, _ = env.reset()
    for _ in range(3):
        obs, *_ = env.step({a: env.reference_action(a) for a in env.agents})
    sent = obs["follower_3"]["estimate"]                     # [position, velocity state]
    got = obs["follower_4"]["neighbours"][0]
    np.testing.assert_allclose(got[0], sent[0] + 0.1, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got[1], sent[1])
    np.testing.assert_array_equal(obs["follower_4"]["neighbours"][1],
                                  obs["follower_5"]["estimate"])
    assert "neighbours" not in obs["follower_3"]             # the pinned follower hears none
