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
