"""`fptfc-mj run` end to end: a real subprocess, the five outputs, determinism."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

from fptfc_mj import paths
from fptfc_mj import trajectory as log
from fptfc_mj.studies import runner
from tests.conftest import PAPER, paper_with
from tests.terminal import Tty

SMALL_VIDEO = ["video.width=320", "video.height=180"]


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT))
    return subprocess.run([sys.executable, "-m", "fptfc_mj.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_run_smoke_writes_playable_mp4_and_outputs(tmp_path):
    out = tmp_path / "run"
    proc = _cli("run", str(PAPER), "--horizon", "0.5", "--out", str(out), "--quiet",
                "--no-figures", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    names = {p.name for p in out.iterdir()}
    assert {"manifest.json", "metrics.json", "model.xml", "paper.mp4", "trajectory.npz"} <= names
    frames = iio.imread(out / "paper.mp4", plugin="pyav" if _has_pyav() else None)
    assert frames.shape == (15, 720, 1280, 3)          # 0.5 s at 30 fps
    assert all(f.std() > 5 for f in frames)             # not blank
    a = log.load(out / "trajectory.npz")
    assert a["pos"].shape == (500, 9, 2) and a["leader"].shape == (500, 3, 2)
    assert np.isnan(a["pos_hat"][:, a["roles"] == 0]).all()
    assert np.isfinite(a["pos_hat"][:, a["roles"] == 1]).all()
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is True and set(m["followers"]) == {f"follower_{i}" for i in range(3, 10)}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["scenario"]["name"] == "paper" and manifest["seed"] == 0
    assert manifest["model_sha256"] == manifest["files_sha256"]["model.xml"]
    model = mujoco.MjModel.from_xml_path(str(out / "model.xml"))
    assert model.nu == 9 * 6
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def _has_pyav() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def test_same_scenario_same_seed_bit_identical(tmp_path):
    sc = paper_with("horizon=0.3", *SMALL_VIDEO)
    runs = [runner.run(sc, tmp_path / f"r{i}", progress=False, figures=False)
            for i in range(2)]
    for name in ("trajectory.npz", "model.xml", "paper.mp4", "manifest.json"):
        assert (runs[0].folder / name).read_bytes() == (runs[1].folder / name).read_bytes(), name
    m0, m1 = (json.loads((r.folder / "metrics.json").read_text()) for r in runs)
    m0.pop("timing"), m1.pop("timing")             # wall-clock measurements only
    assert m0 == m1


def test_bad_override_is_one_line_exit_2_and_writes_nothing(tmp_path):
    out = tmp_path / "never"
    proc = _cli("run", str(PAPER), "--set", "controller.gamma=fast", "--out", str(out),
                cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "controller.gamma" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_paper_scenario_full_horizon(tmp_path):
    out = tmp_path / "paper"
    proc = _cli("run", str(PAPER), "--out", str(out), "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    # decoded whole: the container's frame count may be unknown to imageio (improps: inf)
    import imageio_ffmpeg

    assert imageio_ffmpeg.count_frames_and_secs(str(out / "paper.mp4"))[0] == 600


# ------------------------------------------------------------ the Python API as a user runs it

def _first_python_block(text: str, after: str = "") -> str:
    start = text.index(after) if after else 0
    begin = text.index("```python\n", start) + len("```python\n")
    return text[begin:text.index("```", begin)]


API_BLOCKS = {
    "README": lambda: _first_python_block((paths.ROOT / "README.md").read_text(),
                                          "## Python API and plug-ins"),
    "docs/api.md": lambda: _first_python_block((paths.ROOT / "docs" / "api.md").read_text()),
}


@pytest.mark.parametrize(("doc", "how"), [
    ("README", "file"), ("README", "stdin"), ("docs/api.md", "file"),
    # stdin is the same path for either block; the README's covers it in the default run
    pytest.param("docs/api.md", "stdin", marks=pytest.mark.slow)])
def test_the_documented_api_block_runs_as_a_script(doc, how, tmp_path):
    """The block as a user saves it (no ``if __name__ == "__main__":`` guard) returns, from a
    file and from stdin, having written its run folder with the MP4 and the figures (drawn
    by a child process beside the render: nothing re-imports the script)."""
    block = API_BLOCKS[doc]()
    assert "run_scenario" in block and "__main__" not in block
    (tmp_path / "scenarios").symlink_to(paths.SCENARIOS)
    script = tmp_path / "mine.py"
    script.write_text(block)
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT))
    cmd = [sys.executable, str(script)] if how == "file" else [sys.executable, "-"]
    with open(script) as stdin:
        proc = subprocess.run(cmd, cwd=tmp_path, env=env, stdin=stdin if how == "stdin" else
                              subprocess.DEVNULL, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "renders" / "mine"
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is True
    assert (out / "paper.mp4").is_file() and (out / "figures" / "INDEX.md").is_file()
    assert len(list((out / "figures").glob("fig*.png"))) == 16


def _modules_after(argv: list[str], cwd: Path, env: dict | None = None
                   ) -> tuple[int, set[str]]:
    """(exit code, every module imported) of the CLI run in a fresh process with ``argv``
    (in ``env``, by default this process's environment)."""
    code = ("import json, sys\nfrom fptfc_mj import cli\nrc = cli.main(sys.argv[1:])\n"
            "print(json.dumps([rc, sorted(sys.modules)]))")
    env = dict(os.environ if env is None else env, PYTHONPATH=str(paths.ROOT))
    proc = subprocess.run([sys.executable, "-c", code, *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)
    rc, modules = json.loads(proc.stdout.strip().splitlines()[-1])
    return rc, set(modules)


def _has(modules: set[str], package: str) -> bool:
    return any(m == package or m.startswith(package + ".") for m in modules)


def test_commands_import_only_what_they_use(tmp_path):
    """The smallest run loads no plotting, no k-d trees, no optimiser and no video stack,
    and, stepping on the numpy path (``compiled="auto"``), neither numba nor scipy;
    ``check`` not even the simulator's scene composer."""
    env = {k: v for k, v in os.environ.items() if k != "FPTFC_MJ_JIT"}
    rc, mods = _modules_after(["run", str(PAPER), "--horizon", "0.01", "--no-video",
                               "--no-figures", "--no-report", "--quiet", "--out",
                               str(tmp_path / "r")], tmp_path, env)
    assert rc == 0
    for package in ("matplotlib", "scipy", "optuna", "fptfc_mj.output.video",
                    "imageio", "imageio_ffmpeg", "fptfc_mj.output.figures.common", "numba",
                    "llvmlite"):
        assert not _has(mods, package), package
    rc, mods = _modules_after(["check", str(PAPER)], tmp_path, env)
    assert rc == 0
    for package in ("matplotlib", "scipy", "optuna", "fptfc_mj.output.video",
                    "dm_control", "fptfc_mj.sim", "numba", "llvmlite"):
        assert not _has(mods, package), package


def test_metrics_time_every_phase_of_the_run_folder(tmp_path):
    sc = paper_with("horizon=0.1", *SMALL_VIDEO, "attacks[0].start=0.02")
    outcome = runner.run(sc, tmp_path / "r", progress=False)
    phases = json.loads((outcome.folder / "metrics.json").read_text())["timing"]["phases"]
    assert set(runner.PHASES) <= set(phases) and all(v >= 0 for v in phases.values())
    assert outcome.metrics["timing"]["phases"] == phases


def test_a_horizon_without_a_control_step_is_one_line_exit_2(tmp_path):
    proc = _cli("run", str(PAPER), "--horizon", "1e-10", "--out", str(tmp_path / "r"),
                cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "fptfc-mj: error: horizon: 1e-10 s holds no control step of 0.001 s: nothing to "
        "simulate (give at least 0.001)"]
    assert list(tmp_path.iterdir()) == []


PHASE_LINES = ("loading the simulator and the scenario", "preparing the simulation",
               "writing trajectory.npz and model.xml", "computing the metrics",
               "drawing Figures 1-16", "rendering the MP4",
               "writing REPORT.md, manifest.json and metrics.json")


def test_every_phase_shows_a_status_line_on_a_terminal_and_nothing_off_it(tmp_path):
    argv = ["run", str(PAPER), "--horizon", "0.1", *(f"--set={s}" for s in SMALL_VIDEO)]
    tty = Tty(*argv, "--out", str(tmp_path / "tty"), cwd=tmp_path)
    rc, err = tty.finish()
    assert rc == 0, err
    for line in PHASE_LINES:
        assert f"fptfc-mj: {line}" in err, (line, err)
    piped = _cli(*argv, "--out", str(tmp_path / "pipe"), cwd=tmp_path)
    assert piped.returncode == 0, piped.stderr
    assert not any(line in piped.stderr for line in PHASE_LINES), piped.stderr
    assert "%|" not in piped.stderr                      # no bars either


def test_run_warns_on_the_actuation_budget_before_simulating_and_says_na_without_a_unit(
        tmp_path):
    """``run`` prints the warnings ``check`` prints (the preconditions and the actuation
    budget) before it simulates; a horizon that ends before T_phi has no error after T_phi,
    said as "n/a (why)" with no unit behind it."""
    out = _cli("run", "scenarios/paper_omni3.yaml", "--horizon", "0.05", "--no-video",
               "--no-figures", "--no-report", "--quiet", "--out", str(tmp_path / "r"),
               cwd=Path(__file__).resolve().parent.parent)
    assert out.returncode == 0, out.stderr
    budget = [x for x in out.stderr.splitlines()
              if x.startswith("fptfc-mj: warning: actuation budget:")]
    assert budget and all("x the" in x for x in budget), out.stderr
    summary = out.stdout.strip().splitlines()[-1]
    assert "true n/a (after T_phi: horizon 0.05 s ends at or before T_phi" in summary, summary
    assert ") m," not in summary and "estimated n/a;" in summary, summary
