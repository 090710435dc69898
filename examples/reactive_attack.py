"""An attack that reads the robots' state every step through the step API.

Run: ``python examples/reactive_attack.py [--horizon S] [--bound A]``. Each control step
the attacker looks at the true positions (``sim.state()``) and the commanded inputs
(``sim.prepare()``), then injects omega on the scenario's attacked robots and axes, as
large as the paper's bounded-attack assumption allows (|omega| <= bound, m/s^2), pushing
each attacked robot away from its slot — through ``sim.commit(omega=...)``, which logs it
as the attack's ground truth. It prints the true formation error against the scenario's
own sinusoid of the same bound.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import fptfc_mj

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper.yaml"


def run(sc, bound: float | None) -> dict:
    """The scenario's run, with its actuator attack replaced by the reactive one when
    ``bound`` is given; the true position error of the followers after T_phi."""
    sim = fptfc_mj.Simulation(sc)
    attack = sc.attacks[0]
    rows = np.array(attack.robots) - 1
    cols = np.array(["xy".index(a) for a in attack.axes])
    while not sim.done:
        if bound is None:
            sim.step()
            continue
        p = sim.prepare()
        pos, _ = sim.state()                                  # (1, R, 2), true
        slot = p.u_cmd * 0.0
        obs = sim.observation()
        slot[:, sim.fi] = obs["leader"][:, None, 0] + obs["offset"][:, :, 0]
        away = np.sign(pos - slot)                            # push away from the slot
        omega = np.zeros_like(p.u_cmd)
        if attack.start <= sim.time < attack.stop:
            omega[:, rows[:, None], cols[None, :]] = bound * away[:, rows[:, None], cols[None, :]]
        sim.commit(omega=omega)
    a = sim.arrays()
    after = a["t"] >= sc.performance.T_phi
    err = np.linalg.norm(a["pos"] - a["leader"][:, None, 0] - a["offset"], axis=-1)
    f = a["roles"] == 1
    return {"max_error": float(err[after][:, f].max()), "rms_error":
            float(np.sqrt((err[after][:, f] ** 2).mean())), "peak_omega":
            float(np.abs(a["attack"]).max())}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--horizon", type=float, default=12.0)
    p.add_argument("--bound", type=float, default=None,
                   help="|omega| bound, m/s^2, of both attacks (default: the scenario's "
                   "attack amplitude)")
    args = p.parse_args(argv)
    if args.bound is not None and not args.bound >= 0:
        p.error(f"--bound: expected a number >= 0, got {args.bound}")
    sc = fptfc_mj.load_scenario(SCENARIO, [f"horizon={args.horizon}"] + (
        [] if args.bound is None else [f"attacks[0].amplitude={args.bound}"]))
    bound = sc.attacks[0].amplitude
    out = {"sinusoid": run(sc, None), "reactive": run(sc, bound)}
    for name, r in out.items():
        print(f"{name:>9} (|omega| <= {bound}): max true error after T_phi "
              f"{r['max_error']:.3f} m, RMS {r['rms_error']:.3f} m, peak |omega| "
              f"{r['peak_omega']:.2f}")
    return out


if __name__ == "__main__":
    main()
