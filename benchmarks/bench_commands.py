"""The commands as a user times them: each run as its own process, beside its limit measured
as a process in the same run.

- ``run scenarios/paper.yaml --no-video --no-figures --no-report`` per simulated step, from
  two horizons (so that start-up and the fixed costs cancel), against ``mj_step`` of the
  run's own model.xml over the same steps;
- the smallest run (``--horizon 0.1``, no outputs) and ``check`` against the import floor,
  ``python -c "import mujoco, numpy"``;
- the main job (README's first command, every output) against a bare ``mujoco.Renderer``
  drawing its frames of the run's model.xml (``mj_forward`` + ``update_scene`` + ``render``
  at the video's size, nothing on top), a process started just before and one just after
  the job (their mean is the limit: a shared machine's load drifts within a minute), and
  once more without the model's 4x multisampling, as the video draws (for the record: a
  stricter floor); the job's phases from its metrics.json (``timing.phases``);
- where the smallest run's start-up goes: ``python -X importtime`` of it (the heaviest
  packages, and whether matplotlib, scipy, numba, optuna or the video stack were
  imported at all), and what the compiled path costs a process before its loop
  (``Simulation(...)`` with the kernels, numba's import included, against
  ``FPTFC_MJ_JIT=0``, each in a fresh process);
- the ``compiled="auto"`` policy at its threshold: the run of one physics step fewer than
  :data:`fptfc_mj.sim.core.AUTO_COMPILED_STEPS` (the numpy path) beside the run at the
  threshold (the compiled path), both as processes.

Each short command runs ``--repeat`` times and its median is taken. Every process gets the
same environment (the scene cache and the kernels' cache warm: one untimed run first).

Run: python benchmarks/bench_commands.py [--repeat N] [--job-horizon S] [--no-job]
[--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.yaml"
QUIET = ["--no-video", "--no-figures", "--no-report", "--quiet"]
HORIZONS = (2.0, 40.0)
"""The two horizons of the per-step figure, s: 38 000 steps between them, so that the
start-up noise of two processes (±0.2 s on a shared machine) moves it by ±5 µs."""
WATCHED = ("matplotlib", "scipy.spatial", "optuna", "fptfc_mj.output.video", "imageio",
           "imageio_ffmpeg", "dm_control", "scipy", "numba", "llvmlite")
"""Packages whose import by the smallest run is reported."""

BARE = """
import sys, time
import mujoco
model = mujoco.MjModel.from_xml_path(sys.argv[1])
if len(sys.argv) > 5:
    model.vis.quality.offsamples = int(sys.argv[5])
data = mujoco.MjData(model)
mujoco.mj_resetDataKeyframe(model, data, 0)
with mujoco.Renderer(model, int(sys.argv[3]), int(sys.argv[2])) as r:
    for _ in range(int(sys.argv[4])):
        mujoco.mj_forward(model, data)
        r.update_scene(data, "overhead")
        r.render()
"""
"""A bare renderer's process: the frames of model.xml at a size, nothing drawn on top (an
optional fifth argument sets the model's offscreen multisampling)."""

MJ_STEP = """
import sys, time
import mujoco, numpy as np
model = mujoco.MjModel.from_xml_path(sys.argv[1])
data = mujoco.MjData(model)
mujoco.mj_resetDataKeyframe(model, data, 0)
data.ctrl[:] = np.random.default_rng(0).uniform(-1, 1, model.nu)
n = int(sys.argv[2])
from fptfc_mj import mjsetup
import contextlib
with mjsetup.untimed() if sys.argv[3] == "untimed" else contextlib.nullcontext():
    start = time.perf_counter()
    mujoco.mj_step(model, data, nstep=n)
    print(1e6 * (time.perf_counter() - start) / n)
"""
"""mj_step of model.xml, µs per step (ctrl held at a fixed random value), in MuJoCo's own C
loop (``nstep``), as _core.physics_only: with MuJoCo's profiling timers off (``untimed``, as
the simulation steps) or on (``timed``, the bindings' default)."""

KERNELS = """
import os, sys, time
start = time.perf_counter()
import fptfc_mj
from fptfc_mj.scenario import load
from fptfc_mj.sim.core import Simulation
sc = load(sys.argv[1], ["horizon=0.1"])
imported = time.perf_counter()
Simulation(sc, compiled=True)._warm_up()
print(time.perf_counter() - imported)
"""
"""Seconds of ``Simulation(paper, horizon 0.1, compiled=True)`` and its pipeline's warm-up in
a fresh process (after the imports; on the compiled path numba's import and the kernels'
and the composed program's cache load)."""


def _env(**extra: str) -> dict:
    """The environment of every timed process: this checkout first on the path and
    ``MUJOCO_GL=egl``, the backend the commands select themselves, for the floor too
    (``import mujoco`` with EGL takes less than with the default GLFW: the stricter
    floor); and Python's bytecode cache written, as a user's Python writes it by default
    (``PYTHONDONTWRITEBYTECODE`` in the benchmark's own environment would make every
    process compile the package's sources again: ~0.2 s a process, measured, where the
    floor's packages have theirs from their install)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl", **extra)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _time(cmd: list[str], *, env: dict | None = None, cwd: Path | None = None) -> float:
    """Wall seconds of one process, which must succeed."""
    start = time.perf_counter()
    proc = subprocess.run(cmd, env=env or _env(), cwd=cwd, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr[-2000:]}")
    return seconds


def _median(cmd: list[str], repeat: int, **kw) -> float:
    return statistics.median(_time(cmd, **kw) for _ in range(repeat))


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "fptfc_mj.cli", *args]


def _output(cmd: list[str], env: dict | None = None) -> str:
    proc = subprocess.run(cmd, env=env or _env(), capture_output=True, text=True, check=True)
    return proc.stdout.strip()


def import_profile(tmp: Path) -> dict:
    """``-X importtime`` of the smallest run: the heaviest top-level packages (cumulative
    ms) and which of :data:`WATCHED` it imported."""
    cmd = [sys.executable, "-X", "importtime", "-m", "fptfc_mj.cli", "run", str(PAPER),
           "--horizon", "0.1", *QUIET, "--out", str(tmp / "imports")]
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, check=True)
    cumulative, self_ms = {}, {}
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        own, total, name = line.split(":", 1)[1].split("|")
        name = name.strip()
        top = name.split(".")[0]
        self_ms[top] = self_ms.get(top, 0.0) + int(own) / 1000.0
        cumulative[name] = int(total) / 1000.0
    heaviest = dict(sorted(self_ms.items(), key=lambda kv: -kv[1])[:8])
    return {"self_ms_by_package": heaviest, "total_ms": sum(self_ms.values()),
            "imported": {w: w in cumulative for w in WATCHED}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--repeat", type=int, default=5, help="runs of each short command")
    p.add_argument("--job-horizon", type=float, default=None,
                   help="horizon of the main job, s (default the scenario's 20 s)")
    p.add_argument("--no-job", action="store_true", help="skip the main job")
    p.add_argument("--wheeled-job", action="store_true",
                   help="also scenarios/paper_omni3.yaml's run folder against a bare renderer")
    p.add_argument("--json")
    a = p.parse_args()
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        smallest = _cli("run", str(PAPER), "--horizon", "0.1", *QUIET, "--out",
                        str(tmp / "small"))
        _time(smallest)                                   # warm the caches, untimed
        floor = _median([sys.executable, "-c", "import mujoco, numpy"], a.repeat)
        small = _median(smallest, a.repeat)
        check = _median(_cli("check", str(PAPER)), a.repeat)
        out["startup"] = {"import_floor_s": floor, "smallest_run_s": small, "check_s": check,
                          "smallest_ratio": small / floor, "check_ratio": check / floor}
        print(f"import floor (python -c 'import mujoco, numpy') {floor:.2f} s; smallest run "
              f"{small:.2f} s = {small / floor:.2f} x; check {check:.2f} s = "
              f"{check / floor:.2f} x")

        # per simulated step: two horizons, the fixed costs cancel (both on the compiled
        # path: compiled="auto" steps a short run on the numpy path)
        from fptfc_mj.sim.core import AUTO_COMPILED_STEPS

        if min(HORIZONS) / 0.001 < AUTO_COMPILED_STEPS:
            raise RuntimeError(f"the horizons {HORIZONS} must both take the compiled path "
                               f"({AUTO_COMPILED_STEPS} physics steps or more)")
        walls = {}
        for h in HORIZONS:
            cmd = _cli("run", str(PAPER), "--horizon", str(h), *QUIET, "--out",
                       str(tmp / f"h{h:g}"))
            walls[h] = min(_time(cmd) for _ in range(max(2, a.repeat // 2)))
        xml = tmp / f"h{HORIZONS[1]:g}" / "model.xml"
        steps = {h: int(json.loads((tmp / f"h{h:g}" / "metrics.json").read_text())
                        ["timing"]["steps"]) for h in HORIZONS}
        per_step = 1e6 * (walls[HORIZONS[1]] - walls[HORIZONS[0]]) / (
            steps[HORIZONS[1]] - steps[HORIZONS[0]])
        mj, mj_timed = (statistics.median(float(_output(
            [sys.executable, "-c", MJ_STEP, str(xml), str(steps[HORIZONS[1]]), how]))
            for _ in range(3)) for how in ("untimed", "timed"))
        timing = {h: json.loads((tmp / f"h{h:g}" / "metrics.json").read_text())["timing"]
                  for h in HORIZONS}
        extra_steps = steps[HORIZONS[1]] - steps[HORIZONS[0]]
        parts = {k: 1e6 * (v - timing[HORIZONS[0]]["phases"].get(k, 0.0)) / extra_steps
                 for k, v in timing[HORIZONS[1]]["phases"].items()}
        parts["of which the loop"] = 1e6 * (timing[HORIZONS[1]]["loop_seconds"]
                                            - timing[HORIZONS[0]]["loop_seconds"]) / extra_steps
        out["per_step"] = {"horizons_s": list(HORIZONS), "wall_s": [walls[h] for h in HORIZONS],
                           "steps": [steps[h] for h in HORIZONS],
                           "us_per_step_from_outside": per_step, "mj_step_us": mj,
                           "ratio": per_step / mj, "mj_step_timed_us": mj_timed,
                           "ratio_to_timed": per_step / mj_timed,
                           "phases_long": timing[HORIZONS[1]]["phases"],
                           "us_per_step_by_phase": parts}
        print(f"run --no-video --no-figures --no-report: {walls[HORIZONS[0]]:.2f} s at "
              f"{HORIZONS[0]:g} s, {walls[HORIZONS[1]]:.2f} s at {HORIZONS[1]:g} s: "
              f"{per_step:.1f} µs per simulated step from outside; mj_step {mj:.2f} µs "
              f"(MuJoCo's profiling timers off, as the run steps): {per_step / mj:.2f} x; with "
              f"the bindings' default timers {mj_timed:.2f} µs: {per_step / mj_timed:.2f} x")
        print(f"    per simulated step, by phase ({HORIZONS[1]:g} s run less "
              f"{HORIZONS[0]:g} s run; write and judge overlap): "
              + ", ".join(f"{k} {v:.1f} µs" for k, v in parts.items()))

        # the compiled="auto" threshold: one physics step below it and at it
        below = (AUTO_COMPILED_STEPS - 1) * 0.001
        numpy_run = _median(_cli("run", str(PAPER), "--horizon", f"{below:.3f}", *QUIET,
                                 "--out", str(tmp / "below")), max(2, a.repeat // 2))
        out["auto_threshold"] = {"physics_steps": AUTO_COMPILED_STEPS,
                                 "numpy_path_s": numpy_run,
                                 "compiled_path_s": walls[HORIZONS[0]]
                                 if HORIZONS[0] == AUTO_COMPILED_STEPS * 0.001 else None}
        print(f"    compiled='auto' at {AUTO_COMPILED_STEPS} physics steps: "
              f"{AUTO_COMPILED_STEPS - 1} steps on the numpy path {numpy_run:.2f} s"
              + (f", {AUTO_COMPILED_STEPS} on the compiled path {walls[HORIZONS[0]]:.2f} s"
                 if out["auto_threshold"]["compiled_path_s"] is not None else ""))

        imports = import_profile(tmp)
        jit = statistics.median(float(_output([sys.executable, "-c", KERNELS, str(PAPER)]))
                                for _ in range(3))
        numpy_path = statistics.median(float(_output(
            [sys.executable, "-c", KERNELS, str(PAPER)], env=_env(FPTFC_MJ_JIT="0")))
            for _ in range(3))
        out["imports"] = imports
        out["kernels"] = {"simulation_with_kernels_s": jit, "simulation_numpy_s": numpy_path,
                          "kernel_load_s": jit - numpy_path}
        print(f"    imports of the smallest run: {imports['total_ms']:.0f} ms in all; "
              + ", ".join(f"{k} {v:.0f}" for k, v in imports["self_ms_by_package"].items()))
        print("    imported: " + ", ".join(f"{k} {'yes' if v else 'no'}"
                                           for k, v in imports["imported"].items()))
        print(f"    Simulation(paper) {jit:.2f} s with the compiled kernels, {numpy_path:.2f} s "
              f"with FPTFC_MJ_JIT=0: numba's import and the kernels' cache load "
              f"~{jit - numpy_path:.2f} s (the smallest run, on the numpy path, pays none "
              f"of it: {small:.2f} s)")

        if not a.no_job:
            out["job"] = main_job(tmp, a.job_horizon)
        if a.wheeled_job:
            out["wheeled_job"] = main_job(tmp, a.job_horizon,
                                          ROOT / "scenarios" / "paper_omni3.yaml")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=2))


def main_job(tmp: Path, horizon: float | None, scenario: Path = PAPER) -> dict:
    """The README's first command (or ``scenario``'s run folder) beside a bare renderer's
    process before and after it."""
    from fptfc_mj.scenario import load

    sc = load(scenario, [] if horizon is None else [f"horizon={horizon}"])
    frames = int(round(sc.horizon * sc.video.fps))
    folder = tmp / f"job-{scenario.stem}"
    cmd = _cli("run", str(scenario), "--out", str(folder), "--quiet")
    if horizon is not None:
        cmd += ["--horizon", str(horizon)]
    if scenario == PAPER:
        xml = tmp / f"h{HORIZONS[1]:g}" / "model.xml"   # the paper's scene (the job writes it)
    else:   # the scene of a one-step run of the scenario, written before the job
        xml = tmp / f"scene-{scenario.stem}" / "model.xml"
        subprocess.run(_cli("run", str(scenario), "--horizon", str(sc.physics.timestep
                                                                    * sc.physics.control_divisor),
                            *QUIET, "--out", str(xml.parent)), check=True, env=_env())
    bare_cmd = [sys.executable, "-c", BARE, str(xml), str(sc.video.width),
                str(sc.video.height), str(frames)]
    before = _time(bare_cmd)
    job = _time(cmd)
    after = _time(bare_cmd)
    plain = _time(bare_cmd + ["0"])          # without the model's 4x multisampling
    if (folder / "model.xml").read_text() != xml.read_text():
        raise RuntimeError("the job's model.xml is not the scenario's scene")
    timing = json.loads((folder / "metrics.json").read_text())["timing"]
    bare = 0.5 * (before + after)
    row = {"horizon_s": sc.horizon, "frames": frames, "job_s": job, "bare_renderer_s": bare,
           "bare_before_s": before, "bare_after_s": after, "ratio": job / bare,
           "bare_renderer_no_msaa_s": plain, "ratio_no_msaa": job / plain,
           "phases": timing.get("phases", {}), "video": timing.get("video", {})}
    print(f"{scenario.stem} job ({sc.horizon:g} s, {frames} frames): {job:.1f} s; a bare "
          f"Renderer's process "
          f"drawing the same frames {bare:.1f} s ({before:.1f} before, {after:.1f} after): "
          f"{job / bare:.2f} x")
    print(f"    the same bare renderer without the model's 4x multisampling (the video draws "
          f"without it) {plain:.1f} s: {job / plain:.2f} x")
    print("    phases: " + ", ".join(f"{k} {v:.2f} s" for k, v in row["phases"].items()))
    return row


if __name__ == "__main__":
    main()
