"""`fptfc-mj view` where no window can open, or with an option out of its range: exit 2
with exactly one line (GLFW's own warning folded into it), before anything is simulated.
The options are checked before the display, so their errors show without one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("display", [":987", "nowhere:0", ""])
def test_a_display_that_does_not_answer_is_one_line_exit_2(tmp_path, display):
    pytest.importorskip("glfw")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PYTHONPATH=str(ROOT), DISPLAY=display)
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", "paper"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("fptfc-mj: error: no display: ")
    assert line.endswith("; or add --web to watch it in a browser")
    assert list(tmp_path.iterdir()) == []


def test_a_wayland_display_alone_is_named_not_none(tmp_path):
    """WAYLAND_DISPLAY set and no DISPLAY (a GLFW built for X11 only fails): the line names
    the display given, not "cannot open display None"."""
    pytest.importorskip("glfw")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PYTHONPATH=str(ROOT), WAYLAND_DISPLAY="wayland-987", XDG_RUNTIME_DIR=str(tmp_path))
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", "paper"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("fptfc-mj: error: no display: cannot open display 'wayland-987' ("), line


# ----------------------------------------------------------------------------- bad options
def view(*args, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """``fptfc-mj view ARGS`` with no display at all: an option's error must come first."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A 0.1 s run: 100 samples of 1 ms."""
    from fptfc_mj.cli import main as cli_main

    run = tmp_path_factory.mktemp("view_errors") / "run"
    assert cli_main(["run", str(ROOT / "scenarios" / "paper.yaml"), "--out", str(run),
                     "--horizon", "0.1", "--no-video", "--no-figures", "--no-report",
                     "--quiet", "--plant", "ode"]) == 0
    return run


@pytest.mark.parametrize("args, message", [
    (["--speed", "nan"], "--speed: expected a finite number > 0, got nan"),
    (["--speed", "inf"], "--speed: expected a finite number > 0, got inf"),
    (["--speed", "0"], "--speed: expected a finite number > 0, got 0"),
    (["--trail", "nan"], "--trail: expected a finite number >= 0, got nan"),
    (["--trail", "inf"], "--trail: expected a finite number >= 0, got inf"),
    (["--trail", "-1"], "--trail: expected a finite number >= 0, got -1"),
    (["--start", "nan"], "--start: expected a finite number >= 0, got nan"),
    (["--start", "inf"], "--start: expected a finite number >= 0, got inf"),
    (["--start", "-5"], "--start: expected a finite number >= 0, got -5"),
    (["--start", "1e9"], "--start: 1e+09 s is past the end of the run (0.1 s)"),
    (["--start", "0.1001"], "--start: 0.1001 s is past the end of the run (0.1 s)"),
    (["--web", "--speed", "nan"], "--speed: expected a finite number > 0, got nan"),
])
def test_a_bad_number_for_a_replay_is_one_line_exit_2(run_folder, tmp_path, args, message):
    out = view(run_folder, "--frames", "3", *args, cwd=tmp_path)
    assert (out.returncode, out.stderr) == (2, f"fptfc-mj: error: {message}\n")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, message", [
    (["--trail", "nan"], "--trail: expected a finite number >= 0, got nan"),
    (["--speed=-inf"], "--speed: expected a finite number > 0, got -inf"),
    (["--horizon", "nan"], "--horizon: expected a finite number > 0, got nan"),
    (["--horizon", "inf"], "--horizon: expected a finite number > 0, got inf"),
])
def test_a_bad_number_for_a_live_view_is_one_line_exit_2(tmp_path, args, message):
    out = view("paper", "--frames", "3", *args, cwd=tmp_path)
    assert (out.returncode, out.stderr) == (2, f"fptfc-mj: error: {message}\n")
    assert list(tmp_path.iterdir()) == []


def test_start_at_the_end_of_the_run_is_accepted(run_folder, tmp_path):
    """The run's last moment passes the option checks: the next refusal is the display's."""
    pytest.importorskip("glfw")
    out = view(run_folder, "--frames", "3", "--start", "0.1", cwd=tmp_path)
    assert out.returncode == 2 and out.stderr.startswith("fptfc-mj: error: no display: ")



@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes")
@pytest.mark.parametrize("name", ["trajectory.npz", "model.xml"])
def test_a_run_folders_file_that_is_a_pipe_is_one_line_exit_2(run_folder, tmp_path, name):
    """A run folder whose trajectory.npz is a named pipe: its SHA-256 was read before the
    file was checked, and the command waited on the pipe for good; a model.xml that is one
    was "missing". Both are "not a regular file", exit 2, at once."""
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(run_folder, folder)
    (folder / name).unlink()
    os.mkfifo(folder / name)
    try:
        out = view(folder, "--web", cwd=tmp_path, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"view waited on the pipe {name}")
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert out.stderr.startswith(f"fptfc-mj: error: {folder}/{name}: not a regular file"), \
        out.stderr


def test_an_empty_target_is_named_not_taken_for_the_working_folder(run_folder, tmp_path):
    """``fptfc-mj view ''`` (an unset shell variable, quoted) was the working folder: "./
    manifest.json: missing (not a run folder?)", or, standing in a run folder, its replay.
    It is refused as empty."""
    for cwd in (tmp_path, run_folder):
        out = view("", "--web", cwd=cwd)
        assert (out.returncode, out.stderr) == (2, (
            "fptfc-mj: error: SCENARIO|RUN_DIR: empty; give a scenario file, a shipped "
            "scenario's name (fptfc-mj scenarios lists them) or a run folder\n")), out.stderr
