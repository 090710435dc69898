"""The viewer in a browser: MuJoCo Studio's web client (``fptfc-mj view --web``).

MuJoCo Studio (the ``mujoco-studio`` and ``mujoco-studio-wasm`` packages of mujoco >= 4.1)
serves, from one port, a page running its WebAssembly client, the compiled model, and two
WebSockets: ``/state`` (the physics state, the camera and up to
``state_payload.MAX_EXTRA_GEOMS`` extra geoms, ~60 Hz) and ``/ui`` (a Dear ImGui interface
built here, headless, drawn in the browser, its input sent back). It needs no display.

What the desktop viewer shows, carried the way the client allows:

- the robots, placed from the trajectory as in :mod:`.app` (the same :class:`app.Player`
  drives time, pause, step, scrub and speed), in their role colours (the model's materials);
- the decorations of :class:`fptfc_mj.viewer.draw.Overlay` (slots, halos, contact outlines,
  trails) as extra geoms. The client draws ``mjGEOM_LINE`` without its colour, so every line
  is sent as a thin capsule over the same two points; above the client's geom cap the slot
  and contact outline segments are thinned evenly (every robot keeps part of its ring), the
  trail segments thinned evenly into the room left or hidden, and the panel says which;
- a robot under attack drawn red: the client keeps the model it loaded (its geom colours
  cannot change per frame without reloading the page), so a red cylinder of the chassis'
  size, slightly larger, covers the robot instead;
- the panel (time, speed, real-time factor, what the core can run, state, the robots under
  FDI by their scene names) and buttons and a time slider for pause, step, scrub and speed,
  as an ImGui window; the desktop viewer's keys work while the 3-D view has the focus.

The server listens on 127.0.0.1 unless told otherwise; Studio binds either loopback or all
interfaces (``::``), nothing in between, and has no authentication. Files dropped on the
page are discarded.
"""

# No ``from __future__ import annotations``: Studio reads each handler's message type from
# its annotation at class creation, and the message classes here are made in functions.
import contextlib
import copy
import dataclasses
import errno
import io
import logging
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import mujoco
import numpy as np

from fptfc_mj.output.video import decorations as deco
from fptfc_mj.viewer import app

LOOPBACK = ("127.0.0.1", "localhost")
"""``--host`` values that keep the server on this machine (Studio's ``private``)."""
ALL_INTERFACES = ("0.0.0.0", "::")
"""``--host`` values that open it to every interface (Studio's default, no authentication)."""
TRAIL_WIDTH, RING_WIDTH, CONTACT_WIDTH = 0.10, 0.07, 0.12
"""Capsule radius of a trail, a slot ring and a contact outline segment, over the robot
radius (the desktop viewer's lines are 2.5 px and 2 px wide)."""
ATTACKED_SCALE = 1.04
"""Size of the red cover of an attacked robot over its chassis (radius and height)."""
FRAME_S = 1.0 / 30.0
"""Wall time per frame sent, s (the client draws at its own rate in between)."""
START_TIMEOUT_S = 30.0
"""How long the server may take to bind its port and load the model."""

HANDSHAKE_TIMEOUT_S = 30.0
"""How long a connection may take to send its request (and take the response of one that
is no WebSocket). Studio's server passes ``open_timeout=None`` to websockets' ``serve``: a
client that never finished its request held its socket for good, and a few hundred such
exhausted a 1024-file limit, shutting every browser out."""
CLOSE_GRACE_S = 1.0
"""How long after the stop a connection may take to close before it is cut off. Studio's
server gives its connections no close timeout: one whose client stopped reading (its send
buffer full) could not even be sent its close frame, and held the stop until Studio's
5 s join gave up, its server thread left running."""

_LINE = int(mujoco.mjtGeom.mjGEOM_LINE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)


def problem() -> str | None:
    """None when MuJoCo Studio's web client can be served here, else why not (one line)."""
    try:
        import mujoco_studio_wasm  # noqa: F401
        from mujoco.studio import (
            launch_web,  # noqa: F401
            web_viewer,  # noqa: F401  (its logger binds stdout now)
        )
    except ImportError as exc:
        return (f"--web needs MuJoCo Studio's web client (mujoco >= 4.1 installs "
                f"mujoco-studio and mujoco-studio-wasm): {exc}")
    return _client_folder_problem()


CLIENT_FILES = ("index.html", "web_client.wasm")
"""What a folder of MuJoCo Studio's web client holds (``mujoco_studio_wasm.DIST_DIR``)."""


def _client_folder_problem() -> str | None:
    """Why ``MUJOCO_WEB_VIEWER_DIST`` cannot be served, or None (unset, or a build of the
    client). Studio serves every file of the folder it names, in place of the installed
    client: set to /etc, /passwd was /etc/passwd and the page did not load; a folder that
    does not exist, Studio warned of and passed over."""
    value = os.environ.get("MUJOCO_WEB_VIEWER_DIST")
    if not value:
        return None
    folder = Path(value)
    hint = "; unset it to serve the installed web client"
    if not folder.is_dir():
        return f"MUJOCO_WEB_VIEWER_DIST: {value!r} is not a folder{hint}"
    if not all((folder / name).is_file() for name in CLIENT_FILES):
        return (f"MUJOCO_WEB_VIEWER_DIST: {value!r} holds no {' and '.join(CLIENT_FILES)} "
                f"(it is no build of MuJoCo Studio's web client, and every file in it would "
                f"be served){hint}")
    return None


def host_problem(host: str) -> str | None:
    """None when Studio can bind ``host``, else why not (one line)."""
    if host in LOOPBACK or host in ALL_INTERFACES:
        return None
    return (f"--host: MuJoCo Studio binds loopback or every interface only; give one of "
            f"{', '.join(LOOPBACK + ALL_INTERFACES)}, got {host!r}")


# ----------------------------------------------------------------------------- messages
def _messages():
    """The two messages between the stepping loop and the viewer thread (made on first use:
    ``mujoco.studio`` is imported only for ``--web``)."""
    global _MSG
    if _MSG is None:
        from mujoco.studio import messages

        @dataclasses.dataclass(frozen=True)
        class Frame(messages.Snapshot):
            """What the viewer shows besides the state: extra geoms and the panel rows."""

            geoms: tuple
            rows: tuple
            cursor: float
            end: float
            live: bool
            paused: bool

        @dataclasses.dataclass(frozen=True)
        class Command(messages.Event):
            """A key of :mod:`.app` (``key``), or a time to show (``seek``, s)."""

            key: int | None = None
            seek: float | None = None

        _MSG = (Frame, Command)
    return _MSG


_MSG = None


# ----------------------------------------------------------------------------- geoms
class Geoms:
    """The frame's decorations as the client draws them (see the module docstring).

    Args:
        player: the :class:`app.Player` whose overlay and model are drawn.
        cap: most extra geoms the client takes.
    """

    def __init__(self, player: app.Player, cap: int):
        self.player, self.cap = player, int(cap)
        ov = player.overlay
        self.scene = mujoco.MjvScene(player.model, maxgeom=deco.extra_geoms(len(ov.chassis)))
        self.radius = ov.radius
        m = player.model
        self.cover_size = np.column_stack([m.geom_size[ov.chassis, 0] * ATTACKED_SCALE,
                                           m.geom_size[ov.chassis, 1] * ATTACKED_SCALE])
        self.cover_rgba = ov.attacked_rgba
        self.thinned: dict[str, str] = {}      # what the cap thinned or hid, for the panel

    def frame(self, arrays, k: int, attacked: np.ndarray) -> tuple:
        """The extra geoms of sample ``k`` (robots already placed in the player's data)."""
        ov, data = self.player.overlay, self.player.data
        ov.decorate(self.scene, arrays, k, attacked)
        solid, lines, trail = [], [], []
        for i in range(self.scene.ngeom):
            g = self.scene.geoms[i]
            if g.type != _LINE:
                solid.append(copy.copy(g))
            elif abs(g.pos[2] - deco.Z_TRAIL) < 1e-9:
                trail.append(g)
            else:
                lines.append(g)
        for i in np.flatnonzero(attacked):
            g = mujoco.MjvGeom()
            mujoco.mjv_initGeom(g, _CYLINDER, np.array([*self.cover_size[i], 0.0]),
                                data.geom_xpos[ov.chassis[i]], np.eye(3).ravel(),
                                self.cover_rgba)
            g.category = int(mujoco.mjtCatBit.mjCAT_DECOR)
            solid.append(g)
        room = max(0, self.cap - len(solid))
        self.thinned = {}
        kept = []
        for name, group in (("slots, outlines", lines), ("trails", trail)):
            n = min(room, len(group))
            if n < len(group):
                self.thinned[name] = "thinned" if n else "hidden"
            kept += [group[i] for i in np.linspace(0, len(group) - 1, n).astype(int)]
            room -= n
        return tuple(solid + [self._capsule(g) for g in kept])[:self.cap]

    def _capsule(self, line: mujoco.MjvGeom) -> mujoco.MjvGeom:
        """A capsule over the two ends of an ``mjGEOM_LINE`` connector, its colour kept (the
        connector's frame has its z axis along the line, as a capsule's)."""
        g = copy.copy(line)
        z = float(line.pos[2])
        width = (CONTACT_WIDTH if z > deco.Z_TRAIL + 1e-9 else TRAIL_WIDTH
                 if abs(z - deco.Z_TRAIL) < 1e-9 else RING_WIDTH) * self.radius
        half = 0.5 * float(line.size[2])
        g.type = _CAPSULE
        g.pos[:] = np.asarray(line.pos) + np.asarray(line.mat)[:, 2] * half
        g.size[:] = (width, width, half)
        return g


# ----------------------------------------------------------------------------- plugins
def _plugins(player: app.Player):
    """(viewer-side panel, sim-side bridge) plugins for one player."""
    from mujoco.studio import messages, plugin
    from mujoco.studio.dear_imgui import dear_imgui as imgui

    Frame, Command = _messages()
    keys = {imgui.Key.Space: app.KEY_SPACE, imgui.Key.RightArrow: app.KEY_RIGHT,
            imgui.Key.LeftArrow: app.KEY_LEFT, imgui.Key.UpArrow: app.KEY_UP,
            imgui.Key.DownArrow: app.KEY_DOWN, imgui.Key.Home: app.KEY_HOME,
            imgui.Key.End: app.KEY_END, imgui.Key.Equal: app.KEY_EQUAL,
            imgui.Key.Minus: app.KEY_MINUS}
    points = player.src.points()

    class Panel(plugin.ViewerPlugin):
        """Extra geoms and the panel window, on the viewer thread."""

        def __init__(self):
            self.ready = threading.Event()          # the port bound, the model loaded
            self.connected = threading.Event()      # a browser draws the panel
            self.port: int | None = None
            self.frame = None

        @messages.handler(priority=0)          # after the web viewer's own (INTERNAL = 1)
        def on_model(self, event: messages.PostModelEvent) -> None:
            self.port = int(self.viewer.port)
            # A file dropped on the page would load as the model in Studio's own app; this
            # viewer's loop never takes it, so each drop (up to 64 MB, from any client that
            # holds control) stayed queued in memory for good. Without a queue the server
            # discards it.
            server = getattr(self.viewer, "_web_server", None)
            if server is not None:
                server.drop_queue = None
            self.ready.set()

        @messages.handler
        def on_frame(self, frame: Frame) -> None:
            self.frame = frame
            self.viewer.extra_geoms[:] = list(frame.geoms)

        @messages.handler
        def on_gui(self, event: messages.BuildGuiEvent) -> None:
            if not self.connected.is_set():
                # the browser adopts a camera the viewer changes after it connected
                app.overhead(self.viewer.camera, points)
                self.connected.set()
            f = self.frame
            if f is None:
                return
            send = self.viewer.send_to_sim
            if not imgui.GetIO().WantCaptureKeyboard:
                for key, code in keys.items():
                    if imgui.IsKeyPressed(key):
                        send(Command(key=code))
            imgui.SetNextWindowPos(imgui.Vec2(12, 12), int(imgui.Cond.FirstUseEver))
            imgui.Begin("fptfc-mj", None, int(imgui.WindowFlags.AlwaysAutoResize))
            for label, value in f.rows:
                imgui.Text(f"{label:<17} {value}")
            imgui.Separator()
            buttons = [("Play" if f.paused else "Pause", app.KEY_SPACE)]
            if not f.live:
                buttons = [("|<", app.KEY_HOME), ("-1 s", app.KEY_DOWN),
                           ("<", app.KEY_LEFT)] + buttons + [(">", app.KEY_RIGHT),
                                                             ("+1 s", app.KEY_UP),
                                                             (">|", app.KEY_END)]
            else:
                buttons += [(">", app.KEY_RIGHT)]
            buttons += [("slower", app.KEY_MINUS), ("faster", app.KEY_EQUAL)]
            for i, (text, code) in enumerate(buttons):
                if i:
                    imgui.SameLine()
                if imgui.Button(text):
                    send(Command(key=code))
            if not f.live and f.end > 0:
                changed, t = imgui.SliderFloat("t, s", f.cursor, 0.0, f.end, "%.3f")
                if changed:
                    send(Command(seek=float(t)))
            imgui.End()

    class Bridge(plugin.SimPlugin):
        """The panel's commands, on the stepping thread, into the player."""

        @messages.handler
        def on_command(self, event: Command) -> None:
            if event.key is not None:
                player.on_key(event.key)
            elif event.seek is not None and math.isfinite(event.seek):
                # the slider's Ctrl+click entry takes any number ImGui parses ("1e39" is
                # inf in its float): an infinite one raised out of the serving loop
                player.paused = True
                player.seek(event.seek)

    return Panel(), Bridge()


# ----------------------------------------------------------------------------- serving
class Stop(Exception):
    """SIGTERM while serving (SIGINT arrives as KeyboardInterrupt)."""


class PortError(RuntimeError):
    """The port asked for cannot be listened on (taken, or refused to this user)."""


def serve(player: app.Player, *, host: str = "127.0.0.1", port: int = 0,
          announce=print) -> int:
    """Serve ``player`` in the browser until Ctrl-C (SIGINT) or SIGTERM.

    Args:
        player: the time cursor over a live or replayed source (:class:`app.Player`).
        host: 127.0.0.1 / localhost (this machine only) or 0.0.0.0 / :: (every interface).
        port: the TCP port; 0 takes the first free one from 8080.
        announce: called with the first line (the address, its port) once the server
            listens and holds the model.

    Returns:
        The signal that stopped it (``signal.SIGINT`` or ``signal.SIGTERM``).

    Raises:
        PortError: the port is taken (Studio's message) or cannot be bound (why).
        RuntimeError: the server did not start.
    """
    from mujoco.studio import launch_web, viewer_protocol
    from mujoco.studio.web import state_payload

    Frame, _ = _messages()
    panel, bridge = _plugins(player)
    geoms = Geoms(player, state_payload.MAX_EXTRA_GEOMS)
    config = viewer_protocol.ViewerConfig(gfx="web", title="fptfc-mj", http_port=int(port),
                                          private=host in LOOPBACK)
    banner = io.StringIO()
    _raise_file_limit()
    previous = signal.signal(signal.SIGTERM, _raise_stop)
    stopped = signal.SIGINT
    handle = None
    closed = _ClosedConnections()
    logging.getLogger("asyncio").addFilter(closed)
    moved = _studio_log_to_stderr()
    servers: list = []        # websockets' server under Studio's, once it serves
    try:
        # Studio prints its own banner from the viewer thread: kept off the terminal, so
        # that the first line printed is ours, with the port.
        with (contextlib.redirect_stdout(banner), _timed_handshakes(), _bind_errors(),
              _kept_servers(servers)):
            handle = launch_web.launch(config, plugins=[panel, bridge])
            handle.set_model(player.model, data=player.data)
            start = time.monotonic()
            while not panel.ready.wait(0.05):
                if not handle.is_running() or time.monotonic() - start > START_TIMEOUT_S:
                    raise RuntimeError("the web viewer did not start")
        shown = "127.0.0.1" if host in LOOPBACK else host
        announce(f"fptfc-mj view: http://{'[::1]' if shown == '::' else shown}:{panel.port}/ "
                 "(MuJoCo Studio's web client; Ctrl-C stops it)")
        last, last_frame, said = time.perf_counter(), {}, False
        while handle.is_running():
            now = time.perf_counter()
            if panel.connected.is_set():         # time runs once someone is watching
                player.tick(now - last)
            last = now
            if not said and player.src.live and player.src.sim.errors[0] is not None:
                # the panel says "stopped"; why, as the desktop viewer's command says it
                said = True
                print(f"fptfc-mj view: the run stopped: {player.src.sim.errors[0]}",
                      file=sys.stderr, flush=True)
            _publish(player, geoms, handle, Frame, last_frame)
            handle.sync()
            took = time.perf_counter() - now      # at least as long again for the server
            time.sleep(max(FRAME_S - took, took))
    except KeyboardInterrupt:
        stopped = signal.SIGINT
    except Stop:
        stopped = signal.SIGTERM
    finally:
        signal.signal(signal.SIGTERM, previous)
        if handle is not None:
            _cut_off_later(servers, CLOSE_GRACE_S)
            with contextlib.redirect_stdout(io.StringIO()):
                handle.close()
        logging.getLogger("asyncio").removeFilter(closed)
        for handler in moved:
            handler.setStream(sys.stdout)
    return stopped


def _studio_log_to_stderr() -> list:
    """Studio's server logs each browser's coming and going to standard output: moved to
    standard error (returned: the handlers moved), so that standard output holds this
    command's lines alone (a reader that took the address and left, ``| head -1``, made
    each of those lines a logging traceback)."""
    from mujoco.studio.web import web_server

    moved = [h for h in web_server.logger.handlers
             if isinstance(h, logging.StreamHandler) and h.stream is sys.stdout]
    for handler in moved:
        handler.setStream(sys.stderr)
    return moved


@contextlib.contextmanager
def _timed_handshakes():
    """While Studio's server starts, its ``serve`` (websockets') gives every connection
    :data:`HANDSHAKE_TIMEOUT_S` to open where Studio asks for no limit."""
    from mujoco.studio.web import web_server

    plain = web_server.serve

    def timed(*args, **kwargs):
        if kwargs.get("open_timeout") is None:
            kwargs["open_timeout"] = HANDSHAKE_TIMEOUT_S
        return plain(*args, **kwargs)

    web_server.serve = timed
    try:
        yield
    finally:
        web_server.serve = plain


@contextlib.contextmanager
def _kept_servers(servers: list):
    """While Studio's server starts, the websockets server its ``serve`` makes is appended
    to ``servers`` (for :func:`_cut_off_later`)."""
    from mujoco.studio.web import web_server

    plain = web_server.serve

    def kept(*args, **kwargs):
        async def start():
            server = await plain(*args, **kwargs)
            servers.append(server)
            return server

        return start()

    web_server.serve = kept
    try:
        yield
    finally:
        web_server.serve = plain


def _cut_off_later(servers: list, after: float) -> None:
    """Abort, ``after`` s from now, every connection of ``servers`` still open then (on
    each server's own event loop; one that has ended by then has nothing left to cut)."""
    for server in servers:
        def cut(server=server) -> None:
            for connection in list(server.all_connections):
                connection.transport.abort()

        loop = server.get_loop()
        try:
            loop.call_soon_threadsafe(loop.call_later, after, cut)
        except RuntimeError:      # its loop has closed: the server stopped already
            pass


@contextlib.contextmanager
def _bind_errors():
    """While Studio's server starts, a port it cannot bind is a :class:`PortError` saying
    why: Studio reports every failed ``bind`` as "already in use", a port below 1024
    refused to a user who is not root among them."""
    from mujoco.studio.web import web_server

    plain = web_server.bind_public_socket

    def bind(host, port=0):
        try:
            return plain(host, port)
        except RuntimeError as exc:
            why = _bind_error(host, port) if port else None
            if why is None or why.errno == errno.EADDRINUSE:
                raise PortError(str(exc)) from None
            hint = (" (a port below 1024 needs root: give one from 1024, or leave --port "
                    "out for the first free one from 8080)"
                    if why.errno == errno.EACCES and port < 1024 else "")
            raise PortError(f"Port {port} cannot be listened on: {why.strerror}{hint}") from None

    web_server.bind_public_socket = bind
    try:
        yield
    finally:
        web_server.bind_public_socket = plain


def _bind_error(host: str, port: int) -> OSError | None:
    """Why ``port`` of ``host`` cannot be bound as Studio binds it (None: it can now)."""
    import socket

    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        sock = socket.socket(family, socket.SOCK_STREAM)
    except OSError:          # no IPv6: Studio binds IPv4 instead
        host, sock = "0.0.0.0", socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    with sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            return exc
    return None


def _raise_file_limit() -> None:
    """The soft limit on open files up to the hard one (a browser's page and its sockets
    want more than a 1024 default leaves under many connections)."""
    try:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        if hard == resource.RLIM_INFINITY or soft < hard:
            resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, min(hard, 2**20)), hard))
    except (ImportError, ValueError, OSError):
        pass


class _ClosedConnections(logging.Filter):
    """Drops asyncio's "Task exception was never retrieved" report of a WebSocket that the
    browser closed while Studio's server was sending to it (a client leaving mid-frame:
    its send task ends with ``ConnectionClosed`` as its receive task is already done, and
    the report is a traceback on the terminal), and says once, in one line, that the
    process ran out of open files (asyncio reported every accept it retried with a
    traceback: thousands of lines); every other record passes."""

    out_of_files = False

    def filter(self, record: logging.LogRecord) -> bool:
        if record.getMessage().startswith("socket.accept() out of system resource"):
            if not self.out_of_files:
                self.out_of_files = True
                print("fptfc-mj view: warning: out of open files (too many connections); "
                      "new ones wait until others close", file=sys.stderr)
            return False
        exc = record.exc_info[1] if record.exc_info else None
        try:
            from websockets.exceptions import ConnectionClosed
        except ImportError:   # no websockets: no such report
            return True
        return not isinstance(exc, ConnectionClosed)


def _publish(player: app.Player, geoms: Geoms, handle, Frame, last: dict) -> None:
    """Place the robots of the player's current sample and send the frame's extras (the
    geoms made again only when the sample or the attacked robots changed: a few hundred
    geoms cost milliseconds of Python that the server's thread needs too)."""
    shown = player.frame()
    if shown is None:
        return
    a, k, attacked = shown
    key = (k, attacked.tobytes(), a["t"].size)
    if key != last.get("key"):
        player.overlay.place(player.data, a, k, attacked)
        last["key"], last["geoms"] = key, geoms.frame(a, k, attacked)
    rows = player.panel(a, k, attacked)
    for name, how in geoms.thinned.items():
        rows.append((name, f"{how} (the client's geom cap)"))
    src = player.src
    end = max(src.available - 1, 0) * src.dt
    frame = dict(rows=tuple(rows), cursor=float(k * src.dt), end=float(end),
                 live=bool(src.live), paused=bool(player.paused))
    if key == last.get("sent") and frame == last.get("frame"):
        return
    last["sent"], last["frame"] = key, frame
    handle.send_to_viewer(Frame(geoms=last["geoms"], **frame))


def _raise_stop(signum, frame) -> None:
    raise Stop
