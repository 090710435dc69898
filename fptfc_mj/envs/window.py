"""The desktop window of the environments' ``render_mode="human"`` and what it draws over
the robots (the viewer's too, :mod:`fptfc_mj.viewer.draw`): the MP4's own decorations
(:class:`fptfc_mj.output.video.decorations.Decorator`: desired slots as green rings, a red
halo under an attacked robot, contact outlines, fading trails) and its colours (the model's
role materials; red while a robot's injected FDI signal is non-zero).

The robots are placed from logged positions (slide joints set, ``mj_kinematics``); the
decorations go into a scene's geoms. Nothing here steps physics.
"""

from __future__ import annotations

import os
import threading
import warnings
import weakref
from collections.abc import Mapping

import mujoco
import numpy as np

from fptfc_mj.output import metrics
from fptfc_mj.output.video import decorations as deco
from fptfc_mj.output.video.gl import glfw_text
from fptfc_mj.output.video.painter import role_colours
from fptfc_mj.output.video.timing import fill_nonfinite

LINE_PX = 2.5
"""Trail width in the window, px."""
TRAIL_FPS = 30.0
"""Trail samples per second of trail (as the MP4 at its default rate)."""
FAR = 1.0e4
"""Where a robot with a non-finite logged position is put, m."""


def display_problem() -> str | None:
    """None when a window can open here, else why not (one line)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return ("no display: DISPLAY is not set (run it under a desktop session, or "
                "`xvfb-run fptfc-mj view ...` for a virtual one)")
    try:
        import glfw
    except ImportError:
        return "no display: the viewer needs the glfw package (pip install glfw)"
    with warnings.catch_warnings(record=True) as said:  # GLFW warns as it fails: one line
        warnings.simplefilter("always")
        opened = glfw.init()
        window = None
        if opened:   # a display that opens may make no OpenGL window (an X server without GLX)
            glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
            window = glfw.create_window(16, 16, "fptfc-mj", None, None)
            glfw.default_window_hints()
    why = "; ".join(glfw_text(w.message) for w in said) or "GLFW failed"
    shown = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    if not opened:
        return f"no display: cannot open display {shown!r} ({why})"
    if not window:
        glfw.terminate()
        return f"no display: display {shown!r} makes no OpenGL window ({why})"
    glfw.destroy_window(window)
    # left initialised (mujoco.viewer's own glfw.init is then a no-op): terminating it under
    # a viewer this process has opened, open or closed, aborted the next window's launch
    # (glfwGetVideoMode on a library no longer initialised)
    return None


_WINDOWS: weakref.WeakSet = weakref.WeakSet()
"""The windows this process has opened (:meth:`Window.show`)."""


def window_open() -> str | None:
    """Why no second window can open in this process now (one line), or None: MuJoCo's
    passive viewer draws one window at a time here (two at once crashed the interpreter in
    4 of 5 tries, a segfault in GLFW)."""
    for w in list(_WINDOWS):
        if w.viewer is not None and (w.viewer.is_running()
                                     or (w.thread is not None and w.thread.is_alive())):
            return ("another environment's window is open in this process (the viewer draws "
                    "one at a time); close that environment first, or render this one with "
                    "render_mode='rgb_array'")
    return None


class Overlay:
    """Places the robots of ``model`` from a trajectory and decorates the scene."""

    def __init__(self, model: mujoco.MjModel, names, roles, *, trail: float = 2.0):
        self.model, self.trail = model, float(trail)
        names = [str(n) for n in names]
        roles = np.asarray(roles).astype(int)
        self.qx = np.array([model.joint(f"{n}/x").qposadr[0] for n in names])
        self.qy = np.array([model.joint(f"{n}/y").qposadr[0] for n in names])
        self.chassis = np.array([model.geom(f"{n}/chassis").id for n in names])
        colours = role_colours(model)
        self.normal_rgba = model.geom_rgba[self.chassis].copy()
        self.attacked_rgba = np.array(colours["attacked"], np.float32)
        self.radius = float(model.geom_size[self.chassis, 0].max())
        top_z = 2.0 * float(model.geom_size[self.chassis, 1].max()) + 0.01
        trail_rgba = np.array([colours["leader" if r == 0 else "follower"] for r in roles],
                              np.float32)
        self.deco = deco.Decorator(radius=self.radius, top_z=top_z, robots=len(names),
                                   line_px=LINE_PX, trail_rgba=trail_rgba,
                                   has_slot=np.ones(len(names), bool))

    def place(self, data: mujoco.MjData, arrays: Mapping[str, np.ndarray], k: int,
              attacked: np.ndarray) -> None:
        """Robots at sample ``k``; the ``attacked`` (R,) ones drawn red."""
        pos = np.asarray(arrays["pos"][k], float)
        pos = np.where(np.isfinite(pos), pos, FAR)           # a diverged robot: out of view
        data.qpos[self.qx] = pos[:, 0]
        data.qpos[self.qy] = pos[:, 1]
        self.model.geom_rgba[self.chassis] = np.where(attacked[:, None], self.attacked_rgba,
                                                      self.normal_rgba)
        mujoco.mj_kinematics(self.model, data)

    def decorate(self, scn: mujoco.MjvScene, arrays: Mapping[str, np.ndarray], k: int,
                 attacked: np.ndarray) -> None:
        """Slots, halos, contact outlines and trails of sample ``k`` into ``scn`` (its geoms
        replaced)."""
        scn.ngeom = 0
        t = np.asarray(arrays["t"], float)
        pos = np.asarray(arrays["pos"], float)
        offset = np.asarray(arrays["offset"][k], float)                        # (R, 2)
        slots = np.where(np.abs(np.nan_to_num(offset)).max(axis=1, keepdims=True) > 0.0,
                         np.asarray(arrays["leader"][k, 0], float) + offset, np.nan)
        _, touching = metrics.contacts(pos[k:k + 1], self.radius)
        idx = self.deco.trail_index(t, k, self.trail, TRAIL_FPS) if t.size > 1 else None
        self.deco.draw(scn, pos=np.where(np.isfinite(pos[k]), pos[k], FAR), slots=slots,
                       attacked=attacked, touching=touching[0],
                       trail_pos=None if idx is None else fill_nonfinite(pos[idx[::-1]])[::-1])


def attacked_between(arrays: Mapping[str, np.ndarray], lo: int, hi: int) -> np.ndarray:
    """(R,) bool: robots whose injected FDI signal ``attack`` is non-zero in samples
    [lo, hi]."""
    a = np.nan_to_num(np.asarray(arrays["attack"][lo:hi + 1], float))
    return np.any(a != 0.0, axis=(0, 2))


class Window:
    """``render_mode="human"``: ``mujoco.viewer`` showing the latest logged sample of a
    simulation with the viewer's decorations and a panel (time, robots under FDI); opened
    by the first :meth:`show`.

    Args:
        sim: the stepping core the environment drives.
        sc: its scenario (``video.trail``; the camera fits its slots and initial positions).
        b: the variant shown.
    """

    def __init__(self, sim, sc, b: int = 0):
        self.sim, self.sc, self.b = sim, sc, b
        self.model = self.data = self.overlay = self.viewer = self.thread = None

    def show(self) -> None:
        """Draw the simulation's latest sample (opens the window the first time)."""
        import mujoco.viewer

        if self.viewer is None:
            self.model = mujoco.MjModel.from_xml_string(self.sim.scene.xml)
            self.data = mujoco.MjData(self.model)
            if self.model.nkey:
                self.data.qpos[:] = self.model.key_qpos[0]
            self.overlay = Overlay(self.model, self.sim.scene.names, self.sim.scene.roles,
                                   trail=self.sc.video.trail)
            busy = window_open()
            if busy is not None:
                raise RuntimeError(f"render_mode='human': {busy}")
            before = set(threading.enumerate())
            self.viewer = mujoco.viewer.launch_passive(self.model, self.data,
                                                       show_left_ui=False,
                                                       show_right_ui=False)
            # the viewer's render thread (a daemon): close() waits for it, so the window is
            # gone before the model it draws, or the interpreter, is
            self.thread = next((t for t in threading.enumerate() if t not in before), None)
            _WINDOWS.add(self)
            with self.viewer.lock():
                overhead(self.viewer.cam, scenario_points(self.sc))
        if not self.viewer.is_running():
            return
        a = self.sim.arrays()
        if self.sim.B > 1:
            a = {k: (v[self.b] if k != "steps" else np.asarray(v)[self.b])
                 for k, v in a.items()}
        if np.asarray(a["t"]).size == 0:
            return
        k = int(np.asarray(a["t"]).size - 1)
        attacked = attacked_between(a, k, k)
        with self.viewer.lock():
            self.overlay.place(self.data, a, k, attacked)
            self.overlay.decorate(self.viewer.user_scn, a, k, attacked)
        hit = [str(n) for n, x in zip(self.sim.scene.names, attacked) if x]
        self.viewer.set_texts([(None, mujoco.mjtGridPos.mjGRID_TOPLEFT, "t\nFDI on",
                                f"{a['t'][k]:.3f} s\n{', '.join(hit) or 'none'}")])
        self.viewer.sync()

    def close(self) -> None:
        """Close the window and wait (up to 10 s) for the viewer's thread to end."""
        if self.viewer is not None:
            self.viewer.close()
            if self.thread is not None:
                self.thread.join(timeout=10.0)
            self.viewer = self.thread = None


def scenario_points(sc) -> np.ndarray:
    """(M, 2) positions a view of scenario ``sc`` should keep in sight, m: the initial
    positions and every robot's slot over the horizon."""
    from fptfc_mj.scenario import signals
    from fptfc_mj.scenario.load import time_grid

    t = time_grid(sc)[::50]
    slots = (signals.leader_reference(sc, t)[:, None, 0]
             + signals.formation_offsets(sc, t)[:, :, 0])
    return np.concatenate([slots.reshape(-1, 2),
                           np.asarray(sc.robots.initial_position, float)])


def overhead(cam: mujoco.MjvCamera, points: np.ndarray) -> None:
    """``cam`` made a free camera looking straight down on ``points`` ((M, 2), m)."""
    pos = points[np.isfinite(points).all(axis=1)]
    if pos.size == 0:
        pos = np.zeros((1, 2))
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = [*(0.5 * (lo + hi)), 0.0]
    cam.distance = float(max(hi - lo) * 0.9 + 1.0)
    cam.elevation, cam.azimuth = -90.0, 90.0
