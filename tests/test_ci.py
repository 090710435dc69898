"""The CI smoke workflow in the repository is the one that is tested: its smoke step's
command runs here, and docs/ci.md shows that same step."""

from __future__ import annotations

import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from fptfc_mj import cli

ROOT = Path(__file__).resolve().parent.parent
WORKFLOW = ROOT / ".github" / "workflows" / "smoke.yml"


def smoke_step() -> dict:
    jobs = yaml.safe_load(WORKFLOW.read_text())["jobs"]
    steps = [s for job in jobs.values() for s in job["steps"] if s.get("name") == "smoke"]
    assert len(steps) == 1
    return steps[0]


def test_the_workflow_smoke_command_passes(tmp_path, monkeypatch, restore_signals, capsys):
    argv = shlex.split(smoke_step()["run"])
    assert argv[0] == ".venv/bin/fptfc-mj"
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    rc = cli.main(argv[1:])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert out.count("expect pass") == 3 and "expect FAIL" not in out
    suite = ET.parse(tmp_path / "renders" / "smoke-junit.xml").getroot().find("testsuite")
    assert suite.get("tests") == "3" and suite.get("failures") == "0"
    assert (tmp_path / "renders" / "smoke" / "metrics.json").is_file()


def test_the_smoke_expectations_can_fail(tmp_path, monkeypatch, restore_signals, capsys):
    """The same command with the horizon cut to T_phi: the convergence expectation has no
    settled run to judge and fails, so the smoke test is one that can fail."""
    argv = shlex.split(smoke_step()["run"])[1:]
    argv[argv.index("--horizon") + 1] = "0.5"
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 3
    assert "expect FAIL: paper: overall.convergence_time_estimated <= 2" in \
        capsys.readouterr().out


def test_docs_ci_shows_the_workflow_step():
    doc = (ROOT / "docs" / "ci.md").read_text()
    text = WORKFLOW.read_text()
    block = text[text.index("      - name: smoke"):text.index("      - name: report")].rstrip()
    assert block in doc


def test_ci_script_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    command = ("python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' -c "
               "fptfc_mj/lock.txt && .venv/bin/python -m pytest")
    assert command in readme
    assert (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1] == command
