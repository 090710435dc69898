"""Video cost: render + encode frames per second beside bare mujoco.Renderer frames per
second of the same scene, at 1280x720 and 640x480, measured in one run (the target:
>= 0.8 of the bare renderer at 1280x720, overlays included).

Run: python benchmarks/bench_video.py [--seconds S] [--json PATH]
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

import argparse
import json
import tempfile
import time
from pathlib import Path

import mujoco
from _core import run_arrays

from fptfc_mj import paths
from fptfc_mj.output.video import write_video
from fptfc_mj.scenario import load

SIZES = ((1280, 720), (640, 480))


def bare_renderer_fps(xml: str, width: int, height: int, frames: int) -> float:
    """Frames per second of update_scene + render of the arena camera, nothing drawn on top.

    The state is the model's keyframe after ``mj_forward``, as a user renders it: the
    cameras' and lights' poses come from ``mj_camlight`` (``mj_kinematics`` alone leaves the
    camera at the origin, a frame nearly all black that costs a third of the real one)."""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, height, width) as r:
        r.update_scene(data, "overhead")
        first = r.render()
        # the arena's floor fills the frame: a mostly black frame is a camera left unplaced
        if (first.max(axis=-1) < 16).mean() > 0.5:
            raise RuntimeError("the bare renderer's frame is mostly black: camera not placed")
        start = time.perf_counter()
        for _ in range(frames):
            r.update_scene(data, "overhead")
            r.render()
        return frames / (time.perf_counter() - start)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--seconds", type=float, default=4.0, help="simulated seconds rendered")
    p.add_argument("--json")
    a = p.parse_args()
    sc = load(paths.SCENARIOS / "paper.yaml", [f"horizon={a.seconds}"])
    arrays, xml = run_arrays(sc)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for w, h in SIZES:
            frames = int(round(a.seconds * 30))
            # the bare renderer before and after the video, averaged: the machine's load
            # drifts over a run (a shared machine), and so both see the same on average
            before = bare_renderer_fps(xml, w, h, frames)
            start = time.perf_counter()
            stats = write_video(Path(tmp) / f"v{w}.mp4", xml, arrays, width=w,
                                height=h, fps=30, horizon=sc.horizon)
            wall = time.perf_counter() - start
            video_fps = stats["frames"] / wall
            after = bare_renderer_fps(xml, w, h, stats["frames"])
            bare = 2.0 / (1.0 / before + 1.0 / after)          # frames over the mean time
            rows[f"{w}x{h}"] = {"video_fps": video_fps, "bare_renderer_fps": bare,
                                "bare_before_fps": before, "bare_after_fps": after,
                                "ratio": video_fps / bare, "frames": stats["frames"],
                                "render_ms_per_frame": stats["render_ms_per_frame"],
                                "scene_ms_per_frame": stats.get("scene_ms_per_frame"),
                                "encode_ms_per_frame": stats["encode_ms_per_frame"],
                                "encoder_cpu_ms_per_frame":
                                    stats.get("encoder_cpu_ms_per_frame")}
            print(f"{w}x{h}: render+encode {video_fps:6.1f} fps, bare Renderer {bare:6.1f} fps "
                  f"({before:.1f} before, {after:.1f} after), ratio {video_fps / bare:4.2f}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
