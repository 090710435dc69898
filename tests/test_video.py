"""The MP4 writer: frame count, non-blank frames, determinism, attacked robots in red.

Short: 1 s of the paper scenario, 320x240 frames. Skipped where no EGL context can be made.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

import fptfc_mj  # noqa: F401  (EGL before mujoco)
from fptfc_mj.output import video
from fptfc_mj.sim.core import Simulation
from tests.conftest import paper_with

W, H, FPS = 320, 240, 30


@pytest.fixture(scope="module")
def gl():
    """Skip the module's rendering tests when no offscreen GL context can be created."""
    try:
        r = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16)
    except Exception as exc:  # mujoco.FatalError, ImportError, RuntimeError from EGL
        pytest.skip(f"no offscreen GL context (MUJOCO_GL=egl): {exc}")
    r.close()


@pytest.fixture(scope="module")
def run():
    """1 s of the paper scenario: (arrays, xml)."""
    res = Simulation(paper_with("horizon=1.0")).run()
    assert res.complete
    return res.arrays, res.scene.xml


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write(path: Path, run_, **kw) -> dict:
    arrays, xml = run_
    return video.write_video(path, xml, arrays, width=W, height=H, fps=FPS, horizon=1.0, **kw)


def _reddish(frames: np.ndarray) -> np.ndarray:
    f = frames.astype(int)
    return (f[..., 0] > 150) & (f[..., 1] < 110) & (f[..., 2] < 110)


# ------------------------------------------------------------------ no GL needed


def test_frame_grid_matches_formula():
    t = np.arange(20000) * 1e-3
    times, index = video.frame_samples(t, 30)
    assert times.size == 600
    assert index[0] == 0 and index[1] == 33 and index[-1] == 19967
    # an incomplete run: 1.234 s logged -> floor(1.234 * 30) = 37 frames
    times, index = video.frame_samples(t[:1234], 30)
    assert times.size == 37 and index.max() < 1234


def test_incomplete_flag():
    t = np.arange(1000) * 1e-3
    assert not video.is_incomplete({"t": t, "steps": np.array(1000)}, 1.0)
    assert video.is_incomplete({"t": t[:500], "steps": np.array(500)}, 1.0)
    assert not video.is_incomplete({"t": t[:500]}, None)


# ------------------------------------------------------------------ rendering


def test_writes_playable_mp4(gl, run, tmp_path):
    path = tmp_path / "run.mp4"
    stats = _write(path, run)
    arrays = run[0]
    dt = float(arrays["t"][1] - arrays["t"][0])
    expected = int(np.floor(arrays["t"].size * dt * FPS + 1e-9))
    assert stats["frames"] == expected == 30
    assert stats["render_ms_per_frame"] > 0 and stats["encode_ms_per_frame"] >= 0
    assert [p.name for p in tmp_path.iterdir()] == ["run.mp4"]    # no partial file left

    frames = iio.imread(path)                                      # (F, H, W, 3)
    assert frames.shape == (expected, H, W, 3)
    for f in frames[[0, expected // 2, -1]]:
        assert f.astype(float).std() > 10.0                         # not blank
        g = f.astype(int)
        blue = (g[..., 2] - g[..., 0] > 60) & (g[..., 2] - g[..., 1] > 25)
        gold = (g[..., 0] - g[..., 2] > 80) & (g[..., 1] - g[..., 2] > 40)
        # followers (blue) and leaders (gold) stand out from the grey floor; the legend
        # alone holds a few such pixels, robots and trails add many more
        assert blue.sum() > 150 and gold.sum() > 60
    assert not Path("MUJOCO_LOG.TXT").exists()


def test_bit_identical(gl, run, tmp_path):
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    _write(a, run)
    _write(b, run)
    assert _sha(a) == _sha(b)


def test_attacked_robot_is_red(gl, run, tmp_path):
    arrays, xml = run
    assert not np.any(arrays["attack"])          # the paper's attack starts at 5 s
    hit = dict(arrays)
    r = list(arrays["names"]).index("follower_4")
    hit["attack"] = arrays["attack"].copy()
    hit["attack"][:, r, :] = 0.5
    _write(tmp_path / "clean.mp4", (arrays, xml))
    _write(tmp_path / "hit.mp4", (hit, xml))
    clean, attacked = iio.imread(tmp_path / "clean.mp4"), iio.imread(tmp_path / "hit.mp4")
    below_clock = slice(H // 4, None)            # leave out the clock panel's red text
    for i in (5, 15, 29):
        n_clean = _reddish(clean[i, below_clock]).sum()
        n_hit = _reddish(attacked[i, below_clock]).sum()
        assert n_hit > n_clean + 20, (i, n_clean, n_hit)

    # the red pixels sit on follower_4: compare with a still at the same time
    still = video.render_still(xml, hit, 0.5, width=W, height=H, horizon=1.0)
    ys, xs = np.nonzero(_reddish(still[below_clock]) & ~_reddish(
        video.render_still(xml, arrays, 0.5, width=W, height=H, horizon=1.0)[below_clock]))
    assert ys.size > 20
    assert np.ptp(xs) < W // 8 and np.ptp(ys) < H // 8        # one compact blob


# ------------------------------------------------------------------ views and overlays

VW, VH = 640, 360


def _saturated(px: np.ndarray) -> np.ndarray:
    """Pixels with a clear colour (robots are blue, gold or red; the floor is grey)."""
    p = px.astype(int)
    return p.max(axis=-1) - p.min(axis=-1) > 50


def test_follow_camera_keeps_every_robot_in_frame_and_inset_is_live(gl, run, tmp_path):
    arrays, xml = run
    path = tmp_path / "follow.mp4"
    video.write_video(path, xml, arrays, width=VW, height=VH, fps=FPS, horizon=1.0,
                      camera="follow")
    frames = iio.imread(path)
    painter = video.painter.Painter(xml, arrays, width=VW, height=VH, fps=FPS, camera="follow",
                            trail=2.0, horizon=1.0)
    try:
        centre, depth, _ = painter.follow
        y0, x0 = painter.inset_at
        ih, iw = painter.inset.h, painter.inset.w
    finally:
        painter.close()
    # a pinhole looking straight down from depth d above the robots' tops (0.09 m) puts
    # a point dx m off the centre at W/2 + dx * (H/2) / (d tan(fovy/2)) px (fovy 45 deg)
    f = 0.5 * VH / np.tan(np.radians(45.0) / 2)
    _, index = video.frame_samples(arrays["t"], FPS)
    pos = arrays["pos"][index]                                    # (F, R, 2)
    u = VW / 2 + (pos[..., 0] - centre[:, None, 0]) * f / depth[:, None]
    v = VH / 2 - (pos[..., 1] - centre[:, None, 1]) * f / depth[:, None]
    r_px = 0.1 * f / depth[:, None]
    assert (u - r_px >= 0).all() and (u + r_px <= VW).all()
    assert (v - r_px >= 0).all() and (v + r_px <= VH).all()
    # ... and each robot's centre pixel in the decoded frame is robot-coloured
    for i in (0, len(frames) // 2, len(frames) - 1):
        for ui, vi in zip(u[i], v[i]):
            patch = frames[i, int(vi) - 1:int(vi) + 2, int(ui) - 1:int(ui) + 2]
            assert _saturated(patch).any(), (i, ui, vi)
    # the inset reveals its curves as time goes on: between an early and the last frame
    # its plot area changes, from near its left edge (the curves start at t = 0)
    early, late = frames[3, y0:y0 + ih, x0:x0 + iw], frames[-1, y0:y0 + ih, x0:x0 + iw]
    changed = np.abs(early.astype(int) - late.astype(int)).max(axis=-1) > 40
    assert changed.sum() > 200
    assert np.flatnonzero(changed.any(axis=0)).min() < iw // 3


def test_scale_bar_length_matches_the_view(gl, run):
    arrays, xml = run
    painter = video.painter.Painter(xml, arrays, width=VW, height=VH, fps=FPS, camera="follow",
                            trail=0.0, horizon=1.0)
    try:
        centre, depth, _ = painter.follow
        ppm = painter.px_per_m(10)
    finally:
        painter.close()
    # robots' mid-height is 0.05 m, their tops 0.09 m: the scale plane is 0.04 m further
    f = 0.5 * VH / np.tan(np.radians(45.0) / 2)
    assert ppm == pytest.approx(f / (depth[10] + 0.04), rel=1e-9)
    assert video.camera.nice_length(ppm, 100) in {0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 2.5, 5.0}
    assert video.camera.nice_length(100.0, 240) == 2.0         # 2.4 m fit -> 2 m
    assert video.camera.nice_length(100.0, 260) == 2.5


def test_every_view_renders(gl, run):
    arrays, xml = run
    for cam in ("overhead", "both", "oblique"):
        img = video.render_still(xml, arrays, 0.5, width=VW, height=VH, camera=cam,
                                 horizon=1.0)
        assert img.shape == (VH, VW, 3) and img.astype(float).std() > 10.0
    with pytest.raises(ValueError, match="no camera 'nope'"):
        video.render_still(xml, arrays, 0.5, width=VW, height=VH, camera="nope")


def test_the_smallest_frames_the_schema_allows_render(gl, run, tmp_path):
    """video.width and video.height go down to 16 px: every view writes an MP4 of that
    size, a scale bar too short for its white half is drawn plain, the picture-in-picture
    and a scale bar that would not fit are left out, and a frame far taller than wide
    still fits the robots into its width."""
    arrays, xml = run
    for w, h, cam in [(16, 16, "follow"), (16, 16, "both"), (17, 31, "overhead"),
                      (1920, 16, "both"), (16, 1080, "follow")]:
        path = tmp_path / f"{w}x{h}_{cam}.mp4"
        stats = video.write_video(path, xml, arrays, width=w, height=h, fps=5, horizon=1.0,
                                  camera=cam)
        frames = iio.imread(path)
        # odd sizes are padded by one pixel for yuv420p
        assert frames.shape == (stats["frames"], h + h % 2, w + w % 2, 3), (w, h, cam)
        assert stats["frames"] == 5
    # the robots in the middle rows of the 16 x 1080 frame (below the clock and legend)
    assert _saturated(frames[:, 300:800]).sum(axis=(1, 2)).min() > 10
    painter = video.painter.Painter(xml, arrays, width=16, height=16, fps=5, camera="both",
                                    trail=2.0, horizon=1.0)
    try:
        assert painter.pip is None and painter.scale is None
    finally:
        painter.close()
    bar = video.overlay.ScaleBar(video.overlay.font(9), 2)
    for px in (2, 3, 4):
        patch = bar.patch(0.1, px)
        assert patch.shape == bar.shape(0.1, px)


def test_role_colours_come_from_the_models_materials(gl, run):
    arrays, xml = run
    model = mujoco.MjModel.from_xml_string(xml)
    colours = video.painter.role_colours(model)
    mid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, "role_attacked")
    assert colours["attacked"] == pytest.approx(tuple(model.mat_rgba[mid]))
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, "follower_3/body")
    assert tuple(model.mat_rgba[body]) == pytest.approx(colours["follower"])
    stripped = xml.replace('name="role_attacked"', 'name="other"')
    with pytest.raises(ValueError, match="no material 'role_attacked'"):
        video.render_still(stripped, arrays, 0.5, width=VW, height=VH)


def test_contacts_by_hand_and_both_code_paths():
    from fptfc_mj.output import metrics

    # robots of radius 0.1: 0.15 m apart touch, 0.2 m apart just touch, 0.25 m do not
    pos = np.array([[[0.0, 0.0], [0.15, 0.0], [1.0, 0.0], [1.2, 0.0], [3.0, 3.0]]])
    pairs, touching = metrics.contacts(pos, 0.1)
    assert pairs.tolist() == [2]
    assert touching.tolist() == [[True, True, True, True, False]]
    # the k-d tree (many robots) and the pairwise path (few) agree
    rng = np.random.default_rng(3)
    many = rng.uniform(0, 4, size=(5, 100, 2))
    p_tree, t_tree = metrics.contacts(many, 0.1)
    d = np.linalg.norm(many[:, :, None] - many[:, None], axis=-1)
    close = (d <= 0.2) & ~np.eye(100, dtype=bool)
    assert p_tree.tolist() == (close.sum(axis=(1, 2)) // 2).tolist()
    assert (t_tree == close.any(axis=2)).all()
