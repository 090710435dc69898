"""Decorations of a frame: desired slots, attack halos, trails, and outlines of robots that
touch or overlap.

Two painters of the same decorations: :class:`Decorator` adds them to a MuJoCo scene as geoms
(the interactive viewer), thin ``mjGEOM_LINE`` segments throughout; :class:`PixelDecorator`
draws them into the rendered frame (the MP4), anti-aliased, from the camera's own
projection, hidden behind the robots by the frame's depth buffer. On a software GL
(llvmpipe) each line geom costs a draw call: the ~400 of a 9-robot frame doubled the
frame's render time, and their edges needed the 4x multisampling that costs as much again
(measured, docs/benchmarks.md); drawn as pixels they cost ~2 ms.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from fptfc_mj.output.video import raster
from fptfc_mj.output.video.camera import project

SLOT_RGBA = (0.10, 0.62, 0.32, 0.90)
"""Ring of a follower's desired slot."""
SLOT_FILL_RGBA = (0.10, 0.62, 0.32, 0.12)
"""Translucent disc inside the slot ring."""
HALO_RGBA = (0.90, 0.15, 0.15, 0.50)
"""Disc under a robot that is under attack."""
CONTACT_RGBA = (0.85, 0.10, 0.75, 1.0)
"""Outline of a robot that touches or overlaps another (magenta)."""

TRAIL_SEGMENTS = 40
"""Most line segments per robot trail."""
RING_SEGMENTS = 20
"""Line segments per slot ring."""
GEOM_BUDGET = 4000
"""Trail and ring segments per frame; many robots get fewer segments each (at least 4)."""
SLOT_SCALE = 1.6
"""Slot ring radius over robot radius."""
HALO_SCALE = 1.9
"""Attack halo radius over robot radius."""
CONTACT_SCALE = 1.18
"""Contact outline radius over robot radius."""

Z_FILL, Z_SLOT, Z_HALO, Z_TRAIL = 0.001, 0.003, 0.005, 0.006
"""Heights the decorations are drawn at, m (below the robots' tops; the contact outlines
at the tops)."""

_EYE = np.eye(3).ravel()
_ZERO3 = np.zeros(3)
_LINE = int(mujoco.mjtGeom.mjGEOM_LINE)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
_DECOR = int(mujoco.mjtCatBit.mjCAT_DECOR)
_UNKNOWN = int(mujoco.mjtObj.mjOBJ_UNKNOWN)


def extra_geoms(robots: int) -> int:
    """Decoration geoms a frame of ``robots`` robots may add (renderer ``max_geom``)."""
    ring, trail = segments(robots)
    return robots * (trail + 2 * ring + 3) + 64


def segments(robots: int) -> tuple[int, int]:
    """(ring, trail) segments per robot under :data:`GEOM_BUDGET`."""
    ring = int(np.clip(GEOM_BUDGET // (3 * robots), 4, RING_SEGMENTS))
    trail = int(np.clip(2 * GEOM_BUDGET // (3 * robots), 4, TRAIL_SEGMENTS))
    return ring, trail


class Decorator:
    """Adds the decorations of one frame to a renderer's scene.

    Args:
        radius: robot radius, m.
        top_z: height of the robots' tops, m.
        robots: number of robots R.
        line_px: trail width, px.
        trail_rgba: (R, 4) trail colour per robot (alpha set per frame).
        has_slot: (R,) bool, robots with a formation slot.
    """

    def __init__(self, *, radius: float, top_z: float, robots: int, line_px: float,
                 trail_rgba: np.ndarray, has_slot: np.ndarray):
        self.radius, self.top_z, self.line_px = radius, top_z, line_px
        self.ring_segments, self.trail_segments = segments(robots)
        self.trail_rgba = np.asarray(trail_rgba, np.float32)
        self.has_slot = np.where(has_slot)[0]
        self._slot = np.array(SLOT_RGBA, np.float32)
        self._fill = np.array(SLOT_FILL_RGBA, np.float32)
        self._halo = np.array(HALO_RGBA, np.float32)
        self._contact = np.array(CONTACT_RGBA, np.float32)
        ang = np.linspace(0, 2 * np.pi, self.ring_segments + 1)
        self._unit = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(ang.size)])

    # ------------------------------------------------------------------ primitives
    @staticmethod
    def add(scn: mujoco.MjvScene, kind: int, size: np.ndarray, pos: np.ndarray,
            rgba: np.ndarray) -> mujoco.MjvGeom | None:
        """Append a decoration geom (float64 size, pos (3,); float32 rgba (4,))."""
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, kind, size, pos, _EYE, rgba)
        # mjv_initGeom leaves these as found, and a fresh scene's geom buffer is
        # uninitialised memory: left alone (objtype in particular), frames differed between
        # renderers, seen here as rare 1-2 level differences where translucent lines meet.
        g.category = _DECOR
        g.objtype = _UNKNOWN
        g.objid = -1
        g.segid = scn.ngeom
        g.transparent = int(rgba[3] < 1.0)
        g.camdist = 0.0
        scn.ngeom += 1
        return g

    def line(self, scn, a: np.ndarray, b: np.ndarray, width: float, rgba: np.ndarray) -> None:
        """A line from ``a`` to ``b`` ((3,) world, m), ``width`` px wide."""
        g = self.add(scn, _LINE, _ZERO3, a, rgba)
        if g is not None:
            mujoco.mjv_connector(g, _LINE, width, a, b)

    def ring(self, scn, centre: np.ndarray, radius: float, z: float, width: float,
             rgba: np.ndarray) -> None:
        pts = self._unit * radius + np.array([centre[0], centre[1], z])
        for j in range(self.ring_segments):
            self.line(scn, pts[j], pts[j + 1], width, rgba)

    # ------------------------------------------------------------------ a frame
    def draw(self, scn: mujoco.MjvScene, *, pos: np.ndarray, slots: np.ndarray,
             attacked: np.ndarray, touching: np.ndarray, trail_pos: np.ndarray | None,
             width_scale: float = 1.0) -> None:
        """Slot rings, attack halos, contact outlines and trails of one frame.

        Args:
            scn: the renderer's scene after ``update_scene``.
            pos: (R, 2) robot positions, m.
            slots: (R, 2) desired slots, m (used where ``has_slot``).
            attacked: (R,) bool, under attack in this frame.
            touching: (R,) bool, touching or overlapping another robot.
            trail_pos: (M, R, 2) past positions, newest first, or None for no trail.
            width_scale: factor on line widths (the follow view's zoom).
        """
        ring = SLOT_SCALE * self.radius
        fill = np.array([ring, 0.001, 0.0])
        slot_w = 0.8 * self.line_px * width_scale
        for i in self.has_slot:
            c = slots[i]
            if not np.isfinite(c).all():
                continue
            self.add(scn, _CYLINDER, fill, np.array([c[0], c[1], Z_FILL]), self._fill)
            self.ring(scn, c, ring, Z_SLOT, slot_w, self._slot)
        halo = np.array([HALO_SCALE * self.radius, 0.001, 0.0])
        for i in np.where(attacked)[0]:
            self.add(scn, _CYLINDER, halo, np.array([pos[i, 0], pos[i, 1], Z_HALO]),
                     self._halo)
        cw = 2.0 * self.line_px * width_scale
        for i in np.where(touching)[0]:
            self.ring(scn, pos[i], CONTACT_SCALE * self.radius, self.top_z, cw, self._contact)
        if trail_pos is None or trail_pos.shape[0] < 2:
            return
        m = trail_pos.shape[0]
        alpha = trail_alpha(m)
        pts = np.empty((m, trail_pos.shape[1], 3))
        pts[..., :2] = trail_pos
        pts[..., 2] = Z_TRAIL
        w = self.line_px * width_scale
        for i in range(trail_pos.shape[1]):
            rgba = self.trail_rgba[i].copy()
            p = pts[:, i]
            for j in range(m - 1):
                rgba[3] = alpha[j]
                self.line(scn, p[j + 1], p[j], w, rgba)

    def trail_index(self, t: np.ndarray, k: int, trail: float, fps: float) -> np.ndarray | None:
        """Sample indices of the trail ending at sample ``k``, newest first (None: none)."""
        return trail_index(t, k, trail, fps, self.trail_segments)


def trail_alpha(m: int) -> np.ndarray:
    """Opacity of each of the m - 1 segments of an m-point trail, newest first (fading)."""
    return 0.75 * (1.0 - np.arange(m - 1) / (m - 1)) + 0.05


def trail_index(t: np.ndarray, k: int, trail: float, fps: float,
                most: int) -> np.ndarray | None:
    """Sample indices of the trail ending at sample ``k``, newest first, at most ``most + 1``
    of them (None: none)."""
    if trail <= 0:
        return None
    dt = float(t[1] - t[0])
    points = trail * fps          # a trail near the float limit: inf points, capped to most
    n = int(min(most, max(2, math.ceil(points)))) if points < most else most
    with np.errstate(over="ignore"):               # there, the oldest point is at -inf
        tt = t[k] - np.arange(n + 1) * (trail / n)
    tt = tt[tt >= t[0] - 0.5 * dt]
    if tt.size < 2:
        return None
    idx = np.unique(np.clip(np.rint((tt - t[0]) / dt).astype(np.int64), 0, k))[::-1]
    return idx if idx.size >= 2 else None


def _rgb(rgba) -> np.ndarray:
    return np.array([255.0 * c for c in rgba[:3]])


class PixelDecorator:
    """Draws the decorations of one frame into its pixels (what :class:`Decorator` adds as
    geoms), each at its height in the world, hidden where the rendered scene stands above it.

    Args: as :class:`Decorator`.
    """

    def __init__(self, *, radius: float, top_z: float, robots: int, line_px: float,
                 trail_rgba: np.ndarray, has_slot: np.ndarray):
        self.radius, self.top_z, self.line_px = radius, top_z, line_px
        self.trail_segments = segments(robots)[1]
        self.trail_rgb = np.asarray(trail_rgba, float)[:, :3] * 255.0
        self.has_slot = np.where(has_slot)[0]
        self._canvas: raster.Canvas | None = None

    def trail_index(self, t: np.ndarray, k: int, trail: float, fps: float) -> np.ndarray | None:
        """Sample indices of the trail ending at sample ``k``, newest first (None: none)."""
        return trail_index(t, k, trail, fps, self.trail_segments)

    @staticmethod
    def _ellipses(cam, centres: np.ndarray, radius: float, z: float, width: int, height: int):
        """Image centres (N, 2) and axes (N, 2, 2) of horizontal circles at height ``z``."""
        n = centres.shape[0]
        pts = np.empty((3, n, 3))
        pts[:, :, :2] = centres
        pts[:, :, 2] = z
        pts[1, :, 0] += radius
        pts[2, :, 1] += radius
        uv = project(cam, pts.reshape(-1, 3), width, height).reshape(3, n, 2)
        return uv[0], np.stack([uv[1] - uv[0], uv[2] - uv[0]], axis=-1)

    def draw(self, frame: np.ndarray, depth: raster.Depth | None, cam, *, pos: np.ndarray,
             slots: np.ndarray, attacked: np.ndarray, touching: np.ndarray,
             trail_pos: np.ndarray | None) -> None:
        """Slot discs and rings, attack halos, trails and contact outlines, in that order.

        Args:
            frame: (H, W, 3) uint8 rendered image, drawn into.
            depth: its depth buffer (:class:`~fptfc_mj.output.video.raster.Depth`).
            cam: the camera of the render (:func:`~fptfc_mj.output.video.camera.scene_camera`).
            pos, slots, attacked, touching, trail_pos: as :meth:`Decorator.draw`.
        """
        H, W = frame.shape[:2]
        if raster.kernels() is not None and (self._canvas is None or
                                              (self._canvas.H, self._canvas.W) != (H, W)):
            self._canvas = raster.Canvas(W, H)

        def layer(z: float) -> raster.Layer:
            return raster.Layer(frame, depth, z, self._canvas)

        ring = SLOT_SCALE * self.radius
        slot = slots[self.has_slot]
        slot = slot[np.isfinite(slot).all(axis=1)]
        if slot.shape[0]:
            n = slot.shape[0]
            c, ax = self._ellipses(cam, slot, ring, Z_FILL, W, H)
            lay = layer(Z_FILL)
            lay.ellipses(c, ax, np.full(n, SLOT_FILL_RGBA[3]), np.tile(_rgb(SLOT_FILL_RGBA),
                                                                         (n, 1)))
            lay.blend()
            c, ax = self._ellipses(cam, slot, ring, Z_SLOT, W, H)
            lay = layer(Z_SLOT)
            lay.ellipses(c, ax, np.full(n, SLOT_RGBA[3]), np.tile(_rgb(SLOT_RGBA), (n, 1)),
                           width=0.8 * self.line_px)
            lay.blend()
        hit = pos[np.asarray(attacked, bool)]
        if hit.shape[0]:
            c, ax = self._ellipses(cam, hit, HALO_SCALE * self.radius, Z_HALO, W, H)
            lay = layer(Z_HALO)
            lay.ellipses(c, ax, HALO_RGBA[3] * np.ones(hit.shape[0]),
                           np.tile(_rgb(HALO_RGBA), (hit.shape[0], 1)))
            lay.blend()
        if trail_pos is not None and trail_pos.shape[0] >= 2:
            m, R = trail_pos.shape[:2]
            alpha = trail_alpha(m)
            pts = np.empty((m, R, 3))
            pts[..., :2] = trail_pos
            pts[..., 2] = Z_TRAIL
            uv = project(cam, pts.reshape(-1, 3), W, H).reshape(m, R, 2)
            lay = layer(Z_TRAIL)
            lay.segments(uv[1:].reshape(-1, 2), uv[:-1].reshape(-1, 2), self.line_px,
                           np.repeat(alpha, R), np.tile(self.trail_rgb, (m - 1, 1)))
            lay.blend()
        touch = pos[np.asarray(touching, bool)]
        if touch.shape[0]:
            n = touch.shape[0]
            c, ax = self._ellipses(cam, touch, CONTACT_SCALE * self.radius, self.top_z, W, H)
            lay = layer(self.top_z)
            lay.ellipses(c, ax, CONTACT_RGBA[3] * np.ones(n), np.tile(_rgb(CONTACT_RGBA),
                                                                        (n, 1)),
                           width=2.0 * self.line_px)
            lay.blend()
