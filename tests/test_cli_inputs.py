"""Bad command lines found by the adversarial pass over the CLI, each one line and exit 2
with nothing written: argparse's errors, --set text that is not UTF-8, horizons without a
control step in check and compare, an empty --controllers, --out through a broken link or
as a link itself, an --out name that is not UTF-8 (accepted, as the file system takes it)."""

from __future__ import annotations

import os

import pytest

from fptfc_mj import cli
from fptfc_mj.output import files


def _one_line(capsys) -> str:
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    return lines[0]


def _main(args) -> int:
    try:
        return cli.main(args)
    except SystemExit as exc:       # argparse ends the process itself
        return exc.code


@pytest.mark.parametrize("args, says", [
    (["run", "paper", "--horizon", "abc"], "argument --horizon: invalid float value"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    ([], "the following arguments are required: COMMAND"),
    (["validate", "--horizon", "1"], "the following arguments are required: scenario"),
    (["run", "paper", "--set", "name=caf\udce9"], "--set: 'name=caf\\udce9' is not UTF-8 text"),
    (["check", "paper", "--horizon", "1e-10"], "horizon: 1e-10 s holds no control step"),
    (["compare", "paper", "--horizon", "1e-10", "--out", "OUT"], "holds no control step"),
    (["compare", "paper", "--controllers", "", "--out", "OUT"], "no controller given"),
    (["compare", "paper", "--controllers", " , ", "--out", "OUT"], "no controller given"),
    (["run", "", "--out", "OUT"], "an empty name; no scenario file ''"),
    (["check", ""], "an empty name; no scenario file ''"),
    (["sweep", "", "--out", "OUT"], "an empty name; no sweep file ''"),
])
def test_bad_command_lines_are_one_line_exit_2(tmp_path, capsys, monkeypatch, args, says):
    monkeypatch.chdir(tmp_path)
    assert _main([str(tmp_path / "out") if a == "OUT" else a for a in args]) == 2
    assert says in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_out_through_a_broken_link_or_as_a_link_is_refused(tmp_path, capsys):
    (tmp_path / "broken").symlink_to(tmp_path / "nowhere")
    assert _main(["run", "paper", "--horizon", "0.01", "--no-video",
                  "--out", str(tmp_path / "broken" / "x")]) == 2
    assert "is a broken link" in _one_line(capsys)
    assert not (tmp_path / "nowhere").exists()
    (tmp_path / "folder").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "folder")
    assert _main(["run", "paper", "--horizon", "0.01", "--no-video",
                  "--out", str(tmp_path / "link")]) == 2
    assert "is a symbolic link" in _one_line(capsys)
    assert list((tmp_path / "folder").iterdir()) == []


def test_an_out_name_that_is_not_utf8_is_checked_as_bytes(tmp_path):
    name = os.fsdecode(b"caf\xe9")
    assert files.check_destination(tmp_path / name) == tmp_path / name
    with pytest.raises(files.OutputError, match="bytes; the limit is"):
        files.check_destination(tmp_path / (name * 60))


@pytest.mark.parametrize("parts,why", [
    (["d" * 200] * 25, "as an absolute path; the limit is 3800"),
    (["a", "d" * 300, "b"], "the folder name 'dddd"),
], ids=["path-too-long", "folder-name-too-long"])
def test_an_out_path_the_file_system_cannot_hold_is_refused_before_running(tmp_path, capsys,
                                                                        parts, why):
    """Refused before anything runs (exit 2, one line), and no folder of it is made."""
    out = os.path.join(str(tmp_path), *parts)
    assert _main(["run", "paper", "--horizon", "0.01", "--no-video", "--no-figures",
                  "--no-report", "--out", out]) == 2
    assert why in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [
    ["check", "paper"], ["run", "paper", "--no-video"], ["compare", "paper"],
    ["validate", "paper"], ["sweep", "scenarios/sweeps/tphi.yaml"],
], ids=lambda c: c[0])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_a_horizon_option_that_is_not_finite_is_named_as_the_option(tmp_path, capsys,
                                                                   monkeypatch, command,
                                                                   value):
    from fptfc_mj.paths import ROOT

    monkeypatch.chdir(tmp_path)
    command = [str(ROOT / c) if c.endswith(".yaml") else c for c in command]
    out = [] if command[0] == "check" else ["--out", str(tmp_path / "o")]
    assert _main([*command, f"--horizon={value}", *out]) == 2
    assert _one_line(capsys) == f"fptfc-mj: error: --horizon: expected a finite number > 0, " \
                                f"got {float(value):g}"
    assert list(tmp_path.iterdir()) == []


def test_a_folder_given_as_the_scenario_is_named_a_folder(tmp_path, capsys, monkeypatch):
    """A folder without a suffix is said to be one (not "no shipped scenario of that
    name"); a folder named like a shipped scenario does not hide that scenario."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    for arg in ("adir", "adir/"):
        assert _main(["check", arg]) == 2
        assert _one_line(capsys) == "fptfc-mj: error: 'adir' is a directory, not a scenario file"
    (tmp_path / "paper").mkdir()
    assert _main(["check", "paper", "--horizon", "0.01"]) == 0


def test_shipped_scenarios_are_described_by_their_own_first_comment_line(capsys):
    """Each shipped scenario opens with the YAML language server's schema directive: the
    listing skips it and describes the scenario by its first comment line for the reader."""
    from fptfc_mj import paths
    from fptfc_mj.commands import scenarios

    shipped = paths.builtin_scenarios()
    assert shipped
    for name, path in shipped.items():
        said = scenarios.describe(path)
        lines = path.read_text(encoding="utf-8").splitlines()
        own = next(line[1:].strip() for line in lines if "$schema" not in line)
        assert "yaml-language-server" not in said and "$schema" not in said, name
        assert said.split()[:3] == own.split()[:3], (name, said)
    assert _main(["scenarios"]) == 0
    listed = dict(line.split(None, 1) for line in capsys.readouterr().out.splitlines())
    assert listed["paper"] == ("The paper's Sec. 5 example: nine planar robots, FDI on the "
                               "actuator channel.")


def test_editor_directives_are_no_part_of_a_description(tmp_path):
    from fptfc_mj.commands import scenarios

    path = tmp_path / "mine.yaml"
    path.write_text("# yaml-language-server: $schema=x.json\n# -*- mode: yaml -*-\n"
                    "# My swarm: a test. Second sentence.\n\nname: mine\n", encoding="utf-8")
    assert scenarios.describe(path) == "My swarm: a test."
    path.write_text("# yaml-language-server: $schema=x.json\n\nname: mine\n", encoding="utf-8")
    assert scenarios.describe(path) == "mine"
