"""The paper's controller as a PettingZoo policy (fptfc_mj.envs.FormationEnv).

    python examples/env_reference_formation.py [--horizon S]

One agent per follower; each takes ``env.reference_action(agent)``, the scenario controller's
command for it, so the rollout is the paper's closed loop. Prints each agent's return (minus
the time integral of its true consensus error, m s) and the true formation error at the end.
"""

import argparse

import numpy as np

from fptfc_mj.envs import FormationEnv


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--horizon", type=float, default=3.0, help="simulated time, s")
    args = p.parse_args()
    env = FormationEnv("paper", overrides=[f"horizon={args.horizon}"])
    observations, _ = env.reset(seed=0)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        actions = {agent: env.reference_action(agent) for agent in env.agents}
        observations, rewards, _, _, _ = env.step(actions)
        for agent, r in rewards.items():
            returns[agent] += r
    for agent, total in returns.items():
        neighbours = env.observation_space(agent).spaces.get("neighbours")
        n_in = 0 if neighbours is None else neighbours.shape[0]
        print(f"{agent}: {n_in} in-neighbour(s), return {total:.4f} m s")
    a = env.arrays()
    fi = a["roles"] == 1
    err = np.linalg.norm(a["pos"][-1, fi] - a["leader"][-1, 0] - a["offset"][-1, fi], axis=-1)
    print(f"true formation error at t = {a['t'][-1]:.3f} s: max {err.max():.4f} m")


if __name__ == "__main__":
    main()
