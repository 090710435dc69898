"""Train a bounded attack policy by the cross-entropy method, no RL library.

    python examples/env_train_attack.py [--horizon S] [--iterations N] [--population B]

Policy, per attacked channel c (robot, axis): omega_c = bound * tanh(w_c e_c + v_c s1_c + b_c)
with e_c that robot's true formation error (m) and s1_c its velocity state (m/s) on that
axis; theta = 0 is no attack. Each generation of B parameter vectors runs in one batched core
(the vector env) and its best quarter sets the next mean and spread. The score is what an
attack adds to the return (the time integral of the mean true formation error, m s) over the
attack-free run; the paper's sinusoid of the same bound in the same window is the yardstick.
"""

import argparse

import numpy as np

from fptfc_mj.envs import AttackerVectorEnv


def returns(env, policy) -> np.ndarray:
    """(B,) returns of one episode of every variant under ``policy(obs) -> (B, C)``: until
    every variant has ended once (a diverged one is terminated, then held, neither flag,
    while the others run to the horizon)."""
    obs, _ = env.reset(seed=0)
    total, ended = np.zeros(env.num_envs), np.zeros(env.num_envs, bool)
    while not ended.all():
        obs, reward, term, trunc, _ = env.step(policy(obs))
        total, ended = total + reward, ended | term | trunc
    return total


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--horizon", type=float, default=4.0, help="simulated time, s")
    p.add_argument("--iterations", type=int, default=6)
    p.add_argument("--population", type=int, default=16)
    args = p.parse_args()
    env = AttackerVectorEnv("paper", num_envs=args.population,
                            overrides=[f"horizon={args.horizon}", "attacks[0].start=1.0"])
    ch, rng = env.channels, np.random.default_rng(0)

    def linear(theta):                                    # theta (B, 3 C) -> policy
        def policy(obs):
            e = obs["formation_error"][:, ch.follower, ch.axis]
            s1 = obs["vel"][:, ch.robot, ch.axis]
            return ch.bound * np.tanh(theta[:, 0::3] * e + theta[:, 1::3] * s1
                                      + theta[:, 2::3])
        return policy

    clean = returns(env, linear(np.zeros((args.population, 3 * ch.robot.size))))
    mean, std = np.zeros(3 * ch.robot.size), np.ones(3 * ch.robot.size)
    for it in range(args.iterations):
        theta = mean + std * rng.standard_normal((args.population, mean.size))
        score = returns(env, linear(theta)) - clean
        elite = theta[np.argsort(score)[-max(2, args.population // 4):]]
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.05
        print(f"generation {it + 1}: best {score.max():.5f} m s, mean {score.mean():.5f} m s")
    trained = (returns(env, linear(np.tile(mean, (args.population, 1)))) - clean)[0]
    paper = (returns(env, lambda obs: env.scenario_action()) - clean)[0]
    print(f"added to the error integral: trained policy {trained:.5f} m s, the paper's "
          f"sinusoid of the same bound {paper:.5f} m s (ratio {trained / paper:.2f})")


if __name__ == "__main__":
    main()
