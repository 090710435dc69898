"""Step-loop cost beside physics-only mj_step of the same model.xml, measured in one run, on
the paper scenario and on paper_realistic (every realism effect on), and on the wheeled
robots (paper_omni3, paper_diffdrive), with the cost of each stage of the step; and the
paper scenario with a plug-in controller (examples/custom_controller.py) with its compiled
kernels and as plain Python (``pd_luenberger_numpy``, stepped staged).

The ratio compares the loop with ``mj_step`` (MuJoCo's C loop) over the same number of
physics steps (paper_realistic controls every 10th physics step), each the fastest of
:data:`REPEATS` runs taken in turns. The wheeled rows add the same run with
the plant's firmware on its numpy path (a Python loop over the physics steps calling the
bindings), beside the compiled substep loop.

Run: python benchmarks/bench_loop.py [--horizon S] [--json PATH] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import json

from _core import physics_only, run_single

from fptfc_mj import paths
from fptfc_mj.scenario import load
from fptfc_mj.sim.core import Simulation

SCENARIOS = ("paper", "paper_realistic", "paper_omni3", "paper_diffdrive")
#: the scenarios on the wheeled robots (their plant has a numpy path to compare with)
WHEELED = ("paper_omni3", "paper_diffdrive")


def numpy_firmware_us(sc) -> float:
    """µs per control step of a run of ``sc`` with the wheeled plant's firmware on its
    numpy path (the controller as in the compiled run)."""
    sim = Simulation(sc)
    sim.plant.compiled = False
    sim.run()
    return 1e6 * sim.loop_seconds / sim.K


#: runs of the loop and of mj_step, in turns; each figure is the fastest (the machine's other
#: tenants only ever slow a run down, and they come and go within a minute)
REPEATS = 3


def measure(name: str, horizon: float) -> dict:
    sc = load(paths.SCENARIOS / f"{name}.yaml", [f"horizon={horizon}"])
    run = run_single(sc, profile=True)
    loops, physics, timed = [run["us_per_step"]], [], []
    for i in range(REPEATS):
        if i:
            loops.append(run_single(sc)["us_per_step"])
        physics.append(physics_only(run["xml"], run["physics_steps"]))
        timed.append(physics_only(run["xml"], run["physics_steps"], timers=True))
    loop_us, phys_us, timed_us = min(loops), min(physics), min(timed)
    row = {"scenario": name, "loop_us_per_step": loop_us, "loop_runs_us": loops,
           "mj_step_runs_us": physics,
           "control_steps": run["steps"], "physics_steps": run["physics_steps"],
           "mj_step_us": phys_us, "mj_step_timed_us": timed_us,
           "ratio": loop_us * run["steps"] / (phys_us * run["physics_steps"]),
           "ratio_to_timed": loop_us * run["steps"] / (timed_us * run["physics_steps"]),
           "stepping": run["stepping"], "staged_us_per_step": run.get("staged_us_per_step"),
           "stages_us": run["stages_us"], "kernels_us": run.get("kernels_us", {})}
    if name in WHEELED:
        row["numpy_firmware_us_per_step"] = numpy_firmware_us(sc)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--horizon", type=float, default=5.0)
    p.add_argument("--json")
    p.add_argument("--only", nargs="+", choices=SCENARIOS, help="these scenarios alone")
    a = p.parse_args()
    rows = {}
    for name in a.only or SCENARIOS:
        r = rows[name] = measure(name, a.horizon)
        print(f"{name}: loop {r['loop_us_per_step']:.1f} µs per control step, mj_step "
              f"{r['mj_step_us']:.1f} µs x {r['physics_steps'] // r['control_steps']} per "
              f"control step: ratio {r['ratio']:.2f} x (mj_step with MuJoCo's profiling "
              f"timers off, as the core steps; with the bindings' default timers "
              f"{r['mj_step_timed_us']:.1f} µs: {r['ratio_to_timed']:.2f} x)")
        if r["staged_us_per_step"] is not None:
            print("    compiled; each stage's kernels alone, µs per control step:")
            for stage, us in r["kernels_us"].items():
                print(f"    {stage:<24}{us:8.2f}")
            print(f"    the same run through the stages' apply "
                  f"{r['staged_us_per_step']:.1f} µs per control step, by stage:")
        else:
            print(f"    {r['stepping']}; by stage:")
        for stage, us in r["stages_us"].items():
            print(f"    {stage:<24}{us:8.1f} µs/step")
        if "numpy_firmware_us_per_step" in r:
            numpy_us = r["numpy_firmware_us_per_step"]
            print(f"    the firmware on its numpy path: loop {numpy_us:.1f} µs per control "
                  f"step, {numpy_us / r['loop_us_per_step']:.2f} x the compiled loop")
    if not a.only:
        rows["plugin"] = plugin(a.horizon)
        r = rows["plugin"]
        print(f"plug-in controller (examples/custom_controller.py) on paper: with its kernels "
              f"{r['kernel_us']:.1f} µs per control step ({r['kernel_stepping']}), plain "
              f"Python {r['python_us']:.1f} µs ({r['python_stepping']}): "
              f"{r['python_us'] / r['kernel_us']:.1f} x")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=2)


def plugin(horizon: float) -> dict:
    """The example plug-in controller with its kernels and without (a warm-up run each)."""
    import runpy

    runpy.run_path(str(paths.ROOT / "examples" / "custom_controller.py"))
    out = {}
    for key, kind in (("kernel", "pd_luenberger"), ("python", "pd_luenberger_numpy")):
        sc = load(paths.SCENARIOS / "paper.yaml", [f"horizon={horizon}",
                                                   f"controller.kind={kind}"])
        run = run_single(sc)
        out[f"{key}_us"], out[f"{key}_stepping"] = run["us_per_step"], run["stepping"]
    return out


if __name__ == "__main__":
    main()
