"""A random attack agent against the paper's formation (fptfc_mj.envs.AttackerEnv).

    python examples/env_random_attacker.py [--horizon S]

Each control step the agent draws omega uniformly within the bound on the attacked robots
and axes (those of scenarios/paper.yaml's attack, inside its window); it prints the return
(the time integral of the mean true formation error, m s) beside that of the paper's own
sinusoid of the same bound.
"""

import argparse

import gymnasium
import numpy as np

import fptfc_mj.envs  # noqa: F401  (registers fptfc_mj/Attacker-v0)


def rollout(env, policy, seed: int = 0) -> float:
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += reward
        done = terminated or truncated
    return total


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--horizon", type=float, default=4.0, help="simulated time, s")
    args = p.parse_args()
    env = gymnasium.make("fptfc_mj/Attacker-v0", scenario="paper",
                         overrides=[f"horizon={args.horizon}", "attacks[0].start=1.0"])
    rng = np.random.default_rng(0)
    space = env.action_space
    random_return = rollout(env, lambda obs: rng.uniform(space.low, space.high))
    paper_return = rollout(env, lambda obs: env.unwrapped.scenario_action())
    print(f"channels: {', '.join(env.unwrapped.channels.labels)}; bound "
          f"{space.high.max():g} m/s^2")
    print(f"return (integral of the mean true formation error): random {random_return:.4f} "
          f"m s, paper's sinusoid {paper_return:.4f} m s")


if __name__ == "__main__":
    main()
