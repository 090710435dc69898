"""`fptfc-mj view --web`: served headless (no DISPLAY), loaded in headless Chromium, the
screenshot shows the formation in its colours (against a blank page and the bare floor);
the first line names the port; Ctrl-C and SIGTERM stop it cleanly; --host and --port are
checked."""

from __future__ import annotations

import io
import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fptfc_mj.cli import main as cli_main
from tests.browser import Browser, chromium

ROOT = Path(__file__).resolve().parents[1]
PAPER = "scenarios/paper.yaml"
URL = re.compile(r"^fptfc-mj view: http://(?P<host>[^ ]+):(?P<port>\d+)/ ")

studio = pytest.importorskip("mujoco.studio.launch_web", reason="MuJoCo Studio (mujoco>=4.1)")


def counts(png: bytes) -> dict[str, float]:
    """Pixel counts of the robots' colours under the web client's light (role blue, role
    gold, attacked red) and the image's spread."""
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    return {"std": float(a.std()),
            "follower": int(((b - r > 80) & (b > 150)).sum()),
            "leader": int(((r > 180) & (g > 120) & (b < 100) & (r - b > 100)).sum()),
            "attacked": int(((r > 170) & (g < 100) & (b < 100)).sum())}


def serve(*args) -> tuple[subprocess.Popen, str]:
    """``fptfc-mj view --web ARGS`` without a display; (process, its first stdout line)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.Popen([sys.executable, "-m", "fptfc_mj.cli", "view", "--web",
                             *map(str, args)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc, proc.stdout.readline()


def stop(proc: subprocess.Popen, sig=signal.SIGINT) -> tuple[int, str, str]:
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """0.5 s of the paper's run, its attack on over [0.2, 0.4) s."""
    run = tmp_path_factory.mktemp("web") / "run"
    assert cli_main(["run", PAPER, "--out", str(run), "--horizon", "0.5", "--no-video",
                     "--no-figures", "--no-report", "--quiet", "--set",
                     "attacks[0].start=0.2", "--set", "attacks[0].stop=0.4"]) == 0
    return run


@pytest.mark.skipif(chromium() is None, reason="chromium is not installed "
                    "(apt-get install -y chromium)")
def test_browser_shows_the_formation(run_folder, tmp_path):
    proc, first = serve(run_folder, "--start", "0.3", "--paused")
    browser = None
    try:
        m = URL.match(first)
        assert m and m["host"] == "127.0.0.1", first
        browser = Browser()
        blank = counts(browser.shots("about:blank", until=lambda png: True, every=0.5))

        def formation(png: bytes) -> bool:
            c = counts(png)
            return c["follower"] > 5 * 20 and c["leader"] > 2 * 20 and c["attacked"] > 2 * 20

        png = browser.shots(f"http://127.0.0.1:{m['port']}/", until=formation)
        (tmp_path / "web.png").write_bytes(png)
        c = counts(png)
        assert blank["std"] < 1.0 and c["std"] > 20.0, (blank, c)       # not a blank page
        # at t = 0.3 s (paused): 5 unattacked followers blue, 2 leaders gold, follower_4 and
        # follower_7 red under the attack, as the desktop viewer shows them
        assert formation(png), (c, browser.console[-5:])
    finally:
        if browser is not None:
            browser.close()
        code, out, err = stop(proc)
    assert code == 130 and out.rstrip().endswith("fptfc-mj view: stopped"), (code, out, err)
    assert "Traceback" not in err, err


@pytest.mark.skipif(chromium() is None, reason="chromium is not installed "
                    "(apt-get install -y chromium)")
def test_a_live_view_that_diverges_says_why_on_the_terminal():
    """The panel says "stopped"; the terminal said nothing of why (the desktop viewer's
    command says it once its window closes): one line as the run stops."""
    import threading

    proc, first = serve(PAPER, "--horizon", "0.5", "--set", "observer.y1=3000")
    lines, said = [], threading.Event()

    def read():
        for line in proc.stderr:
            lines.append(line)
            if "the run stopped" in line:
                said.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    browser = None
    try:
        m = URL.match(first)
        assert m, first
        browser = Browser()                    # time runs once a browser draws the panel
        browser.shots(f"http://127.0.0.1:{m['port']}/", until=lambda png: said.is_set(),
                      timeout=120.0)
    finally:
        if browser is not None:
            browser.close()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        reader.join(timeout=10)
    assert proc.returncode == 130, lines
    said = [line for line in lines if "the run stopped" in line]
    assert len(said) == 1 and said[0].startswith("fptfc-mj view: the run stopped: diverged "
                                                 "at t = "), lines
    assert not any("Traceback" in line for line in lines), lines


def test_sigterm_stops_a_live_view_and_the_port_is_free_again():
    proc, first = serve(PAPER, "--horizon", "1")
    m = URL.match(first)
    assert m, first
    code, out, err = stop(proc, signal.SIGTERM)
    assert code == 128 + signal.SIGTERM and "Traceback" not in err, (code, err)
    with socket.socket() as s:        # nothing listens there any more: it can be bound again
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # (past TIME_WAIT sockets)
        s.bind(("127.0.0.1", int(m["port"])))
        s.listen()


def test_a_taken_port_is_one_line_and_exit_2():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        proc, first = serve(PAPER, "--horizon", "1", "--port", port)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and first == "" and "Traceback" not in err
    assert err.count("\n") == 1 and f"--port: Port {port} is already in use" in err, err


NOT_ROOT = """
import errno, socket, sys
plain = socket.socket.bind
def bind(self, address):           # as for a user who is not root
    if address[1] == 80:
        raise PermissionError(errno.EACCES, "Permission denied")
    return plain(self, address)
socket.socket.bind = bind
from fptfc_mj.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_port_refused_to_this_user_says_so_not_in_use():
    # Studio reports every failed bind as "already in use": --port 80 of a user who is not
    # root said another web viewer was running there
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-c", NOT_ROOT, "view", "--web", PAPER, "--horizon",
                          "1", "--port", "80"], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and out.stdout == "" and out.stderr.count("\n") == 1, out
    assert out.stderr.startswith("fptfc-mj: error: --port: Port 80 cannot be listened on: "
                                 "Permission denied (a port below 1024 needs root"), out.stderr


def test_host_other_than_loopback_or_all_is_refused():
    out = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", "--web", PAPER,
                          "--host", "192.0.2.1"], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "--host: MuJoCo Studio binds loopback or every interface only" in out.stderr


def test_host_and_port_need_web():
    out = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", PAPER, "--port",
                          "9000"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert (out.returncode, out.stderr) == (2, "fptfc-mj: error: --host/--port: only with "
                                               "--web\n")
