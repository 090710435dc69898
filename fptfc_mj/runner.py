"""Run a scenario end to end: step loop, then trajectory, model, metrics, video, manifest,
published atomically into the output folder."""

from __future__ import annotations

import gc
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
        stop_flag=None, source: str | None = None, overrides: list[str] = ()) -> RunOutcome:
    """Simulate ``sc`` and write its outputs to ``out`` (see README, "Outputs").

    Raises OutputError before simulating when ``out`` holds something other than a run.
    """
    files.check_destination(out)
    loop = StepLoop(sc)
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
        complete, error = result.complete, result.error
        if video:
            stats = _render(sc, loop.dt, result, staging, progress, stop_flag)
            m["video"] = stats
            if stats.get("stopped"):
                complete, error = False, error or stats["stopped"]
                m["complete"], m["error"] = complete, error
        files.write_json(staging / "metrics.json", m)
        files.write_json(staging / "manifest.json", manifest.build(
            sc, staging, source=source, overrides=list(overrides), complete=complete))
        folder = files.publish(staging, out, complete=complete)
    except BaseException:
        import shutil

        shutil.rmtree(staging, ignore_errors=True)
        raise
    return RunOutcome(folder, complete, error, m, stats)


class _RenderStopped(Exception):
    """Raised from the render's per-frame callback when a stop was requested."""


def _render(sc: Scenario, dt: float, result, staging: Path, progress: bool, stop_flag) -> dict:
    """Write the MP4 of the logged trajectory; a stop request ends it at the current frame.

    Only the leading rows with finite positions are rendered (a run stopped for a
    non-finite state logs that state as its last row). When a stop ends the render, the
    frames written so far stay in the MP4 if it decodes, and the returned stats carry
    ``stopped``.
    """
    from fptfc_mj.output.video import write_video

    arrays = finite_prefix(result.arrays)
    v = sc.video
    vbar = _bar(int(arrays["t"].size * dt * v.fps), progress, "render")
    frames = [0]

    def on_frame(n: int) -> None:
        frames[0] += 1
        if vbar:
            vbar.update(1)
        if stop_flag is not None and stop_flag():
            raise _RenderStopped

    path = staging / f"{sc.name}.mp4"
    stopped = False
    try:
        stats = write_video(path, result.scene.xml, arrays, width=v.width, height=v.height,
                            fps=v.fps, camera=v.camera, trail=v.trail, horizon=sc.horizon,
                            progress=on_frame)
    except _RenderStopped:
        stopped = True
    finally:
        if vbar:
            vbar.close()
    if not stopped:
        return dict(stats or {})
    # The writer was abandoned mid-file: once nothing refers to it, closing it (its
    # finaliser) makes ffmpeg write the index. A file that still does not decode is removed.
    gc.collect()
    playable = path.exists() and _decodes(path)
    if path.exists() and not playable:
        path.unlink()
    return {"stopped": f"interrupted while rendering, after {frames[0]} frames",
            "frames": frames[0], "file": path.name if playable else None}


def _decodes(path: Path) -> bool:
    """Whether ffmpeg decodes ``path`` to at least one frame."""
    import imageio_ffmpeg

    try:
        return imageio_ffmpeg.count_frames_and_secs(str(path))[0] > 0
    except (RuntimeError, OSError):
        return False


PER_ROBOT_STATIC = ("roles", "names", "steps")


def finite_prefix(arrays: dict) -> dict:
    """``arrays`` cut to the rows before the first non-finite true position."""
    bad = ~np.isfinite(arrays["pos"]).all(axis=(1, 2))
    n = int(np.argmax(bad)) if bad.any() else bad.size
    if n == bad.size:
        return arrays
    return {k: (v if k in PER_ROBOT_STATIC else v[:n]) for k, v in arrays.items()}


def _bar(total: int, enabled: bool, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step" if desc == "simulate" else "frame",
                file=sys.stderr, dynamic_ncols=True, leave=False, disable=None)
