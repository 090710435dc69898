"""Every input path held to the scenario file's standard: sweep files, size limits, device
files, and schema-valid values that used to crash ``run`` (``check`` and ``run`` agree)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fptfc_mj import cli, paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import load
from fptfc_mj.studies.sweep import spec

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.yaml"
SWARM = ROOT / "scenarios" / "swarm_100.yaml"


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("fptfc-mj: error:"), err
    assert "Traceback" not in err
    return err


def _sweep(body: str, base: Path = PAPER) -> str:
    return f"name: s\nbase: {base}\n" + body


LAUGHS = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
    for p, c in zip("abcdefgh", "bcdefghi"))

BROKEN_SWEEPS = {
    "billion laughs": LAUGHS.encode() + b"name: s\n",
    "billion laughs in a grid": (LAUGHS + _sweep("grid:\n  seed: *i\n")).encode(),
    "syntax": b"name: s\nbase: [unclosed\n",
    "not utf-8": b"name: s\xff\xfe\n",
    "duplicate key": _sweep("grid:\n  seed: [1, 2]\ngrid:\n  seed: [3]\n").encode(),
    "nan range": _sweep("sample:\n  count: 2\n  seed: 0\n  keys:\n"
                        "    controller.gamma: {uniform: [.nan, 2.0]}\n").encode(),
    "1e30 range": _sweep("sample:\n  count: 2\n  seed: 0\n  keys:\n"
                         "    controller.gamma: {uniform: [1.0, 1.0e30]}\n").encode(),
    "grid typo": _sweep("grid:\n  controller.gamam: [1.0, 2.0]\n").encode(),
    "invalid set": _sweep("set: [horizon=-1]\ngrid:\n  seed: [1, 2]\n").encode(),
    "plot empty": _sweep("grid:\n  seed: [1, 2]\nplot: []\n").encode(),
    "name slash": b"name: ../../etc\nbase: " + str(PAPER).encode() + b"\ngrid: {seed: [1]}\n",
    "name dotdot": b"name: ..\nbase: " + str(PAPER).encode() + b"\ngrid: {seed: [1]}\n",
    "grid too big": _sweep("grid:\n" + "".join(
        f"  attacks[0].{k}: [{', '.join(str(i / 10) for i in range(1, 12))}]\n"
        for k in ("amplitude", "frequency", "phase", "start"))).encode(),
    "sample too big": _sweep("sample:\n  count: 1000000000\n  seed: 0\n  keys:\n"
                             "    seed: {integers: [0, 10]}\n").encode(),
    "base device": b"name: s\nbase: /dev/zero\ngrid: {seed: [1]}\n",
    "base missing": b"name: s\nbase: nowhere.yaml\ngrid: {seed: [1]}\n",
    "grid nan value": _sweep("grid:\n  controller.gamma: [1.0, .nan]\n").encode(),
    "invalid last variant": _sweep("grid:\n  controller.gamma: [1.0, 2.0, -3.0]\n").encode(),
    "top not mapping": b"- a\n- b\n",
    "unknown top key": _sweep("grids: {seed: [1]}\n").encode(),
}


@pytest.mark.parametrize("case", sorted(BROKEN_SWEEPS))
def test_broken_sweep_files_are_one_line_and_write_nothing(case, tmp_path, capsys):
    path = tmp_path / "sweep.yaml"
    path.write_bytes(BROKEN_SWEEPS[case])
    out = tmp_path / "out"
    rc = cli.main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"])
    assert rc == 2
    one_line_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.yaml"]


GRID_KEYS = st.sampled_from([
    "controller.gamma", "controller.gamam", "performance.T_phi", "robots.mass", "seed",
    "attacks[0].amplitude", "attacks[5].amplitude", "nonsense", "horizon", "video.fps"])
VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 10**6),
                   st.text(max_size=5), st.booleans(), st.none())


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(grid=st.dictionaries(GRID_KEYS, st.lists(VALUES, min_size=1, max_size=3), min_size=1,
                            max_size=3))
def test_generated_grids_are_refused_before_any_variant_runs(tmp_path_factory, grid):
    """A generated grid either resolves to valid scenarios for every variant, or the sweep
    command refuses it with one line and exit 2 before writing anything."""
    import yaml

    tmp = tmp_path_factory.mktemp("grid")
    path = tmp / "sweep.yaml"
    path.write_text(_sweep(yaml.safe_dump({"set": ["horizon=0.01"], "grid": grid})))
    try:
        spec.resolve(spec.load(path))
        valid = True
    except ScenarioError as exc:
        valid = False
        assert "\n" not in str(exc)
    assume(not valid)  # running valid grids is test_sweep's business
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = cli.main(["sweep", str(path), "--out", str(tmp / "out"), "--workers", "1",
                       "--quiet"])
    assert rc == 2 and err.getvalue().count("\n") == 1
    assert not (tmp / "out").exists()


def test_sweep_set_and_horizon_apply_to_every_variant(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(_sweep("grid:\n  controller.gamma: [1.0, 2.0]\n"))
    sweep = spec.load(path, ["horizon=0.02", "performance.T_phi=0.5"])
    scs = spec.resolve(sweep)
    assert [sc.horizon for sc in scs] == [0.02, 0.02]
    assert [sc.performance.T_phi for sc in scs] == [0.5, 0.5]
    assert [sc.controller.gamma for sc in scs] == [1.0, 2.0]


def test_sweep_name_cannot_escape_renders(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "s.yaml"
    path.write_text(f"name: a/b\nbase: {PAPER}\ngrid: {{seed: [1]}}\n")
    assert cli.main(["sweep", str(path), "--quiet"]) == 2
    assert "name" in one_line_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


@pytest.mark.parametrize("body, says", [
    ("seed: " + "1" * 4301, "seed: an integer of more than 4300 digits"),
    ("seed: -" + "1" * 4301, "seed: an integer of more than 4300 digits"),
    ("seed: 0x" + "f" * 3600, "seed: an integer of more than 4300 digits"),
    ("robots:\n  initial_position: [[0, " + "9" * 5000 + "]]",
     "robots.initial_position[0][1]: an integer of more than 4300 digits"),
    ("1" * 4301, "(line 1): an integer of more than 4300 digits"),
    ("name: 2001-02-30", "name: '2001-02-30' is not a date: day is out of range"),
], ids=["decimal", "negative", "hex", "nested", "document", "date"])
def test_a_literal_python_cannot_build_is_refused_at_its_key(tmp_path, capsys, body, says):
    """The limit is Python's own (an int of over 4300 decimal digits has no text form):
    refused in one line at the key, not in a traceback from the YAML constructor."""
    path = tmp_path / "big.yaml"
    path.write_text(body + "\n")
    assert cli.main(["check", str(path)]) == 2
    assert one_line_error(capsys).removeprefix("fptfc-mj: error: ").startswith(
        says if "(line" not in says else f"{path} {says}")


def test_a_long_integer_in_set_is_refused_at_its_key(capsys):
    assert cli.main(["check", str(PAPER), "--set", "horizon=" + "7" * 4400]) == 2
    assert one_line_error(capsys) == (
        "fptfc-mj: error: horizon: cannot read the value: --set horizon= (line 1): an integer "
        "of more than 4300 digits; no scenario value is that large\n")
    assert cli.main(["check", str(PAPER), "--set", "seed=" + "1" * 4300]) == 2
    assert "seed: expected a value <=" in one_line_error(capsys)   # read, then out of range


# --------------------------------------------------------------------------- size limits


@pytest.mark.parametrize("followers", [3001, 10_000, 10_000_000, 2**62])
def test_swarm_size_is_refused_before_anything_is_built(followers, capsys):
    """At most 3000 followers: a run of 10000 spent over 14 minutes and 6 GB composing its
    scene before it was stopped."""
    rc = cli.main(["check", str(SWARM), "--set", f"swarm.followers={followers}"])
    assert rc == 2 and one_line_error(capsys) == (
        f"fptfc-mj: error: swarm.followers: expected a value <= 3000, got {followers}\n")


@settings(max_examples=10, deadline=2000)
@given(followers=st.integers(3001, 10**12))
def test_generated_swarm_sizes_are_refused_fast(followers):
    """The deadline (2 s per example) is the point: nothing of that size is allocated."""
    with pytest.raises(ScenarioError, match="swarm.followers"):
        from fptfc_mj.scenario import load

        load(SWARM, [f"swarm.followers={followers}"])


@pytest.mark.parametrize("followers, k, says", [
    (3000, 9999, "expected a value <= 64, got 9999"),
    (1000, 999, "expected a value <= 64, got 999"),
    (3000, 64, "64 neighbours for each of 3000 followers is 192000 edges; the limit is "
               "50000 (about what a hand-written graph.edges can hold): lower swarm.k to 16 or "
               "less"),
    (1000, 51, "51 neighbours for each of 1000 followers is 51000 edges; the limit is 50000 "
               "(about what a hand-written graph.edges can hold): lower swarm.k to 50 or less"),
])
def test_a_knn_graph_too_large_is_refused_before_anything_is_built(followers, k, says, capsys,
                                                                    monkeypatch):
    """No k-d tree is made (a million generated edges took 37 s and 500 MB in check)."""
    import scipy.spatial

    def refuse(*_):
        raise AssertionError("a k-d tree was built")

    monkeypatch.setattr(scipy.spatial, "cKDTree", refuse)
    rc = cli.main(["check", str(SWARM), "--set", f"swarm.followers={followers}",
                   "--set", "swarm.topology=knn", "--set", f"swarm.k={k}"])
    assert rc == 2 and one_line_error(capsys) == f"fptfc-mj: error: swarm.k: {says}\n"


def test_a_knn_graph_at_the_edge_limit_is_generated():
    from fptfc_mj.scenario import load
    from fptfc_mj.scenario.schema import MAX_SWARM_EDGES

    sc = load(SWARM, ["swarm.followers=1000", "swarm.topology=knn", "swarm.k=50", "horizon=1"])
    assert 1000 * 50 == MAX_SWARM_EDGES
    assert MAX_SWARM_EDGES - 1000 <= len(sc.graph.edges) <= MAX_SWARM_EDGES + 1000


def test_device_pipe_and_huge_files_are_refused(tmp_path, capsys):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    big = tmp_path / "big.yaml"
    with open(big, "wb") as fh:
        fh.truncate(5 * 2**20)  # sparse: 5 MiB claimed, nothing allocated
    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\nbase: /dev/zero\ngrid: {seed: [1]}\n")
    for argv in (["check", "/dev/zero"], ["check", str(fifo)], ["check", str(big)],
                 ["run", "/dev/urandom", "--out", str(tmp_path / "o")],
                 ["sweep", str(fifo), "--out", str(tmp_path / "o")],
                 ["sweep", "/dev/zero", "--out", str(tmp_path / "o")],
                 ["check", str(tmp_path)]):
        assert cli.main(argv) == 2, argv
        one_line_error(capsys)
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- check == run

RISKY = st.one_of(
    st.tuples(st.just("horizon"), st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3, 1.5e-3])),
    st.tuples(st.just("robots.mass"), st.floats(1e-16, 10.0)),
    st.tuples(st.just("robots.radius"), st.floats(1e-10, 0.3)),
    st.tuples(st.just("attacks[0].amplitude"), st.floats(-5.0, 5.0)),
    st.tuples(st.just("attacks[0].delay"), st.sampled_from([0.001, 0.005, 3600.0, 1e5, 1e20,
                                                            1e300])),
    st.tuples(st.just("realism.delay"), st.sampled_from(
        [{"latency": 0.001}, {"latency": 1e20}, {"latency": -1.0}])),
    st.tuples(st.just("realism.sensor"), st.sampled_from(
        [{"noise_std": -0.1}, {"noise_std": 0.01}])),
)
KIND = st.sampled_from(["noise", "delay", "sinusoid"])


@settings(max_examples=14, deadline=None, suppress_health_check=list(HealthCheck))
@given(change=RISKY, kind=KIND)
def test_check_and_run_agree(tmp_path_factory, change, kind, restore_signals):
    """``check`` says invalid (exit 2) exactly when ``run`` does; otherwise ``run`` ends in
    0 (done) or 1 (diverged cleanly), never a traceback."""
    import contextlib
    import io
    import json

    key, value = change
    sets = ["horizon=0.01", "attacks[0].start=0.0", "attacks[0].stop=0.01",
            f"attacks[0].kind={kind}"]
    if kind == "delay":
        sets += ["attacks[0].target=broadcast", "attacks[0].delay=0.002"]
    sets.append(f"{key}={json.dumps(value)}")
    args = [a for s in sets for a in ("--set", s)]
    out = tmp_path_factory.mktemp("agree") / "o"
    codes = []
    for argv in (["check", str(PAPER)] + args,
                 ["run", str(PAPER), "--out", str(out), "--no-video", "--no-figures",
                  "--no-report", "--quiet"] + args):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            codes.append(cli.main(argv))
        assert "Traceback" not in err.getvalue()
    check_rc, run_rc = codes
    assert (check_rc == 2) == (run_rc == 2), (change, kind, codes)
    assert run_rc in (0, 1, 2)


@pytest.mark.parametrize("text", ["overall.nope < 1", "followers.robot_99.x < 1",
                                  "overall.peak_contrl < 1"])
def test_check_refuses_an_expected_metric_run_refuses(tmp_path, capsys, text):
    """A metric no run can have: ``check`` refuses it in the very line ``run`` does."""
    import json

    sets = ["--set", f"expect={json.dumps([text])}"]
    assert cli.main(["run", str(PAPER), "--horizon", "0.01", "--out", str(tmp_path / "o"),
                     "--quiet", *sets]) == 2
    said = one_line_error(capsys)
    assert said.startswith(f"fptfc-mj: error: expect[0]: no metric {text.split()[0]!r}")
    assert cli.main(["check", str(PAPER), *sets]) == 2
    assert one_line_error(capsys) == said
    assert list(tmp_path.iterdir()) == []


def test_check_accepts_an_expected_metric_a_run_has(capsys):
    assert cli.main(["check", str(PAPER), "--set",
                     'expect=["overall.peak_control > 0", "followers.follower_3.rms_control '
                     '< 1"]']) == 0


def untimed(rec: dict) -> dict:
    """A record less what differs between runs of one variant: timing, so the digest."""
    return {k: v for k, v in rec.items() if k != "digest"} | {"metrics": {
        k: v for k, v in rec["metrics"].items() if not k.startswith("timing.")}}


def test_damaged_variant_records_are_rerun_not_trusted(tmp_path):
    """A record file someone edited (nested a million deep, another variant's id) is not
    trusted: the variant runs again and its record is rewritten."""
    import json

    path = tmp_path / "s.yaml"
    path.write_text(_sweep("set: [horizon=0.01]\ngrid:\n  controller.gamma: [1.0, 2.0]\n"))
    out = tmp_path / "out"
    argv = ["sweep", str(path), "--workers", "1", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 0
    records = sorted((out / "variants").iterdir())
    good = records[0].read_text()
    for damage in (b"[" * 1_000_000, json.dumps({"id": "x", "status": "ok"}).encode()):
        records[0].write_bytes(damage)
        assert cli.main(argv) == 0
        assert untimed(json.loads(records[0].read_text())) == untimed(json.loads(good))


@pytest.mark.parametrize("overrides, line", [
    # a swarm's followers were listed one by one: a line of kilobytes
    (["swarm.followers=400"], "attacks[0].robots[1]: robot 570 is not a follower; followers "
                              "are 2..401"),
    (["swarm.followers=400", "attacks[0].robots=[3, 1]"],
     "attacks[0].robots[1]: robot 1 is not a follower; followers are 2..401"),
])
def test_a_long_list_of_robots_is_said_by_its_runs(capsys, overrides, line):
    args = ["check", "swarm_1000", *(a for o in overrides for a in ("--set", o))]
    assert cli.main(args) == 2
    assert capsys.readouterr().err == f"fptfc-mj: error: {line}\n"


def test_a_huge_value_out_of_range_is_cut_in_its_message(capsys):
    # the whole value was printed: 4300 digits on one line
    assert cli.main(["check", "paper", "--set", "seed=" + "1" * 4000]) == 2
    err = capsys.readouterr().err
    assert err == (f"fptfc-mj: error: seed: expected a value <= 9223372036854775807, got "
                   f"{'1' * 57}...\n")


def test_robot_numbers_in_a_message_are_runs_past_twenty():
    from fptfc_mj.scenario.crosscheck import number_list

    assert number_list({9, 3, 4}) == "[3, 4, 9]"
    assert number_list(set(range(2, 5)) | set(range(6, 9)) | set(range(10, 404))) == \
        "2..4, 6..8, 10..403"
    assert number_list(set(range(1, 100, 2))) == "50 robots from 1 to 99"


@pytest.mark.parametrize("override, line", [
    ("robots.initial_position=[[0,0],[1e11,0],[1,1],[2,2],[3,3],[4,4],[5,5],[6,6],[7,7]]",
     "robots.initial_position[1][0]: 1e+11 m; "),
    ("robots.initial_position=[[0,0],[1,0],[1,1],[2,-1e10],[3,3],[4,4],[5,5],[6,6],[7,7]]",
     "robots.initial_position[3][1]: -1e+10 m; "),
    ('leader.position=["1e11*t","0"]', "leader.position[0]: reaches 1e+10 at t = 0.1 s; "),
    ('leader.velocity=["0","-2e10"]', "leader.velocity[1]: reaches -2e+10 at t = 0 s; "),
    ('formation.offset=["1e12*cos(t)","0"]',
     "formation.offset[0]: reaches 1e+12 at t = 0 s, robot m = 2; "),
])
def test_a_start_or_reference_past_mujocos_range_is_refused_at_its_key(capsys, tmp_path,
                                                                         override, line):
    """Values of 1e10 or more (mjMAXVAL) passed check, and run diverged at its first step
    (mjWARN_BADQPOS or BADCTRL at t = 0)."""
    out = tmp_path / "out"
    for extra in ([], ["run", "--out", str(out)]):
        command = extra[:1] or ["check"]
        assert cli.main([*command, "paper", "--set", override, "--set", "horizon=1",
                         *extra[1:]]) == 2
        assert capsys.readouterr().err == (f"fptfc-mj: error: {line}MuJoCo takes a position, "
                                           "velocity or control of 1e+10 (mjMAXVAL) or more "
                                           "as diverged\n")
    assert not out.exists()


def test_a_long_precondition_list_is_said_by_its_runs():
    """The precondition |sigma_hat(0)| < rho(0) listed every axis outside (a swarm's made a
    line of 3 kB); past ten it says how many and which robots."""
    from fptfc_mj.studies.checks import analyse

    detail = next(c.detail for c in analyse(load(paths.SCENARIOS / "swarm_100.yaml",
                                                 ["swarm.spread=1000"])).conditions
                  if c.name.startswith("|sigma_hat(0)|"))
    assert detail.endswith("; outside: 199 of 200 axes, robots 2..101")
