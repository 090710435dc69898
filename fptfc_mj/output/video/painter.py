"""One frame of the video: robots placed from the log, the scene from the chosen view, the
decorations, then the overlays (inset, legend, clock, scale bar, picture-in-picture,
robot names)."""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

import fptfc_mj  # noqa: F401  (sets MUJOCO_GL before mujoco loads)
from fptfc_mj import mjsetup as _mj_warnings  # noqa: F401  (no MUJOCO_LOG.TXT)
from fptfc_mj.output import metrics
from fptfc_mj.output.video import camera as cams
from fptfc_mj.output.video import decorations as deco
from fptfc_mj.output.video import inset as insets
from fptfc_mj.output.video import overlay as ov
from fptfc_mj.output.video import raster
from fptfc_mj.output.video.gl import Offscreen
from fptfc_mj.output.video.timing import fill_nonfinite, frame_samples, is_incomplete

CAMERAS = ("follow", "overhead", "both", "oblique")
"""Views: ``follow`` fits the formation frame by frame; ``overhead`` the arena's fixed
straight-down camera raised to fit the whole run; ``both`` the follow view with the overhead
one as a picture-in-picture; ``oblique`` the arena's fixed oblique camera."""
MATERIALS = {"leader": "role_leader", "follower": "role_follower", "attacked": "role_attacked"}
"""The model's materials that hold the role and attack colours."""
MARKER_WHITE = 0.45
"""How much white the robots' top marker keeps (1 = the model's white)."""
HEADLIGHT = (0.40, 0.20)
"""Headlight ambient and diffuse used for the video (the arena has 0.45, 0.35)."""
LIGHT_SCALE = 0.8
"""Factor on the model lights' diffuse for the video."""
QUALITY = {"numslices": 20, "numstacks": 2}
"""Caps on the model's mesh quality for builtin geoms in the video (the arena has 28, 16)."""
INSET_HEIGHT = 0.62
"""Inset height over the frame height."""
MIN_ROBOT_PX = 3.0
"""Least radius a robot is drawn with, px."""
OBLIQUE_LABELS = 30
"""The oblique view (no single scale) numbers the robots of teams up to this size."""
FOOTPRINT = (230, 40, 40)
"""The follow view's footprint drawn on the picture-in-picture."""


@dataclass(frozen=True)
class Shot:
    """The GL part of one frame (:meth:`Painter.scene`): the logged sample ``k``, the
    read-back image (H, W, 3) uint8 and depth buffer (H, W) float32 (row 0 at the top),
    the camera that drew them, the robots under attack within the frame, and the
    picture-in-picture image (or None)."""

    k: int
    img: np.ndarray
    depth: np.ndarray
    cam: mujoco.MjvGLCamera
    attacked: np.ndarray
    pip: np.ndarray | None


@dataclass(frozen=True)
class _Robot:
    name: str
    number: int
    role: int
    qx: int
    qy: int
    chassis: int
    marker: int


def role_colours(model: mujoco.MjModel) -> dict[str, tuple[float, float, float, float]]:
    """The role and attack colours, read from the model's materials by name."""
    out = {}
    for role, name in MATERIALS.items():
        mid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, name)
        if mid < 0:
            raise ValueError(f"the model has no material {name!r} (the {role} colour); "
                             "it comes from assets/arena/arena.xml")
        out[role] = tuple(float(c) for c in model.mat_rgba[mid])
    return out


class Painter:
    """Renders frames of one run; owns its model copy, data and renderers.

    Args:
        xml: the scene's MJCF.
        arrays: the run's arrays (see :func:`fptfc_mj.output.video.write_video`).
        width, height: frame size, px.
        fps: frames per second, 1/s.
        camera: one of :data:`CAMERAS`, or a camera name or id in the model.
        trail: drawn trail length, s.
        horizon: the scenario's horizon, s (marks an incomplete run; the inset's time axis).
        inset: draw the live error inset.
        scale_bar: draw the scale bar (straight-down views).
    """

    def __init__(self, xml: str, arrays: Mapping[str, np.ndarray], *, width: int, height: int,
                 fps: float, camera: str | int, trail: float, horizon: float | None,
                 inset: bool = True, scale_bar: bool = True):
        if width < 16 or height < 16:
            raise ValueError(f"frame size {width}x{height} is below 16x16 px")
        self.width, self.height, self.fps, self.trail = int(width), int(height), fps, trail
        self.t = np.asarray(arrays["t"], float)
        self.times, self.index = frame_samples(self.t, fps)
        self.dt = float(self.t[1] - self.t[0])
        raw_pos = np.asarray(arrays["pos"], float)                                 # (K, R, 2)
        self.pos = fill_nonfinite(raw_pos)
        # every joint (heading, wheels) where the plant logged them (the wheeled robots)
        joints = arrays.get("joint_pos")
        self.joint_pos = None if joints is None else np.asarray(joints, float)
        attack = np.nan_to_num(np.asarray(arrays["attack"], float))              # (K, R, 2)
        self.attacked = np.any(attack != 0.0, axis=-1)                             # (K, R)
        leader = np.asarray(arrays["leader"], float)[:, 0, :]                     # (K, 2)
        offset = np.asarray(arrays["offset"], float)                               # (K, R, 2)
        self.slots = leader[:, None, :] + offset                                  # (K, R, 2)
        # every robot with a formation slot (the followers, and leaders off the reference)
        self.has_slot = np.nan_to_num(np.abs(offset)).max(axis=(0, 2)) > 0.0       # (R,)
        names = [str(n) for n in np.asarray(arrays["names"])]
        roles = np.asarray(arrays["roles"]).astype(int)
        self.incomplete = is_incomplete(arrays, horizon)
        self.horizon = horizon

        model = mujoco.MjModel.from_xml_string(xml)
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), self.width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), self.height)
        # true role colours: the arena's lights sum to 1.3 x albedo on the robots' tops
        model.vis.headlight.ambient[:] = HEADLIGHT[0]
        model.vis.headlight.diffuse[:] = HEADLIGHT[1]
        model.light_diffuse[:] *= LIGHT_SCALE
        # software GL (llvmpipe) pays per triangle: flat cylinders seen from above need no
        # stacks (200 robots: ~3x faster). No multisampling: the thin rings and trails that
        # needed it are drawn as anti-aliased pixels (decorations.PixelDecorator), and
        # llvmpipe's 4x (or 2x) multisampling costs 2.5x the whole render at 720p (measured)
        q = model.vis.quality
        q.numslices = min(int(q.numslices), QUALITY["numslices"])
        q.numstacks = min(int(q.numstacks), QUALITY["numstacks"])
        q.offsamples = 0
        self.model, self.data = model, mujoco.MjData(model)
        if model.nkey:
            self.data.qpos[:] = model.key_qpos[0]
        self.colours = role_colours(model)
        self.robots = [
            _Robot(n, _number(n, i), int(r), int(model.joint(f"{n}/x").qposadr[0]),
                   int(model.joint(f"{n}/y").qposadr[0]), int(model.geom(f"{n}/chassis").id),
                   _geom_id(model, f"{n}/marker"))
            for i, (n, r) in enumerate(zip(names, roles))]
        R = len(self.robots)
        self.radius = float(max(model.geom_size[r.chassis, 0] for r in self.robots))
        half_h = float(max(model.geom_size[r.chassis, 1] for r in self.robots))
        self.top_z = 2 * half_h + 0.01
        self.mid_z = half_h + 0.01
        self._qx = np.array([r.qx for r in self.robots])
        self._qy = np.array([r.qy for r in self.robots])
        self._chassis = np.array([r.chassis for r in self.robots])
        self._marker = np.array([r.marker for r in self.robots])
        self._has_marker = self._marker >= 0
        hit_rgba = np.array(self.colours["attacked"], np.float32)
        self._chassis_rgba = (model.geom_rgba[self._chassis].copy(), np.tile(hit_rgba, (R, 1)))
        self._sizes = (model.geom_size[self._chassis, 0].copy(),
                       model.geom_size[self._marker[self._has_marker], 0].copy())
        # the white top marker would hide the role colour on small frames: tint it
        role_rgba = np.array([self.colours["leader" if r.role == 0 else "follower"]
                              for r in self.robots], np.float32)
        self._marker_rgba = (np.array([_tint(c) for c in role_rgba], np.float32),
                             np.tile(np.array(_tint(hit_rgba), np.float32), (R, 1)))
        # touching robots at each frame's sample
        self.pairs, self.touching = metrics.contacts(self.pos[self.index], self.radius)

        self.layout = lay = ov.Layout.of(self.width, self.height)
        self.mode = camera if camera in ("follow", "overhead", "both") else "fixed"
        fixed = {"follow": "overhead", "both": "overhead", "overhead": "overhead"}.get(
            camera, camera)
        if camera == "chase":                # the camera that follows robot 1 (wheeled robots)
            fixed = f"{self.robots[0].name}/chase"
        self.cam_id = _camera_id(model, fixed)
        pts = np.concatenate([raw_pos.reshape(-1, 2),
                              self.slots[:, self.has_slot].reshape(-1, 2)])
        if self.mode in ("overhead", "both"):
            usable = lay.usable if self.mode == "overhead" else (0.96, 0.96)
            cams.fit_overhead(model, self.cam_id, pts,
                              extent=deco.SLOT_SCALE * self.radius + 0.25, width=self.width,
                              height=self.height, usable=usable, top_z=self.top_z)
        self.follow = None
        if self.mode in ("follow", "both"):
            frame_pts = np.concatenate([self.pos[self.index],
                                        np.nan_to_num(self.slots[self.index][:, self.has_slot],
                                                      nan=0.0)], axis=1)
            if not self.has_slot.any():
                frame_pts = self.pos[self.index]
            fovy = float(model.vis.global_.fovy)
            centre, depth = cams.follow_track(
                frame_pts, radius=deco.SLOT_SCALE * self.radius, fovy_deg=fovy,
                width=self.width, height=self.height, usable=lay.usable, fps=fps)
            self.follow = (centre, depth, cams.focal_px(fovy, self.height))

        self._grow_floor()
        self._far_plane()
        self.view: Offscreen | None = None          # GL: made by the thread that draws
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = 0
        self.line_px = max(1.0, 2.5 * self.height / 720)     # trail width, px
        trail_rgba = np.array([self.colours["leader" if r.role == 0 else "follower"]
                               for r in self.robots], np.float32)
        self.deco = deco.PixelDecorator(radius=self.radius, top_z=self.top_z, robots=R,
                                   line_px=self.line_px, trail_rgba=trail_rgba,
                                   has_slot=self.has_slot)

        s = lay.text_px
        self.font, self.small = ov.font(s), ov.font(max(9, int(round(s * 0.8))))
        self.tiny = ov.font(max(8, int(round(s * 0.68))))
        pad = lay.pad
        self._build_panels(arrays, inset, scale_bar)
        self.pip = None                                 # (w, h, x, y) of the overhead inset
        if self.mode == "both":
            pw = max(16, (lay.side or self.width // 4) - 2 * pad)
            ph = max(16, int(round(pw * self.height / self.width)))
            if pw + 2 * pad <= self.width and ph + 2 * pad <= self.height:  # else left out
                self.pip = (pw, ph, pad, self.height - pad - ph)
        self._pip_view: Offscreen | None = None
        self.labels = ov.Labels(self.small, [r.name for r in self.robots])

    def _grow_floor(self) -> None:
        """Extend the floor plane (this video's model copy only; its squares keep their
        size) so that no view shows past its edge."""
        m = self.model
        gid = _geom_id(m, "floor")
        if gid < 0:
            return
        need = np.zeros(2)
        aspect = np.array([self.width / self.height, 1.0])
        if self.follow is not None:
            centre, depth, f = self.follow
            half = (0.5 * self.height / f) * depth[:, None] * aspect          # (F, 2)
            need = np.maximum(need, (np.abs(centre) + half).max(axis=0))
        if self.mode in ("overhead", "both"):
            c = self.cam_id
            tan = np.tan(np.radians(float(m.cam_fovy[c])) / 2)
            need = np.maximum(need, np.abs(m.cam_pos[c, :2]) + m.cam_pos[c, 2] * tan * aspect)
        size = m.geom_size[gid, :2].copy()
        grow = np.maximum(1.0, 1.05 * need / size)
        if (grow > 1.0).any():
            m.geom_size[gid, :2] = size * grow
            mat = int(m.geom_matid[gid])
            if mat >= 0 and not m.mat_texuniform[mat]:
                m.mat_texrepeat[mat] *= grow.astype(np.float32)

    def _far_plane(self) -> None:
        """Move the far clipping plane (``zfar`` x the model's extent) past the floor of
        every straight-down view: fitting the robots into a frame far narrower than tall
        raises the camera beyond it (16 x 200 px: 170 m, 16 x 1080 px: 2 km, where the far
        plane of the arena is 120 m away), and the frame would show nothing."""
        m = self.model
        height = 0.0
        if self.follow is not None:
            height = float(np.max(self.follow[1])) + self.top_z
        if self.mode in ("overhead", "both"):
            height = max(height, float(m.cam_pos[self.cam_id, 2]))
        need = 1.25 * height / float(m.stat.extent)
        if need > m.vis.map.zfar:
            m.vis.map.zfar = need

    # ----------------------------------------------------------------- panels
    def _build_panels(self, arrays, inset: bool, scale_bar: bool) -> None:
        lay, pad = self.layout, self.layout.pad
        c = self.colours
        rows = [("leader", "disc", c["leader"]), ("follower", "disc", c["follower"]),
                ("under FDI attack", "disc", c["attacked"]),
                ("desired slot", "ring", deco.SLOT_RGBA),
                ("touching another robot", "outline", deco.CONTACT_RGBA)]
        if self.trail > 0:
            rows.append((f"trail (last {self.trail:g} s)", "line", (0.35, 0.35, 0.35, 1.0)))
        if any((self.px_per_m(i) or np.inf) * self.radius < MIN_ROBOT_PX
               for i in range(self.times.size)):
            rows.append((f"robots drawn at least {2 * MIN_ROBOT_PX:g} px wide", "disc",
                         c["follower"]))
        square = _floor_square(self.model)
        if square is not None:
            rows.append((f"floor squares {square:g} m", "square", (0.80, 0.80, 0.78, 1.0)))
        self.legend = ov.legend(rows, self.font, self.small, pad)
        lines = [(self.font, f"t = {float(np.nanmax(self.t)):.2f} s")]
        if self.incomplete:
            lines += [(self.font, "INCOMPLETE RUN"), (self.small, self._ends_text())]
        ever = np.where(self.attacked.any(axis=0))[0]
        if ever.size:
            lines.append((self.small, self._fdi_text([self.robots[i].name for i in ever])))
        if self.touching.any():
            lines.append((self.small, self._touch_text(len(self.robots), int(self.pairs.max()))))
        max_w = (lay.side - pad) if lay.side else self.width - pad
        self.clock = ov.Clock(lines, pad, max(32, max_w))
        self.boxes = [(pad, pad, pad + self.clock.w, pad + self.clock.h)]    # x0, y0, x1, y1
        lh, lw = self.legend.shape
        if self.height < ov.LEGEND_MIN_HEIGHT:
            self.legend_at = None
        elif lay.side and pad + self.clock.h + pad + lh < self.height:
            self.legend_at = (pad + self.clock.h + pad, pad)
        else:
            self.legend_at = (pad, max(0, self.width - lw - pad))
        if self.legend_at is not None:
            y, x = self.legend_at
            self.boxes.append((x, y, x + lw, y + lh))
        self.inset = None
        if inset:
            if lay.side:
                w = lay.side - pad - pad // 2
                h = int(INSET_HEIGHT * self.height)
                at = (pad, self.width - w - pad)
            else:
                w, h = int(0.42 * self.width), int(0.34 * self.height)
                at = (self.height - h - pad, self.width - w - pad)
            if insets.fits((w, h), (self.small, self.tiny)):
                horizon = self.horizon if self.horizon is not None else float(self.t[-1])
                any_attack = self.attacked.any(axis=1)
                self.inset = insets.Inset(self.t, horizon, insets.normalised_errors(arrays),
                                          insets.formation_error(arrays), any_attack, (w, h),
                                          (self.small, self.tiny))
                self.inset_at = at
                self.boxes.append((at[1], at[0], at[1] + w, at[0] + h))
        straight = self.mode in ("follow", "both", "overhead")
        if self.mode == "overhead":
            axis = self.model.cam_mat0[self.cam_id].reshape(3, 3)[:, 2]
            straight = axis[2] >= 0.999
        self.scale = None
        if scale_bar and straight:
            bar = ov.ScaleBar(self.small, int(0.16 * self.width))
            bars = {self._bar_length(bar, ppm) for i in range(self.times.size)
                    if (ppm := self.px_per_m(i)) is not None}
            shapes = [bar.shape(*b) for b in bars]
            if shapes:
                # bottom left, as wide as it gets in any frame; left out where it would run
                # off the frame or over another panel (small frames)
                h, w = max(h for h, _ in shapes), max(w for _, w in shapes)
                x0 = (lay.side + pad) if lay.side else pad
                box = (x0, self.height - pad - h, x0 + w, self.height - pad)
                if box[1] >= pad and box[2] <= self.width - pad and \
                        not any(ov.overlap(box, b) for b in self.boxes):
                    self.scale = bar

    @staticmethod
    def _bar_length(bar: ov.ScaleBar, ppm: float) -> tuple[float, int]:
        """The scale bar's length at ``ppm`` px per metre: m, and px on screen."""
        length = cams.nice_length(ppm, bar.target_px)
        return length, max(2, int(round(length * ppm)))

    def _ends_text(self) -> str:
        of = f" of {self.horizon:g} s" if self.horizon is not None else ""
        return f"log ends at {self.t.size * self.dt:.2f} s{of}"

    @staticmethod
    def _fdi_text(names: list[str]) -> str:
        shown = ", ".join(names[:ov.FDI_LIST_MAX])
        more = f" (+{len(names) - ov.FDI_LIST_MAX})" if len(names) > ov.FDI_LIST_MAX else ""
        return f"FDI on {shown}{more}"

    @staticmethod
    def _touch_text(robots: int, pairs: int) -> str:
        return f"touching: {robots} robots, {pairs} pair{'s' if pairs != 1 else ''}"

    # ----------------------------------------------------------------- a frame
    def px_per_m(self, frame: int) -> float | None:
        """Pixels per metre at the robots' mid-height in frame ``frame`` (None: no single
        scale, as in the oblique view)."""
        if self.follow is not None:
            _, depth, f = self.follow
            return f / (depth[frame] + self.top_z - self.mid_z)
        m, c = self.model, self.cam_id
        axis = m.cam_mat0[c].reshape(3, 3)[:, 2]
        if axis[2] < 0.999:
            return None
        return cams.focal_px(float(m.cam_fovy[c]), self.height) / (m.cam_pos[c, 2] - self.mid_z)

    def _view(self, frame: int):
        if self.follow is None:
            return self.cam_id
        centre, depth, _ = self.follow
        return cams.free_camera(centre[frame], depth[frame], self.top_z)

    def render(self, frame: int) -> np.ndarray:
        """Frame ``frame`` as an (H, W, 3) uint8 image."""
        return self.finish(frame, self.scene(frame))

    def open_gl(self) -> None:
        """Make the GL views (current to the calling thread; :meth:`scene` makes them on
        its first call otherwise). Raises what the GL backend raises when none works."""
        if self.view is not None:
            return
        m = self.model
        self.view = Offscreen(m, self.width, self.height, max_geom=m.ngeom + 64)
        if self.pip is not None:
            pw, ph, _, _ = self.pip
            self._pip_view = Offscreen(m, pw, ph, max_geom=m.ngeom + 16)

    def scene(self, frame: int) -> Shot:
        """The GL part of frame ``frame``: the robots placed, the scene drawn and read back
        (and the picture-in-picture); only this touches the model, data and GL. The GL
        views are made by the first call, current to its thread (:meth:`close` there)."""
        if self.view is None:
            self.open_gl()
        k = int(self.index[frame])
        half = 0.5 / self.fps
        lo = int(np.clip(np.ceil((self.times[frame] - half - self.t[0]) / self.dt), 0, k))
        hi = int(np.clip(np.floor((self.times[frame] + half - self.t[0]) / self.dt), k,
                         self.t.size - 1))
        attacked = self.attacked[lo:hi + 1].any(axis=0)             # within this frame
        m, d = self.model, self.data
        if self.joint_pos is not None and np.isfinite(self.joint_pos[k]).all():
            d.qpos[:] = self.joint_pos[k]
        d.qpos[self._qx] = self.pos[k, :, 0]
        d.qpos[self._qy] = self.pos[k, :, 1]
        hit = attacked[:, None]
        m.geom_rgba[self._chassis] = np.where(hit, self._chassis_rgba[1], self._chassis_rgba[0])
        mk = self._has_marker
        m.geom_rgba[self._marker[mk]] = np.where(hit[mk], self._marker_rgba[1][mk],
                                                 self._marker_rgba[0][mk])
        self._min_size(frame)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)                       # cameras and lights (no physics)
        self.view.update(d, self._view(frame), self.option)
        img, depth = self.view.render(depth=True)
        cam = cams.scene_camera(self.view.scene)
        pip = self._pip(frame) if self.pip is not None else None
        return Shot(k, img, depth, cam, attacked, pip)

    def finish(self, frame: int, shot: Shot) -> np.ndarray:
        """Frame ``frame`` from its :meth:`scene`: the decorations and the overlays drawn
        into the shot's image (no GL), which is returned."""
        k, img, cam, attacked = shot.k, shot.img, shot.cam, shot.attacked
        touching = self.touching[frame]
        idx = self.deco.trail_index(self.t, k, self.trail, self.fps)
        self.deco.draw(img, raster.Depth(shot.depth, cam), cam, pos=self.pos[k],
                       slots=self.slots[k], attacked=attacked, touching=touching,
                       trail_pos=None if idx is None else self.pos[idx])
        self._overlay(img, frame, k, cam, attacked, touching, shot.pip)
        return img

    def _min_size(self, frame: int) -> None:
        """Robots drawn at least :data:`MIN_ROBOT_PX` px in radius (a wide view of robots
        far apart would shrink them below a pixel); the legend says so when it happens."""
        ppm = self.px_per_m(frame)
        grow = 1.0 if ppm is None else max(1.0, MIN_ROBOT_PX / (self.radius * ppm))
        m = self.model
        m.geom_size[self._chassis, 0] = self._sizes[0] * grow
        m.geom_size[self._marker[self._has_marker], 0] = self._sizes[1] * grow

    def _overlay(self, img: np.ndarray, frame: int, k: int, cam, attacked: np.ndarray,
                 touching: np.ndarray, pip: np.ndarray | None) -> None:
        pad = self.layout.pad
        ppm = self.px_per_m(frame)
        # robot radius on screen; a view without one scale (oblique) labels small teams
        r_px = self.radius * ppm if ppm is not None else \
            (ov.LABEL_MIN_PX if len(self.robots) <= OBLIQUE_LABELS else 0.0)
        uv = None
        if r_px >= ov.LABEL_MIN_PX:
            pts = np.column_stack([self.pos[k], np.full(len(self.robots), self.top_z)])
            uv = cams.project(cam, pts, self.width, self.height)
        if pip is not None:
            _, _, x, y = self.pip
            img[y:y + pip.shape[0], x:x + pip.shape[1]] = pip
        if self.inset is not None:
            y, x = self.inset_at
            self.inset.paste(img, y, x, float(self.t[k]))
        if self.legend_at is not None:
            ov.blend(img, self.legend, *self.legend_at)
        texts = [(self.font, f"t = {self.t[k]:.2f} s", (15, 15, 15))]
        if self.incomplete:
            texts += [(self.font, "INCOMPLETE RUN", (200, 20, 20)),
                      (self.small, self._ends_text(), (90, 20, 20))]
        hit = [r.name for r, a in zip(self.robots, attacked) if a]
        if hit:
            texts.append((self.small, self._fdi_text(hit), (200, 20, 20)))
        if touching.any():
            texts.append((self.small, self._touch_text(int(touching.sum()),
                                                       int(self.pairs[frame])), (150, 20, 130)))
        ov.blend(img, self.clock.patch(texts), pad, pad)
        if self.scale is not None and ppm is not None:
            patch = self.scale.patch(*self._bar_length(self.scale, ppm))
            x0 = (self.layout.side + pad) if self.layout.side else pad
            ov.blend(img, patch, self.height - pad - patch.shape[0], x0)
        if uv is not None:
            self.labels.draw(img, uv, r_px, self.boxes)

    def _pip(self, frame: int) -> np.ndarray:
        """The overhead view, small (for the bottom left), with the follow view's
        footprint."""
        r = self._pip_view
        r.update(self.data, self.cam_id, self.option)
        small, _ = r.render()
        h, w = small.shape[:2]
        small[[0, -1], :] = 120
        small[:, [0, -1]] = 120
        centre, depth, f = self.follow
        half = np.array([0.5 * self.width, 0.5 * self.height]) * depth[frame] / f
        corners = np.array([[centre[frame, 0] - half[0], centre[frame, 1] + half[1], self.top_z],
                            [centre[frame, 0] + half[0], centre[frame, 1] - half[1],
                             self.top_z]])
        uv = cams.project(cams.scene_camera(r.scene), corners, w, h)
        if np.isfinite(uv).all():
            (u0, v0), (u1, v1) = np.clip(np.rint(uv), 0, [w - 1, h - 1]).astype(int)
            small[v0:v1 + 1, [u0, u1]] = FOOTPRINT
            small[[v0, v1], u0:u1 + 1] = FOOTPRINT
        return small

    def close(self) -> None:
        """Free the GL views (from the thread that drew the scenes)."""
        for v in (self.view, self._pip_view):
            if v is not None:
                v.close()
        self.view = self._pip_view = None


def _floor_square(model: mujoco.MjModel) -> float | None:
    """Side of one square of the floor's builtin checker (two squares per texture repeat),
    m, or None when the floor has no such texture."""
    gid = _geom_id(model, "floor")
    if gid < 0 or model.geom_matid[gid] < 0:
        return None
    mat = int(model.geom_matid[gid])
    rep = float(model.mat_texrepeat[mat, 0])
    if rep <= 0 or model.mat_texuniform[mat]:
        return None
    return float(2 * model.geom_size[gid, 0] / rep / 2)


def _tint(rgba, white: float = MARKER_WHITE) -> tuple[float, float, float, float]:
    """``rgba`` mixed with white (a fraction ``white``), opaque."""
    return tuple((1 - white) * c + white for c in rgba[:3]) + (1.0,)


def _geom_id(model: mujoco.MjModel, name: str) -> int:
    return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name))


def _number(name: str, i: int) -> int:
    m = re.search(r"(\d+)$", name)
    return int(m.group(1)) if m else i + 1


def _camera_id(model: mujoco.MjModel, camera: str | int) -> int:
    if isinstance(camera, (int, np.integer)):
        if not -1 <= camera < model.ncam:
            raise ValueError(f"camera id {camera} outside [-1, {model.ncam})")
        return int(camera)
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cid < 0:
        have = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"no camera {camera!r} in the model; cameras are {have} (or one of "
                         f"{', '.join(CAMERAS[:3])})")
    return cid
