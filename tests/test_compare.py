"""`fptfc-mj compare`: a short run of three controllers; Table 1 holds their metrics."""

from __future__ import annotations

import csv
import json

import pytest

from fptfc_mj import cli
from fptfc_mj.output import table
from tests.conftest import PAPER
from tests.short_run import SHORT


def test_short_compare_writes_table_from_each_runs_metrics(tmp_path):
    out = tmp_path / "cmp"
    args = ["compare", str(PAPER), "--controllers", "fptfc,linear,adrc", "--out", str(out),
            "--quiet"]
    for o in SHORT:
        args += ["--set", o]
    assert cli.main(args) == 0
    for name in ("table1.md", "table1.csv", "formations.png", "REPORT.md", "manifest.json"):
        assert (out / name).is_file(), name
    rows = list(csv.reader((out / "table1.csv").read_text().splitlines()))
    assert [r[0] for r in rows[1:]] == ["fptfc", "linear", "adrc"]
    assert len(rows[0]) == 1 + len(table.COLUMNS)
    for r in rows[1:]:
        m = json.loads((out / r[0] / "metrics.json").read_text())["overall"]
        for (header, key, _), cell in zip(table.COLUMNS, r[1:]):
            if m.get(key) is None:
                assert cell == "", (r[0], header)
            else:
                assert float(cell) == pytest.approx(m[key], rel=1e-15), (r[0], header)
        assert m["attack_gain"] is not None                 # attack-free reference ran
    md = (out / "table1.md").read_text()
    assert "| fptfc | linear | adrc |" in md
    report = (out / "REPORT.md").read_text()
    assert report.count("holds") + report.count("does not hold") >= 3


def test_unknown_controller_is_a_usage_error(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(PAPER), "--controllers", "fptfc,pid", "--out",
                     str(out)]) == 2
    assert "--controllers" in capsys.readouterr().err
    assert not out.exists()


def test_a_controller_given_twice_is_a_usage_error(tmp_path, capsys):
    # it ran twice, the second overwriting the first's folder, two identical columns
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(PAPER), "--controllers", "fptfc,linear,fptfc", "--out",
                     str(out)]) == 2
    assert capsys.readouterr().err == (
        "fptfc-mj: error: --controllers: 'fptfc' is given twice (each controller runs once: "
        "its folder and its column are named by it)\n")
    assert not out.exists()


@pytest.mark.parametrize("given", ["fptfc,,linear", "fptfc,linear,", ",fptfc", "fptfc, ,adrc"])
def test_an_empty_controller_entry_is_a_usage_error(tmp_path, capsys, given):
    # it was dropped: a name left out between two commas ran a comparison of the others
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(PAPER), "--controllers", given, "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"fptfc-mj: error: --controllers: {given!r} has an empty entry; give each "
        "controller's name once, separated by commas\n")
    assert not out.exists()


def test_a_rerun_that_diverges_keeps_the_complete_comparison_and_says_what_ran(
        tmp_path, capsys, restore_signals):
    """A comparison has no metrics.json of its own: a rerun that diverged replaced a
    complete one (its manifest said so); and the diverged controller's column read as any
    other, the one never run unmentioned."""
    out = tmp_path / "cmp"
    cmd = ["compare", str(PAPER), "--horizon", "0.05", "--controllers", "fptfc,ppc_hgo,linear",
           "--quiet", "--out", str(out)]
    assert cli.main(cmd) == 0
    good = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert cli.main(cmd + ["--set", "controller.hgo_epsilon=1e-6"]) == 1   # ppc_hgo diverges
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == good
    partial = tmp_path / "cmp.incomplete"
    m = json.loads((partial / "manifest.json").read_text())
    assert (m["complete"], m["ran"], m["not_run"]) == (False, ["fptfc", "ppc_hgo"], ["linear"])
    names = [r["controller"] for r in csv.DictReader((partial / "table1.csv").open())]
    assert names == ["fptfc", "ppc_hgo (incomplete)"]
    md = (partial / "table1.md").read_text()
    assert "| fptfc | ppc_hgo (incomplete) |" in md and "not run: linear" in md
    assert "**Incomplete:** ppc_hgo: diverged at t = " in (partial / "REPORT.md").read_text()
