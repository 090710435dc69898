"""The README's main job, ``fptfc-mj run scenarios/paper.yaml`` with every output, beside a
bare ``mujoco.Renderer`` drawing the same frames of its model.xml, measured in one run.

The job runs as a user runs it (a subprocess of the installed command) into a temporary
folder; a bare renderer draws the run's frames (horizon x fps) of the run's own model.xml
at the video's size with the arena camera and nothing on top, before and after the job
(their mean is the limit: the load of a shared machine drifts over a run). ``--horizon``
shortens both alike (the job's figures and Fig. 8's runs shrink with it).

Run: python benchmarks/bench_job.py [--horizon S] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _core import build_scene
from bench_video import bare_renderer_fps

from fptfc_mj import paths
from fptfc_mj.scenario import load


def _children_cpu() -> float:
    """CPU seconds of this process's finished children (the job and what it ran)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--horizon", type=float, default=None, help="simulated time, s")
    p.add_argument("--json")
    a = p.parse_args()
    scenario = paths.SCENARIOS / "paper.yaml"
    sc = load(scenario)
    horizon = sc.horizon if a.horizon is None else a.horizon
    frames = int(round(horizon * sc.video.fps))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "paper"
        cmd = [sys.executable, "-m", "fptfc_mj.cli", "run", str(scenario), "--out", str(out),
               "--quiet"]
        if a.horizon is not None:
            cmd += ["--horizon", str(a.horizon)]
        # the bare renderer before and after the job (the scene's model.xml, the one the
        # job writes): the load of a shared machine drifts over a run, so that both see
        # the same on average
        xml0 = build_scene(sc).xml
        before = frames / bare_renderer_fps(xml0, sc.video.width, sc.video.height, frames)
        cpu0 = _children_cpu()
        start = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        job = time.perf_counter() - start
        job_cpu = _children_cpu() - cpu0
        xml = (out / "model.xml").read_text()
        timing = json.loads((out / "metrics.json").read_text())["timing"]
    if xml != xml0:
        raise RuntimeError("the job's model.xml is not the scenario's scene")
    c0 = time.process_time()
    after = frames / bare_renderer_fps(xml, sc.video.width, sc.video.height, frames)
    bare_cpu = time.process_time() - c0
    bare = 0.5 * (before + after)
    loop_s = timing["loop_seconds"]
    video_s = (timing.get("video") or {}).get("wall_s", 0.0)
    row = {"horizon": horizon, "frames": frames, "job_s": job, "bare_renderer_s": bare,
           "bare_before_s": before, "bare_after_s": after, "ratio": job / bare,
           "job_cpu_s": job_cpu, "bare_cpu_s": bare_cpu, "loop_s": loop_s, "video_s": video_s,
           "rest_s": job - loop_s - video_s}
    print(f"main job ({horizon:g} s, {frames} frames): {job:.1f} s; bare Renderer of the same "
          f"frames {bare:.1f} s ({before:.1f} before, {after:.1f} after): ratio {job / bare:.2f}")
    print(f"    step loop {loop_s:.1f} s, video {video_s:.1f} s, the rest (start-up, the "
          f"attack-free reference run, figures, Fig. 8's runs, files) {row['rest_s']:.1f} s")
    print(f"    CPU time: the job {job_cpu:.1f} s (its processes, ffmpeg included), the bare "
          f"renderer {bare_cpu:.1f} s (after)")
    if a.json:
        Path(a.json).write_text(json.dumps(row, indent=2))


if __name__ == "__main__":
    main()
