"""Where the video looks from: the fixed overhead camera raised to fit the run, a follow
camera that fits the formation frame by frame, world-to-pixel projection and the scale.

Both views look straight down, so a point at height z seen from a camera at height h lands
``f / (h - z)`` pixels per metre from the image centre, f = (H / 2) / tan(fovy / 2).
Robots are fitted into the middle of the frame (``usable`` fractions of its width and
height), leaving the side strips to the clock, legend and inset.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

FOLLOW_MARGIN = 0.05
"""Room around the formation in the follow view, m (beyond each robot's radius)."""
FOLLOW_MIN_HALF = 0.6
"""Least half-height the follow view shows, m: a tight formation still shows the floor grid."""
FOLLOW_SMOOTH = 1.0
"""Time over which the follow camera's centre and height are smoothed, s."""
NICE = (1.0, 2.0, 2.5, 5.0)
"""Scale-bar lengths are these times a power of ten."""


def project(cam: mujoco.MjvGLCamera, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """World points to pixel coordinates of an image rendered from ``cam``.

    Args:
        cam: the camera the scene was drawn with, :func:`scene_camera`.
        points: (N, 3) world points, m.
        width, height: image size, px.

    Returns:
        (N, 2) pixel (column, row) from the image's top-left corner; NaN behind the camera.
    """
    p = np.asarray(points, float).reshape(-1, 3)
    fwd = np.asarray(cam.forward, float)
    up = np.asarray(cam.up, float)
    right = np.cross(fwd, up)
    rel = p - np.asarray(cam.pos, float)
    xc, yc, zc = rel @ right, rel @ up, rel @ fwd
    near, bottom, top = float(cam.frustum_near), float(cam.frustum_bottom), float(cam.frustum_top)
    half = 0.5 * width / height * (top - bottom)
    centre = float(cam.frustum_center)
    out = np.full((p.shape[0], 2), np.nan)
    ok = zc > 1e-9
    if cam.orthographic:
        xn, yn = xc, yc
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            xn, yn = xc * near / zc, yc * near / zc
    out[ok, 0] = (xn[ok] - (centre - half)) / (2 * half) * width
    out[ok, 1] = (top - yn[ok]) / (top - bottom) * height
    return out


def scene_camera(scene: mujoco.MjvScene) -> mujoco.MjvGLCamera:
    """The camera a scene is drawn with: without stereo ``mjr_render`` uses the average of
    the scene's two eye cameras (``camera[0]`` alone sits half the model's ``ipd`` to the
    left: ~6 px at 720p in the follow view)."""
    return mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])


def focal_px(fovy_deg: float, height: int) -> float:
    """Pixels per unit of (lateral offset / depth) of a camera with vertical field fovy."""
    return 0.5 * height / math.tan(math.radians(fovy_deg) / 2)


def fit_overhead(model: mujoco.MjModel, cam_id: int, points: np.ndarray, *, extent: float,
                 width: int, height: int, usable: tuple[float, float],
                 top_z: float) -> None:
    """Raise the straight-down fixed camera ``cam_id`` until every point is in view.

    Args:
        model: the model whose ``cam_pos`` is changed.
        cam_id: camera id; cameras that do not look straight down are left as they are.
        points: (P, 2) world points, m (non-finite ones left out).
        extent: what each point needs around it, m (robot radius and margin).
        width, height: frame size, px.
        usable: fractions of the frame's width and height the points may fill.
        top_z: height of the robots' tops, m.
    """
    if cam_id < 0:
        return
    axis = model.cam_mat0[cam_id].reshape(3, 3)[:, 2]        # camera looks along -z_cam
    if axis[2] < 0.999:
        return
    pts = points[np.isfinite(points).all(axis=1)]
    if pts.size == 0:
        return
    hx = float(np.max(np.abs(pts[:, 0] - model.cam_pos[cam_id, 0]))) + extent
    hy = float(np.max(np.abs(pts[:, 1] - model.cam_pos[cam_id, 1]))) + extent
    tan = math.tan(math.radians(float(model.cam_fovy[cam_id])) / 2)
    need = max(hx / (tan * usable[0] * width / height), hy / (tan * usable[1])) + top_z
    if need > model.cam_pos[cam_id, 2]:
        model.cam_pos[cam_id, 2] = need


def _moving(x: np.ndarray, half: int, fn) -> np.ndarray:
    """``fn`` over the window [i - half, i + half] of each row of (F, ...) ``x`` (edges
    repeat the end values)."""
    if half <= 0 or x.shape[0] < 2:
        return x.copy()
    pad = np.concatenate([np.repeat(x[:1], half, 0), x, np.repeat(x[-1:], half, 0)])
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1, axis=0)
    return fn(win, axis=-1)


def follow_track(points: np.ndarray, *, radius: float, fovy_deg: float, width: int,
                 height: int, usable: tuple[float, float], fps: float,
                 margin: float = FOLLOW_MARGIN, min_half: float = FOLLOW_MIN_HALF,
                 smooth: float = FOLLOW_SMOOTH) -> tuple[np.ndarray, np.ndarray]:
    """Centre and depth of a straight-down follow camera, per frame.

    The centre is the bounding box's middle averaged over ``smooth`` seconds; the depth is
    the least that keeps every point (with ``radius + margin`` around it) inside the usable
    part of the frame, then a running maximum over ``smooth`` s averaged over half that
    window, so it never falls below what a frame needs.

    Args:
        points: (F, P, 2) world points per frame (robots and slots), m; finite.
        radius: robot radius, m.
        fovy_deg: the camera's vertical field of view, degrees.
        width, height: frame size, px.
        usable: fractions of the frame's width and height the points may fill.
        fps: frame rate, 1/s.
        margin: room beyond each robot's radius, m.
        min_half: least half-height of the usable view, m.
        smooth: smoothing time, s.

    Returns:
        ``(centre, depth)``: (F, 2) m, and (F,) m from the camera to the robots' tops.
    """
    f = focal_px(fovy_deg, height)
    lo, hi = points.min(axis=1), points.max(axis=1)                     # (F, 2)
    half = max(0, int(round(0.5 * smooth * fps)))
    centre = _moving(0.5 * (lo + hi), half, np.mean)
    extent = np.abs(points - centre[:, None, :]).max(axis=1) + radius + margin   # (F, 2)
    hw, hh = 0.5 * usable[0] * width, 0.5 * usable[1] * height          # px
    need = np.maximum(np.maximum(extent[:, 0] * f / hw, extent[:, 1] * f / hh),
                      min_half * f / hh)
    depth = _moving(_moving(need, half, np.max), half // 2, np.mean)
    return centre, np.maximum(depth, need)


def free_camera(centre: np.ndarray, depth: float, plane_z: float) -> mujoco.MjvCamera:
    """A free camera ``depth`` m above (centre, plane_z), looking straight down, image up
    along +y."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (float(centre[0]), float(centre[1]), plane_z)
    cam.distance = float(depth)
    cam.azimuth = 90.0
    cam.elevation = -90.0
    return cam


def nice_length(px_per_m: float, target_px: float) -> float:
    """The longest 1-2-2.5-5 x 10^n length, m, drawn at most ``target_px`` long."""
    want = target_px / px_per_m
    e = math.floor(math.log10(want))
    best = NICE[0] * 10.0**e
    for n in NICE:
        if n * 10.0**e <= want * (1 + 1e-9):
            best = n * 10.0**e
    return best
