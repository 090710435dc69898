"""The scenario file's JSON Schema: generated from the schema dataclasses, committed as
docs/scenario.schema.json, named on the first line of every shipped scenario, and every
shipped scenario valid against it; against the parser, a few files it must refuse."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fptfc_mj import paths
from fptfc_mj.scenario import json_schema, yamlio
from fptfc_mj.scenario.load import load

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted(paths.SCENARIOS.glob("*.yaml"))
"""The shipped scenarios (scenarios/sweeps and scenarios/tune hold study files, which
name a scenario as their base)."""


@pytest.fixture(scope="module")
def validator():
    doc = json.loads((ROOT / json_schema.SCHEMA_PATH).read_text())
    jsonschema.Draft202012Validator.check_schema(doc)
    return jsonschema.Draft202012Validator(doc)


def test_committed_schema_is_the_generated_one():
    out = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "schema", "--json"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout == (ROOT / json_schema.SCHEMA_PATH).read_text(), (
        "docs/scenario.schema.json is stale: fptfc-mj schema --json > "
        "docs/scenario.schema.json")


def test_there_are_shipped_scenarios():
    assert {p.name for p in SCENARIOS} >= {"paper.yaml", "swarm_100.yaml"}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_every_shipped_scenario_names_the_schema_and_is_valid(path, validator):
    first = path.read_text().splitlines()[0]
    target = first.removeprefix(json_schema.MODELINE)
    assert first.startswith(json_schema.MODELINE), first
    assert (path.parent / target).resolve() == (ROOT / json_schema.SCHEMA_PATH).resolve()
    data = yamlio.read_yaml(path.read_text(), str(path))
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
              for e in validator.iter_errors(data)]
    assert errors == []
    load(path)                                      # and the parser agrees


@pytest.mark.parametrize("change, where", [
    (lambda d: d.update(horizon=-1.0), "horizon"),
    (lambda d: d.update(horizonn=1.0), ""),                          # unknown key
    (lambda d: d["robots"].update(radius="big"), "robots/radius"),
    (lambda d: d["controller"].update(chi=[1.0]), "controller/chi"),
    (lambda d: d["attacks"][0].update(target="motor"), "attacks/0/target"),
    (lambda d: d.pop("observer"), ""),                               # required section
    (lambda d: d["robots"].pop("initial_position"), "robots"),       # required without swarm
    (lambda d: d["performance"].update(form="linear"), "performance/form"),
])
def test_the_schema_refuses_what_the_parser_refuses(change, where, validator):
    from fptfc_mj.errors import ScenarioError
    from fptfc_mj.scenario import from_dict

    data = yamlio.read_yaml((paths.SCENARIOS / "paper.yaml").read_text(), "paper.yaml")
    change(data)
    errors = list(validator.iter_errors(data))
    assert errors, "the schema accepted it"
    assert any("/".join(map(str, e.absolute_path)) == where for e in errors), [
        ("/".join(map(str, e.absolute_path)), e.message) for e in errors]
    with pytest.raises(ScenarioError):
        from_dict(data)


def test_a_swarm_file_needs_no_generated_keys_and_refuses_them(validator):
    data = yamlio.read_yaml((paths.SCENARIOS / "swarm_100.yaml").read_text(), "swarm")
    assert list(validator.iter_errors(data)) == []
    data["robots"]["initial_position"] = [[0.0, 0.0], [1.0, 0.0]]
    assert list(validator.iter_errors(data)), "a generated key was accepted under swarm"


def test_numbers_as_pyyaml_reads_them_are_accepted(validator):
    data = yamlio.read_yaml((paths.SCENARIOS / "paper.yaml").read_text(), "paper.yaml")
    data["physics"]["servo_gain"] = "1.0e5"           # PyYAML 1.1: a string; the parser: 1e5
    assert list(validator.iter_errors(data)) == []
    data["physics"]["servo_gain"] = "fast"
    assert list(validator.iter_errors(data))
