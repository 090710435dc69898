"""The examples run as a user runs them, and a pip-installed plug-in becomes a
``controller.kind`` for the CLI."""

from __future__ import annotations

import csv
import os
import runpy
import shutil
import subprocess
import sys

import numpy as np
import pytest

from fptfc_mj.paths import ROOT

EXAMPLES = ROOT / "examples"


def _example(name: str, *argv: str):
    module = runpy.run_path(str(EXAMPLES / name), run_name="example")
    return module, module["main"](list(argv))


def test_custom_controller_is_registered_and_compared_with_fptfc():
    import fptfc_mj
    from fptfc_mj import registry

    module, rows = _example("custom_controller.py", "--horizon", "2.5")
    assert "pd_luenberger" in registry.controllers.names()
    assert set(rows) == {"fptfc", "pd_luenberger"}
    for o in rows.values():
        assert np.isfinite(o["max_pos_error_after_T_phi"])
    assert rows["fptfc"]["peak_control"] != rows["pd_luenberger"]["peak_control"]
    # the registered factory is what a scenario's controller.kind reaches
    sc = fptfc_mj.load_scenario(ROOT / "scenarios" / "paper.yaml",
                                ["horizon=0.01", "controller.kind=pd_luenberger"])
    sim = fptfc_mj.Simulation(sc)
    assert isinstance(sim.controller, module["PDLuenberger"])


def test_reactive_attack_logs_what_it_injected_within_its_bound():
    module, out = _example("reactive_attack.py", "--horizon", "5.3")
    import fptfc_mj

    sc = fptfc_mj.load_scenario(ROOT / "scenarios" / "paper.yaml", ["horizon=5.3"])
    bound = sc.attacks[0].amplitude
    assert out["reactive"]["peak_omega"] == pytest.approx(bound, abs=0)
    assert out["sinusoid"]["peak_omega"] <= bound + 1e-12
    assert out["reactive"]["max_error"] != out["sinusoid"]["max_error"] or \
        out["reactive"]["rms_error"] != out["sinusoid"]["rms_error"]


def test_reactive_attack_takes_the_bound_its_docstring_names():
    """``python examples/reactive_attack.py [--horizon S] [--bound A]``: both attacks keep
    to the bound given (the flag was named but not accepted: exit 2)."""
    _, out = _example("reactive_attack.py", "--horizon", "5.3", "--bound", "0.2")
    assert out["reactive"]["peak_omega"] == pytest.approx(0.2, abs=0)
    assert 0 < out["sinusoid"]["peak_omega"] <= 0.2 + 1e-12
    with pytest.raises(SystemExit) as exc:
        _example("reactive_attack.py", "--bound", "-1")
    assert exc.value.code == 2


def test_unknown_controller_kind_is_one_line_listing_the_registered_ones():
    import fptfc_mj
    from fptfc_mj.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"^controller.kind: unknown controller 'nope'; "
                       r"registered controllers are: fptfc, fptfc_cancel, "):
        fptfc_mj.load_scenario(ROOT / "scenarios" / "paper.yaml", ["controller.kind=nope"])


@pytest.fixture
def installed_plugin(tmp_path_factory):
    """examples/plugin pip-installed (from a copy: a build writes beside its sources)."""
    source = tmp_path_factory.mktemp("plugin") / "plugin"
    shutil.copytree(EXAMPLES / "plugin", source)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["install", "--no-deps", str(source)], check=True, timeout=300)
    try:
        yield "damped_pd"
    finally:
        subprocess.run(pip + ["uninstall", "-y", "fptfc-mj-damped-pd"], timeout=300)


def test_installed_plugin_is_a_kind_for_compare(installed_plugin, tmp_path):
    out = tmp_path / "cmp"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "compare",
                        str(ROOT / "scenarios" / "paper.yaml"), "--controllers",
                        f"fptfc,{installed_plugin}", "--horizon", "3", "--out", str(out),
                        "--quiet"], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader((out / "table1.csv").open()))
    kinds = [r[next(iter(r))] for r in rows]
    assert any(installed_plugin in k for k in kinds) and any("fptfc" in k for k in kinds)
    assert (out / installed_plugin / "trajectory.npz").is_file()
    bad = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "compare",
                          str(ROOT / "scenarios" / "paper.yaml"), "--controllers",
                          "fptfc,nope", "--horizon", "1", "--out", str(tmp_path / "x")],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert installed_plugin in bad.stderr.strip().splitlines()[-1]
