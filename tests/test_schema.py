"""Strict scenario schema: the whole schema walked, YAML-level errors, --set, limits, docs."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from fptfc_mj import cli, paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.paths import ROOT
from fptfc_mj.scenario import from_dict, load, reference, to_dict
from fptfc_mj.scenario.load import (
    BYTES_PER_ROBOT_SAMPLE,
    MAX_DEPTH,
    MAX_NODES,
    MAX_ROBOT_SAMPLES,
)
from fptfc_mj.trajectory import ROBOT_ARRAYS, TrajectoryLog
from tests.conftest import PAPER
from tests.scenario_walk import (
    SCHEMA_ROOT,
    dataclasses_of,
    get,
    path_of,
    present,
    walk,
    wrong_value,
)


@pytest.fixture(scope="module")
def full(every_key):
    return every_key


def cli_error(tmp_path, data=None, *, text=None, argv=(), capsys):
    """Run ``fptfc-mj check`` in-process on ``data`` (or raw YAML ``text``); (rc, stderr)."""
    f = tmp_path / "s.yaml"
    f.write_text(text if text is not None else yaml.safe_dump(data, sort_keys=False))
    rc = cli.main(["check", str(f), *argv])
    return rc, capsys.readouterr().err


def _mutations(full):
    leaves = list(walk(SCHEMA_ROOT, full))
    for leaf in leaves:
        if leaf.tokens and present(full, leaf.tokens):
            yield "wrong type", leaf, path_of(leaf.tokens)
        if leaf.is_field and leaf.required:
            yield "deleted", leaf, path_of(leaf.tokens)
    for leaf in [None] + [lf for lf in leaves if lf.is_field and dataclasses.is_dataclass(lf.tp)]:
        yield "unknown sibling", leaf, None



def test_walk_covers_every_field_of_every_dataclass(full):
    # the swarm section generates robots and graph.edges, so it has its own scenario
    swarm = to_dict(load(paths.SCENARIOS / "swarm_100.yaml"))
    seen = {leaf.owner for data in (full, swarm) for leaf in walk(SCHEMA_ROOT, data)
            if leaf.owner}
    every = {(cls, f.name) for cls in dataclasses_of(SCHEMA_ROOT) for f in dataclasses.fields(cls)}
    assert every - seen == set()


def test_every_key_mutated_gives_exit_2_and_one_line_naming_it(full, tmp_path, capsys):
    checked = 0
    for kind, leaf, expected in _mutations(full):
        data = copy.deepcopy(full)
        if kind == "wrong type":
            parent, key = get(data, leaf.tokens[:-1]), leaf.tokens[-1]
            parent[key] = wrong_value(leaf.tp)
        elif kind == "deleted":
            del get(data, leaf.tokens[:-1])[leaf.tokens[-1]]
        else:
            tokens = () if leaf is None else leaf.tokens
            get(data, tokens)["zz_unknown"] = 1
            expected = path_of(tokens + ("zz_unknown",))
        rc, err = cli_error(tmp_path, data, capsys=capsys)
        assert rc == 2, (kind, expected, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, (kind, expected, err)
        assert lines[0].startswith(f"fptfc-mj: error: {expected}: "), (kind, expected, err)
        assert "Traceback" not in err
        checked += 1
    assert checked >= 150  # 3 kinds over ~70 keys


def test_deleting_an_optional_key_takes_its_default(full):
    data = copy.deepcopy(full)
    del data["video"]
    del data["physics"]["integrator"]
    sc = from_dict(data)
    assert sc.video == SCHEMA_ROOT.__dataclass_fields__["video"].default
    assert sc.physics.integrator == "implicitfast"


@pytest.mark.parametrize("text,expected", [
    ("", "is empty"),
    ("# only a comment\n", "is empty"),
    ("- 1\n- 2\n", ".yaml' is not a scenario: a scenario is a mapping of keys "
                   "(docs/scenario.md), got a list"),
    ("just a string\n", "' is not a scenario: a scenario is a mapping of keys "
                        "(docs/scenario.md), got str"),
    ("<mujoco/>\n", "' is not a scenario: a scenario is a mapping of keys "
                    "(docs/scenario.md), got str '<mujoco/>'"),
    ("name: a\nname: b\n", "name: duplicate key (lines 1 and 2)"),
    ("robots:\n  mass: 1\n  mass: 2\n", "robots.mass: duplicate key (lines 2 and 3)"),
    ("1: x\n", "[1]: keys are names, got int 1"),
    ("[1, 2]: x\n", "not valid YAML"),
    ("a: [1, 2\n", "not valid YAML (line 2"),
    ("a: !!python/object/apply:os.system ['true']\n", "not valid YAML"),
    ("a: &x [*x]\n", "recursive"),
])
def test_yaml_level_errors(tmp_path, capsys, text, expected):
    rc, err = cli_error(tmp_path, text=text, capsys=capsys)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert expected in err


def test_billion_laughs_refused_before_it_is_built(tmp_path, capsys):
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, 9):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    rc, err = cli_error(tmp_path, text="\n".join(lines) + "\n", capsys=capsys)
    assert rc == 2 and f"more than {MAX_NODES} YAML nodes" in err


def test_deep_nesting_refused(tmp_path, capsys):
    text = "a: " + "[" * (MAX_DEPTH + 5) + "]" * (MAX_DEPTH + 5) + "\n"
    rc, err = cli_error(tmp_path, text=text, capsys=capsys)
    assert rc == 2 and "nested deeper" in err


def test_merge_keys_are_not_duplicates(full):
    text = yaml.safe_dump(full, sort_keys=False).replace(
        "physics:\n", "base: &b {timestep: 0.001}\nphysics:\n  <<: *b\n", 1)
    from fptfc_mj.scenario.load import read_yaml

    data = read_yaml(text, "merge")  # the merge key is no duplicate
    del data["base"]
    assert from_dict(data).physics.timestep == 0.001


def test_a_text_read_again_gives_fresh_equal_data(full):
    """read_yaml remembers what a text built: a second read is equal to a first parse by
    PyYAML itself, shares nothing with what the first read handed out (a caller that edits
    its data changes no later read), keeps an alias's two uses one object as PyYAML builds
    them, and a text that failed fails again."""
    from fptfc_mj.scenario.load import read_yaml

    text = yaml.safe_dump(full, sort_keys=False) + "extra: &x [1, 2]\nagain: *x\n"
    first = read_yaml(text, "again")
    first["physics"]["timestep"] = -1.0
    first["extra"].append(3)
    second = read_yaml(text, "again")
    assert second == yaml.safe_load(text)
    assert second["again"] is second["extra"]
    bad = "a: 1\na: 2\n"
    for _ in range(2):
        with pytest.raises(ScenarioError, match="duplicate"):
            read_yaml(bad, "twice")


def test_the_parser_reads_each_section_s_hints_once():
    import typing

    from fptfc_mj.scenario import schema
    from fptfc_mj.scenario.parse import type_hints

    for cls in (schema.Scenario, schema.Leader, schema.Physics):
        assert dict(type_hints(cls)) == typing.get_type_hints(cls)
        assert type_hints(cls) is type_hints(cls)


def test_path_problems(tmp_path, capsys):
    rc = cli.main(["check", str(tmp_path)])
    assert rc == 2 and "is a directory" in capsys.readouterr().err
    rc = cli.main(["check", str(tmp_path / "missing.yaml")])
    assert rc == 2 and "no scenario file" in capsys.readouterr().err
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"name: caf\xe9\n")
    rc = cli.main(["check", str(bad)])
    assert rc == 2 and "not UTF-8" in capsys.readouterr().err


@pytest.mark.parametrize("item,expected", [
    ("robots.initial_position[20][0]=1", "robots.initial_position[20]: no such list entry"),
    ("graph.adjacency[7]=[0]", "graph.adjacency[7]: no such list entry"),
    ("horizon[0]=1", "horizon[0]: not a list here"),
    # were "not a list here (got a mapping)": the override had made an empty mapping there
    ("video.nosuch[0]=1", "video.nosuch[0]: no list to index: the scenario has no "
                          "video.nosuch (set the whole of it: video.nosuch=[...])"),
    ("realism.collisions[0]=1", "realism.collisions[0]: no list to index"),
    ("horizon.x=1", "horizon.x: cannot set a key inside float"),
    ("horizon", "--set: expected key.path=value"),
    ("a..b=1", "--set: bad key path"),
    ("robots.leaders[-1]=1", "--set: bad key path"),
    ("horizon=[1, 2", "horizon: cannot read the value"),
    ("horizon={a: 1, a: 2}", "horizon.a: cannot read the value: duplicate key"),
    ("attacks=[[{a: 1, a: 2}]]", "attacks[0][0].a: cannot read the value: duplicate key"),
    ("horizon=.nan", "horizon: expected a finite number"),
    ("horizon=-1", "horizon: expected a value > 0"),
    ("physics.timestep=0", "physics.timestep: expected a value > 0"),
    ("physics.control_divisor=7", "physics.control_divisor: 7 does not divide"),
    ("horizon=0.0105", "horizon: 0.0105 s is not a whole number of physics steps"),
    ("horizon=1e9", "horizon: 1e+09 s at a timestep of 0.001 s is 1e+12 physics steps"),
    ("horizon=600", f"horizon: 600 s logs 600000 samples of 9 robots, about 2.05 GB; the "
                    f"limit is {MAX_ROBOT_SAMPLES:.0e} robot-samples"),
    ("horizon=" + "9" * 400, "horizon: expected a finite number, got an integer too large"),
    ("observer.y1=0", "observer.y1: expected a value > 0"),
    ("controller.gamma=-5", "controller.gamma: expected a value > 0"),
    ("controller.chi=[10, -1]", "controller.chi[1]: expected a value > 0"),
    ("network.alpha=[0, 1]", "network.alpha[0]: expected a value > 0"),
    ("leader.tracking_gains=[-1, 40]", "leader.tracking_gains[0]: expected a value > 0"),
    ("graph.adjacency[2][5]=-1", "graph.adjacency[2][5]: weights are >= 0"),
    ("graph.adjacency[2][2]=1", "graph.adjacency[2][2]: self-loops"),
    ("graph.adjacency[2]=[0, 1]", "graph.adjacency[2]: expected 7 entries, got 2"),
    ("graph.adjacency[0][1]=1", "graph.adjacency: no follower has an empty row"),
    ("graph.adjacency[6]=[0, 0, 0, 0, 0, 0, 0]", None),   # pinned too: still valid
    ("robots.leaders=[1, 12]", "robots.leaders[1]: robot 12 does not exist"),
    ("robots.leaders=[1, 1]", "robots.leaders: a robot is listed twice"),
    ("attacks[0].robots=[1]", "attacks[0].robots[0]: robot 1 is not a follower"),
    ("attacks[0].stop=1", "attacks[0].stop: must be after start"),
    ("name=../../x", "name: expected a string matching"),
    ("seed=-1", "seed: expected a value >= 0"),
    ("video.width=1.5", "video.width: expected an integer, got float 1.5"),
    ("physics.integrator=RK4", "physics.integrator: expected one of"),
    ("graph.normalize=1", "graph.normalize: expected true or false, got int 1"),
    # w t overflowed to inf from t = 1.8 s, sin(inf) NaN: check passed, the run diverged
    ("attacks[0].frequency=1.0e308", "attacks[0].frequency: the sinusoid is not finite at "
                                     "t = 5 s (value nan)"),
    ("attacks[0]={kind: ramp, robots: [4], amplitude: 1.0e308, start: 5.0, stop: 10.0}",
     "attacks[0].amplitude: the ramp is not finite at t = 6.798 s (value inf)"),
    ("attacks[0].amplitude=1.0e308", None),       # finite: a divergence the run reports
])
def test_set_and_range_errors(capsys, item, expected):
    rc = cli.main(["check", str(PAPER), "--set", item])
    err = capsys.readouterr().err
    if expected is None:
        assert rc == 0, err
        return
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1
    assert f"fptfc-mj: error: {expected}" in err, err


def test_an_index_into_a_list_the_scenario_has_not_says_so():
    """A swarm's generated robots.initial_position was "not a list here (got a mapping)";
    an empty list's range was "(0..-1)"."""
    with pytest.raises(ScenarioError) as err:
        load(paths.SCENARIOS / "swarm_100.yaml", ["robots.initial_position[0]=[1, 1]"])
    assert (err.value.path, err.value.message) == (
        "robots.initial_position[0]", "no list to index: the scenario has no "
        "robots.initial_position (set the whole of it: robots.initial_position=[...])")
    with pytest.raises(ScenarioError) as err:
        load(PAPER, ["attacks=[]", "attacks[0].kind=bias"])
    assert (err.value.path, err.value.message) == (
        "attacks[0]", "no such list entry to override: the list is empty")


def test_spanning_tree_error_names_the_unreachable_followers():
    adj = [[0.0] * 7 for _ in range(7)]
    adj[1][2], adj[2][1] = 1.0, 1.0          # followers 2 and 3 hear only each other
    for m in (3, 4, 5, 6):
        adj[m][0] = 1.0
    with pytest.raises(ScenarioError, match=r"followers 2 \(robot 4\), 3 \(robot 5\) are not "):
        load(PAPER, [f"graph.adjacency={adj}"])


_CHAIN = "[3, 1, 1.0], [4, 2, 1.0], [5, 3, 1.0], [6, 4, 1.0], [7, 5, 1.0]"


@pytest.mark.parametrize("argv, expected", [
    # a subnormal weight: SuperLU's "Factor is exactly singular" was a traceback (exit 1),
    # with normalize true too (the sparse rows were scaled by 1/sum = inf)
    (["graph.edges=[[2, 1, 1.0e-320], " + _CHAIN + "]"], "graph.edges: F = L + C cannot be "
     "factorised"),
    (["graph.edges=[[2, 1, 1.0e-320], " + _CHAIN + "]", "graph.normalize=false"],
     "graph.edges: F = L + C cannot be factorised"),
    # an eigenvalue of 1e-300: the dense form of the same graph is refused, the sparse one ran
    (["graph.edges=[[2, 1, 1.0e-300], " + _CHAIN + "]", "graph.normalize=false"],
     "graph.edges: F = L + C is numerically singular (condition number 2e+300"),
    (["graph.edges=[[2, 1, 1.0e-11], " + _CHAIN + "]", "graph.normalize=false"], None),
    # rows summing to inf were normalised to zeros: follower 2 heard no one, unpinned, and
    # check said "[ok] spanning tree"
    (["graph.edges=[[2, 1, 1.0e308], [2, 3, 1.0e308], " + _CHAIN + "]"],
     "graph.edges: follower 2's weights sum to inf"),
    (["graph.adjacency[1]=[1.0e308, 0, 1.0e308, 0, 0, 0, 0]"],
     "graph.adjacency[1]: follower 2's weights sum to inf"),
])
@pytest.mark.filterwarnings("error")      # a numpy warning is a second stderr line
def test_graph_weights_that_floating_point_cannot_take_are_refused(capsys, argv, expected):
    sparse = ["graph.adjacency=[]"] if argv[0].startswith("graph.edges") else []
    rc = cli.main(["check", str(PAPER), *[a for item in sparse + argv for a in ("--set", item)]])
    err = capsys.readouterr().err
    if expected is None:
        assert rc == 0, err
        return
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert f"fptfc-mj: error: {expected}" in err, err


def test_log_memory_per_robot_sample_is_what_the_limit_assumes():
    def nbytes(R):
        return sum(a.nbytes for a in TrajectoryLog(100, R, ["r"] * R, [1] * R).arrays.values())

    per_robot_sample = (nbytes(5) - nbytes(4)) / 100
    tables = (3 * 2 + 2) * 8            # the loop's offsets (K,R,3,2) and omega (K,R,2) tables
    # layout of output/log.py: robot arrays, clipped, r_hat, beta_norm, then the attack
    # ground truth sensor_attack, broadcast_error, attack_active
    assert per_robot_sample == len(ROBOT_ARRAYS) * 16 + 2 + 32 + 32 + 16 + 32 + 1
    assert per_robot_sample + tables <= BYTES_PER_ROBOT_SAMPLE < 1.1 * (per_robot_sample + tables)


def test_round_trip_of_the_resolved_scenario(paper):
    assert from_dict(to_dict(paper)) == paper


def test_docs_scenario_md_is_up_to_date():
    committed = (ROOT / "docs" / "scenario.md").read_text()
    assert committed == reference.markdown(), "regenerate: fptfc-mj schema > docs/scenario.md"


def test_docs_mention_every_key(full):
    text = reference.markdown()
    for leaf in walk(SCHEMA_ROOT, full):
        if leaf.is_field:
            shown = path_of(leaf.tokens).replace("attacks[0]", "attacks[i]")
            assert f"`{shown}`" in text, shown


def test_signals_checked_over_the_grid():
    with pytest.raises(ScenarioError, match=r"leader.position\[0\]: not finite at t = 0 s"):
        load(PAPER, ["leader.position[0]=1/t", "horizon=0.01"])
    with pytest.raises(ScenarioError, match=r"formation.offset\[1\]: not finite at t = 0 s, "
                       r"robot m = 3"):
        load(PAPER, ["formation.offset[1]=1/(m - 3)", "horizon=0.01"])
    assert np.isfinite(load(PAPER, ["formation.offset[1]=1/(m - 1)", "horizon=0.01"]).horizon)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="abcnmz:[]{},-&*!?|>'\"#%@`\n 0123456789.e", max_size=80))
def test_arbitrary_yaml_text_gives_scenario_errors_only(text):
    from fptfc_mj.scenario.load import read_yaml

    try:
        data = read_yaml(text, "fuzz")
        from_dict(data)
    except ScenarioError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="abcrobts.leadr[]0129=-:{} ,'\"x", max_size=40))
def test_arbitrary_set_items_give_scenario_errors_only(item):
    try:
        from_dict({"name": "x"}, [item])
    except ScenarioError as exc:
        assert "\n" not in str(exc)
