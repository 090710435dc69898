"""`fptfc-mj view --web` against what a user or a client gets wrong: options a run folder
cannot take, a taken port with every interface asked for, the client's geom cap over a
formation's rings, and clients that send garbage."""

from __future__ import annotations

import asyncio
import http.client
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import pytest

from fptfc_mj.cli import main as cli_main
from fptfc_mj.viewer import app, web

ROOT = Path(__file__).resolve().parents[1]
PAPER = "scenarios/paper.yaml"
URL = re.compile(r"^fptfc-mj view: http://(?P<host>[^ ]+):(?P<port>\d+)/ ")
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
needs_studio = pytest.mark.skipif(web.problem() is not None, reason="MuJoCo Studio's web "
                                  "client (mujoco>=4.1)")


def _serve(run_folder) -> tuple[subprocess.Popen, str]:
    """``view --web RUN_FOLDER`` without a display; (process, its first stdout line)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.Popen([sys.executable, "-m", "fptfc_mj.cli", "view", "--web",
                             str(run_folder)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc, proc.stdout.readline()


def _stop(proc: subprocess.Popen) -> tuple[str, str]:
    """Ctrl-C; its stdout and stderr."""
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=60)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """0.5 s of the paper's run."""
    run = tmp_path_factory.mktemp("webadv") / "run"
    assert cli_main(["run", str(ROOT / PAPER), "--out", str(run), "--horizon", "0.5", "--no-video",
                     "--no-figures", "--no-report", "--quiet"]) == 0
    return run


def test_plant_with_a_run_folder_is_refused(run_folder, capsys):
    # a run folder replays what it ran: --plant ode was silently ignored
    assert cli_main(["view", str(run_folder), "--plant", "ode"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--plant" in err and "replays as it was run" in err, err


def test_geom_cap_thins_every_robots_ring_and_says_so(run_folder):
    player = app.Player(app.ReplaySource(run_folder), trail=0.0)
    player.seek(0.3)
    a, k, attacked = player.frame()
    player.overlay.place(player.data, a, k, attacked)
    full = web.Geoms(player, 10**6).frame(a, k, attacked)
    rings = [g for g in full if g.type == _CAPSULE]
    cap = len(full) - len(rings) + len(rings) // 2
    geoms = web.Geoms(player, cap)
    shown = geoms.frame(a, k, attacked)
    kept = {tuple(g.pos.round(9)) for g in shown if g.type == _CAPSULE}
    assert len(shown) == cap
    # thinned over all the rings: the last robot's keeps its last segment (cut at the cap,
    # the robots last in order lost their rings)
    assert tuple(rings[-1].pos.round(9)) in kept

    class Handle:
        def send_to_viewer(self, frame):
            self.frame = frame

    handle = Handle()
    web._publish(player, geoms, handle, lambda **kw: kw, {})
    assert ("slots, outlines", "thinned (the client's geom cap)") in handle.frame["rows"]



@needs_studio
def test_a_web_client_folder_from_the_environment_must_be_a_build_of_it(tmp_path,
                                                                      monkeypatch):
    """MUJOCO_WEB_VIEWER_DIST (Studio's option for a development build of its client) names
    the folder the server serves its files from: set to /etc, the server served
    /etc/passwd at /passwd, and a page that could not load. A folder without the client's
    index.html and web_client.wasm, or no folder, is one line, exit 2; a build is served."""
    for value, said in ((str(tmp_path), "holds no index.html and web_client.wasm"),
                        (str(tmp_path / "nowhere"), "is not a folder")):
        monkeypatch.setenv("MUJOCO_WEB_VIEWER_DIST", value)
        problem = web.problem()
        assert problem is not None and problem.startswith(
            f"MUJOCO_WEB_VIEWER_DIST: {value!r} {said}"), problem
    for name in ("index.html", "web_client.wasm"):
        (tmp_path / name).write_bytes(b"")
    monkeypatch.setenv("MUJOCO_WEB_VIEWER_DIST", str(tmp_path))
    assert web.problem() is None

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_WEB_VIEWER_DIST"] = "/etc"
    try:
        out = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", "--web", PAPER],
                             cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("it served /etc")
    assert out.returncode == 2 and out.stdout == "" and out.stderr.count("\n") == 1, out
    assert out.stderr.startswith("fptfc-mj: error: MUJOCO_WEB_VIEWER_DIST: '/etc' "), out


@needs_studio
def test_a_web_client_of_another_mujoco_version_is_one_line(run_folder, tmp_path):
    """mujoco-studio-wasm of another version than mujoco's: Studio refuses it in two lines
    (the mismatch, then the pip command on its own line); now one, exit 2."""
    import mujoco_studio_wasm

    shadow = tmp_path / "mujoco_studio_wasm"
    shadow.mkdir()
    (shadow / "__init__.py").write_text(f"__version__ = '0.0.1'\n"
                                        f"DIST_DIR = {mujoco_studio_wasm.DIST_DIR!r}\n")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(ROOT)])
    out = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", "--web",
                          str(run_folder)], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and out.stdout == "", out
    assert out.stderr.count("\n") == 1 and "0.0.1" in out.stderr, out.stderr
    assert "pip install --upgrade" in out.stderr, out.stderr

@needs_studio
def test_taken_port_on_every_interface_is_one_line():
    # the warning about every interface came before the bind that failed: two lines
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        out = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", "--web", PAPER,
                              "--horizon", "1", "--host", "0.0.0.0", "--port", str(port)],
                             cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stdout == "", out
    assert out.stderr.count("\n") == 1 and f"Port {port} is already in use" in out.stderr


@needs_studio
def test_garbage_clients_leave_it_serving_and_ctrl_c_ends_it(run_folder):
    websockets = pytest.importorskip("websockets")
    proc, first = _serve(run_folder)
    try:
        m = URL.match(first)
        assert m, first
        port = int(m["port"])
        for method, path in (("GET", "/../../etc/passwd"), ("GET", "/" + "a" * 10000),
                             ("HEAD", "/"), ("POST", "/ui"), ("GET", "/model?crc32=x")):
            c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            c.request(method, path)
            assert c.getresponse().status in (400, 403, 404, 414, 426, 200), path
            c.close()

        async def clients():
            url = f"ws://127.0.0.1:{port}"
            for handshake in (b"\x00" * 8, "text"):         # not a Studio UI Hello
                async with websockets.connect(url + "/ui") as c:
                    await c.send(handshake)
                    with pytest.raises(websockets.ConnectionClosed):
                        await asyncio.wait_for(c.recv(), 10)
            async with websockets.connect(url + "/state") as c:
                for garbage in ("garbage", b"\xff" * 4096, "max_spectators=x"):
                    await c.send(garbage)
            for _ in range(50):                            # connect and drop at once
                await (await websockets.connect(url + "/state")).close()
            async with websockets.connect(url + "/state?sid=after", max_size=2**24) as c:
                while not isinstance(await asyncio.wait_for(c.recv(), 10), bytes):
                    pass                                   # a state payload still comes

        asyncio.run(clients())
        assert proc.poll() is None
    finally:
        out, err = _stop(proc)
    code = proc.returncode
    assert code == 128 + signal.SIGINT and out.rstrip().endswith("fptfc-mj view: stopped")
    assert "Traceback" not in out + err, (out, err)



@needs_studio
def test_a_client_that_stopped_reading_does_not_hold_up_the_stop(run_folder):
    """A WebSocket client that stopped reading (a stalled link, a suspended laptop's
    tunnel) filled the server's send buffer: at SIGTERM its close frame could not be
    written, Studio's server thread waited on it until its 5 s join gave up, and the
    command took 5 s to stop, its server thread left running. Now a connection that has
    not closed :data:`web.CLOSE_GRACE_S` after the stop is cut off."""
    proc, first = _serve(run_folder)
    stalled = socket.socket()
    try:
        port = int(URL.match(first)["port"])
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.connect(("127.0.0.1", port))
        stalled.sendall(b"GET /state?sid=stalled HTTP/1.1\r\nHost: x\r\n"
                        b"Connection: Upgrade\r\nUpgrade: websocket\r\n"
                        b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                        b"Sec-WebSocket-Version: 13\r\n\r\n")
        time.sleep(6)                           # state payloads fill what it leaves unread
        start = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
        took = time.monotonic() - start
    finally:
        stalled.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + signal.SIGTERM, (out, err)
    assert out.rstrip().endswith("fptfc-mj view: stopped") and "Traceback" not in err, err
    assert took < web.CLOSE_GRACE_S + 2.0, took

@needs_studio
@pytest.mark.parametrize("reader", ["stays", "took the address and left"])
def test_standard_output_holds_the_commands_lines_alone(run_folder, reader):
    """Studio's server logged each browser's coming and going to standard output (after
    the address, between it and "stopped"); with its reader gone (``| head -1``) each was
    a 35-line logging traceback. Now on standard error."""
    websockets = pytest.importorskip("websockets")
    proc, first = _serve(run_folder)
    try:
        port = URL.match(first)["port"]
        if reader != "stays":
            proc.stdout.close()

        async def browser():
            async with websockets.connect(f"ws://127.0.0.1:{port}/state?sid=s",
                                          max_size=2**24) as c:
                for _ in range(3):
                    await asyncio.wait_for(c.recv(), 10)

        asyncio.run(browser())
        time.sleep(0.5)                        # its disconnection logged too
    finally:
        proc.send_signal(signal.SIGINT)
        err = proc.stderr.read()
        out = proc.stdout.read() if reader == "stays" else ""
        proc.wait(timeout=60)
    assert "Traceback" not in err and "Logging error" not in err, err
    assert "Browser connected" in err, err
    if reader == "stays":
        assert (proc.returncode, out) == (130, "fptfc-mj view: stopped\n")
    else:
        assert proc.returncode == 141              # docs/ci.md: the reader closed the pipe


@needs_studio
def test_dropped_files_are_not_kept(run_folder):
    # the viewer loop never takes a drop: each stayed queued in memory for good
    websockets = pytest.importorskip("websockets")
    proc, first = _serve(run_folder)

    def rss_mb() -> float:
        status = Path(f"/proc/{proc.pid}/status").read_text()
        return int(re.search(r"VmRSS:\s+(\d+)", status)[1]) / 1024

    try:
        url = f"ws://127.0.0.1:{URL.match(first)['port']}"

        async def drops() -> list[float]:
            async with websockets.connect(url + "/ui?sid=me") as ui:   # hold control
                await ui.send(b"\x08\x00\x00\x00\x00\x00\x01\x01")     # Studio UI Hello v1
                try:
                    await asyncio.wait_for(ui.recv(), 10)
                except websockets.ConnectionClosed:
                    pytest.skip("this Studio's UI handshake is not version 1")
                sizes = []
                for i in range(8):
                    async with websockets.connect(url + "/drop?sid=me",
                                                  write_limit=2**25) as drop:
                        await drop.send(struct.pack("<I", 5) + f"m{i}.xm".encode()
                                        + b"x" * 16 * 2**20)
                        await drop.send(b"")                    # the end of the drop
                        await asyncio.wait_for(drop.wait_closed(), 10)
                    sizes.append(rss_mb())
                return sizes

        sizes = asyncio.run(drops())
    finally:
        out, err = _stop(proc)
    assert proc.returncode == 128 + signal.SIGINT and "Traceback" not in out + err, err
    # from the first drop on: its receive buffers may stay with the allocator and move it
    # by 16-32 MB either way (measured); six more drops kept, as before, would add 96 MB
    assert sizes[-1] - sizes[1] < 48, sizes


@needs_studio
def test_a_seek_to_a_non_finite_time_is_ignored(run_folder):
    # a number typed into the slider (Ctrl+click) that ImGui parses as inf or nan raised
    # OverflowError / ValueError in the serving loop
    player = app.Player(app.ReplaySource(run_folder))
    _, bridge = web._plugins(player)
    _, Command = web._messages()
    player.seek(0.2)
    for t in (float("inf"), float("-inf"), float("nan")):
        bridge.on_command(Command(seek=t))
        assert player.k == 200
    bridge.on_command(Command(seek=1e30))              # finite: the end of the run
    assert player.k == player.src.available - 1


def test_a_client_that_leaves_mid_send_prints_no_traceback(caplog):
    """A browser closing while Studio's server sends to it ends that send task with
    ConnectionClosed, which asyncio reports at collection as "Task exception was never
    retrieved" with a traceback (once in a full suite's garbage-client test); the server's
    filter drops that report, and only it."""
    import gc
    import logging

    exceptions = pytest.importorskip("websockets.exceptions")
    from websockets.frames import Close

    def orphaned(error: Exception) -> str:
        async def send():
            raise error

        async def main():
            task = asyncio.ensure_future(send())
            await asyncio.sleep(0)
            del task
            gc.collect()

        caplog.clear()
        with caplog.at_level(logging.ERROR, logger="asyncio"):
            asyncio.run(main())
            gc.collect()
        return caplog.text

    closed_ok = exceptions.ConnectionClosedOK(Close(1000, ""), Close(1000, ""), True)
    assert "never retrieved" in orphaned(closed_ok)          # what the filter is for
    logger = logging.getLogger("asyncio")
    kept = web._ClosedConnections()
    logger.addFilter(kept)
    try:
        assert "never retrieved" not in orphaned(
            exceptions.ConnectionClosedOK(Close(1000, ""), Close(1000, ""), True))
        assert "never retrieved" in orphaned(ValueError("a real fault"))   # still said
    finally:
        logger.removeFilter(kept)


@needs_studio
def test_studios_server_gets_a_handshake_timeout_while_it_starts(monkeypatch):
    """Studio passes open_timeout=None to websockets' serve (a client that never ends its
    request holds a socket for good): the serving wrapper gives it HANDSHAKE_TIMEOUT_S,
    keeps a timeout given, and puts Studio's serve back."""
    from mujoco.studio.web import web_server

    seen = []
    monkeypatch.setattr(web_server, "serve", lambda *a, **kw: seen.append(kw) or "server")
    recorder = web_server.serve
    with web._timed_handshakes():
        assert web_server.serve(None, open_timeout=None, ping_timeout=None) == "server"
        web_server.serve(None, open_timeout=3)
    assert web_server.serve is recorder
    assert [kw["open_timeout"] for kw in seen] == [web.HANDSHAKE_TIMEOUT_S, 3]
    assert seen[0]["ping_timeout"] is None


def test_running_out_of_files_is_one_line_not_a_traceback_per_accept(capsys):
    """asyncio logged every accept it retried, out of files, with a traceback (2000 lines
    in seconds under a flood of idle clients): the filter says it once."""
    import logging

    kept = web._ClosedConnections()
    records = [logging.LogRecord("asyncio", logging.ERROR, __file__, 1,
                                 "socket.accept() out of system resource", None, None)
               for _ in range(3)]
    assert [kept.filter(r) for r in records] == [False] * 3
    assert capsys.readouterr().err == ("fptfc-mj view: warning: out of open files (too many "
                                       "connections); new ones wait until others close\n")
    other = logging.LogRecord("asyncio", logging.ERROR, __file__, 1, "something else", None,
                              None)
    assert kept.filter(other)


@needs_studio
@pytest.mark.slow
def test_idle_half_requests_are_dropped_and_the_server_serves_again(run_folder):
    """1100 clients that send half a request, against a process held to 1024 files (its
    hard limit): they held every socket for good; now they are closed after the handshake
    timeout, and the model is served again."""
    import resource
    import urllib.request

    def held():
        resource.setrlimit(resource.RLIMIT_NOFILE, (1024, 1024))

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.Popen([sys.executable, "-m", "fptfc_mj.cli", "view", "--web",
                             str(run_folder)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=held)
    socks = []
    try:
        port = int(URL.match(proc.stdout.readline())["port"])
        for _ in range(1100):
            s = socket.create_connection(("127.0.0.1", port))
            s.sendall(b"GET / HTTP/1.1\r\n")
            socks.append(s)
        time.sleep(web.HANDSHAKE_TIMEOUT_S + 3)
        url = f"http://127.0.0.1:{port}/model?total_bytes"
        assert b"total_bytes" in urllib.request.urlopen(url, timeout=10).read()
    finally:
        for s in socks:
            s.close()
        out, err = _stop(proc)
    assert "Traceback" not in err and len(err.splitlines()) <= 1, err
