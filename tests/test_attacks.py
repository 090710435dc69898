"""Attack kinds, their schedules and ground truth, against hand-computed signals."""

from __future__ import annotations

import numpy as np
import pytest

from fptfc_mj import attacks
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import from_dict, to_dict
from fptfc_mj.sim.core import Simulation
from tests.conftest import paper_with

DT = 0.001


def _attack(**kw) -> list[str]:
    """--set overrides replacing the paper's attack by one entry with ``kw``."""
    entry = {"kind": "bias", "robots": [4], "axes": ["x"], "amplitude": 1.0, "start": 0.01,
             "stop": 0.03}
    entry.update(kw)
    flow = ", ".join(f"{k}: {v if not isinstance(v, list) else v}" for k, v in entry.items())
    return ["horizon=0.05", f"attacks=[{{{flow}}}]"]


def _omega_steps(sc, K: int) -> np.ndarray:
    stage = attacks.ActuatorStage([sc], DT)
    u = np.zeros((1, len(sc.robots.initial_position), 2))
    return np.stack([stage.omega(k, u)[0][0] for k in range(K)])


def test_sinusoid_per_step_matches_the_time_table(paper):
    """The per-step stage gives the waveform table of (3.1) the paper's attack defines."""
    t = np.arange(12000) * DT
    table = attacks.from_scenario(paper.attacks[0]).signal(t, 9)
    steps = _omega_steps(paper, t.size)
    np.testing.assert_allclose(steps, table, rtol=0, atol=1e-15)
    assert np.all(steps[t < 5.0] == 0) and np.all(steps[t >= 10.0] == 0)
    assert np.abs(steps[(t >= 5) & (t < 10)][:, [3, 6]]).max() == pytest.approx(0.5, abs=1e-6)


def test_ramp_and_bias_by_hand():
    sc = paper_with(*_attack(kind="ramp", amplitude=2.0))
    om = _omega_steps(sc, 50)
    t = np.arange(50) * DT
    inside = (t >= 0.01) & (t < 0.03)
    np.testing.assert_allclose(om[:, 3, 0], np.where(inside, 2.0 * (t - 0.01), 0.0),
                               atol=1e-15)
    assert np.all(om[:, :, 1] == 0) and np.all(np.delete(om, 3, axis=1) == 0)
    sc = paper_with(*_attack(kind="bias", amplitude=-0.7))
    np.testing.assert_array_equal(_omega_steps(sc, 50)[:, 3, 0], np.where(inside, -0.7, 0.0))


def test_noise_is_seeded_and_has_its_standard_deviation():
    over = _attack(kind="noise", amplitude=0.3, start=0.0, stop=5.0, seed=11)
    over[0] = "horizon=5.0"
    a = _omega_steps(paper_with(*over), 5000)[:, 3, 0]
    b = _omega_steps(paper_with(*over), 5000)[:, 3, 0]
    np.testing.assert_array_equal(a, b)
    assert abs(a.std() - 0.3) < 0.02 and abs(a.mean()) < 0.02
    other = _omega_steps(paper_with(*over[:-1], over[-1].replace("seed: 11", "seed: 12")),
                         5000)[:, 3, 0]
    assert not np.array_equal(a, other)


def test_bernoulli_holds_each_draw_for_its_period():
    over = _attack(kind="bernoulli", amplitude=1.5, start=0.0, stop=4.0, period=0.01,
                   probability=0.3, seed=3)
    over[0] = "horizon=4.0"
    om = _omega_steps(paper_with(*over), 4000)[:, 3, 0]
    assert set(np.unique(om)) <= {0.0, 1.5}
    blocks = om.reshape(400, 10)
    assert np.all(blocks == blocks[:, :1])                     # constant within a period
    assert abs((blocks[:, 0] > 0).mean() - 0.3) < 0.08


def test_replay_plays_back_the_recorded_command():
    over = _attack(kind="replay", record_start=0.005, record_stop=0.010, start=0.020,
                   stop=0.035)
    a = Simulation(paper_with(*over)).run().arrays
    recorded = a["u_cmd"][5:10, 3, 0]
    np.testing.assert_allclose(a["u_applied"][20:35, 3, 0], np.tile(recorded, 3), atol=1e-12)
    np.testing.assert_allclose(a["attack"][20:35, 3, 0],
                               np.tile(recorded, 3) - a["u_cmd"][20:35, 3, 0], atol=1e-12)
    assert np.all(a["attack_active"][20:35, 3] == 1) and np.all(a["attack_active"][:20] == 0)


def test_sensor_spoof_is_logged_and_seen_by_the_observer():
    over = _attack(kind="bias", target="sensor", amplitude=0.2)
    a = Simulation(paper_with(*over)).run().arrays
    clean = Simulation(paper_with("horizon=0.05", "attacks=[]")).run().arrays
    t = a["t"]
    inside = (t >= 0.01) & (t < 0.03)
    np.testing.assert_array_equal(a["sensor_attack"][:, 3, 0], np.where(inside, 0.2, 0.0))
    assert np.all(a["attack"] == 0)
    assert np.all(a["attack_active"][inside, 3] == 2)
    first = np.argmax(inside)
    np.testing.assert_array_equal(a["pos_hat"][: first + 1], clean["pos_hat"][: first + 1])
    assert np.abs(a["pos_hat"][first + 1:, 3] - clean["pos_hat"][first + 1:, 3]).max() > 1e-6


def _scenario(*entries):
    """The paper scenario, 0.05 s, with ``entries`` as its attacks."""
    data = to_dict(paper_with("horizon=0.05"))
    data["attacks"] = list(entries)
    return from_dict(data)


def _channel(*entries, K=40):
    sc = _scenario(*entries)
    stage = attacks.ChannelStage([sc], DT)
    rng = np.random.default_rng(0)
    sent0 = rng.normal(size=(K, 1, 7, 2))
    sent1 = rng.normal(size=(K, 1, 7, 2))
    got = [stage.apply(k, sent0[k], sent1[k]) for k in range(K)]
    return sent0, sent1, np.stack([g[0] for g in got]), np.stack([g[1] for g in got])


def _entry(**kw):
    e = {"kind": "delay", "target": "broadcast", "robots": [4], "axes": ["x", "y"],
         "start": 0.01, "stop": 0.03}
    e.update(kw)
    return e


def test_broadcast_delay_delivers_the_earlier_state():
    s0, s1, r0, r1 = _channel(_entry(kind="delay", delay=0.004))
    j = 1                                       # robot 4 is follower 2
    np.testing.assert_array_equal(r0[10:30, 0, j], s0[6:26, 0, j])
    np.testing.assert_array_equal(r1[10:30, 0, j], s1[6:26, 0, j])
    np.testing.assert_array_equal(r0[:10], s0[:10])
    np.testing.assert_array_equal(np.delete(r0, j, axis=2), np.delete(s0, j, axis=2))


def test_broadcast_drop_holds_the_last_delivered_state():
    s0, _, r0, _ = _channel(_entry(kind="drop", probability=1.0))
    np.testing.assert_array_equal(r0[10:30, 0, 1], np.repeat(s0[9:10, 0, 1], 20, axis=0))
    np.testing.assert_array_equal(r0[30:], s0[30:])


def test_broadcast_corruption_touches_the_chosen_state_only():
    s0, s1, r0, r1 = _channel(_entry(kind="bias", amplitude=0.5, state="velocity",
                                     axes=["y"]))
    np.testing.assert_array_equal(r0, s0)
    d = r1 - s1
    assert np.allclose(d[10:30, 0, 1, 1], 0.5) and np.count_nonzero(d) == 20


def test_zero_broadcast_attack_reproduces_the_unattacked_run():
    """The received-state form of (4.17) equals its matrix form when nothing is changed."""
    over = _attack(kind="bias", target="broadcast", amplitude=0.0, start=0.0, stop=0.05)
    a = Simulation(paper_with(*over)).run().arrays
    b = Simulation(paper_with("horizon=0.05", "attacks=[]")).run().arrays
    np.testing.assert_allclose(a["pos"], b["pos"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a["u_cmd"], b["u_cmd"], rtol=0, atol=1e-9)
    fi = a["roles"] == 1
    assert np.all(a["broadcast_error"][:, fi] == 0) and np.isnan(a["broadcast_error"][:, ~fi]).all()


@pytest.mark.parametrize("kw, where", [
    ({"kind": "delay", "delay": 0.1}, "attacks[0].target"),
    ({"kind": "delay", "target": "broadcast"}, "attacks[0].delay"),
    ({"kind": "replay"}, "attacks[0].record_start"),
    ({"kind": "replay", "record_start": 0.0, "record_stop": 0.02}, "attacks[0].record_stop"),
    ({"kind": "sinusoid", "amplitude": "null"}, "attacks[0].amplitude"),
    ({"kind": "noise", "target": "radio"}, "attacks[0].target"),
    ({"robots": [4, 6, 4]}, "attacks[0].robots[2]"),
    ({"axes": ["y", "y"]}, "attacks[0].axes[1]"),
])
def test_bad_attack_entries_name_their_key(kw, where):
    with pytest.raises(ScenarioError) as err:
        paper_with(*_attack(**kw))
    assert err.value.path == where


def test_a_robot_or_axis_listed_twice_is_refused_not_counted_twice():
    """[4, 4] once added the value twice on the compiled path and once on the numpy
    path (a fancy-indexed +=): the same scenario gave two ``attack`` logs."""
    for kw in ({"robots": [4, 4]}, {"axes": ["x", "x"]}):
        with pytest.raises(ScenarioError, match="listed twice"):
            paper_with(*_attack(**kw))


@pytest.mark.parametrize("divisor, delay, whole", [
    (1, 0.0004, False), (1, 0.0015, False), (1, 0.003, True),
    (2, 0.003, False), (2, 0.004, True), (3, 0.009, True),
])
def test_a_delay_between_control_steps_is_refused_as_a_latency_is(divisor, delay, whole):
    """A delay attack is buffered per control step (period = timestep x divisor): one of
    0.4 steps would run as no delay while the robots are marked attacked. Refused at its
    key with the words realism.delay.latency gets for the same seconds."""
    period = [f"physics.control_divisor={divisor}", "horizon=0.054"]
    attack = _attack(kind="delay", target="broadcast", delay=delay)[1:]
    latency = [f"realism.delay.latency={delay}", "attacks=[]"]
    if whole:
        sc = paper_with(*period, *attack)
        assert attacks.Injection(sc.attacks[0], [2], 0.001 * divisor, 0,
                                 steps=54).delay_steps == round(delay / 0.001 / divisor)
        paper_with(*period, *latency)
        return
    got = {}
    for name, sets in (("attack", attack), ("latency", latency)):
        with pytest.raises(ScenarioError) as err:
            paper_with(*period, *sets)
        got[name] = err.value
    assert got["attack"].path == "attacks[0].delay"
    assert got["latency"].path == "realism.delay.latency"
    assert got["attack"].message == got["latency"].message == (
        f"{delay} s is not a whole number of control periods of {0.001 * divisor} s")


@pytest.mark.parametrize("divisor, period, steps", [
    (1, 0.0025, None), (1, 0.0015, None), (2, 0.003, None),
    (1, 0.003, 3), (2, 0.004, 2), (1, 0.0, 1),
])
def test_a_bernoulli_hold_between_control_steps_is_refused(divisor, period, steps):
    """A hold of 2.5 control steps was rounded to 2 (and 1.5 to 2) without a word; refused
    at its key as a delay between steps is."""
    sets = [f"physics.control_divisor={divisor}", "horizon=0.054",
            *_attack(kind="bernoulli", period=period)[1:]]
    if steps is None:
        with pytest.raises(ScenarioError) as err:
            paper_with(*sets)
        assert err.value.path == "attacks[0].period"
        assert err.value.message == (f"{period} s is not a whole number of control periods "
                                     f"of {0.001 * divisor} s")
        return
    sc = paper_with(*sets)
    assert attacks.Injection(sc.attacks[0], [2], 0.001 * divisor, 0,
                             steps=54).period == steps


# ----------------------------------------------------------------- registered attack kinds


class _Square:
    """A registered kind: +a / -a alternating every ``params[0]`` s (a second, hand-written
    code path for the expected signal below)."""

    def __init__(self, spec, rows, dt, rng):
        self.spec, self.rows = spec, rows
        self.half = spec.params[0]

    def delta(self, k, t, clean):
        sign = 1.0 if int((t - self.spec.start) // self.half) % 2 == 0 else -1.0
        return np.full((self.rows.size, len(self.spec.axes)), sign * self.spec.amplitude)


@pytest.mark.parametrize("target, key, bit", [("actuator", "attack", 1),
                                              ("sensor", "sensor_attack", 2)])
def test_a_registered_attack_kind_is_logged_like_a_builtin(target, key, bit):
    import fptfc_mj
    from fptfc_mj.sim.core import Simulation

    fptfc_mj.register_attack("square_test", _Square)
    sc = paper_with("horizon=0.05", f"attacks=[{{kind: square_test, target: {target}, "
                    "robots: [4, 6], axes: [y], amplitude: 0.3, params: [0.01], start: 0.01, "
                    "stop: 0.04}]")
    a = Simulation(sc).run().arrays
    t = a["t"]
    inside = (t >= 0.01) & (t < 0.04)
    want = np.where(inside, np.where(((t - 0.01) // 0.01) % 2 == 0, 0.3, -0.3), 0.0)
    np.testing.assert_allclose(a[key][:, [3, 5], 1], np.stack([want, want], 1), atol=1e-15)
    others = [0, 1, 2, 4, 6, 7, 8]
    assert np.abs(a[key][:, :, 0]).max() == 0 and np.abs(a[key][:, others]).max() == 0
    np.testing.assert_array_equal(a["attack_active"][:, 3] & bit, np.where(inside, bit, 0))


def test_an_unknown_attack_kind_names_its_key_and_the_registered_kinds():
    from fptfc_mj.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"^attacks\[0\]\.kind: unknown attack kind "
                       r"'nope'; kinds are: sinusoid, bias, ramp, noise, bernoulli, replay, "
                       r"delay, drop"):
        paper_with("attacks=[{kind: nope, robots: [4], start: 0, stop: 1}]")


def test_a_hand_added_sensor_stage_is_logged_as_an_attack():
    """A stage a user appends to the sensor chain (no ``delta`` / ``active`` of its own):
    what it adds is the sensor_attack ground truth, and its robots are labelled."""

    class Spoof:
        def apply(self, k, w):
            out = w.copy()
            if k >= 3:
                out[:, 4, 0] += 0.25
            return out

    sim = Simulation(paper_with("horizon=0.01"))
    sim.sensor_chain.append(Spoof())
    a = sim.run().arrays
    want = np.zeros_like(a["sensor_attack"])
    want[3:, 4, 0] = 0.25
    np.testing.assert_allclose(a["sensor_attack"], want, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(a["attack_active"][:, 4] & 2, np.where(np.arange(10) >= 3,
                                                                         2, 0))
    assert (a["attack_active"][:, [0, 1, 2, 3, 5, 6, 7, 8]] == 0).all()
