"""The render phase of a run folder: the MP4 of the logged trajectory.

A stop request ends it at the current frame (the frames so far stay in the MP4 if it
decodes). A full disk (or a file-size limit) is not a rendering failure: it is raised, so
that the command exits 4 and publishes nothing. Any other failure (no working EGL, a
MuJoCo renderer or ffmpeg error) leaves every other output and says why in
``metrics.json``'s ``timing.video.failed``.
"""

from __future__ import annotations

import errno
import gc
import os
from pathlib import Path

import numpy as np

from fptfc_mj.scenario import Scenario
from fptfc_mj.studies.feedback import Feedback

DISK_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
"""An OSError with one of these is the disk's (full, over quota, over a file-size limit)."""
PER_ROBOT_STATIC = ("roles", "names")


class _RenderStopped(Exception):
    """Raised from the render's per-frame callback when a stop was requested."""


def render(sc: Scenario, dt: float, xml: str, arrays: dict, folder: Path, *,
           feedback: Feedback, stop_flag=None) -> dict:
    """Write ``<folder>/<name>.mp4`` of ``arrays`` (the run's, control step ``dt`` s, scene
    ``xml``); returns the video's stats for ``metrics.json``'s ``timing.video``.

    Only the leading rows with finite positions are rendered (a run stopped for a
    non-finite state logs that state as its last row). ``stop_flag()`` true ends the
    render at the current frame: the stats then carry ``stopped``. OSError of
    :data:`DISK_ERRNOS` is raised.
    """
    from fptfc_mj.output.video import write_video

    arrays = finite_prefix(arrays)
    if arrays["t"].size < 2:
        return {"frames": 0, "skipped": f"{arrays['t'].size} finite sample(s): too few to "
                "render"}
    v = sc.video
    bar = feedback.bar(int(arrays["t"].size * dt * v.fps), "render", "frame")
    frames = [0]

    def on_frame(n: int) -> None:
        frames[0] += 1
        if bar is not None:
            bar.update(1)
        if stop_flag is not None and stop_flag():
            raise _RenderStopped

    path = Path(folder) / f"{sc.name}.mp4"
    stopped = False
    try:
        stats = write_video(path, xml, arrays, width=v.width, height=v.height, fps=v.fps,
                            camera=v.camera, trail=v.trail, horizon=sc.horizon,
                            progress=on_frame, inset=v.inset)
    except _RenderStopped:
        stopped = True
    except (KeyboardInterrupt, MemoryError):
        raise
    except OSError as exc:
        if exc.errno in DISK_ERRNOS:
            raise  # the disk, not rendering: the CLI's exit 4
        return _failed(path, exc)
    except Exception as exc:  # no working EGL, a MuJoCo renderer or ffmpeg error
        return _failed(path, exc)
    finally:
        if bar is not None:
            bar.close()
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


GL_OFF = ("disable", "disabled", "off", "false", "0")
"""The ``MUJOCO_GL`` values that turn MuJoCo's rendering off (MuJoCo 4.1's
``gl_context.py``)."""
GL_VALUES = ("egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1", *GL_OFF)
"""Every ``MUJOCO_GL`` value MuJoCo accepts on Linux (case and spaces aside)."""

HINTS = {"egl": "; EGL needs a GPU driver or Mesa's EGL (libegl1, libegl-mesa0)",
         "osmesa": "; OSMesa needs Mesa's off-screen library (libosmesa6)",
         "glfw": "; GLFW needs a display (DISPLAY or WAYLAND_DISPLAY)",
         **dict.fromkeys(GL_OFF, "; that value turns MuJoCo's rendering off (--no-video "
                         "skips the MP4)")}
"""What a ``MUJOCO_GL`` backend that made no GL context needs."""


def _failed(path: Path, exc: BaseException) -> dict:
    """The MP4 could not be made: the partial file goes, the run keeps every other output,
    and metrics.json's timing.video.failed says why."""
    gc.collect()
    if path.exists():
        path.unlink()
    from fptfc_mj.output.video.gl import GLUnavailable

    # only a GL context that could not be made is the backend's fault: say what it needs
    gl = isinstance(exc, GLUnavailable)   # its message: the backend's own reason first
    said = str(exc) if gl else f"{type(exc).__name__}: {exc}"
    first = (said.strip().splitlines() or [""])[0][:300]
    backend = os.environ.get("MUJOCO_GL", "").lower().strip()
    hint = HINTS.get(backend, "") if gl else ""
    device = os.environ.get("MUJOCO_EGL_DEVICE_ID")
    if gl and backend == "egl" and device is not None:   # the user's choice is first to blame
        hint = (f"; MUJOCO_EGL_DEVICE_ID={device[:40]!r} chooses the EGL device (unset it to "
                "take the first that works)")
    platform = os.environ.get("PYOPENGL_PLATFORM", "")
    if gl and backend in ("egl", "osmesa") and platform.lower().strip() not in ("", backend):
        hint = (f"; PYOPENGL_PLATFORM={platform[:40]!r} is set: MuJoCo's {backend} backend "
                f"needs it unset or {backend!r}")
    return {"frames": 0, "file": None,
            "failed": f"rendering failed ({first}) with MUJOCO_GL="
                      f"{os.environ.get('MUJOCO_GL')}{hint}"}


def _decodes(path: Path) -> bool:
    """Whether ffmpeg decodes ``path`` to at least one frame."""
    import imageio_ffmpeg

    try:
        return imageio_ffmpeg.count_frames_and_secs(str(path))[0] > 0
    except (RuntimeError, OSError):
        return False


def finite_prefix(arrays: dict) -> dict:
    """``arrays`` cut to the rows before the first non-finite true position."""
    bad = ~np.isfinite(arrays["pos"]).all(axis=(1, 2))
    n = int(np.argmax(bad)) if bad.any() else bad.size
    if n == bad.size:
        return arrays
    out = {k: (v if k in PER_ROBOT_STATIC or k == "steps" else v[:n]) for k, v in arrays.items()}
    out["steps"] = np.array(n)
    return out
