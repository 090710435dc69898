"""Sweep throughput beside physics-only Batch stepping, and 1000 robots against real time,
measured in one run and printed as ratios.

1. Throughput: ``batch`` variants of the paper scenario (T_phi spread, as in
   scenarios/sweeps/tphi.yaml) stepped together by the batched core (``Simulation.run``:
   a block of :data:`fptfc_mj.stage.BLOCK` variants at a time), in variant-steps per
   second, beside physics alone: ``mujoco.batch.Batch`` of the same model stepping ``batch``
   simulations with ctrl held (one thread, as the sweep runs here); the two in turn
   ``--repeats`` times, the fastest of each. Beside them, the same run with every variant
   in every call (``Simulation.block = None``), and ``Batch`` of one block's simulations
   stepping as many simulation-steps (the stricter floor: MuJoCo's own batch, blocked).
   The same variants as a sweep file of them runs them (its planner's cuts, the sweep's
   default batch): beside ``Batch`` of as many simulations as a cut, and of all of them.
2. 1000 robots: the generated swarm (scenarios/swarm_1000.yaml, knn graph), control every
   1 ms physics step: the loop's cost per step against the 1 ms of simulated time it
   covers, beside mj_step of the same model alone; with 9 and 100 robots for the scaling;
   and the 1000 robots again at the scenario's own control rate (every second step).
   Each row is the fastest of ``--repeats`` runs, loop and mj_step alike, taken in turn on
   one scene, and each stage's cost the smallest of as many instrumented runs (the machine
   is shared: a single run moves by 10-30% with the load).

Run: python benchmarks/bench_sweep.py [--batch 256] [--steps 1000] [--swarm-steps 300]
     [--repeats 3] [--swarm-only] [--json PATH]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time

import mujoco
import mujoco.batch
import numpy as np
from _core import build_scene, physics_only, run_batched, run_single

from fptfc_mj import mjsetup, paths
from fptfc_mj.scenario import load


def batch_physics(model: mujoco.MjModel, nsim: int, steps: int, *,
                  timers: bool = False) -> float:
    """Simulation-steps per second of Batch(model, nsim, 1 thread), ctrl held; MuJoCo's
    profiling timers off as the simulation steps, or on (``timers``: the bindings'
    default, as a bare script runs Batch)."""
    b = mujoco.batch.Batch(model, nsim, nthread=1, persistent=True)
    b.reset(keyframe=0)
    b.bind("ctrl")[:] = np.random.default_rng(0).uniform(-1, 1, (nsim, model.nu))
    with contextlib.nullcontext() if timers else mjsetup.untimed():
        start = time.perf_counter()
        for _ in range(steps):
            b.step(stage=mujoco.mjtStage.mjSTAGE_VEL)
        return nsim * steps / (time.perf_counter() - start)


def throughput(batch: int, steps: int, repeats: int = 3) -> dict:
    horizon = steps * 0.001
    values = np.linspace(0.5, 4.0, batch)
    variants = [load(paths.SCENARIOS / "paper.yaml",
                     [f"horizon={horizon!r}", f"performance.T_phi={float(v)!r}"])
                for v in values]
    scene = build_scene(variants[0])
    runs, physics, timed, whole, small = [], [], [], [], []
    for i in range(repeats):   # in turn, the fastest of each (a shared machine)
        run = run_batched(variants, scene, profile=i == repeats - 1)
        runs.append(batch * run["steps"] / run["seconds"])
        physics.append(batch_physics(scene.model, batch, run["steps"]))
        timed.append(batch_physics(scene.model, batch, run["steps"], timers=True))
        unblocked = run_batched(variants, scene, block=None)
        whole.append(batch * unblocked["steps"] / unblocked["seconds"])
        if run["blocked"]:      # Batch of one block's simulations, as many steps in all
            small.append(batch_physics(scene.model, run["block"],
                                       run["steps"] * batch // run["block"]))
    batched, physics_best, timed_best = max(runs), max(physics), max(timed)
    block = run["block"] if run["blocked"] else None
    return {"batch": batch, "steps": run["steps"], "batched_variant_steps_per_s": batched,
            "batch_physics_sim_steps_per_s": physics_best, "ratio": batched / physics_best,
            "batch_physics_timed_sim_steps_per_s": timed_best,
            "ratio_to_timed": batched / timed_best, "blocked": run["blocked"], "block": block,
            "unblocked_variant_steps_per_s": max(whole),
            "unblocked_ratio": max(whole) / physics_best,
            "batch_of_block_sim_steps_per_s": max(small) if small else None,
            "ratio_to_batch_of_block": batched / max(small) if small else None,
            "batched_runs": runs, "batch_physics_runs": physics, "unblocked_runs": whole,
            "stepping": run["stepping"], "stages_us": run["stages_us"],
            "kernels_us": run.get("kernels_us", {}),
            "staged_us_per_step": run.get("staged_us_per_step"),
            "staged_variant_steps_per_s": (batch * 1e6 / run["staged_us_per_step"]
                                           if run.get("staged_us_per_step") else None)}


def as_planned(batch: int, steps: int, physics_256: float, repeats: int = 3) -> dict:
    """The same ``batch`` variants as a sweep file of them runs them: cut by the sweep's own
    planner (its default ``batch``, one worker), each cut stepped on its own batched core in
    turn; beside ``Batch`` of as many simulations as a cut holds, and ``physics_256`` (the
    sim-steps per second of ``Batch`` of all of them)."""
    import tempfile
    from pathlib import Path

    from fptfc_mj.scenario import from_dict
    from fptfc_mj.studies.sweep import engine, spec

    values = [float(v) for v in np.linspace(0.5, 4.0, batch)]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "tphi.yaml"
        path.write_text(json.dumps({"name": "tphi", "base": str(paths.SCENARIOS / "paper.yaml"),
                                    "set": [f"horizon={steps * 0.001!r}"],
                                    "grid": {"performance.T_phi": values}}))
        sweep = spec.load(path)
        tasks = engine.plan(sweep, list(sweep.variants), workers=1)
    cuts = [[from_dict(d) for d in task.data] for task in tasks]
    scene = build_scene(cuts[0][0])
    size = max(len(c) for c in cuts)
    runs, physics = [], []
    for _ in range(repeats):
        seconds = 0.0
        for cut in cuts:
            run = run_batched(cut, scene)
            seconds += run["seconds"]
        runs.append(batch * run["steps"] / seconds)
        physics.append(batch_physics(scene.model, size, run["steps"] * batch // size))
    best, same = max(runs), max(physics)
    return {"cuts": len(cuts), "cut_size": size, "variant_steps_per_s": best,
            "batch_physics_same_size_sim_steps_per_s": same, "ratio_same_size": best / same,
            "ratio_to_batch_of_all": best / physics_256, "runs": runs, "physics_runs": physics}


def swarm(followers: int, steps: int, *, profile: bool = False, repeats: int = 1,
          shipped_rate: bool = False) -> dict:
    """The loop's cost per 1 ms physics step of the generated swarm; control every physics
    step, or with ``shipped_rate`` at the scenario's own rate (every second step)."""
    rate = [] if shipped_rate else ["physics.control_divisor=1"]
    sc = load(paths.SCENARIOS / "swarm_1000.yaml",
              [f"swarm.followers={followers}", f"horizon={steps * 0.001!r}", *rate,
               "attacks=[]"])
    start = time.perf_counter()
    scene = build_scene(sc)
    build = time.perf_counter() - start
    loops, physics, profiles = [], [], []
    for _ in range(repeats):
        run = run_single(sc, scene, profile=profile)
        loops.append(run["us_per_step"] * run["steps"] / run["physics_steps"])
        physics.append(physics_only(scene.xml, steps))
        profiles.append(run.get("stages_us"))
    loop_us, mj_us = min(loops), min(physics)
    out = {"robots": followers + 1, "loop_us_per_step": loop_us,
           "control_divisor": sc.physics.control_divisor, "mj_step_us_per_step": mj_us,
           "build_s": build, "real_time_factor": 1000.0 / loop_us, "loop_runs_us": loops,
           "mj_step_runs_us": physics, "rest_us_per_step": loop_us - mj_us,
           "stepping": run["stepping"]}
    if run.get("staged_us_per_step"):
        out["staged_us_per_step"] = run["staged_us_per_step"]
    if profile:  # each stage's least disturbed figure
        out["stages_us"] = {k: min(p[k] for p in profiles) for k in profiles[0]}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--swarm-steps", type=int, default=300)
    p.add_argument("--repeats", type=int, default=3, help="runs per robot count (fastest)")
    p.add_argument("--swarm-only", action="store_true", help="the robot-count rows alone")
    p.add_argument("--json")
    a = p.parse_args()
    t = None
    if not a.swarm_only:
        t = throughput(a.batch, a.steps, a.repeats)
        print(f"sweep, paper scenario, {a.batch} variants x {t['steps']} steps: batched core "
              f"{t['batched_variant_steps_per_s']:.0f} variant-steps/s, physics-only Batch "
              f"{t['batch_physics_sim_steps_per_s']:.0f} sim-steps/s (MuJoCo's profiling timers "
              f"off, as the core steps): ratio {t['ratio']:.2f}; Batch with the bindings' "
              f"default timers {t['batch_physics_timed_sim_steps_per_s']:.0f}: ratio "
              f"{t['ratio_to_timed']:.2f}")
        if t["blocked"]:
            print(f"    stepped {t['block']} variants at a time; every variant in every call "
                  f"{t['unblocked_variant_steps_per_s']:.0f} variant-steps/s: ratio "
                  f"{t['unblocked_ratio']:.2f}; beside Batch of {t['block']} simulations "
                  f"({t['batch_of_block_sim_steps_per_s']:.0f} sim-steps/s, as many steps): "
                  f"ratio {t['ratio_to_batch_of_block']:.2f}")
        if t["staged_variant_steps_per_s"]:
            print(f"    compiled; the same batch through the stages' apply "
                  f"{t['staged_variant_steps_per_s']:.0f} variant-steps/s, by stage:")
        for stage, us in t["stages_us"].items():
            print(f"    {stage:<24}{us:10.1f} µs per batch step")
        kernels = t["kernels_us"]
        if kernels:
            print("    each stage's kernels alone over the whole batch (every variant in every "
                  "call), µs per variant-step:")
            for stage, us in kernels.items():
                print(f"    {stage:<24}{us / a.batch:10.2f}")
            physics = kernels.get("plant.physics", 0.0) / a.batch
            rest = sum(kernels.values()) / a.batch - physics
            batch_us = 1e6 / t["batch_physics_sim_steps_per_s"]
            t["bound"] = batch_us / (physics + rest)
            print(f"    the kernels but the physics {rest:.2f} µs a variant-step beside the "
                  f"physics kernel's {physics:.2f} and Batch's {batch_us:.2f}: the loop that "
                  f"steps every variant in every call reaches at most {t['bound']:.2f} of "
                  f"Batch")
        p = t["as_planned"] = as_planned(a.batch, a.steps, t["batch_physics_sim_steps_per_s"],
                                         a.repeats)
        print(f"  the same {a.batch} variants as a sweep file runs them ({p['cuts']} cuts of "
              f"{p['cut_size']}, the sweep's default batch): {p['variant_steps_per_s']:.0f} "
              f"variant-steps/s; / Batch of {p['cut_size']}: {p['ratio_same_size']:.2f}, "
              f"/ Batch of {a.batch}: {p['ratio_to_batch_of_all']:.2f}")
    rows = [swarm(n, a.swarm_steps, profile=n == 999, repeats=a.repeats) for n in (8, 99, 999)]
    print(f"swarm, knn grid, {a.swarm_steps} steps of 1 ms, fastest of {a.repeats} runs:")
    for r in rows:
        print(f"  {r['robots']:>5} robots: loop {r['loop_us_per_step']:8.0f} µs/step, mj_step "
              f"{r['mj_step_us_per_step']:6.0f} µs (rest {r['rest_us_per_step']:6.0f} µs), "
              f"{r['real_time_factor']:.2f} x real time (build {r['build_s']:.1f} s)")
    for stage, us in rows[-1]["stages_us"].items():
        print(f"    {stage:<24}{us:10.1f} µs/step")
    shipped = swarm(999, a.swarm_steps, repeats=a.repeats, shipped_rate=True)
    print(f"  1000 robots at swarm_1000.yaml's own control rate (every "
          f"{shipped['control_divisor']} physics steps): {shipped['loop_us_per_step']:.0f} µs "
          f"per 1 ms step, mj_step {shipped['mj_step_us_per_step']:.0f} µs, "
          f"{shipped['real_time_factor']:.2f} x real time")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"throughput": t, "scaling": rows, "swarm_as_shipped": shipped}, fh,
                      indent=2)


if __name__ == "__main__":
    main()
