"""The viewer: a run folder replayed, or a scenario stepped live, in ``mujoco.viewer``.

Keys (also shown in the window):

=============  ==================================================================
Space          pause / resume
Right / Left   one control step forward / back (pauses; live: forward only)
Up / Down      1 s forward / back (replay)
Home / End     start / end of the run (replay)
``=`` / ``-``  playback twice / half as fast
=============  ==================================================================

The overlay shows the time, the playback speed, the real-time factor (simulated seconds
shown per wall-clock second over the last second; live, also what the core can run) and
which robots are under attack.
"""

from __future__ import annotations

import collections
import os
import queue
import time
from pathlib import Path

import mujoco
import numpy as np

from fptfc_mj.envs.window import overhead, scenario_points
from fptfc_mj.viewer import draw

KEY_SPACE, KEY_RIGHT, KEY_LEFT, KEY_DOWN, KEY_UP = 32, 262, 263, 264, 265
KEY_HOME, KEY_END, KEY_MINUS, KEY_EQUAL = 268, 269, 45, 61
FRAME_S = 1.0 / 60.0
"""Target wall time per drawn frame, s."""
HELP = ("Space: pause   Right/Left: step   Up/Down: 1 s   Home/End: ends   =/-: speed")


class ReplaySource:
    """A run folder: its ``trajectory.npz`` over its ``model.xml``, both checked as input
    (:mod:`fptfc_mj.output.rundir`; a failure is a ScenarioError naming the file)."""

    live = False

    def __init__(self, folder: Path):
        from fptfc_mj.output import rundir

        run = rundir.read(folder)
        self.scenario = run.scenario
        self._arrays = run.arrays
        self.xml = _model_xml(Path(folder) / "model.xml", self._arrays["names"])
        rundir.check_hash(Path(folder), "model.xml", run.manifest)  # as the run wrote it
        from fptfc_mj.scenario.derived import derived

        grid = derived(self.scenario)      # the logged t is its grid (rundir checks it)
        self.dt, self.K = float(grid.dt), int(np.asarray(self._arrays["t"]).size)
        self.horizon = grid.K * self.dt
        # stopped early (diverged, interrupted): its samples end before the horizon
        self.complete = run.manifest.get("complete") is not False and self.K == grid.K
        self.names, self.roles = self._arrays["names"], self._arrays["roles"]
        self.capacity = None

    @property
    def duration(self) -> float:
        """The time the run covers, s: its K samples of dt each (the horizon, unless the run
        was stopped early)."""
        return self.K * self.dt

    @property
    def available(self) -> int:
        return self.K

    def points(self) -> np.ndarray:
        """(M, 2) positions the camera should keep in view, m: every logged position."""
        return np.asarray(self._arrays["pos"], float).reshape(-1, 2)

    def arrays(self):
        return self._arrays

    def advance(self, k: int) -> None:
        """Samples up to ``k`` exist already."""


class LiveSource:
    """A scenario stepped by the core as the viewer asks for samples."""

    live = True

    def __init__(self, sc, plant: str = "mujoco"):
        from fptfc_mj.envs import core

        self.sim = core.simulation([sc], plant=plant)
        self.sim.reset()
        self.xml = self.sim.scene.xml
        self.dt, self.K = float(self.sim.dt), int(self.sim.K)
        self.horizon = self.K * self.dt
        self.names, self.roles = self.sim.scene.names, self.sim.scene.roles
        self.capacity: float | None = None       # simulated s per wall s of the core
        self._cache = None
        self._points = scenario_points(sc)

    @property
    def available(self) -> int:
        return int(self.sim.k)

    def points(self) -> np.ndarray:
        """(M, 2) positions the camera should keep in view, m: the initial positions and
        every robot's slot over the horizon."""
        return self._points

    def arrays(self):
        if self._cache is None:
            self._cache = self.sim.arrays()
        return self._cache

    def advance(self, k: int, budget_s: float = 0.7 * FRAME_S) -> None:
        """Step the core towards ``k`` samples for at most ``budget_s`` of wall time."""
        start, n0 = time.perf_counter(), self.sim.k
        while self.sim.k < min(k, self.K) and not self.sim.done:
            self.sim.step(1)
            if time.perf_counter() - start > budget_s:
                break
        took = time.perf_counter() - start
        if self.sim.k > n0 and took > 0:
            self.capacity = (self.sim.k - n0) * self.dt / took
            self._cache = None


class Player:
    """Time cursor, pause, speed and keys over a source; draws into a passive viewer."""

    def __init__(self, source, *, trail: float = 2.0, speed: float = 1.0,
                 paused: bool = False):
        self.src = source
        self.model = mujoco.MjModel.from_xml_string(source.xml)
        self.data = mujoco.MjData(self.model)
        if self.model.nkey:
            self.data.qpos[:] = self.model.key_qpos[0]
        self.overlay = draw.Overlay(self.model, source.names, source.roles, trail=trail)
        self.k = 0                     # sample shown
        self.cursor = 0.0              # time shown, s (continuous while playing)
        self.speed = speed
        self.paused = paused
        self.keys: queue.SimpleQueue = queue.SimpleQueue()
        self._shown = collections.deque(maxlen=120)      # (wall time, time shown)
        self._last_k = 0

    # ------------------------------------------------------------------ input
    def on_key(self, key: int) -> None:
        """The viewer's key callback (its UI thread): queued for the loop."""
        self.keys.put(int(key))

    def handle(self, key: int) -> None:
        src, last = self.src, max(self.src.available - 1, 0)
        if key == KEY_SPACE:
            self.paused = not self.paused
        elif key == KEY_RIGHT:
            self.paused = True
            if src.live and self.k >= last:
                src.advance(src.available + 1)
            self.k = min(self.k + 1, max(src.available - 1, 0))
        elif key == KEY_LEFT and not src.live:
            self.paused, self.k = True, max(self.k - 1, 0)
        elif key in (KEY_UP, KEY_DOWN) and not src.live:
            step = int(round(1.0 / src.dt))
            self.k = int(np.clip(self.k + (step if key == KEY_UP else -step), 0, last))
        elif key == KEY_HOME and not src.live:
            self.k = 0
        elif key == KEY_END and not src.live:
            self.k = last
        # the keys move the speed within 1/64x..64x; a --speed beyond it is kept by the key
        # that would move it further out, not pulled back by it
        elif key == KEY_EQUAL:
            self.speed = max(self.speed, min(self.speed * 2.0, 64.0))
        elif key == KEY_MINUS:
            self.speed = min(self.speed, max(self.speed / 2.0, 1.0 / 64.0))
        else:
            return
        self.cursor = self.k * src.dt

    def seek(self, t: float) -> None:
        """Show the sample at time ``t``, s (clipped to what exists)."""
        self.k = int(np.clip(round(t / self.src.dt), 0, max(self.src.available - 1, 0)))
        self.cursor = self.k * self.src.dt
        self._last_k = self.k

    # ------------------------------------------------------------------ frames
    def tick(self, wall_dt: float) -> None:
        """Advance the cursor by ``wall_dt`` s of wall time (unless paused)."""
        while not self.keys.empty():
            self.handle(self.keys.get())
        src = self.src
        if not self.paused:
            # never past the horizon, which nothing exists beyond: a huge finite speed
            # would otherwise overflow the cursor to inf
            self.cursor = min(self.cursor + wall_dt * self.speed, src.K * src.dt)
            want = int(self.cursor / src.dt) + 1
            if src.live:      # stepping may take most of a frame's time
                src.advance(want, budget_s=0.7 * max(FRAME_S, min(wall_dt, 0.5)))
            end = src.available - 1
            if end < want - 1:                         # the run (or the core) is behind
                self.cursor = max(end, 0) * src.dt
            self.k = int(np.clip(int(self.cursor / src.dt), 0, max(end, 0)))
            if not src.live and self.k >= src.K - 1:
                self.paused = True

    def real_time_factor(self) -> float | None:
        """Simulated seconds shown per wall second over the last second."""
        if len(self._shown) < 2 or self.paused:
            return None
        (w0, t0), (w1, t1) = self._shown[0], self._shown[-1]
        return (t1 - t0) / (w1 - w0) if w1 > w0 else None

    def draw(self, viewer) -> None:
        shown = self.frame()
        if shown is None:
            return
        a, k, attacked = shown
        with viewer.lock():
            self.overlay.place(self.data, a, k, attacked)
            self.overlay.decorate(viewer.user_scn, a, k, attacked)
        rows = self.panel(a, k, attacked)
        viewer.set_texts([
            (None, mujoco.mjtGridPos.mjGRID_TOPLEFT, "\n".join(r[0] for r in rows),
             "\n".join(r[1] for r in rows)),
            (mujoco.mjtFontScale.mjFONTSCALE_100, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT,
             HELP, "")])
        viewer.sync()

    def frame(self) -> tuple[dict, int, np.ndarray] | None:
        """(arrays, sample shown, (R,) attacked since the last frame) of the next frame, or
        None before the first sample; updates the real-time factor's window."""
        a = self.src.arrays()
        if a["t"].size == 0:
            return None
        k = min(self.k, a["t"].size - 1)
        lo = min(self._last_k, k) if not self.paused else k
        attacked = draw.attacked_between(a, lo, k)
        self._last_k = k
        now = time.perf_counter()
        self._shown.append((now, k * self.src.dt))
        while self._shown and now - self._shown[0][0] > 1.0:
            self._shown.popleft()
        return a, k, attacked

    def state_word(self) -> str:
        """``playing``, ``paused``, and live also ``done`` (the horizon) or ``stopped``; a
        replay of a run that stopped early, ``stopped (run incomplete)`` at its last
        sample."""
        if self.src.live and self.src.sim.done:
            return "done" if self.src.sim.k >= self.src.K else "stopped"
        if not self.src.live and not self.src.complete and self.k >= self.src.K - 1:
            return "stopped (run incomplete)"
        return "paused" if self.paused else "playing"

    def panel(self, a, k: int, attacked: np.ndarray) -> list[tuple[str, str]]:
        """The panel's (label, value) rows: time, speed, real-time factor, (live) what the
        core can run, state, and the robots under FDI by their scene names."""
        horizon = self.src.horizon        # a run that stopped early: still the scenario's
        rtf = self.real_time_factor()
        rows = [("t", f"{a['t'][k]:.3f} / {horizon:.2f} s"),
                ("speed", draw.speed_label(self.speed)),
                ("real-time factor", "n/a" if rtf is None else f"{rtf:.2f}")]
        if self.src.live:
            cap = self.src.capacity
            rows.append(("core can run", "n/a" if cap is None else f"{cap:.2f}x real time"))
        hit = [str(n) for n, x in zip(self.src.names, attacked) if x]
        return rows + [("state", self.state_word()), ("FDI on", ", ".join(hit) or "none")]


MAX_MODEL_BYTES = 64 * 2**20
"""A model.xml larger than this is refused before it is read."""


def _model_xml(path: Path, names) -> str:
    """The MJCF text of a run folder's ``model.xml``, compiled once to check it holds the
    logged robots (their slide joints and chassis)."""
    from fptfc_mj.errors import ScenarioError

    if path.is_symlink():   # as manifest.json and trajectory.npz (rundir.read)
        raise ScenarioError(str(path), "a symbolic link; a run folder holds the files its run "
                            "wrote")
    if path.is_dir():
        raise ScenarioError(str(path), "a folder, not the model file its run wrote")
    if not path.exists():
        raise ScenarioError(str(path), "missing (a run folder has the model it ran)")
    if not path.is_file():   # a FIFO, a device: "missing" before
        raise ScenarioError(str(path), "not a regular file (a run folder holds the files its "
                            "run wrote)")
    if path.stat().st_size > MAX_MODEL_BYTES:
        raise ScenarioError(str(path), f"larger than {MAX_MODEL_BYTES // 2**20} MB")
    try:
        xml = path.read_text(encoding="utf-8")
        referenced = _file_reference(xml)
        if referenced is None:
            model = mujoco.MjModel.from_xml_string(xml)
    except (UnicodeDecodeError, ValueError) as exc:
        said = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        raise ScenarioError(str(path), f"not a model MuJoCo can load: {said}") from None
    if referenced is not None:
        raise ScenarioError(str(path), f"{referenced}: a run's model.xml is self-contained "
                            "and names no file (not the model its run wrote)")
    for n in map(str, names):
        for element, name in (("joint", f"{n}/x"), ("joint", f"{n}/y"), ("geom", f"{n}/chassis")):
            kind = mujoco.mjtObj.mjOBJ_JOINT if element == "joint" else mujoco.mjtObj.mjOBJ_GEOM
            if mujoco.mj_name2id(model, kind, name) < 0:
                raise ScenarioError(str(path), f"has no {element} {name!r} for the logged robot "
                                    f"{n!r} (not this run's model)")
    from fptfc_mj.output.video.painter import role_colours

    try:
        role_colours(model)
    except ValueError as exc:
        raise ScenarioError(str(path), str(exc)) from None
    return xml


FILE_ATTRIBUTES = frozenset({"meshdir", "texturedir", "assetdir"})
"""MJCF attributes naming a folder of files; those naming a file begin with ``file``
(``<include file>``, ``<mesh file>``, ``<texture fileup>``, ...)."""


def _file_reference(xml: str) -> str | None:
    """The first element of the MJCF text ``xml`` that names a file or a folder of files
    (``<include file="...">``), as ``<tag attribute="value">``; None when none does. The
    models the project writes name none: MuJoCo would read whatever such a name points to
    (a FIFO's: it waited for ever). ValueError when ``xml`` is not well-formed XML."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ValueError(f"not well-formed XML: {exc}") from None
    for element in root.iter():
        for name, value in element.attrib.items():
            if name.startswith("file") or name in FILE_ATTRIBUTES:
                return f"<{element.tag} {name}={value[:80]!r}>"
    return None


def run(player: Player, *, frames: int | None = None, screenshot: Path | None = None) -> int:
    """Open the window and play until it is closed (or ``frames`` frames were drawn, then
    save a screenshot of the X display to ``screenshot``). Returns the frames drawn."""
    import threading

    import mujoco.viewer

    before = set(threading.enumerate())
    viewer = mujoco.viewer.launch_passive(player.model, player.data,
                                          key_callback=player.on_key,
                                          show_left_ui=False, show_right_ui=False)
    _frame_camera(viewer, player)
    drawn, last = 0, time.perf_counter()
    try:
        while viewer.is_running():
            now = time.perf_counter()
            player.tick(now - last)
            last = now
            player.draw(viewer)
            drawn += 1
            if frames is not None and drawn >= frames:
                break
            time.sleep(max(0.0, FRAME_S - (time.perf_counter() - now)))
        if screenshot is not None:
            time.sleep(0.5)                       # the viewer's thread draws the last sync
            _grab(screenshot)
    finally:
        viewer.close()
        # the viewer's UI thread must end before the interpreter (and GLFW) shuts down
        for thread in set(threading.enumerate()) - before:
            thread.join(timeout=5.0)
    return drawn


def _frame_camera(viewer, player: Player) -> None:
    with viewer.lock():
        overhead(viewer.cam, player.src.points())


def _grab(path: Path) -> None:
    from PIL import ImageGrab

    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        ImageGrab.grab(xdisplay=os.environ.get("DISPLAY")).save(path)
    except OSError as exc:      # a full disk: PIL removes its partial file, names none
        exc.filename = exc.filename or str(path)
        raise
