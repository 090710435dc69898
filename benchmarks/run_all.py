"""Every benchmark in one command, each target of the speed issue beside its limit measured
in the same run, as ratios, with met / not met and, where not met, what limits it.

Run: python benchmarks/run_all.py [--json PATH] [--quick]

Every floor (``mj_step``, ``Batch``) steps with MuJoCo's profiling timers off, as the
simulation does (:func:`fptfc_mj.mjsetup.untimed`): the same physics work; each ratio
against the floor with the bindings' default timers on (what a bare script of ``mj_step``
gets) is printed beside it.

``--quick`` shortens every measurement (2 s horizons, 64 variants, a 4 s main job); the
ratios are noisier but the same quantities. The commands (the main job among them) are
timed from outside, as processes (``bench_commands.py``).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _run(script: str, *args: str) -> dict:
    with tempfile.NamedTemporaryFile(suffix=".json") as fh:
        subprocess.run([sys.executable, str(HERE / script), *args, "--json", fh.name],
                       check=True, cwd=HERE)
        return json.loads(Path(fh.name).read_text())


def _top(stages: dict[str, float], n: int = 4) -> str:
    """The ``n`` costliest stages of a profile, physics excluded: where the time goes."""
    rows = sorted(((k, v) for k, v in stages.items() if k != "plant.physics"),
                  key=lambda kv: -kv[1])
    return ", ".join(f"{k} {v:.1f} µs" for k, v in rows[:n])


def _where(run: dict, per: str, physics_us: float | None = None) -> str:
    """What a run's time goes to: a compiled run's physics and costliest kernels (and what
    the stages' apply would take), or the costliest stages of a staged run."""
    if run.get("stepping") != "compiled":
        return f"{run.get('stepping', 'staged')}; per {per}: " + _top(run["stages_us"])
    text = "compiled"
    if physics_us is not None:
        text += f"; physics alone {physics_us:.1f} µs per {per}"
    if run.get("kernels_us"):
        text += "; costliest kernels: " + _top(run["kernels_us"])
    staged = run.get("staged_us_per_step")
    if staged:
        text += f" (through the stages' apply: {staged:.0f} µs per {per})"
    return text


def targets(r: dict) -> list[tuple[str, str, str, bool, str]]:
    """(what, measured, target, met, what limits it) per target of the issue."""
    out = []
    for name in ("paper", "paper_realistic", "paper_omni3", "paper_diffdrive"):
        loop = r["loop"][name]
        ratio = loop["ratio"]
        out.append((f"step loop / mj_step, {name}",
                    f"{ratio:.2f} x ({loop['loop_us_per_step']:.1f} µs vs "
                    f"{loop['physics_steps'] // loop['control_steps']} x "
                    f"{loop['mj_step_us']:.1f} µs; {loop['stepping']}; against mj_step with "
                    f"the bindings' default timers {loop['ratio_to_timed']:.2f} x)", "<= 2 x",
                    ratio <= 2.0,
                    _where(loop, "control step", loop["mj_step_us"] * loop["physics_steps"]
                           / loop["control_steps"])))
    plug = r["loop"].get("plugin")
    if plug:
        out.append(("plug-in controller (examples/custom_controller.py), plain Python / with "
                    "its kernels", f"{plug['python_us'] / plug['kernel_us']:.1f} x "
                    f"({plug['python_us']:.0f} µs vs {plug['kernel_us']:.1f} µs per step)",
                    "reported", True, plug["python_stepping"]))
    sw = r["sweep"]["throughput"]
    per_step_phys = 1e6 * sw["batch"] / sw["batch_physics_sim_steps_per_s"]
    where = _where(sw, "batch step", per_step_phys)
    if sw.get("bound"):
        where += (f"; the kernels alone over the whole batch (physics kernel + the rest) "
                  f"bound its loop of every variant in every call at {sw['bound']:.2f}")
    blocks = ""
    if sw.get("blocked"):
        blocks = (f"; {sw['block']} variants at a time; every variant in every call "
                  f"{sw['unblocked_ratio']:.2f}; / Batch of {sw['block']}: "
                  f"{sw['ratio_to_batch_of_block']:.2f}")
    out.append((f"batched sweep {sw['batch']} variants / physics-only Batch",
                f"{sw['ratio']:.2f} (against Batch with the bindings' default timers "
                f"{sw['ratio_to_timed']:.2f}{blocks})", ">= 0.8", sw["ratio"] >= 0.8, where))
    planned = sw.get("as_planned")
    if planned:
        out.append((f"the same {sw['batch']} variants as a sweep file runs them "
                    f"({planned['cuts']} cuts of {planned['cut_size']}) / physics-only Batch "
                    f"of {planned['cut_size']}", f"{planned['ratio_same_size']:.2f}",
                    "reported", True, f"/ Batch of {sw['batch']}: "
                    f"{planned['ratio_to_batch_of_all']:.2f}"))
    big = r["sweep"]["scaling"][-1]
    out.append((f"{big['robots']} robots at a 1 kHz step / real time",
                f"{big['real_time_factor']:.2f} x ({big['loop_us_per_step']:.0f} µs per 1 ms "
                f"step)", ">= 1.2 x", big["real_time_factor"] >= 1.2,
                f"mj_step of that model alone {big['mj_step_us_per_step']:.0f} µs; "
                + _where(big, "step")))
    shipped = r["sweep"].get("swarm_as_shipped")
    if shipped:
        out.append((f"{shipped['robots']} robots, swarm_1000.yaml's own control rate (every "
                    f"{shipped['control_divisor']} physics steps) / real time",
                    f"{shipped['real_time_factor']:.2f} x ({shipped['loop_us_per_step']:.0f} "
                    "µs per 1 ms step)", "reported", True,
                    f"mj_step of that model alone {shipped['mj_step_us_per_step']:.0f} µs"))
    c = r["commands"]
    step = c["per_step"]
    out.append(("`run --no-video --no-figures --no-report` per simulated step from outside / "
                "mj_step", f"{step['ratio']:.1f} x ({step['us_per_step_from_outside']:.0f} µs "
                f"vs {step['mj_step_us']:.1f} µs; against mj_step with the bindings' default "
                f"timers {step['ratio_to_timed']:.1f} x)", "<= 3 x", step["ratio"] <= 3.0,
                "per simulated step, by phase: " + ", ".join(
                    f"{k} {v:.0f} µs" for k, v in step["us_per_step_by_phase"].items())))
    st = c["startup"]
    kernels = c["kernels"]
    why = (f"imports {c['imports']['total_ms']:.0f} ms (" + ", ".join(
        f"{k} {v:.0f}" for k, v in list(c["imports"]["self_ms_by_package"].items())[:5])
        + "; numba and scipy: " + ", ".join(
            f"{k} {'imported' if c['imports']['imported'].get(k) else 'not imported'}"
            for k in ("numba", "scipy")) + " (the numpy path, compiled='auto'); "
        f"numba and the kernels would add {kernels['kernel_load_s']:.2f} s")
    out.append(("smallest run (`--horizon 0.1`, no outputs) / `python -c 'import mujoco, "
                "numpy'`", f"{st['smallest_ratio']:.2f} x ({st['smallest_run_s']:.2f} s vs "
                f"{st['import_floor_s']:.2f} s)", "<= 3 x", st["smallest_ratio"] <= 3.0, why))
    out.append(("`check` / the import floor", f"{st['check_ratio']:.2f} x "
                f"({st['check_s']:.2f} s)", "<= 2 x", st["check_ratio"] <= 2.0,
                "the scenario's loading and its checks, imports above all (numba and scipy "
                "are not imported)"))
    job = c["job"]
    out.append(("main job `fptfc-mj run scenarios/paper.yaml` / a bare Renderer's process, "
                "same frames", f"{job['ratio']:.2f} ({job['job_s']:.0f} s vs "
                f"{job['bare_renderer_s']:.0f} s, {job['frames']} frames)",
                "<= 1.3 (stretch 1.0)", job["ratio"] <= 1.3,
                "phases: " + ", ".join(f"{k} {v:.1f} s" for k, v in job["phases"].items())))
    wj = c.get("wheeled_job")
    if wj:
        out.append(("wheeled run folder `fptfc-mj run scenarios/paper_omni3.yaml` / a bare "
                    "Renderer's process, same frames", f"{wj['ratio']:.2f} ({wj['job_s']:.0f} s "
                    f"vs {wj['bare_renderer_s']:.0f} s, {wj['frames']} frames)", "<= 1.5",
                    wj["ratio"] <= 1.5,
                    "phases: " + ", ".join(f"{k} {v:.1f} s" for k, v in wj["phases"].items())))
    v = r["video"]["1280x720"]
    out.append(("video 1280x720 / bare Renderer", f"{v['ratio']:.2f} ({v['video_fps']:.1f} vs "
                f"{v['bare_renderer_fps']:.1f} fps)", ">= 0.8", v["ratio"] >= 0.8,
                f"render {v.get('render_ms_per_frame', float('nan')):.1f} ms/frame, bare "
                f"{1000 / v['bare_renderer_fps']:.1f} ms/frame"))
    e = r.get("envs")
    if e:
        out.append((f"vector env B = {e['batch']} / {e['batch']} single envs",
                    f"{e['vector_over_singles']:.1f} x (single env overhead over the core "
                    f"{e['env_overhead']:.2f})", ">= 10 x", e["vector_over_singles"] >= 10.0,
                    "the single envs' per-step Python, amortised over the batch"))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--json", help="write every figure here")
    p.add_argument("--quick", action="store_true", help="shorter measurements")
    a = p.parse_args()
    start = time.perf_counter()
    q = a.quick
    results = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "python": platform.python_version()},
        "loop": _run("bench_loop.py", "--horizon", "2" if q else "5"),
        "sweep": _run("bench_sweep.py", "--batch", "64" if q else "256",
                      "--steps", "300" if q else "1000", "--swarm-steps", "100" if q else "300"),
        "video": _run("bench_video.py", "--seconds", "2" if q else "4"),
        "commands": _run("bench_commands.py", "--wheeled-job",
                         *(["--repeat", "3", "--job-horizon", "4"] if q else [])),
        "envs": _run("bench_envs.py", "--steps", "300" if q else "1000", "--batch", "64"),
    }
    results["seconds"] = time.perf_counter() - start
    results["targets"] = [dict(zip(("what", "measured", "target", "met", "limit"), row))
                          for row in targets(results)]
    print("\ntargets (ratios measured in this run)")
    for t in results["targets"]:
        print(f"  {t['what']}: {t['measured']}; target {t['target']}: "
              f"{'met' if t['met'] else 'NOT MET'}")
        if not t["met"]:
            print(f"      limited by: {t['limit']}")
    print(f"  total {results['seconds']:.0f} s")
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
