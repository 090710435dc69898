"""`fptfc-mj view`: live and replay windows under Xvfb (screenshots show the robots in their
colours), keys and time cursor, the live source against the core's own run, no display."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fptfc_mj import scenario as scenario_mod
from fptfc_mj.cli import main as cli_main
from fptfc_mj.sim.core import Simulation
from fptfc_mj.viewer import app

PAPER = "scenarios/paper.yaml"
ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- helpers
def _xvfb(*options: str):
    """DISPLAY of a private Xvfb server (1280x800) started with ``options``, skipped where
    Xvfb is not installed. The server picks a free display itself (``-displayfd``), so
    that test workers running side by side never pick the same one."""
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (apt-get install -y xvfb)")
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x800x24",
                             "-nolisten", "tcp", *options], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, pass_fds=(write,))
    os.close(write)
    with os.fdopen(read) as told:
        number = told.readline().strip()
    if not number:
        proc.kill()
        pytest.fail(f"Xvfb exited ({proc.wait()}) without naming its display")
    try:
        yield f":{number}"
    finally:                    # also when the test closes the generator early
        proc.terminate()
        proc.wait(timeout=10)


@pytest.fixture(scope="module")
def xvfb():
    yield from _xvfb()


def view(display: str | None, *args, cwd=ROOT) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    if display is not None:
        env["DISPLAY"] = display
    return subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=240)


def colours(png: Path) -> dict[str, int]:
    """Pixel counts of the robots' role and attack colours (ROLE_RGBA, ATTACKED_RGBA under
    the arena's light) and the image's spread."""
    from PIL import Image

    a = np.asarray(Image.open(png).convert("RGB")).astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    return {"std": float(a.std()),
            "follower": int(((b - r > 80) & (b > 150)).sum()),
            "leader": int(((r > 180) & (g > 120) & (b < 100) & (r - b > 100)).sum()),
            "attacked": int(((r > 170) & (g < 100) & (b < 100)).sum())}


# ----------------------------------------------------------------------------- windows
def test_live_view_shows_the_robots(xvfb, tmp_path):
    shot = tmp_path / "live.png"
    out = view(xvfb, PAPER, "--horizon", "1", "--set", "attacks[0].start=0.0", "--trail", "0",
               "--frames", "25", "--screenshot", shot)
    assert out.returncode == 0, out.stderr
    c = colours(shot)
    assert c["std"] > 20.0                                   # not blank
    # with trails off, these colours come from the robots alone: 5 unattacked followers,
    # 2 leaders, robots 4 and 7 red while the attack is on
    assert c["follower"] > 5 * 20 and c["leader"] > 2 * 20 and c["attacked"] > 2 * 20, c


def test_a_live_view_that_diverges_says_why_and_exits_1(xvfb, tmp_path):
    """The window's panel says "stopped"; the command says what stopped it (the run's
    divergence, as `run` would), exit 1."""
    out = view(xvfb, PAPER, "--horizon", "0.05", "--set", "observer.y1=3000", "--speed", "64",
               "--frames", "60")
    assert out.returncode == 1, out.stderr
    (line,) = out.stderr.splitlines()
    assert line.startswith("fptfc-mj view: the run stopped: diverged at t = "), line


def test_replay_view_shows_the_run(xvfb, tmp_path):
    run = tmp_path / "run"
    assert cli_main(["run", PAPER, "--out", str(run), "--horizon", "0.5", "--no-video",
                     "--no-figures", "--no-report", "--quiet", "--set",
                     "attacks[0].start=0.2", "--set", "attacks[0].stop=0.4"]) == 0
    during, after = tmp_path / "during.png", tmp_path / "after.png"
    for shot, t in ((during, "0.3"), (after, "0.45")):
        out = view(xvfb, run, "--start", t, "--paused", "--trail", "0", "--frames", "5",
                   "--screenshot", shot)
        assert out.returncode == 0, out.stderr
    c, d = colours(during), colours(after)
    assert c["std"] > 20.0 and c["follower"] > 5 * 20 and c["leader"] > 2 * 20
    assert c["attacked"] > 2 * 20 and d["attacked"] == 0, (c, d)   # red only in the window
    assert d["follower"] > c["follower"]                    # robots 4 and 7 blue again


def test_a_display_without_opengl_says_so_and_exits_2(tmp_path):
    """An X server that opens but makes no OpenGL window (no GLX, as over some remote
    desktops): one line naming the display and GLFW's reason, exit 2 (it was GLFW's
    warning, the viewer's "ERROR: could not create window" and exit 1)."""
    server = _xvfb("-extension", "GLX")
    display = next(server)
    try:
        out = view(display, ROOT / PAPER, "--frames", "1", cwd=tmp_path)
    finally:
        server.close()
    assert out.returncode == 2, out.stderr
    assert out.stderr == (f"fptfc-mj: error: no display: display {display!r} makes no OpenGL "
                          "window (GLX: GLX extension not found); or add --web to watch it in "
                          "a browser\n")
    assert list(tmp_path.iterdir()) == []


def test_view_without_a_display_says_so_and_exits_2(tmp_path):
    out = view(None, ROOT / PAPER, cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "no display" in out.stderr
    assert "Traceback" not in out.stderr and list(tmp_path.iterdir()) == []


def refused(out: subprocess.CompletedProcess, message: str) -> None:
    """Exit 2 with exactly one line, ``message``."""
    assert (out.returncode, out.stderr) == (2, f"fptfc-mj: error: {message}\n")


def test_view_of_a_folder_that_is_not_a_run(tmp_path):
    refused(view(None, tmp_path), f"{tmp_path}/manifest.json: missing (not a run folder?)")


def test_view_of_a_run_with_a_foreign_model(replay_folder, tmp_path):
    bad = tmp_path / "run"
    shutil.copytree(replay_folder, bad)
    (bad / "model.xml").write_text("<mujoco/>")
    refused(view(None, bad), f"{bad}/model.xml: has no joint 'leader_1/x' for the logged robot "
            "'leader_1' (not this run's model)")


def test_view_of_a_run_whose_model_is_a_link_a_folder_or_truncated(replay_folder, tmp_path):
    """model.xml as a symbolic link was replayed (its digest matched) where manifest.json and
    trajectory.npz links are refused; a folder in its place was called "missing"; a truncated
    one gave MuJoCo's message with its newlines inside the one line."""
    bad = tmp_path / "run"
    shutil.copytree(replay_folder, bad)
    model = bad / "model.xml"
    model.rename(tmp_path / "elsewhere.xml")
    model.symlink_to(tmp_path / "elsewhere.xml")
    refused(view(None, bad), f"{model}: a symbolic link; a run folder holds the files its run "
            "wrote")
    model.unlink()
    model.mkdir()
    refused(view(None, bad), f"{model}: a folder, not the model file its run wrote")
    model.rmdir()
    model.write_text((tmp_path / "elsewhere.xml").read_text()[:500])
    out = view(None, bad)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert f"{model}: not a model MuJoCo can load: " in out.stderr and "\\n" not in out.stderr


def test_view_of_a_run_whose_model_was_edited(replay_folder, tmp_path):
    """A model.xml that still holds the logged robots but not as the run wrote them (its
    chassis five times wider) is refused as trajectory.npz is: by the manifest's digest."""
    bad = tmp_path / "run"
    shutil.copytree(replay_folder, bad)
    xml = (bad / "model.xml").read_text()
    chassis = 'size="0.10000000000000001 0.040000000000000001"'
    assert chassis in xml
    (bad / "model.xml").write_text(xml.replace(chassis, 'size="0.5 0.04"'))
    refused(view(None, bad), f"{bad}/model.xml: is not the file its run wrote: its SHA-256 "
            "differs from the one manifest.json records (changed after the run)")


@pytest.mark.parametrize("edit,named", [
    (lambda xml, other: xml.replace("<worldbody>", f'<include file="{other}"/><worldbody>', 1),
     "<include file={other!r}>"),
    (lambda xml, other: xml.replace("<worldbody>", f'<compiler meshdir="{other.parent}"/>'
                                    "<worldbody>", 1), "<compiler meshdir={dir!r}>"),
])
def test_view_of_a_run_whose_model_names_a_file_is_refused_before_mujoco_reads_it(
        replay_folder, tmp_path, edit, named):
    """The models a run writes name no file; MuJoCo reads whatever an <include file> or a
    meshdir names, anywhere (a FIFO's: view waited for ever), and with the manifest's
    digest made that of the edited file the replay went on. Refused now before MuJoCo
    parses it: one line naming the element, exit 2."""
    import hashlib

    bad = tmp_path / "run"
    shutil.copytree(replay_folder, bad)
    other = tmp_path / "elsewhere.xml"
    other.write_text("<mujoco><option timestep='0.001'/></mujoco>")
    model = bad / "model.xml"
    model.write_text(edit(model.read_text(), other))
    manifest = json.loads((bad / "manifest.json").read_text())
    manifest["files_sha256"]["model.xml"] = hashlib.sha256(model.read_bytes()).hexdigest()
    (bad / "manifest.json").write_text(json.dumps(manifest))
    refused(view(None, bad), f"{model}: " + named.format(other=str(other)[:80],   # as shown
                                                         dir=str(other.parent)[:80])
            + ": a run's model.xml is self-contained and names no file (not the model its "
            "run wrote)")


def test_view_of_a_run_whose_model_is_a_fifo_says_so(replay_folder, tmp_path):
    """A FIFO in model.xml's place was called "missing"."""
    bad = tmp_path / "run"
    shutil.copytree(replay_folder, bad)
    (bad / "model.xml").unlink()
    os.mkfifo(bad / "model.xml")
    refused(view(None, bad), f"{bad}/model.xml: not a regular file (a run folder holds the "
            "files its run wrote)")
    (bad / "model.xml").unlink()
    refused(view(None, bad), f"{bad}/model.xml: missing (a run folder has the model it ran)")


def test_screenshot_never_overwrites(replay_folder, tmp_path):
    shot = tmp_path / "mine.png"
    shot.write_bytes(b"not ours")
    out = view(":0", replay_folder, "--frames", "1", "--screenshot", shot)
    assert out.returncode == 2 and "exists" in out.stderr
    assert shot.read_bytes() == b"not ours"


@pytest.mark.parametrize("where, why", [
    ("run/shot.png", "is inside {run!r}, a folder fptfc-mj wrote"),
    ("run/figures/shot.png", "is inside {run!r}, a folder fptfc-mj wrote"),
    ("/proc/shot.png", "cannot write into '/proc'"),
    ("file/shot.png", "cannot write into {file!r}: not a folder"),
])
def test_a_screenshot_that_cannot_go_there_is_refused_before_the_window(replay_folder,
                                                                        tmp_path, where, why):
    """Into a run folder it would be a file the folder's marker does not list (every later
    run into it refused); where no file can be made it failed after the window closed, exit
    4 saying "nothing was published". Exit 2, one line, before any display is needed."""
    run = tmp_path / "run"
    shutil.copytree(replay_folder, run)
    (tmp_path / "file").write_text("mine")
    before = sorted(p.name for p in run.iterdir())
    shot = Path(where) if where.startswith("/") else tmp_path / where
    out = view(None, run, "--frames", "1", "--screenshot", shot)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert out.stderr.startswith("fptfc-mj: error: --screenshot")
    assert why.format(run=str(run), file=str(tmp_path / "file")) in out.stderr, out.stderr
    assert sorted(p.name for p in run.iterdir()) == before


def test_a_screenshot_on_a_full_disk_names_its_file(tmp_path, monkeypatch, capsys):
    """The disk full while the PNG is saved (PIL removes its partial file and raises an
    OSError naming none): the one line names the screenshot."""
    import errno

    from PIL import Image, ImageGrab

    def full(self, fp, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ImageGrab, "grab", lambda **kw: Image.new("RGB", (4, 4)))
    monkeypatch.setattr(Image.Image, "save", full)
    shot = tmp_path / "shot.png"
    with pytest.raises(OSError) as info:
        app._grab(shot)
    assert info.value.filename == str(shot) and not shot.exists()


# ----------------------------------------------------------------------------- cursor, keys
@pytest.fixture(scope="module")
def replay_folder(tmp_path_factory):
    run = tmp_path_factory.mktemp("replay") / "run"
    assert cli_main(["run", PAPER, "--out", str(run), "--horizon", "2.5", "--no-video",
                     "--no-figures", "--no-report", "--quiet", "--plant", "ode"]) == 0
    return run


@pytest.fixture(scope="module")
def replay(replay_folder):
    return app.ReplaySource(replay_folder)


def test_keys_pause_step_and_scrub(replay):
    p = app.Player(replay)
    last = replay.K - 1
    for key, k, paused in [(app.KEY_SPACE, 0, True), (app.KEY_RIGHT, 1, True),
                           (app.KEY_RIGHT, 2, True), (app.KEY_LEFT, 1, True),
                           (app.KEY_UP, 1001, True), (app.KEY_UP, 2001, True),
                           (app.KEY_UP, last, True), (app.KEY_DOWN, last - 1000, True),
                           (app.KEY_HOME, 0, True), (app.KEY_END, last, True),
                           (app.KEY_LEFT, last - 1, True), (app.KEY_SPACE, last - 1, False)]:
        p.on_key(key)
        p.tick(0.0)
        assert (p.k, p.paused) == (k, paused), key
    p.handle(app.KEY_EQUAL)
    p.handle(app.KEY_EQUAL)
    p.handle(app.KEY_MINUS)
    assert p.speed == 2.0



@pytest.mark.parametrize("speed", [100.0, 1e-3])
def test_faster_is_never_slower_and_slower_never_faster(replay, speed):
    """A --speed beyond the keys' range (1/64x to 64x): "faster" (=) from 100x made it 64x
    and "slower" (-) from 0.001x made it 1/64x, each the opposite of its name. Past its end
    of the range, a key keeps the speed; the other end's key moves it as before."""
    p = app.Player(replay, speed=speed)
    p.handle(app.KEY_EQUAL)
    assert p.speed >= speed
    p = app.Player(replay, speed=speed)
    p.handle(app.KEY_MINUS)
    assert p.speed <= speed
    p = app.Player(replay, speed=speed)
    p.handle(app.KEY_EQUAL if speed < 1 else app.KEY_MINUS)
    assert p.speed == (2 * speed if speed < 1 else speed / 2)

def test_playback_follows_wall_time_times_speed(replay):
    p = app.Player(replay, speed=2.0)
    p.tick(0.25)                                  # 0.5 s of the run
    assert p.k == 500 and not p.paused
    p.tick(10.0)                                  # past the end: the last sample, paused
    assert p.k == replay.K - 1 and p.paused
    p.seek(1.2345)
    assert p.k == 1234 or p.k == 1235


def test_the_largest_speed_and_trail_do_not_overflow(replay):
    """The largest floats --speed and --trail accept: the cursor stops at the horizon
    (replay and live), and a trail takes its most points (the MP4's trails too)."""
    from fptfc_mj.output.video.decorations import trail_index

    big = 1.7976931348623157e308
    p = app.Player(replay, speed=big, trail=big)
    p.tick(0.5)
    assert p.k == replay.K - 1 and p.paused
    # its points lie a huge time apart: none before the first sample, as for any trail
    # much longer than the run
    assert trail_index(np.asarray(replay.arrays()["t"]), replay.K - 1, big, 30.0, 60) is None
    src = app.LiveSource(scenario_mod.load(PAPER, ["horizon=0.02"]), plant="ode")
    p = app.Player(src, speed=big, trail=big)
    for _ in range(100):                      # each tick steps up to 0.35 s of wall time
        p.tick(0.5)
        if src.sim.done:
            break
    assert src.sim.done and p.k == src.K - 1


def test_a_replay_of_a_run_that_stopped_early_says_so(tmp_path):
    """A diverged run replayed: the panel showed its 14 samples as the horizon ("0.013 /
    0.01 s") and "paused" at the end, a complete run's; the live view of it says
    "stopped" over the scenario's horizon."""
    run = tmp_path / "div"
    assert cli_main(["run", PAPER, "--out", str(run), "--horizon", "0.5", "--no-video",
                     "--no-figures", "--no-report", "--quiet", "--set",
                     "observer.y1=3000"]) == 1                       # diverges at 13 ms
    src = app.ReplaySource(run)
    p = app.Player(src)
    assert 1 < src.K < 500
    assert dict(p.panel(*p.frame()))["state"] == "playing"
    p.tick(10.0)
    rows = dict(p.panel(*p.frame()))
    assert rows["t"] == f"{(src.K - 1) * 0.001:.3f} / 0.50 s", rows
    assert rows["state"] == "stopped (run incomplete)", rows
    assert not src.complete


def test_a_replay_of_one_sample_keeps_its_time_step(tmp_path, capsys):
    """One sample: the time step was taken as 1 s (the run "lasted" 1 s, --start 0.9 was
    accepted); it is the scenario's."""
    run = tmp_path / "one"
    assert cli_main(["run", PAPER, "--out", str(run), "--horizon", "0.001", "--no-video",
                     "--no-figures", "--no-report", "--quiet", "--plant", "ode"]) == 0
    src = app.ReplaySource(run)
    assert (src.K, src.dt, src.duration) == (1, 0.001, 0.001)
    assert src.complete
    capsys.readouterr()
    assert cli_main(["view", str(run), "--start", "0.9"]) == 2
    assert capsys.readouterr().err == ("fptfc-mj: error: --start: 0.9 s is past the end of "
                                       "the run (0.001 s)\n")


def test_live_source_steps_the_core_as_the_run_does():
    sc = scenario_mod.load(PAPER, ["horizon=0.05", "attacks[0].start=0.0"])
    src = app.LiveSource(sc)
    p = app.Player(src)
    p.tick(0.02)                # 20 ms at 1x asks for samples 0..20; the time budget may
    assert 1 <= src.available <= 21                    # leave fewer, never more
    assert p.k == src.available - 1 or p.k == 20       # the cursor waits for the core
    p.handle(app.KEY_SPACE)
    n = src.available
    p.handle(app.KEY_RIGHT)                       # paused at the newest sample: one more step
    assert src.available == n + 1
    while src.available < src.K:
        src.advance(src.K)
    ref = Simulation(sc).run().arrays
    got = src.arrays()
    for key in ("pos", "vel", "pos_hat", "u_cmd", "attack", "u_applied"):
        np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
