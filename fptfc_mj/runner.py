"""Run a scenario end to end: step loop, then trajectory, model, metrics, video, manifest,
published atomically into the output folder."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from fptfc_mj.output import files, log, manifest, metrics
from fptfc_mj.scenario import Scenario
from fptfc_mj.sim.loop import StepLoop


@dataclass
class RunOutcome:
    folder: Path
    complete: bool
    error: str | None
    metrics: dict
    video: dict | None


def run(sc: Scenario, out: Path, *, video: bool = True, progress: bool = True,
        stop_flag=None, source: str | None = None, overrides: list[str] = (),
        plant: str = "mujoco") -> RunOutcome:
    """Simulate ``sc`` on ``plant`` ("mujoco" or "ode") and write its outputs to ``out``
    (see README, "Outputs")."""
    loop = StepLoop(sc, plant=plant)
    bar = _bar(loop.K, progress, "simulate")
    done = [0]

    def tick(n: int) -> None:
        bar.update(n - done[0]) if bar else None
        done[0] = n

    result = loop.run(progress=tick if bar else None, stop_flag=stop_flag)
    if bar:
        bar.close()
    staging = files.staging_dir(out)
    try:
        log.save(staging / "trajectory.npz", result.arrays)
        files.write_text(staging / "model.xml", result.scene.xml)
        m = metrics.compute(result.arrays, sc, loop_seconds=result.loop_seconds,
                            complete=result.complete, error=result.error)
        stats = None
        if video:
            from fptfc_mj.output.video import write_video

            v = sc.video
            frames = int(result.arrays["t"].size * loop.dt * v.fps)
            vbar = _bar(frames, progress, "render")
            stats = write_video(staging / f"{sc.name}.mp4", result.scene.xml, result.arrays,
                                width=v.width, height=v.height, fps=v.fps, camera=v.camera,
                                trail=v.trail, horizon=sc.horizon,
                                progress=(lambda n: vbar.update(1)) if vbar else None)
            if vbar:
                vbar.close()
            m["video"] = stats
        files.write_json(staging / "metrics.json", m)
        files.write_json(staging / "manifest.json", manifest.build(
            sc, staging, source=source, overrides=list(overrides), complete=result.complete,
            plant=plant))
        folder = files.publish(staging, out, complete=result.complete)
    except BaseException:
        import shutil

        shutil.rmtree(staging, ignore_errors=True)
        raise
    return RunOutcome(folder, result.complete, result.error, m, stats)


def _bar(total: int, enabled: bool, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step" if desc == "simulate" else "frame",
                file=sys.stderr, dynamic_ncols=True, leave=False, disable=None)
