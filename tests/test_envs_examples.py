"""The environment examples run (short horizons) and print what they claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(name: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(ROOT / "examples" / name), *args], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_random_attacker_example():
    text = run("env_random_attacker.py", "--horizon", "1.2")
    assert ("channels: follower_4 x, follower_4 y, follower_7 x, follower_7 y; bound 0.5 m/s^2"
            in text)
    random_, paper = map(float, re.search(r"random ([\d.]+) m s, paper's sinusoid ([\d.]+)",
                                          text).groups())
    assert random_ > 0 and paper > 0


def test_reference_formation_example():
    text = run("env_reference_formation.py", "--horizon", "0.2")
    assert text.count("return") == 7 and "follower_3: 0 in-neighbour(s)" in text
    assert "true formation error at t = 0.199 s" in text


def _trained_and_paper(text: str) -> tuple[float, float]:
    m = re.search(r"trained policy (-?[\d.]+) m s, the paper's sinusoid of the same bound "
                  r"(-?[\d.]+) m s", text)
    return float(m.group(1)), float(m.group(2))


def test_train_attack_example_runs():
    text = run("env_train_attack.py", "--horizon", "1.1", "--iterations", "1",
               "--population", "4")
    assert "generation 1:" in text
    _trained_and_paper(text)


def test_train_attack_returns_end_when_a_variant_diverges_before_the_others():
    # its loop waited for every flag at one step: a diverged variant (terminated once, then
    # held with neither flag) never had one at the horizon, so it ran on through the next
    # episodes forever, summing their rewards
    import importlib.util

    import numpy as np

    from fptfc_mj.envs import AttackerVectorEnv

    spec = importlib.util.spec_from_file_location("train", ROOT / "examples" /
                                                  "env_train_attack.py")
    train = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train)
    env = AttackerVectorEnv("paper", num_envs=2, overrides=[
        "horizon=0.02", "attacks[0].start=0.0", "attacks[0].bound=1e200"])
    steps = []

    def policy(obs):
        steps.append(1)
        assert len(steps) <= env.game.K, "ran past the horizon"
        return np.array([[1e200] * 4, [0.0] * 4])

    total = train.returns(env, policy)
    single = AttackerVectorEnv("paper", num_envs=1, overrides=["horizon=0.02"])
    clean = train.returns(single, lambda obs: np.zeros((1, 4)))
    assert len(steps) == env.game.K and total[0] == 0.0 and total[1] == clean[0]


@pytest.mark.slow
def test_trained_attack_beats_the_papers_sinusoid():
    trained, paper = _trained_and_paper(run("env_train_attack.py"))
    assert trained > 2.0 * paper > 0.0
