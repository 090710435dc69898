"""The video's pixel decorations (fptfc_mj/output/video/raster.py): coverage against areas
in closed form, the compiled path against the numpy path pixel for pixel, the depth
buffer's heights against a pinhole camera by hand, and in a rendered frame: the camera
used to project matches where GL drew, and trails are hidden on a robot's top.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import fptfc_mj  # noqa: F401  (EGL before mujoco)
from fptfc_mj.output import video
from fptfc_mj.output.video import camera as cams
from fptfc_mj.output.video import raster
from fptfc_mj.sim.core import Simulation
from tests.conftest import paper_with
from tests.test_video import gl  # noqa: F401  (the fixture: skip without an EGL context)

W, H = 160, 120


def _coverage(draw, canvas=None) -> float:
    """Sum of coverage of white shapes on a black frame, in pixels."""
    frame = np.zeros((H, W, 3), np.uint8)
    layer = raster.Layer(frame, None, 0.0, canvas)
    draw(layer)
    layer.blend()
    return frame[..., 0].astype(float).sum() / 255.0


WHITE = np.array([[255.0, 255.0, 255.0]])


def test_areas_match_closed_forms():
    # a disc of radius 20 px: pi r^2; a ring of radius 30 px, 3 px wide: 2 pi r w;
    # a segment of 60 px, 4 px wide with round ends: L w + pi (w/2)^2
    centre = np.array([[80.3, 60.7]])
    disc = _coverage(lambda ly: ly.ellipses(centre, 20.0 * np.eye(2)[None], [1.0], WHITE))
    assert disc == pytest.approx(math.pi * 400, rel=0.01)
    ring = _coverage(lambda ly: ly.ellipses(centre, 30.0 * np.eye(2)[None], [1.0], WHITE,
                                            width=3.0))
    assert ring == pytest.approx(2 * math.pi * 30 * 3, rel=0.02)
    a, b = np.array([[40.2, 50.5]]), np.array([[100.2 * 0.6 + 40.2 * 0.4, 50.5 + 48.0]])
    length = float(np.hypot(*(b - a)[0]))
    seg = _coverage(lambda ly: ly.segments(a, b, 4.0, [1.0], WHITE))
    assert seg == pytest.approx(length * 4 + math.pi * 4, rel=0.02)
    # half opacity halves the level blended in (to a level)
    half = _coverage(lambda ly: ly.ellipses(centre, 20.0 * np.eye(2)[None], [0.5], WHITE))
    assert half == pytest.approx(0.5 * disc, rel=0.01)


def test_a_layer_keeps_the_largest_coverage_where_its_shapes_overlap():
    # two overlapping half-opaque discs: inside both the level is that of one (0.5), not
    # 0.75 as two blends would give
    frame = np.zeros((H, W, 3), np.uint8)
    layer = raster.Layer(frame, None, 0.0)
    layer.ellipses(np.array([[70.0, 60.0], [90.0, 60.0]]), np.repeat(15.0 * np.eye(2)[None],
                                                                     2, 0),
                   [0.5, 0.5], np.repeat(WHITE, 2, 0))
    layer.blend()
    assert frame[60, 80, 0] == 128                      # 0.5 * 255 + 0.5, truncated


def test_compiled_and_numpy_paths_draw_the_same_pixels():
    if raster.kernels() is None:
        pytest.skip("numba unavailable or FPTFC_MJ_JIT=0")
    rng = np.random.default_rng(3)
    base = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    # a depth buffer whose left half stands 0.05 m above the floor (a robot's top)
    cam = mujoco.MjvGLCamera()
    cam.pos[:] = (0.0, 0.0, 3.0)
    cam.forward[:] = (0.0, 0.0, -1.0)
    cam.up[:] = (0.0, 1.0, 0.0)
    cam.frustum_near, cam.frustum_far = 0.02, 100.0
    cam.frustum_bottom, cam.frustum_top = -0.01, 0.01
    lin = np.where(np.arange(W)[None, :] < W // 2, 3.0 - 0.05, 3.0) * np.ones((H, 1))
    n, f = 0.02, 100.0
    buf = (n * f / ((f - n) * lin) - n / (f - n)).astype(np.float32)
    depth = raster.Depth(buf, cam)
    a = rng.uniform(-20, W + 20, (200, 2))
    b = a + rng.normal(0, 25, (200, 2))
    b[:5] = a[:5]                                       # points, too
    centres = rng.uniform(0, W, (12, 2))
    axes = rng.normal(0, 12, (12, 2, 2))
    axes[:4] = 35.0 * np.eye(2) + rng.normal(0, 4, (4, 2, 2))     # large, near-round rings
    out = []
    for canvas in (None, raster.Canvas(W, H)):
        frame = base.copy()
        for d in (None, depth):
            ly = raster.Layer(frame, d, 0.003, canvas)
            ly.segments(a, b, 2.5, np.linspace(0.05, 1, 200),
                        np.tile([[20.0, 90.0, 220.0]], (200, 1)))
            ly.blend()
            ly = raster.Layer(frame, d, 0.003, canvas)
            ly.ellipses(centres, axes, np.full(12, 0.6), np.tile([[30.0, 160.0, 80.0]], (12, 1)),
                        width=2.0)
            ly.ellipses(centres[:6], axes[:6], np.full(6, 0.2), np.tile([[200.0, 10, 10]], (6, 1)))
            ly.blend()
        out.append(frame)
    assert (out[0] != base).any(axis=-1).sum() > 2000
    np.testing.assert_array_equal(out[0], out[1])


def test_depth_buffer_heights_by_hand():
    # a pinhole 3 m above the floor, looking down: a pixel whose depth-buffer value says
    # "2.95 m along the view axis" is 0.05 m high, wherever it sits in the image
    cam = mujoco.MjvGLCamera()
    cam.pos[:] = (0.4, -0.2, 3.0)
    cam.forward[:] = (0.0, 0.0, -1.0)
    cam.up[:] = (0.0, 1.0, 0.0)
    n, f = 0.02, 50.0
    cam.frustum_near, cam.frustum_far = n, f
    cam.frustum_bottom, cam.frustum_top = -0.01, 0.01
    lin = np.array([[2.95, 3.0], [2.5, 1.0]])
    buf = (n * f / ((f - n) * lin) - n / (f - n)).astype(np.float32)
    d = raster.Depth(buf, cam)
    z = d.z(np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1]))
    np.testing.assert_allclose(z, [0.05, 0.0, 0.5, 2.0], atol=2e-4)   # float32 buffer


# ------------------------------------------------------------------ in a rendered frame


FRAME = 20


@pytest.fixture()
def painter(gl):  # noqa: F811
    """A 640x360 follow-view painter of 1 s of the paper scenario, frame FRAME drawn."""
    res = Simulation(paper_with("horizon=1.0")).run()
    p = video.painter.Painter(res.scene.xml, res.arrays, width=640, height=360, fps=30,
                              camera="follow", trail=0.0, horizon=1.0, inset=False)
    p.render(FRAME)
    yield p
    p.close()


def test_projection_matches_where_gl_draws_the_robots(painter):
    p, frame = painter, FRAME
    img, _ = p.view.render()
    cam = cams.scene_camera(p.view.scene)
    k = int(p.index[frame])
    uv = cams.project(cam, np.column_stack([p.pos[k], np.full(len(p.robots),
                                                              p.top_z)]), 640, 360)
    r_px = p.radius * p.px_per_m(frame)
    # the robot's top: the saturated pixels within its radius of the projected centre,
    # their centroid within half a pixel of it in y (symmetric) and ~1 px in x (the
    # side the perspective shows on one side only)
    sat = img.astype(int).max(-1) - img.astype(int).min(-1) > 60
    rows, cols = np.mgrid[0:360, 0:640]
    for u, v in uv:
        near = ((cols + 0.5 - u) ** 2 + (rows + 0.5 - v) ** 2 < (0.8 * r_px) ** 2) & sat
        assert near.sum() > 0.5 * math.pi * (0.8 * r_px) ** 2
        assert abs(cols[near].mean() + 0.5 - u) < 1.0
        assert abs(rows[near].mean() + 0.5 - v) < 0.5
    # scene.camera[0] alone (the left eye) is ipd / 2 off: a few pixels here
    off = cams.project(p.view.scene.camera[0], np.array([[*p.pos[k, 0], p.top_z]]),
                       640, 360)[0] - uv[0]
    assert abs(off[0]) > 1.5


def test_trails_hide_under_the_robots_and_show_on_the_floor(painter):
    p, frame = painter, FRAME
    img, depth = p.view.render(depth=True)
    cam = cams.scene_camera(p.view.scene)
    k = int(p.index[frame])
    uv = cams.project(cam, np.column_stack([p.pos[k], np.full(len(p.robots), 0.006)]),
                      640, 360)
    r_px = p.radius * p.px_per_m(frame)
    length = 6 * r_px
    # a robot and a direction whose stroke meets no other robot (nor the frame's edge)
    pick = None
    for i, c in enumerate(uv):
        for d in ([1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]):
            end = c + length * np.array(d)
            others = np.delete(uv, i, axis=0)
            t = np.clip((others - c) @ d / length, 0, 1)
            gap = np.hypot(*(others - (c + t[:, None] * length * np.array(d))).T)
            inside = (0 < end[0] < 640) and (0 < end[1] < 360)
            if inside and (gap > 2 * r_px).all():
                pick = (c, np.array(d))
                break
        if pick:
            break
    assert pick is not None
    c, d = pick
    drawn = img.copy()
    canvas = raster.Canvas(640, 360) if raster.kernels() is not None else None
    ly = raster.Layer(drawn, raster.Depth(depth, cam), 0.006, canvas)
    ly.segments(c[None], (c + length * d)[None], 5.0, [1.0], np.array([[255.0, 0, 0]]))
    ly.blend()
    changed = (drawn != img).any(axis=-1)
    steps = np.arange(0.0, length, 1.0)
    pts = np.rint(c + steps[:, None] * d - 0.5).astype(int)       # pixels on the axis
    hit = changed[pts[:, 1], pts[:, 0]]
    on_robot = steps < 0.7 * r_px
    on_floor = steps > 1.5 * r_px
    assert not hit[on_robot].any()                   # hidden on the robot's top
    assert hit[on_floor].all()                       # drawn on the floor
