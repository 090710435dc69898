"""Failures of the machine, not of the input: a full disk, an unreachable or malformed Ray
address, no working renderer. Each is one line and an exit code of its own (README)."""

from __future__ import annotations

import errno
import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fptfc_mj import cli, paths
from fptfc_mj.commands import common
from fptfc_mj.output import files, manifest
from fptfc_mj.studies.sweep import engine

PAPER = paths.SCENARIOS / "paper.yaml"
QUICK = ["--horizon", "0.01", "--no-video", "--no-figures", "--quiet"]


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("disk") / "run"
    assert cli.main(["run", str(PAPER), "--out", str(out)] + QUICK) == 0
    return out


@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
@given(nth=st.integers(0, 12), kind=st.sampled_from([errno.ENOSPC, errno.EDQUOT, errno.EIO]))
def test_a_full_disk_is_one_line_exit_4_and_keeps_the_previous_run(good_run, nth, kind,
                                                                   monkeypatch_module,
                                                                   restore_signals_module):
    """Whichever write fails (the n-th), the command says so in one line, exits 4,
    publishes nothing and leaves the previous run exactly as it was, with no staging folder
    beside it."""
    before = {p: p.read_bytes() for p in good_run.rglob("*") if p.is_file()}
    calls = [0]
    real = files.write_via

    def full(path, writer):
        calls[0] += 1
        if calls[0] > nth:
            raise OSError(kind, os.strerror(kind), str(path))
        return real(path, writer)

    monkeypatch_module.setattr(files, "write_via", full)
    import io
    from contextlib import redirect_stderr, redirect_stdout

    err = io.StringIO()
    try:
        with redirect_stderr(err), redirect_stdout(io.StringIO()):
            rc = cli.main(["run", str(PAPER), "--out", str(good_run)] + QUICK)
    finally:
        monkeypatch_module.setattr(files, "write_via", real)
    if calls[0] <= nth:  # the run needed fewer writes than nth: nothing failed
        assert rc == 0
        return
    text = err.getvalue()
    lines = [ln for ln in text.splitlines() if not ln.startswith(manifest.LOCK_NOTE)]
    assert rc == common.EXIT_OUTPUT and len(lines) == 1 and text.endswith("\n"), text
    assert ("disk is full" in text) == (kind != errno.EIO)
    after = {p: p.read_bytes() for p in good_run.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in good_run.parent.iterdir()) == ["run"]


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


@pytest.fixture(scope="module")
def restore_signals_module():
    import signal

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


def _sweep(tmp: Path) -> Path:
    path = tmp / "s.yaml"
    path.write_text(f"name: s\nbase: {PAPER}\nset: [horizon=0.01]\ngrid: {{seed: [1, 2]}}\n")
    return path


def _tune(tmp: Path) -> Path:
    path = tmp / "t.yaml"
    path.write_text(f"name: t\nbase: {PAPER}\nset: [horizon=0.01]\n"
                    "space: {controller.gamma: {range: [2.0, 8.0]}}\n"
                    "objective: {minimize: overall.peak_control}\ntrials: 1\nbatch: 1\n")
    return path


@settings(max_examples=30, deadline=None)
@given(address=st.one_of(st.text(max_size=30), st.from_regex(r"[a-z]{1,5}:[0-9]{6,9}",
                                                             fullmatch=True),
                         st.just("http://x:1"), st.just(":80"), st.just("host:0")))
def test_malformed_ray_addresses_are_bad_input(address):
    from fptfc_mj.errors import ScenarioError

    try:
        engine.parse_address(address)
    except ScenarioError as exc:
        assert "--address" in str(exc)
        return
    # accepted: then it is host:port (or auto) with a port in range
    assert address == "auto" or 0 < int(address.rsplit(":", 1)[1]) < 65536


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_ray_address_is_exit_5_quickly_and_writes_nothing(tmp_path, capsys):
    sweep = _sweep(tmp_path)
    out = tmp_path / "out"
    port = _free_port()
    rc = cli.main(["sweep", str(sweep), "--executor", "ray", "--address",
                   f"127.0.0.1:{port}", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == common.EXIT_CLUSTER and err.count("\n") == 1, err
    assert not out.exists()
    rc = cli.main(["sweep", str(sweep), "--executor", "ray", "--address", "not an address",
                   "--out", str(out), "--quiet"])
    assert rc == 2 and not out.exists()


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_an_address_without_the_ray_executor_is_bad_input(tmp_path, capsys, command):
    """--address with the local executor ran every batch here, ignoring the cluster the
    user named; it is refused, exit 2, one line naming --address, nothing written."""
    study = _sweep(tmp_path) if command == "sweep" else _tune(tmp_path)
    out = tmp_path / "out"
    rc = cli.main([command, str(study), "--address", f"127.0.0.1:{_free_port()}",
                   "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--address" in err and "--executor ray" in err
    assert not out.exists()


def test_a_port_that_is_not_ray_is_a_bounded_wait(tmp_path, capsys, monkeypatch):
    """Something accepts connections but is no Ray cluster: ray.init alone would wait for
    minutes (or, since ray 2.61, refuse at once with its own words); either way the sweep
    exits 5 with one line naming the address, within RAY_JOIN_SECONDS (shortened here) and
    the start-up around it, whatever Ray says."""
    import time

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    port = server.getsockname()[1]
    stop = threading.Event()

    def accept():
        conns = []
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conns.append(server.accept()[0])
            except OSError:
                pass
        for c in conns:
            c.close()

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    monkeypatch.setattr(engine, "RAY_JOIN_SECONDS", 4.0)
    try:
        out = tmp_path / "out"
        began = time.monotonic()
        rc = cli.main(["sweep", str(_sweep(tmp_path)), "--executor", "ray", "--address",
                       f"127.0.0.1:{port}", "--out", str(out), "--quiet"])
        took = time.monotonic() - began
    finally:
        stop.set()
        t.join()
        server.close()
    err = capsys.readouterr().err
    assert rc == common.EXIT_CLUSTER and err.count("\n") == 1, err
    assert err.startswith("fptfc-mj: error: ") and f"127.0.0.1:{port}" in err, err
    # the bound plus the connect check and a sweep's start-up: seconds, where an unbounded
    # ray.init waits minutes
    assert took < engine.RAY_JOIN_SECONDS + engine.RAY_CONNECT_SECONDS + 30, took
    assert not out.exists()


def test_no_working_renderer_loses_only_the_mp4(tmp_path):
    """A real failure: MUJOCO_GL=osmesa on a machine without OSMesa (the CLI in a child
    process, since MuJoCo reads MUJOCO_GL once). Exit 6, every other output written and
    metrics.json saying why."""
    out = tmp_path / "run"
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    probe = subprocess.run([sys.executable, "-c", "import OpenGL.osmesa as o; "
                            "raise SystemExit(0 if bool(o.OSMesaCreateContextExt) else 1)"],
                           env=env, capture_output=True)
    if probe.returncode == 0:
        pytest.skip("OSMesa works here: no rendering failure to provoke")
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "run", str(PAPER), "--out",
                           str(out), "--horizon", "0.05", "--no-figures", "--no-report",
                           "--quiet"], env=env, capture_output=True, text=True, timeout=300,
                          cwd=tmp_path)
    assert done.returncode == common.EXIT_VIDEO, done.stderr
    assert "Traceback" not in done.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [files.MARKER, "manifest.json", "metrics.json", "model.xml", "trajectory.npz"])
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is True
    assert "rendering failed" in m["timing"]["video"]["failed"]
    assert "MUJOCO_GL=osmesa" in m["timing"]["video"]["failed"]


@pytest.mark.parametrize("value", ["foo", "eg l", "vulkan"])
def test_a_mujoco_gl_that_mujoco_refuses_is_one_line_exit_2(tmp_path, value, monkeypatch,
                                                            capsys):
    """MuJoCo raises at import for a MUJOCO_GL it does not know: the command says so in
    one line before anything imports it (the environment is input too), exit 2."""
    monkeypatch.setenv("MUJOCO_GL", value)
    assert cli.main(["check", str(PAPER)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"fptfc-mj: error: MUJOCO_GL: {value!r} is not a rendering backend MuJoCo knows "
        "(egl, osmesa, glfw, glx, or disable); unset it to render with EGL"]
    monkeypatch.setenv("MUJOCO_GL", " EGL ")   # MuJoCo's own reading: case and spaces
    assert cli.main(["check", str(PAPER)]) == 0


def test_a_removed_working_folder_is_one_line_exit_2(tmp_path):
    """A shell standing in a folder removed meanwhile: every command says so in one line,
    exit 2 (it was exit 4, "an output could not be written: No such file or directory",
    naming nothing: a library's import asked for the working folder)."""
    gone = tmp_path / "gone"
    script = ("import os, sys; os.chdir(sys.argv[1]); os.rmdir(sys.argv[1]); "
              "from fptfc_mj import cli; sys.exit(cli.main(sys.argv[2:]))")
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT))
    for args in (["run", str(PAPER), "--out", str(tmp_path / "run")] + QUICK,
                 ["check", str(PAPER)]):
        gone.mkdir()
        done = subprocess.run([sys.executable, "-c", script, str(gone), *args], env=env,
                              capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert (done.returncode, done.stderr) == (2, (
            "fptfc-mj: error: the working folder: No such file or directory (removed?); run "
            "the command from an existing folder\n")), done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [["check", str(PAPER)], ["--version"],
                                  ["run", str(PAPER), "--out", "run"] + QUICK])
def test_a_reader_that_closes_the_pipe_ends_the_command_quietly(tmp_path, args):
    """``fptfc-mj check paper | head -1``: standard output's reader gone is exit 141
    (128 + SIGPIPE) and nothing on stderr; a run's folder is published all the same (it
    was exit 4 saying "nothing was published", and --version a traceback)."""
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT))
    p = subprocess.Popen([sys.executable, "-m", "fptfc_mj.cli", *args], cwd=tmp_path, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()                                   # the reader goes away at once
    err = p.stderr.read().decode()
    assert (p.wait(timeout=120), err) == (141, "")
    if args[0] == "run":
        assert json.loads((tmp_path / "run" / "metrics.json").read_text())["complete"]


def _studio_problem() -> str | None:
    from fptfc_mj.viewer import web

    return web.problem()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
@pytest.mark.parametrize("args", [
    ["schema"], ["scenarios", "paper"],
    ["run", str(PAPER), "--out", "run", "--horizon", "0.01", "--no-video", "--no-figures",
     "--no-report"],
    pytest.param(["view", "--web", str(PAPER), "--horizon", "0.1"],
                 marks=pytest.mark.skipif(_studio_problem() is not None,
                                          reason="MuJoCo Studio's web client"))])
def test_a_full_standard_output_is_named_and_a_run_still_published(tmp_path, args):
    """Standard output on a full device: one line naming standard output, exit 4. It said
    "the disk is full: No space left on device; nothing was published (a previous run in
    the folder is kept)", naming nothing, of a command that publishes nothing, and of a
    run whose folder was published before its summary line failed; ``view --web``, whose
    address could not be printed, said "no screenshot was saved"."""
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT))
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", *args], cwd=tmp_path,
                              env=env, stdout=full, stderr=subprocess.PIPE, text=True,
                              timeout=120)
    last = done.stderr.splitlines()[-1:]
    assert (done.returncode, last) == (common.EXIT_OUTPUT, [
        "fptfc-mj: error: standard output could not be written: No space left on device"]), \
        done.stderr
    assert "Traceback" not in done.stderr
    if args[0] == "run":
        assert json.loads((tmp_path / "run" / "metrics.json").read_text())["complete"]



@pytest.mark.parametrize("args", [["schema", "--json"], ["scenarios"],
                                  ["run", str(PAPER), "--out", "run"] + QUICK])
def test_a_closed_standard_output_discards_what_is_printed(tmp_path, args):
    """``fptfc-mj schema >&-``: standard output closed before the start; what is printed is
    discarded, as into /dev/null, and the command does its work (it ended in a traceback,
    ``'NoneType' object has no attribute 'flush'``, exit 1)."""
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT))
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", *args], cwd=tmp_path,
                          env=env, stderr=subprocess.PIPE, text=True, timeout=120,
                          preexec_fn=lambda: os.close(1))
    assert (done.returncode, done.stderr) == (0, ""), done.stderr
    if args[0] == "run":
        assert json.loads((tmp_path / "run" / "metrics.json").read_text())["complete"]


@pytest.mark.parametrize("args, escaped", [(["scenarios"], "\\u2026"),
                                           (["schema"], "\\uff54"),
                                           (["scenarios", "paper"], None)])
def test_a_standard_output_without_utf8_escapes_what_it_cannot_write(tmp_path, args,
                                                                      escaped):
    """Standard output in an encoding without the text's characters (PYTHONIOENCODING=ascii,
    a latin-1 terminal, a Windows code page): each is written as its \\u escape, as Python
    writes standard error; ``scenarios`` (its ellipsis) and ``schema`` (its symbols)
    ended in a UnicodeEncodeError traceback, exit 1."""
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT), PYTHONIOENCODING="ascii")
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", *args], cwd=tmp_path,
                          env=env, capture_output=True, timeout=120)
    assert (done.returncode, done.stderr) == (0, b""), done.stderr.decode()
    out = done.stdout.decode("ascii")
    assert escaped is None or escaped in out
    if args == ["scenarios"]:
        assert out.count("\n") == len(paths.builtin_scenarios())


def test_ctrl_c_while_the_commands_load_is_one_line_exit_130(monkeypatch, capsys):
    """Ctrl-C in the first moments of a command, while its modules import (before its
    arguments were parsed): a KeyboardInterrupt traceback, killed by SIGINT; now the line
    every interrupted command prints, exit 130."""
    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_commands", interrupted)
    try:
        code = cli.main(["schema"])
    except KeyboardInterrupt:
        pytest.fail("the KeyboardInterrupt came out of cli.main")
    assert code == 130
    assert capsys.readouterr().err == "fptfc-mj: interrupted; nothing written\n"


def test_ctrl_c_inside_an_extensions_import_is_an_interrupt_not_an_import_error(
        monkeypatch, capsys):
    """Ctrl-C while an extension module initialises (``import mujoco``: pybind11 turns the
    KeyboardInterrupt into ``ImportError: initialization failed``) ended in that traceback,
    exit 1; it is an interrupt, exit 130, one line."""
    from fptfc_mj.commands import schema

    def main(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(schema, "main", main)
    assert cli.main(["schema"]) == 130
    assert capsys.readouterr().err == "fptfc-mj: interrupted; nothing written\n"

    def broken(args):
        raise ImportError("a real missing module")

    monkeypatch.setattr(schema, "main", broken)
    with pytest.raises(ImportError, match="a real missing module"):
        cli.main(["schema"])

def test_an_empty_mujoco_gl_chooses_egl(tmp_path):
    """MUJOCO_GL set but empty is no choice: the package selects EGL, as when it is unset
    (MuJoCo would take GLFW, which needs a display)."""
    env = dict(os.environ, MUJOCO_GL="")
    env.pop("PYOPENGL_PLATFORM", None)
    done = subprocess.run([sys.executable, "-c", "import os, fptfc_mj; "
                           "print(os.environ['MUJOCO_GL'], os.environ['PYOPENGL_PLATFORM'])"],
                          env=env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert done.stdout.split() == ["egl", "egl"], done.stderr


def test_a_mujoco_gl_in_capitals_or_spaces_keeps_its_backend(tmp_path):
    """MuJoCo takes " EGL " as egl; the PYOPENGL_PLATFORM the package sets beside it is
    read the same way, or MuJoCo's EGL backend refuses to load (the MP4 failed, exit 6)."""
    def backend(value: str) -> list[str]:
        env = dict(os.environ, MUJOCO_GL=value)
        env.pop("PYOPENGL_PLATFORM", None)
        done = subprocess.run([sys.executable, "-c", "import os, fptfc_mj; from mujoco import "
                               "gl_context as g; print(os.environ['PYOPENGL_PLATFORM'], "
                               "g.GLContext.__name__)"],
                              env=env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
        return done.stdout.split()

    assert backend(" EGL ") == backend("egl") and backend(" EGL ")[0] == "egl"


def test_render_failure_in_process_keeps_every_other_output(tmp_path, monkeypatch, capsys,
                                                            restore_signals):
    from fptfc_mj.output import video

    def broken(*a, **k):
        raise RuntimeError("eglInitialize failed: EGL_NOT_INITIALIZED")

    monkeypatch.setattr(video, "write_video", broken)
    out = tmp_path / "run"
    rc = cli.main(["run", str(PAPER), "--out", str(out), "--horizon", "0.05", "--quiet",
                   "--no-figures", "--expect", "complete == true"])
    assert rc == common.EXIT_VIDEO
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [files.MARKER, "REPORT.md", "manifest.json", "metrics.json", "model.xml",
         "trajectory.npz"])
    m = json.loads((out / "metrics.json").read_text())
    assert "EGL_NOT_INITIALIZED" in m["timing"]["video"]["failed"]
    assert "MP4 not written" in capsys.readouterr().err


def test_glfw_without_a_display_is_one_line_with_glfws_reason(tmp_path):
    """MUJOCO_GL=glfw where no display is: GLFW warns (four lines of Python warnings) and
    makes no window, and MuJoCo's render context then fails for want of one. The one line
    gives GLFW's reason, not MuJoCo's "an OpenGL platform library has not been loaded"."""
    pytest.importorskip("glfw")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(MUJOCO_GL="glfw", PYTHONPATH=str(paths.ROOT))
    env.pop("PYOPENGL_PLATFORM", None)
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "run", str(PAPER), "--out",
                           "run", "--horizon", "0.05", "--no-figures", "--no-report",
                           "--quiet"], env=env, capture_output=True, text=True, timeout=300,
                          cwd=tmp_path)
    assert done.returncode == common.EXIT_VIDEO, done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith("fptfc-mj: MP4 not written: rendering failed (GLFWError: "), line
    assert "GLFW needs a display" in line and "OpenGL platform library" not in line, line


def test_only_a_gl_context_failure_blames_egl(tmp_path, monkeypatch):
    """The offscreen view wraps what the GL backend raises as GLUnavailable; metrics.json's
    reason then says what EGL needs. Any other rendering error (a bug in the drawing,
    ffmpeg) is reported as itself, with no word of EGL."""
    import mujoco

    from fptfc_mj.output.video import gl
    from fptfc_mj.studies import render

    class NoDisplay:
        def __init__(self, *a, **k):
            raise RuntimeError("eglInitialize failed: EGL_NOT_INITIALIZED")

    monkeypatch.setattr(gl, "_owned_context", lambda: NoDisplay)
    with pytest.raises(gl.GLUnavailable) as caught:
        gl.Offscreen(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16, max_geom=8)
    assert isinstance(caught.value.__cause__, RuntimeError)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    said = render._failed(tmp_path / "run.mp4", caught.value)["failed"]
    assert said.startswith("rendering failed (RuntimeError: eglInitialize failed: "
                           "EGL_NOT_INITIALIZED) with MUJOCO_GL=egl; "), said
    assert said.endswith("; EGL needs a GPU driver or Mesa's EGL (libegl1, libegl-mesa0)"), said
    monkeypatch.setenv("MUJOCO_EGL_DEVICE_ID", "abc")   # MuJoCo's int(): no word of it
    said = render._failed(tmp_path / "run.mp4", caught.value)["failed"]
    assert said.endswith("with MUJOCO_GL=egl; MUJOCO_EGL_DEVICE_ID='abc' chooses the EGL "
                         "device (unset it to take the first that works)"), said
    monkeypatch.delenv("MUJOCO_EGL_DEVICE_ID")
    monkeypatch.setenv("PYOPENGL_PLATFORM", "osmesa")   # MuJoCo's own line prints "{!r}"
    said = render._failed(tmp_path / "run.mp4", caught.value)["failed"]
    assert said.endswith("with MUJOCO_GL=egl; PYOPENGL_PLATFORM='osmesa' is set: MuJoCo's "
                         "egl backend needs it unset or 'egl'"), said
    monkeypatch.delenv("PYOPENGL_PLATFORM")
    monkeypatch.setenv("MUJOCO_GL", "osmesa")   # the backend's own needs, not EGL's
    said = render._failed(tmp_path / "run.mp4", caught.value)["failed"]
    assert said.endswith("with MUJOCO_GL=osmesa; OSMesa needs Mesa's off-screen library "
                         "(libosmesa6)"), said
    said = render._failed(tmp_path / "run.mp4", ValueError("x1 must be greater than or "
                                                           "equal to x0"))["failed"]
    assert said.startswith("rendering failed (ValueError: x1 must be"), said
    assert "EGL" not in said.split("MUJOCO_GL=")[1], said
