"""Anti-aliased lines, rings and discs drawn into a rendered frame, hidden where the
rendered scene stands above them (the robots), read from the frame's depth buffer.

A shape is rasterised over the pixels of its bounding box (a segment is first cut into
pieces of at most :data:`PIECE_PX`, so that boxes stay small), each pixel's coverage from
the distance of its centre to the shape (a one-pixel ramp at the edge, what a box filter
gives). A :class:`Layer` keeps, per pixel, the largest coverage of its shapes (the
segments of one trail meeting at a joint do not darken where they overlap) and is then
blended over the frame.

The per-pixel arithmetic is written once, in scalar form (:func:`surface_z`,
:func:`segment_cover`, :func:`ellipse_cover`, :func:`over`): the numpy path applies it to
arrays of pixels, the compiled path (numba, :mod:`fptfc_mj.method._compile`'s switch and
cache; ~20x faster) calls the same functions in its loops; ``tests/test_video_raster.py``
holds the two paths to the same pixels.

Coordinates are pixels from the image's top-left corner, the centre of pixel (row v,
column u) at (u + 0.5, v + 0.5), as :func:`fptfc_mj.output.video.camera.project` gives.
"""

from __future__ import annotations

import mujoco
import numpy as np

from fptfc_mj.method import _compile

PIECE_PX = 12.0
"""Longest piece a segment is cut into before rasterising, px (bounds each bounding box)."""
HIDE_ABOVE = 0.004
"""A shape at height z is hidden where the rendered surface is more than this above z, m."""


# ----------------------------------------------------------------- scalar-form pieces
def surface_z(b, xn, yn, near, far, ortho, fwd_z, right_z, up_z, pos_z):
    """World height, m, of the rendered surface at a pixel: ``b`` its depth-buffer value
    (MuJoCo's reversed ``mjDEPTH_ZEROFAR`` map: 1 at ``near``, 0 at ``far``), ``xn, yn`` its
    centre on the near plane (camera right and up), ``ortho`` 1.0 for an orthographic
    camera (else 0.0), ``fwd_z, right_z, up_z`` the camera axes' z components, ``pos_z`` its
    height."""
    lin_p = (near * far / (far - near)) / (b + near / (far - near))   # along the view axis
    lin_o = far - b * (far - near)
    lateral = xn * right_z + yn * up_z
    return pos_z + ortho * (lateral + lin_o * fwd_z) + \
        (1.0 - ortho) * (lin_p * (fwd_z + lateral / near))


def segment_cover(px, py, dx, dy, ll, r):
    """Coverage of a pixel whose centre is (px, py) from a segment's start, by the segment
    (dx, dy) (``ll`` its squared length) drawn ``2 r - 1`` px wide with round ends."""
    t = np.minimum(np.maximum((px * dx + py * dy) / np.maximum(ll, 1e-300), 0.0), 1.0)
    qx, qy = px - t * dx, py - t * dy
    return np.minimum(np.maximum(r - np.sqrt(qx * qx + qy * qy), 0.0), 1.0)


def ellipse_cover(px, py, i00, i01, i10, i11, half_width):
    """Coverage of a pixel whose centre is (px, py) from an ellipse's centre, by the ellipse
    whose inverse axes matrix (image offset -> unit-circle coordinates) is [[i00, i01],
    [i10, i11]]: a ring ``2 half_width`` px wide, or with ``half_width`` < 0 the filled
    disc. The distance to the ellipse is taken to first order, (|q| - 1) / |grad |q||."""
    q0 = i00 * px + i01 * py
    q1 = i10 * px + i11 * py
    s = np.sqrt(q0 * q0 + q1 * q1)
    g0 = i00 * q0 + i10 * q1
    g1 = i01 * q0 + i11 * q1
    # |grad| = |(g0, g1)| / s
    dist = (s - 1.0) * np.maximum(s, 1e-12) / np.maximum(np.sqrt(g0 * g0 + g1 * g1), 1e-24)
    disc = (half_width < 0.0) * 1.0
    cover = disc * (0.5 - dist) + (1.0 - disc) * (half_width + 0.5 - np.abs(dist))
    return np.minimum(np.maximum(cover, 0.0), 1.0)


def over(under, alpha, colour):
    """One channel of ``colour`` blended over ``under`` with opacity ``alpha`` (float32),
    rounded to a level."""
    return under + alpha * (colour - under) + np.float32(0.5)


# ----------------------------------------------------------------- the depth buffer
class Depth:
    """The rendered surface's height at given pixels, from one frame's depth buffer.

    Args:
        depth: (H, W) float32 depth buffer as read back, row 0 at the top.
        cam: the camera that drew the frame (:func:`~fptfc_mj.output.video.camera.scene_camera`).
    """

    def __init__(self, depth: np.ndarray, cam: mujoco.MjvGLCamera):
        self.depth = np.ascontiguousarray(depth, np.float32)
        self.H, self.W = depth.shape
        fwd = np.asarray(cam.forward, float)
        up = np.asarray(cam.up, float)
        right = np.cross(fwd, up)
        bottom, top = float(cam.frustum_bottom), float(cam.frustum_top)
        half = 0.5 * self.W / self.H * (top - bottom)
        left = float(cam.frustum_center) - half
        # the near-plane coordinates of each column's and row's pixel centre
        self.xn = left + (np.arange(self.W) + 0.5) / self.W * (2 * half)
        self.yn = top - (np.arange(self.H) + 0.5) / self.H * (top - bottom)
        #: near, far, ortho, fwd_z, right_z, up_z, pos_z (the arguments of surface_z)
        self.params = np.array([float(cam.frustum_near), float(cam.frustum_far),
                                1.0 if cam.orthographic else 0.0, fwd[2], right[2], up[2],
                                float(cam.pos[2])])

    def z(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """World height of the rendered surface at pixels (rows, cols), m."""
        b = self.depth[rows, cols].astype(np.float64)
        return surface_z(b, self.xn[cols], self.yn[rows], *self.params)


# ----------------------------------------------------------------- the compiled path
def _kernels():
    """The compiled loops (None without numba or with FPTFC_MJ_JIT=0). The scalar-form
    pieces are inlined; the per-pixel keep is written out in each loop (a compiled helper
    that takes arrays costs ~10x the loop here: measured)."""
    if not _compile.enabled():
        return None
    surface = _compile.helper(surface_z)
    seg = _compile.helper(segment_cover)
    ell = _compile.helper(ellipse_cover)
    ov = _compile.helper(over)

    def shapes(cov, rgb, touched, nt, W, depth, xn, yn, prm, use_depth, zmax, kind,
               x0, x1, y0, y1, geo, alpha, colour):
        # kind 0: segments, geo rows (ax, ay, dx, dy, r); kind 1: ellipses, geo rows
        # (cx, cy, i00, i01, i10, i11, half_width)
        n0, n1, n2, n3, n4, n5, n6 = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6]
        for n in range(x0.size):
            g0, g1, g2, g3, g4 = geo[n, 0], geo[n, 1], geo[n, 2], geo[n, 3], geo[n, 4]
            ll = g2 * g2 + g3 * g3
            # the pixels visited: a superset of those the shape covers. A segment along its
            # major axis, only those across within r / cos(angle) (+1) of it (~3x fewer
            # than its box); an ellipse row by row, between the chords of the ellipses
            # |q| = 1 -+ reach sigma (reach: the ring's half width + 1 px; sigma: the largest
            # singular value of the inverse axes: one pixel moves |q| at most sigma),
            # leaving out a ring's hole
            scan = kind == 0 and ll > 0.0
            along_x = scan and abs(g2) >= abs(g3)
            if along_x:                                 # columns, then rows across
                m0, m1, q0, q1, a0, b0, da, db = x0[n], x1[n], y0[n], y1[n], g0, g1, g2, g3
            else:                                       # rows, then columns across
                m0, m1, q0, q1, a0, b0, da, db = y0[n], y1[n], x0[n], x1[n], g1, g0, g3, g2
            span = g4 * np.sqrt(ll) / abs(da) + 1.0 if scan else 0.0
            ea = g2 * g2 + g4 * g4                   # |q|^2 = ea x^2 + 2 eb x y + ec y^2
            eb = g2 * g3 + g4 * geo[n, 5] if kind == 1 else 0.0
            ec = g3 * g3 + geo[n, 5] * geo[n, 5] if kind == 1 else 0.0
            hw = geo[n, 6] if kind == 1 else 0.0
            sigma = np.sqrt(0.5 * (ea + ec) + np.sqrt(0.25 * (ea - ec) ** 2 + eb * eb))
            reach = (hw if hw > 0.0 else 0.0) + 1.0
            s_out = 1.0 + reach * sigma
            s_in = 1.0 - reach * sigma if hw >= 0.0 else 0.0
            for m in range(m0, m1):
                lo, hi, h0, h1 = q0, q1, q1, q1               # the row: [lo, h0) + [h1, hi)
                if scan:
                    mid = b0 + min(max((m + 0.5 - a0) / da, 0.0), 1.0) * db
                    lo = max(q0, int(np.floor(mid - span)))
                    hi = min(q1, int(np.floor(mid + span)) + 1)
                    h0 = hi
                elif kind == 1:
                    y = m + 0.5 - g1
                    disc = eb * eb * y * y - ea * (ec * y * y - s_out * s_out)
                    if disc < 0.0:
                        continue
                    root = np.sqrt(disc)
                    lo = max(q0, int(np.floor(g0 + (-eb * y - root) / ea - 0.5)))
                    hi = min(q1, int(np.floor(g0 + (-eb * y + root) / ea - 0.5)) + 2)
                    h0 = h1 = hi
                    inner = eb * eb * y * y - ea * (ec * y * y - s_in * s_in)
                    if s_in > 0.0 and inner > 0.0:
                        root = np.sqrt(inner)
                        h0 = max(lo, int(np.floor(g0 + (-eb * y - root) / ea - 0.5)) + 2)
                        h1 = min(hi, int(np.floor(g0 + (-eb * y + root) / ea - 0.5)) - 1)
                        if h1 <= h0:
                            h0 = h1 = hi
                for q in range(lo, hi):
                    if q >= h0 and q < h1:
                        continue
                for q in range(lo, hi):
                    row, col = (q, m) if along_x else (m, q)
                    if kind == 0:
                        c = seg(col + 0.5 - g0, row + 0.5 - g1, g2, g3, ll, g4)
                    else:
                        c = ell(col + 0.5 - g0, row + 0.5 - g1, g2, g3, g4, geo[n, 5],
                                geo[n, 6])
                    if c <= 0.0:
                        continue
                    a = np.float32(c * alpha[n])
                    p = row * W + col
                    if a <= 0.0 or a < cov[p]:
                        continue
                    if use_depth:
                        z = surface(np.float64(depth[row, col]), xn[col], yn[row], n0, n1, n2,
                                    n3, n4, n5, n6)
                        if z > zmax:
                            continue
                    if cov[p] == 0.0:
                        touched[nt] = p
                        nt += 1
                    cov[p] = a
                    rgb[p, 0] = colour[n, 0]
                    rgb[p, 1] = colour[n, 1]
                    rgb[p, 2] = colour[n, 2]
        return nt

    def blend(flat, cov, rgb, touched, nt):
        for i in range(nt):
            p = touched[i]
            a = cov[p]
            for ch in range(3):
                flat[p, ch] = np.uint8(ov(np.float32(flat[p, ch]), a, rgb[p, ch]))
            cov[p] = 0.0
        return 0

    return {"shapes": _compile.kernel(shapes), "blend": _compile.kernel(blend)}


_KERNELS: dict | None = None
_LOADED = False


def kernels() -> dict | None:
    """The compiled loops, built (or loaded from the cache) on first use."""
    global _KERNELS, _LOADED
    if not _LOADED:
        _KERNELS, _LOADED = _kernels(), True
        if _KERNELS is not None:
            _compile.announce("video")
    return _KERNELS


class Canvas:
    """Per-pixel scratch of one frame size for the compiled path: each pixel's largest
    coverage so far and its colour, and the pixels touched (reset by each blend)."""

    def __init__(self, width: int, height: int):
        self.W, self.H = int(width), int(height)
        self.cov = np.zeros(self.W * self.H, np.float32)
        self.rgb = np.zeros((self.W * self.H, 3), np.float32)
        self.touched = np.zeros(self.W * self.H, np.int64)


# ----------------------------------------------------------------- a layer
def _boxes(lo: np.ndarray, hi: np.ndarray, W: int, H: int):
    """Pixel boxes [x0, x1) x [y0, y1) around the spans ``lo .. hi`` ((N, 2) px), clipped."""
    x0 = np.clip(np.floor(lo[:, 0]), 0, W).astype(np.int64)
    x1 = np.clip(np.ceil(hi[:, 0]), 0, W).astype(np.int64)
    y0 = np.clip(np.floor(lo[:, 1]), 0, H).astype(np.int64)
    y1 = np.clip(np.ceil(hi[:, 1]), 0, H).astype(np.int64)
    return x0, np.maximum(x1, x0), y0, np.maximum(y1, y0)


def _pixels(x0, x1, y0, y1):
    """Every pixel of the boxes: (owner, rows, cols)."""
    nx, ny = x1 - x0, y1 - y0
    count = nx * ny
    total = int(count.sum())
    owner = np.repeat(np.arange(count.size), count)
    local = np.arange(total) - (np.cumsum(count) - count)[owner]
    w = np.maximum(nx[owner], 1)
    return owner, y0[owner] + local // w, x0[owner] + local % w


_NO_DEPTH = np.array([1.0, 2.0, 0.0, -1.0, 0.0, 0.0, 1.0])
"""surface_z's camera arguments where a layer has no depth buffer (never evaluated)."""


class Layer:
    """Shapes at one height, blended over a frame together.

    Args:
        frame: the (H, W, 3) uint8 C-contiguous image drawn into.
        depth: the frame's :class:`Depth`, or None to draw over everything.
        z: the shapes' height, m (pixels where the scene stands higher hide them).
        canvas: scratch of the frame's size for the compiled path (None: the numpy path).
    """

    def __init__(self, frame: np.ndarray, depth: Depth | None, z: float,
                 canvas: Canvas | None = None):
        if not frame.flags.c_contiguous:
            raise ValueError("the frame must be C-contiguous")
        self.frame, self.depth, self.z = frame, depth, z
        self.H, self.W = frame.shape[:2]
        self.k = kernels() if canvas is not None else None
        self.canvas = canvas
        self.nt = 0
        self._idx: list[np.ndarray] = []
        self._alpha: list[np.ndarray] = []
        self._rgb: list[np.ndarray] = []

    def _depth_args(self):
        d = self.depth
        if d is None:
            return np.zeros((1, 1), np.float32), np.zeros(1), np.zeros(1), _NO_DEPTH, False
        return d.depth, d.xn, d.yn, d.params, True

    def _compiled(self, kind: int, x0, x1, y0, y1, geo, alpha, rgb) -> None:
        c = self.canvas
        self.nt = self.k["shapes"](c.cov, c.rgb, c.touched, self.nt, self.W,
                                   *self._depth_args(), self.z + HIDE_ABOVE, kind,
                                   x0, x1, y0, y1, geo, alpha, rgb)

    def _keep(self, owner, rows, cols, cover, alpha, rgb) -> None:
        a = (cover * alpha[owner]).astype(np.float32)
        ok = a > 0.0
        owner, rows, cols, a = owner[ok], rows[ok], cols[ok], a[ok]
        if self.depth is not None and owner.size:
            seen = self.depth.z(rows, cols) <= self.z + HIDE_ABOVE
            owner, rows, cols, a = owner[seen], rows[seen], cols[seen], a[seen]
        self._idx.append(rows * self.W + cols)
        self._alpha.append(a)
        self._rgb.append(rgb[owner])

    def segments(self, a: np.ndarray, b: np.ndarray, width: float, alpha: np.ndarray,
                 rgb: np.ndarray) -> None:
        """Segments from ``a`` to ``b`` ((N, 2) px), ``width`` px wide, round ends.

        Args:
            alpha: (N,) opacity of each segment.
            rgb: (N, 3) colour of each segment, 0-255.
        """
        a, b = np.asarray(a, float), np.asarray(b, float)
        alpha, rgb = np.asarray(alpha, float), np.asarray(rgb, np.float32)
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        r = 0.5 * width + 0.5                              # coverage reaches 0 here
        lo, hi = np.minimum(a, b) - r, np.maximum(a, b) + r
        ok &= (hi[:, 0] > 0) & (lo[:, 0] < self.W) & (hi[:, 1] > 0) & (lo[:, 1] < self.H)
        a, b, alpha, rgb = a[ok], b[ok], alpha[ok], rgb[ok]
        if a.shape[0] == 0:
            return
        d = b - a
        pieces = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / PIECE_PX)).astype(np.int64)
        seg = np.repeat(np.arange(a.shape[0]), pieces)
        j = np.arange(seg.size) - (np.cumsum(pieces) - pieces)[seg]
        pa = a[seg] + (j / pieces[seg])[:, None] * d[seg]
        pb = a[seg] + ((j + 1) / pieces[seg])[:, None] * d[seg]
        pd = pb - pa
        x0, x1, y0, y1 = _boxes(np.minimum(pa, pb) - r, np.maximum(pa, pb) + r, self.W, self.H)
        if self.k is not None:
            self._compiled(0, x0, x1, y0, y1, np.column_stack([pa, pd, np.full(len(pa), r)]),
                           alpha[seg], rgb[seg])
            return
        owner, rows, cols = _pixels(x0, x1, y0, y1)
        if owner.size == 0:
            return
        ll = pd[owner, 0] * pd[owner, 0] + pd[owner, 1] * pd[owner, 1]
        cover = segment_cover(cols + 0.5 - pa[owner, 0], rows + 0.5 - pa[owner, 1],
                              pd[owner, 0], pd[owner, 1], ll, r)
        self._keep(seg[owner], rows, cols, cover, alpha, rgb)

    def ellipses(self, centre: np.ndarray, axes: np.ndarray, alpha: np.ndarray,
                 rgb: np.ndarray, width: float | None = None) -> None:
        """Rings (``width`` px wide) or, with ``width`` None, filled discs, each the image
        ``centre + axes @ (cos s, sin s)`` of a unit circle.

        Args:
            centre: (N, 2) px.
            axes: (N, 2, 2) px, columns the images of the circle's two radii.
            alpha: (N,) opacity.
            rgb: (N, 3) colour, 0-255.
            width: ring width, px; None for discs.
        """
        centre, axes = np.asarray(centre, float), np.asarray(axes, float)
        alpha, rgb = np.asarray(alpha, float), np.asarray(rgb, np.float32)
        det = axes[:, 0, 0] * axes[:, 1, 1] - axes[:, 0, 1] * axes[:, 1, 0]
        ok = np.isfinite(centre).all(axis=1) & np.isfinite(axes).all(axis=(1, 2)) & \
            (np.abs(det) > 1e-9)
        centre, axes, det, alpha, rgb = centre[ok], axes[ok], det[ok], alpha[ok], rgb[ok]
        if centre.shape[0] == 0:
            return
        half_width = -1.0 if width is None else 0.5 * width
        ext = np.hypot(axes[:, :, 0], axes[:, :, 1]) + max(half_width, 0.0) + 1.0
        x0, x1, y0, y1 = _boxes(centre - ext, centre + ext, self.W, self.H)
        inv = np.stack([np.stack([axes[:, 1, 1], -axes[:, 0, 1]], -1),
                        np.stack([-axes[:, 1, 0], axes[:, 0, 0]], -1)], 1) / det[:, None, None]
        if self.k is not None:
            self._compiled(1, x0, x1, y0, y1, np.column_stack(
                [centre, inv.reshape(-1, 4), np.full(len(centre), half_width)]), alpha, rgb)
            return
        owner, rows, cols = _pixels(x0, x1, y0, y1)
        if owner.size == 0:
            return
        m = inv[owner]
        cover = ellipse_cover(cols + 0.5 - centre[owner, 0], rows + 0.5 - centre[owner, 1],
                              m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1], half_width)
        self._keep(owner, rows, cols, cover, alpha, rgb)

    def blend(self) -> None:
        """Blend the layer over the frame: per pixel the shape that covers it most (of
        equal ones the last drawn)."""
        flat = self.frame.reshape(-1, 3)
        if self.k is not None:
            c = self.canvas
            self.nt = self.k["blend"](flat, c.cov, c.rgb, c.touched, self.nt)
            return
        if not self._idx:
            return
        idx = np.concatenate(self._idx)
        if idx.size == 0:
            return
        alpha = np.concatenate(self._alpha)
        rgb = np.concatenate(self._rgb)
        # per pixel the largest coverage, of equal ones the last drawn: a stable sort by
        # pixel then coverage keeps each pixel's last entry
        order = np.lexsort((alpha, idx))
        idx, alpha, rgb = idx[order], alpha[order], rgb[order]
        last = np.ones(idx.size, bool)
        last[:-1] = idx[1:] != idx[:-1]
        idx, alpha, rgb = idx[last], alpha[last], rgb[last]
        under = flat[idx].astype(np.float32)
        flat[idx] = over(under, alpha[:, None], rgb).astype(np.uint8)
