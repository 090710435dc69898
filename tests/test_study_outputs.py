"""Sweep and tune files and outputs: ``base:`` names a shipped scenario as ``run`` does, an
output that cannot be written is named in the exit-4 line with what the study keeps, and a
temporary file never outlives a failed write."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from fptfc_mj import paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.output import files
from fptfc_mj.studies.sweep import spec as sweep_spec
from fptfc_mj.studies.tune import spec as tune_spec

ROOT = Path(__file__).resolve().parents[1]

SWEEP = "name: s\nbase: {base}\nset: [horizon=0.05]\ngrid:\n  performance.T_phi: [0.5, 1.0]\n"
TUNE = ("name: t\nbase: {base}\nset: [horizon=0.05]\ntrials: 2\nspace:\n"
        "  observer.y1: {{range: [5.0, 100.0], log: true}}\n"
        "objective: {{minimize: overall.peak_control}}\n")


@pytest.mark.parametrize("text, load", [(SWEEP, sweep_spec.load), (TUNE, tune_spec.load)])
def test_base_names_a_shipped_scenario_as_run_does(tmp_path, text, load):
    study = tmp_path / "study.yaml"
    study.write_text(text.format(base="paper"))
    assert load(study).base_path == paths.scenario_file("paper")
    (tmp_path / "paper").write_text(paths.scenario_file("paper").read_text())  # beside it: first
    assert load(study).base_path == (tmp_path / "paper").resolve()
    study.write_text(text.format(base="no_such_scenario"))
    with pytest.raises(ScenarioError, match="^base: no scenario file 'no_such_scenario'.*"
                       "shipped: .*paper"):
        load(study)


def test_a_failed_write_names_the_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out.bin"

    def fails(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError(27, "File too large")

    with pytest.raises(OSError) as err:
        files.write_via(target, fails)
    assert err.value.filename == str(target)
    assert list(tmp_path.iterdir()) == []

    def links(tmp: Path) -> None:
        tmp.symlink_to(tmp_path / "nowhere")
        raise ValueError("a writer's own error")

    with pytest.raises(ValueError):
        files.write_via(target, links)
    assert list(tmp_path.iterdir()) == []


def _limited():
    resource.setrlimit(resource.RLIMIT_FSIZE, (40 * 1024, 40 * 1024))


def test_a_sweep_output_too_large_is_named_in_one_exit_4_line(tmp_path):
    (tmp_path / "s.yaml").write_text(SWEEP.format(base="paper"))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "sweep", "s.yaml", "--out",
                           "out"], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300, preexec_fn=_limited)
    assert done.returncode == 4, done.stderr
    (line,) = done.stderr.strip().splitlines()[-1:]
    assert " writing " + str(tmp_path / "out") in line
    assert "rerun the same command" in line and "previous run" not in line
    again = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "sweep", "s.yaml", "--out",
                            "out"], cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0 and "2 skipped (already recorded)" in again.stdout


def test_a_tune_says_nothing_but_its_own_lines(tmp_path):
    (tmp_path / "t.yaml").write_text(TUNE.format(base="paper"))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "tune", "t.yaml", "--out",
                           "out"], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert "Warning" not in done.stderr and "warn" not in done.stderr, done.stderr
