"""Render a logged run as an MP4, robots placed from ``pos``; reads logged arrays and the
run's MJCF only (it never steps physics and imports nothing of the simulator).

For every frame the robots' slide joints are set from the nearest logged sample and
``mujoco.mj_kinematics`` (with ``mj_camlight`` for the cameras) places the bodies. The view
(:data:`CAMERAS`) follows and fits the formation, or is the arena's fixed wide camera, or
both (the wide one as a picture-in-picture). On top of the MuJoCo scene each frame shows:

- robots coloured by role (leaders gold, followers blue, from the model's materials
  ``role_leader`` / ``role_follower``) and drawn in ``role_attacked`` red, with a red halo,
  while their injected FDI signal ``attack`` is non-zero;
- the desired slot ``leader[k, 0] + offset[k, m]`` of every follower as a green ring;
- a magenta outline on every robot that touches or overlaps another (centres at most two
  radii apart), counted in the clock panel;
- a fading trail of the last ``trail`` seconds of every robot;
- a live inset: the followers' normalised errors sigma_bar inside the prescribed +-1 and
  the true formation error, revealed up to the frame's time, the attack window shaded;
- a scale bar, a clock, the attacked robots, a legend, robot names (the scene's, e.g.
  ``follower_4``) where they fit and, for an incomplete run, ``INCOMPLETE RUN``.

The scene holds the arena and the robots only, drawn without multisampling; the slots,
halos, trails and outlines are drawn into the frame's pixels after readback, anti-aliased,
at their height in the world (hidden under the robots by the frame's depth buffer).

Modules: :mod:`.timing` (frame grid), :mod:`.camera` (views, projection, scale),
:mod:`.gl` (render and read back colour and depth), :mod:`.decorations` and :mod:`.raster`
(the decorations, as pixels), :mod:`.overlay` and :mod:`.inset` (panels over the frame),
:mod:`.encoder` (ffmpeg), :mod:`.painter` (one frame).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from fptfc_mj.output.video.camera import project
from fptfc_mj.output.video.encoder import DISK_ERRORS, Encoder, children_cpu_s
from fptfc_mj.output.video.painter import CAMERAS, Painter
from fptfc_mj.output.video.timing import frame_samples, is_incomplete

__all__ = ["CAMERAS", "frame_samples", "is_incomplete", "project", "render_still",
           "write_video"]


def render_still(xml: str, arrays: Mapping[str, np.ndarray], time_s: float, *,
                 width: int = 1280, height: int = 720, camera: str | int = "follow",
                 trail: float = 2.0, horizon: float | None = None, fps: float = 30,
                 inset: bool = True, scale_bar: bool = True) -> np.ndarray:
    """One video frame at (the frame nearest) ``time_s``, as write_video would draw it.

    Args: as :func:`write_video`, plus ``time_s``, the wanted time, s.

    Returns:
        (height, width, 3) uint8 RGB image.
    """
    p = Painter(xml, arrays, width=width, height=height, fps=fps, camera=camera,
                trail=trail, horizon=horizon, inset=inset, scale_bar=scale_bar)
    try:
        i = int(np.clip(np.rint(time_s * fps), 0, p.times.size - 1))
        return p.render(i).copy()
    finally:
        p.close()


def write_video(
    path: str | os.PathLike,
    xml: str,
    arrays: Mapping[str, np.ndarray],
    *,
    width: int = 1280,
    height: int = 720,
    fps: int = 30,
    camera: str | int = "follow",
    trail: float = 2.0,
    horizon: float | None = None,
    progress: Callable[[int], object] | None = None,
    inset: bool = True,
    scale_bar: bool = True,
) -> dict:
    """Render the logged run and write it as an H.264 MP4 (yuv420p).

    Frame i shows time i / fps, i = 0 .. floor(K dt fps) - 1 (dt = t[1] - t[0]), with every
    robot at its nearest logged sample. The file is written beside ``path`` and renamed into
    place when complete. Odd frame sizes are padded by one replicated pixel column/row
    (yuv420p needs even sizes); even sizes are encoded unscaled.

    Args:
        path: the MP4 to write.
        xml: the scene's MJCF (``Scene.xml``); a private model is compiled from it.
        arrays: the run's arrays: ``t`` (K,) s, ``pos`` (K,R,2) m, ``attack`` (K,R,2),
            ``offset`` (K,R,2) m, ``leader`` (K,3,2) (row 0 the reference position, m),
            ``roles`` (R,), ``names`` (R,); for the inset ``sigma_bar`` (K,R,2) (or
            ``sigma_hat`` and ``rho``); optional ``steps``.
        width, height: frame size, px.
        fps: frames per second, 1/s.
        camera: ``follow`` (fits the formation every frame), ``overhead`` (the arena's
            straight-down camera, raised to fit the whole run), ``both`` (follow, with the
            overhead view as a picture-in-picture), or a camera name (``oblique``) or id.
        trail: length of the drawn trails, s (0 for none).
        horizon: the scenario's horizon, s; a run that ends earlier is marked
            ``INCOMPLETE RUN``; the inset's time axis ends there.
        progress: called with the number of frames rendered so far, after each frame.
        inset: draw the live error inset.
        scale_bar: draw the scale bar (straight-down views).

    Returns:
        ``{"frames": F, "render_ms_per_frame": ..., "scene_ms_per_frame": ...,
        "encode_ms_per_frame": ..., "wall_s": ..., "encoder_cpu_ms_per_frame": ...}``: per
        frame, ms, the render time (calling thread: scene, decorations, overlays), the
        part of it that drew the scene (robots placed, GL render and readback), and the
        encoder thread's time handing frames to ffmpeg plus its final flush (ffmpeg
        encodes in its own process, overlapping the rendering, so this is the part the
        pipe could not hide); the total wall time, s; and ffmpeg's CPU time per frame, ms
        (POSIX only, from ``RUSAGE_CHILDREN``).

    Raises:
        OSError: of ``path``, with errno ENOSPC, EDQUOT or EFBIG, when the disk is full,
            over quota or over a file-size limit while the file is written (nothing is
            left at ``path``).
        RuntimeError: when ffmpeg fails otherwise (its last message).
        GLUnavailable: (a RuntimeError, :mod:`.gl`) when no offscreen GL context can be
            made.
    """
    path = Path(path)
    start = time.perf_counter()
    painter = Painter(xml, arrays, width=width, height=height, fps=fps, camera=camera,
                      trail=trail, horizon=horizon, inset=inset, scale_bar=scale_bar)
    n = painter.times.size
    tmp = path.with_name(f".{path.stem}.partial{path.suffix or '.mp4'}")
    enc = Encoder(tmp, width, height, fps)
    cpu0 = children_cpu_s()
    try:
        painter.open_gl()                       # a missing GL fails before ffmpeg starts
        enc.start()
    except BaseException:
        painter.close()
        tmp.unlink(missing_ok=True)
        raise
    render_s = scene_s = 0.0
    done = False
    try:
        for i in range(n):
            t0 = time.perf_counter()
            shot = painter.scene(i)
            t1 = time.perf_counter()
            img = painter.finish(i, shot)
            scene_s += t1 - t0
            render_s += time.perf_counter() - t0
            enc.put(img)
            if enc.error is not None:
                break
            if progress is not None:
                progress(i + 1)
        done = True
    finally:
        enc.finish()
        painter.close()
        if not done:
            tmp.unlink(missing_ok=True)
    if enc.error is not None:
        tmp.unlink(missing_ok=True)
        if isinstance(enc.error, OSError) and enc.error.errno in DISK_ERRORS:
            raise OSError(enc.error.errno, enc.error.strerror, str(path)) from None
        raise RuntimeError(f"encoding {path} failed: {enc.error}") from enc.error
    os.replace(tmp, path)
    stats = {
        "frames": int(n),
        "render_ms_per_frame": 1000.0 * render_s / n,
        "scene_ms_per_frame": 1000.0 * scene_s / n,
        "encode_ms_per_frame": 1000.0 * enc.encode_s / n,
        "wall_s": time.perf_counter() - start,
        "camera": str(camera),
    }
    cpu1 = children_cpu_s()
    if cpu0 is not None and cpu1 is not None:
        stats["encoder_cpu_ms_per_frame"] = 1000.0 * (cpu1 - cpu0) / n
    return stats
