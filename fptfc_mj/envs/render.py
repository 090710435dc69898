"""What the environments' ``render()`` shows: ``rgb_array`` frames drawn by the project's
own video painter (:func:`fptfc_mj.output.video.render_still`: the MP4's frame of the run so
far at its current time, with the scenario's ``video`` settings), ``human`` a
``mujoco.viewer`` window with the viewer's decorations following the episode
(:class:`fptfc_mj.envs.window.Window`).

Frames come at the scenario's ``video.fps`` grid: consecutive control steps inside one frame
period give the same picture. ``render_fps`` in the environments' metadata is the control
rate (1 / control step), so that one frame per step (Gymnasium's ``RecordVideo``) plays
in real time. Each frame draws the run so far anew (a painter over the log), which costs
about a video frame plus the log's length: render an episode you mean to watch, not every
training step.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.scenario.derived import derived

RENDER_MODES = ("rgb_array", "human")


def check_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if it is None or one of :data:`RENDER_MODES`; ValueError naming it
    otherwise, or when ``human`` has no display here."""
    if render_mode is None:
        return None
    if render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode: expected one of {', '.join(RENDER_MODES)} or None, got "
                         f"{render_mode!r}")
    if render_mode == "human":
        from fptfc_mj.envs.window import display_problem, window_open

        problem = window_open() or display_problem()   # GLFW untouched under an open one
        if problem is not None:
            raise ValueError(f"render_mode: 'human' opens the viewer, but {problem}")
    return render_mode


def check_camera(sc, plant: str, render_mode: str | None) -> None:
    """ScenarioError where frames of ``sc`` on ``plant`` cannot take the scenario's camera
    (:func:`fptfc_mj.sim.plants.camera_conflict`), when there is a ``render_mode``."""
    from fptfc_mj.errors import ScenarioError
    from fptfc_mj.sim import plants

    conflict = None if render_mode is None else plants.camera_conflict(sc, plant)
    if conflict is not None:
        raise ScenarioError(*conflict)


def fps(sc) -> float:
    """Control steps per second of scenario ``sc`` (the environments' ``render_fps``)."""
    return 1.0 / float(derived(sc).dt)


def variant(arrays: dict, b: int) -> dict:
    """Variant ``b`` of a batched core's ``arrays()`` (keys with a leading batch axis)."""
    return {k: (v[b] if k != "steps" else np.asarray(v)[b]) for k, v in arrays.items()}


class Frames:
    """``rgb_array`` frames of one simulated variant.

    Args:
        sc: the scenario (its ``video`` section: size, camera, trail, inset).
        scene: the core's compiled scene (its MJCF, names, roles).
    """

    def __init__(self, sc, scene):
        from fptfc_mj.scenario import signals

        self.sc, self.xml = sc, scene.xml
        self.names, self.roles = np.asarray(scene.names), np.asarray(scene.roles)
        self.dt = 1.0 / fps(sc)
        t0 = np.zeros(1)
        self._lead0 = signals.leader_reference(sc, t0)                   # (1, 3, 2)
        self._offs0 = signals.formation_offsets(sc, t0)[:, :, 0]           # (1, R, 2)

    def frame(self, arrays: dict, pos0: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8: the frame at the last logged time of ``arrays`` (a single run's
        keys); before two samples exist, the robots at ``pos0`` ((R, 2), m) at t = 0."""
        from fptfc_mj.output.video import render_still

        v = self.sc.video
        inset = v.inset
        if np.asarray(arrays.get("t", ())).size < 2:
            R = pos0.shape[0]
            arrays = {"t": np.array([0.0, self.dt]), "pos": np.stack([pos0, pos0]),
                      "attack": np.zeros((2, R, 2)),
                      "leader": np.concatenate([self._lead0, self._lead0]),
                      "offset": np.concatenate([self._offs0, self._offs0]),
                      "names": self.names, "roles": self.roles}
            inset = False
        t = np.asarray(arrays["t"], float)
        return render_still(self.xml, arrays, float(t[-1]), width=v.width, height=v.height,
                            camera=v.camera, trail=v.trail, horizon=self.sc.horizon,
                            fps=v.fps, inset=inset)


def window(win, sim, sc):
    """The ``human`` window of ``sim`` (:class:`fptfc_mj.envs.window.Window`, imported
    only for it: it brings the viewer's drawing): ``win`` (an open one, or None) made to
    show ``sim``, the core a reset with other seeds builds (same scene), else a new one."""
    if win is not None:
        win.sim = sim
        return win
    from fptfc_mj.envs.window import Window

    return Window(sim, sc)


def close(win) -> None:
    """Close a ``human`` window (or nothing); None, for the caller to keep."""
    if win is not None:
        win.close()
    return None
