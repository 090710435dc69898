"""An offscreen MuJoCo view that reads back colour and depth of one render into buffers
it owns (what ``mujoco.Renderer`` does for colour alone, allocating a new image per frame).
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np

import fptfc_mj  # noqa: F401  (sets MUJOCO_GL before mujoco's GL loads)
from fptfc_mj import mjsetup as _mj_warnings  # noqa: F401  (no MUJOCO_LOG.TXT)


def _owned_context():
    """MuJoCo's GL context class with its finaliser left to :meth:`Offscreen.close` (as
    ``mujoco.Renderer`` does: the context's own ``__del__`` frees it out of order, and on
    a context that failed to start it prints an ignored AttributeError)."""
    from mujoco import gl_context

    global _OWNED
    if _OWNED is None:
        _OWNED = type("_OwnedGLContext", (gl_context.GLContext,), {"__del__": lambda self: None})
    return _OWNED


_OWNED = None


class GLUnavailable(RuntimeError):
    """No offscreen GL context could be made: the ``MUJOCO_GL`` backend did not load or
    start, or MuJoCo's render context failed on it. ``__cause__`` is the error raised; the
    message leads with what the backend warned as it failed (GLFW warns, makes no window
    and MuJoCo's render context then fails for want of one)."""


def glfw_text(message) -> str:
    """A GLFW warning's description without its code and bytes quoting."""
    text = str(message)
    start, end = text.find("b'"), text.rfind("'")
    return text[start + 2:end] if 0 <= start < end else text


def _unavailable(exc: Exception, said: list) -> GLUnavailable:
    warned = [glfw_text(w.message) for w in said if type(w.message).__name__ == "GLFWError"]
    if warned:
        return GLUnavailable(f"GLFWError: {warned[0]}")
    return GLUnavailable(f"{type(exc).__name__}: {exc}")


class Offscreen:
    """A scene, a GL context and a MuJoCo render context of ``width`` x ``height`` px.

    Args:
        model: the model drawn (its ``vis.global_.offwidth/offheight`` must hold the size).
        width, height: image size, px.
        max_geom: geoms the scene may hold.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, max_geom: int):
        self.model, self.width, self.height = model, int(width), int(height)
        self._ctx = None
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            try:
                self._gl = _owned_context()(self.width, self.height)
            except Exception as exc:
                raise _unavailable(exc, said) from exc
            try:
                self._gl.make_current()
                self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
                self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
            except BaseException as exc:
                self._gl.free()
                if isinstance(exc, Exception):
                    raise _unavailable(exc, said) from exc
                raise
        for w in said:                 # a context made: what it warned is not swallowed
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        self._rgb = np.empty((self.height, self.width, 3), np.uint8)
        self._depth = np.empty((self.height, self.width), np.float32)

    def update(self, data: mujoco.MjData, camera: int | mujoco.MjvCamera,
               option: mujoco.MjvOption) -> None:
        """The scene of ``data`` seen from a fixed camera id (-1: the default free camera)
        or an ``MjvCamera``."""
        if not isinstance(camera, mujoco.MjvCamera):
            cid = int(camera)
            camera = mujoco.MjvCamera()
            if cid == -1:
                mujoco.mjv_defaultFreeCamera(self.model, camera)
            else:
                camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
                camera.fixedcamid = cid
        mujoco.mjv_updateScene(self.model, data, option, None, camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self.scene)

    def render(self, depth: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Draw the scene: a new (H, W, 3) uint8 colour image and, with ``depth``, a new
        (H, W) float32 depth buffer (MuJoCo's ``mjDEPTH_ZEROFAR`` map), row 0 at the top
        (else None)."""
        self._gl.make_current()
        mujoco.mjr_render(self._rect, self.scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, self._depth if depth else None, self._rect, self._ctx)
        return self._rgb[::-1].copy(), (self._depth[::-1].copy() if depth else None)

    def close(self) -> None:
        """Free the render context, then the GL context (once)."""
        if self._ctx is None:
            return
        with self._gl.as_current():
            self._ctx.free()
        self._ctx = None
        self._gl.free()
