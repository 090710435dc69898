"""CI smoke tests that can fail: expectations, JUnit reports, null metrics with a reason,
check --strict, failed preconditions warned before simulating, --version."""

from __future__ import annotations

import json
import operator
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fptfc_mj import cli
from fptfc_mj.errors import OutputError, ScenarioError
from fptfc_mj.studies import expect

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.yaml"
SWARM = ROOT / "scenarios" / "swarm_100.yaml"
QUICK = ["--no-video", "--no-figures", "--no-report", "--quiet"]
PY_OPS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge,
          "==": operator.eq, "!=": operator.ne}


@settings(max_examples=200, deadline=None)
@given(text=st.text(max_size=60))
def test_any_text_parses_or_is_one_line_bad_input(text):
    try:
        e = expect.parse(text)
    except ScenarioError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("--expect")
        return
    assert e.op in PY_OPS


@settings(max_examples=200, deadline=None)
@given(actual=st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=32),
                        st.integers(-10, 10)),
       bound=st.floats(-1e6, 1e6, allow_nan=False, width=32),
       op=st.sampled_from(sorted(PY_OPS)), spaces=st.sampled_from(["", " ", "  "]))
def test_judging_matches_python_comparison(actual, bound, op, spaces):
    """The verdict is Python's own comparison of the metric with the bound (an independent
    path: operator module against the parsed text)."""
    e = expect.parse(f"overall.x{spaces}{op}{spaces}{bound!r}")
    r = expect.judge(e, {"overall": {"x": actual}}, "s")
    assert r.passed == PY_OPS[op](actual, float(repr(bound)))


def test_null_metrics_fail_with_their_reason_and_unknown_keys_name_near_ones():
    m = {"overall": {"a": None, "peak_control": 3.0}, "followers": {"f_2": {"b": 1.0}},
         "complete": True,
         "null_reasons": {"overall.a": "after T_phi: horizon 2 s ends at or before T_phi"}}
    r = expect.judge(expect.parse("overall.a < 1"), m, "s")
    assert not r.passed and "horizon 2 s" in r.reason
    assert expect.judge(expect.parse("overall.a == null"), m, "s").passed
    assert not expect.judge(expect.parse("overall.peak_control == null"), m, "s").passed
    assert expect.judge(expect.parse("followers.f_2.b >= 1"), m, "s").passed
    assert expect.judge(expect.parse("complete == true"), m, "s").passed
    r = expect.judge(expect.parse("overall.peak_contrl < 5"), m, "s")
    assert not r.passed and "peak_control" in r.reason
    with pytest.raises(ScenarioError):
        expect.parse("overall.a < null")
    with pytest.raises(ScenarioError):
        expect.parse("overall.a < nan")


def test_short_horizon_metrics_are_null_with_a_reason(tmp_path, restore_signals):
    import json

    out = tmp_path / "run"
    assert cli.main(["run", str(PAPER), "--out", str(out), "--horizon", "0.02"] + QUICK) == 0
    m = json.loads((out / "metrics.json").read_text())
    T_phi = m["T_phi"]
    for key, value in m["overall"].items():
        if key.endswith("after_T_phi"):
            assert value is None
            assert m["null_reasons"][f"overall.{key}"].startswith("after T_phi: horizon 0.02 s")
    for name, values in m["followers"].items():
        for key, value in values.items():
            if value is None:
                assert f"followers.{name}.{key}" in m["null_reasons"]
    assert T_phi == 2.0


def test_run_expectations_exit_3_write_everything_and_junit(tmp_path, restore_signals, capsys):
    out, junit = tmp_path / "run", tmp_path / "ci" / "junit.xml"
    rc = cli.main(["run", str(PAPER), "--out", str(out), "--horizon", "0.05",
                   "--expect", "overall.peak_control > 0",
                   "--expect", "overall.max_pos_error_after_T_phi < 1",
                   "--junit", str(junit)] + QUICK)
    text = capsys.readouterr().out
    assert rc == 3
    assert "expect pass: paper: overall.peak_control > 0" in text
    assert "expect FAIL: paper: overall.max_pos_error_after_T_phi < 1" in text
    assert "after T_phi: horizon 0.05 s" in text
    assert (out / "metrics.json").is_file() and (out / "trajectory.npz").is_file()
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("tests") == "2" and suite.get("failures") == "1"
    cases = suite.findall("testcase")
    assert [c.find("failure") is None for c in cases] == [True, False]
    # the report is the project's: a rerun may replace it; a user's file may not be
    assert cli.main(["run", str(PAPER), "--out", str(out), "--horizon", "0.05",
                     "--expect", "overall.peak_control > 0", "--junit", str(junit)]
                    + QUICK) == 0
    mine = tmp_path / "mine.xml"
    mine.write_text("<my/>")
    assert cli.main(["run", str(PAPER), "--out", str(tmp_path / "other"), "--horizon", "0.05",
                     "--junit", str(mine)] + QUICK) == 2
    assert mine.read_text() == "<my/>" and not (tmp_path / "other").exists()


def test_a_junit_report_inside_an_output_folder_is_refused_up_front(tmp_path, capsys):
    # the report is a file the folder's marker does not list: every later command into the
    # folder was refused ("holds 'junit.xml', which fptfc-mj did not write")
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: j\nbase: {PAPER}\nset: [horizon=0.02]\n"
                     "grid: {performance.T_phi: [0.01]}\nplot: [overall.peak_control]\n")
    out = tmp_path / "out"
    cmd = ["sweep", str(sweep), "--out", str(out), "--quiet", "--workers", "1",
           "--expect", "overall.peak_control > 0"]
    assert cli.main(cmd + ["--junit", str(out / "junit.xml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fptfc-mj: error: --junit ") and \
        f"is inside the output folder '{out}'" in err[0], err
    assert not out.exists()
    assert cli.main(cmd + ["--junit", str(tmp_path / "ci" / "junit.xml")]) == 0
    capsys.readouterr()
    # any folder the project wrote (its marker), here the sweep's, from another command
    for inside in (out / "junit.xml", out / "variants" / "new" / "junit.xml"):
        with pytest.raises(OutputError, match=f"is inside '{out}', a folder fptfc-mj wrote"):
            expect.check_junit_path(inside)
    assert not (out / "junit.xml").exists() and not (out / "variants" / "new").exists()
    assert cli.main(cmd) == 0                     # the folder still takes a rerun


def test_the_junit_check_makes_a_file_there_and_leaves_nothing(tmp_path):
    where = tmp_path / "a" / "b" / "junit.xml"
    assert expect.check_junit_path(where) == where
    assert list(tmp_path.iterdir()) == []          # the folders and the probe it made: gone
    blocked = tmp_path / "file"
    blocked.write_text("x")
    with pytest.raises(OutputError, match="--junit: cannot write into .*not a folder"):
        expect.check_junit_path(blocked / "junit.xml")
    assert blocked.read_text() == "x" and list(tmp_path.iterdir()) == [blocked]


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize("where", ["/proc/x.xml", "/proc/no/such/x.xml"])
def test_a_junit_path_no_file_can_be_made_in_is_refused_even_as_root(where):
    # os.access says yes to root anywhere: /proc/x.xml passed and failed after publishing
    with pytest.raises(OutputError, match=r"--junit '/proc/.*': cannot write into '/proc'"):
        expect.check_junit_path(Path(where))


def test_scenario_expect_list_is_validated_and_used(tmp_path, restore_signals, capsys):
    sc = tmp_path / "sc.yaml"
    sc.write_text(PAPER.read_text() + "\nexpect:\n  - overall.peak_control < 1.0e-9\n")
    rc = cli.main(["run", str(sc), "--out", str(tmp_path / "o"), "--horizon", "0.02"] + QUICK)
    assert rc == 3 and "expect FAIL" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text(PAPER.read_text() + "\nexpect:\n  - overall.peak_control ~ 1\n")
    assert cli.main(["check", str(bad)]) == 2
    assert "expect[0]" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "compare"])
@pytest.mark.parametrize("given,where,says", [
    (["--expect", "overall.peak_contrl < 1"], "--expect",
     "no metric 'overall.peak_contrl' in a run of this scenario; did you mean "
     "overall.peak_control, overall.rms_control?"),
    (["--expect", "followers.follower_3.rms_contro < 1"], "--expect",
     "no metric 'followers.follower_3.rms_contro' in a run of this scenario; did you mean "
     "followers.follower_3.rms_control, followers.follower_3.peak_control?"),
    (["--set", "expect=[overall.zzz_nothing == 0]"], "expect[0]",
     "no metric 'overall.zzz_nothing' in a run of this scenario"),
])
def test_a_metric_no_run_can_have_is_refused_before_running(tmp_path, restore_signals, capsys,
                                                           command, given, where, says):
    """Refused before anything runs (exit 2, one line, nothing written), with the nearest
    names; every name a run with its report has (the attack companions' too) is known."""
    out = tmp_path / "o"
    assert cli.main([command, str(PAPER), "--horizon", "0.05", "--out", str(out), "--quiet",
                     *given]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"fptfc-mj: error: {where}: {says}"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("given,plot,where,says", [
    (["--expect", "overall.peak_contrl < 1"], "overall.rms_control", "--expect",
     "no metric 'overall.peak_contrl' in a run of this sweep; did you mean "
     "overall.peak_control, overall.rms_control?"),
    (["--set", "expect=[followers.follower_3.zzz < 1]"], "overall.rms_control", "expect[0]",
     "no metric 'followers.follower_3.zzz' in a run of this sweep"),
    ([], "overall.rms_contro", "plot[0]",
     "no metric 'overall.rms_contro' in a run of this sweep; did you mean "
     "overall.rms_control, overall.peak_control?"),
])
def test_a_sweep_refuses_a_metric_no_variant_can_have_before_running(
        tmp_path, restore_signals, capsys, given, plot, where, says):
    """--expect, the variants' expect lists and the plot list, refused before any variant
    runs (exit 2, one line, no folder)."""
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: {PAPER}\ngrid: {{controller.gamma: [1.0, 2.0]}}\n"
                     f"plot: [{plot}]\n")
    out = tmp_path / "sw"
    assert cli.main(["sweep", str(sweep), "--horizon", "0.01", "--workers", "1", "--quiet",
                     "--out", str(out), *given]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"fptfc-mj: error: {where}: {says}"]
    assert not out.exists()


def test_a_sweep_takes_a_metric_that_only_some_variants_have():
    """A name is refused only where no variant can have it: the attack window's metrics
    exist in a variant with attacks, not in one without."""
    from fptfc_mj.scenario import load

    calm, attacked = load(PAPER, ["attacks=[]"]), load(PAPER)
    key = ["overall.rms_pos_error_during_attack"]
    expect.check_names(key, ["--expect"], [calm, attacked], companions=False)
    with pytest.raises(ScenarioError, match=r"^--expect: no metric 'overall.rms_pos_error_"
                                            r"during_attack' in a run of this sweep"):
        expect.check_names(key, ["--expect"], [calm, calm], companions=False)
    with pytest.raises(ScenarioError, match="in a run of this scenario"):
        expect.check_names(["overall.attack_gain"], ["--expect"], calm)


@pytest.mark.parametrize("given, where", [
    (["--expect", "overall.max_attack_deviation < 1"], "--expect"),
    ([], "plot[0]")])
def test_a_sweep_refuses_a_metric_of_the_attack_companions(tmp_path, capsys, given, where):
    # a sweep's variants take no companion runs: overall.attack_gain was taken up front (the
    # names of a run's metrics.json), then its column and plot were empty (a warning) and
    # its expectation failed as missing, exit 3, after every variant had run
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: {PAPER}\ngrid: {{controller.gamma: [1.0, 2.0]}}\n"
                     f"plot: [overall.attack_gain]\n" if not given else
                     f"name: s\nbase: {PAPER}\ngrid: {{controller.gamma: [1.0, 2.0]}}\n")
    out = tmp_path / "sw"
    assert cli.main(["sweep", str(sweep), "--horizon", "0.01", "--workers", "1", "--quiet",
                     "--out", str(out), *given]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"fptfc-mj: error: {where}: no metric 'overall.") and \
        "in a run of this sweep" in line, line
    assert not out.exists()


def test_the_metric_names_known_before_a_run_are_those_of_a_run_with_its_report(
        tmp_path, restore_signals):
    """metrics.names against a real run's metrics.json: the attack window and the attack
    companions' metrics included (a run of 6 s, the attack starting at 5 s)."""
    from fptfc_mj.output import metrics
    from fptfc_mj.scenario import load

    out = tmp_path / "r"
    assert cli.main(["run", str(PAPER), "--horizon", "6", "--out", str(out), "--quiet",
                     "--no-video", "--no-figures"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    overall, each = metrics.names(load(PAPER, ["horizon=6"]))
    assert "attack_gain" in m["overall"] and set(m["overall"]) == overall
    assert all(set(f) == each for f in m["followers"].values())


def test_compare_and_sweep_judge_every_controller_and_variant(tmp_path, restore_signals,
                                                              capsys):
    rc = cli.main(["compare", str(PAPER), "--controllers", "linear,fptfc", "--horizon", "0.01",
                   "--quiet", "--out", str(tmp_path / "c"), "--expect",
                   "overall.peak_control > 0"])
    text = capsys.readouterr().out
    assert rc == 0 and "expect pass: linear:" in text and "expect pass: fptfc:" in text
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: {PAPER}\ngrid: {{controller.gamma: [1.0, 2.0]}}\n")
    rc = cli.main(["sweep", str(sweep), "--horizon", "0.01", "--set", "seed=3", "--workers",
                   "1", "--quiet", "--out", str(tmp_path / "sw"), "--expect",
                   "overall.peak_control < 0"])
    text = capsys.readouterr().out
    assert rc == 3 and text.count("expect FAIL") == 2


def test_an_incomplete_run_passes_no_bound_but_complete_is_judged():
    """A bound met on the part of a run that ran is no pass: of an incomplete run only
    ``complete`` is judged, every other expectation fails and says why."""
    m = {"complete": False, "error": "diverged at t = 0.02 s: NaN in qacc",
         "overall": {"peak_control": 3.0}}
    r = expect.judge(expect.parse("overall.peak_control < 5"), m, "s")
    assert (r.passed, r.actual) == (False, 3.0)
    assert r.reason == ("not judged: the run is incomplete (diverged at t = 0.02 s: NaN in "
                        "qacc), so its metrics cover only the part that ran")
    assert expect.judge(expect.parse("complete == false"), m, "s").passed
    assert not expect.judge(expect.parse("complete == true"), m, "s").passed
    m["complete"] = True
    assert expect.judge(expect.parse("overall.peak_control < 5"), m, "s").passed


def test_compare_fails_a_bound_its_diverged_controller_met(tmp_path, restore_signals, capsys):
    """compare judged a diverged controller's partial metrics as any other's ("expect pass"
    for a bound the diverged run met)."""
    rc = cli.main(["compare", str(PAPER), "--controllers", "fptfc,ppc_hgo", "--horizon", "0.05",
                   "--set", "controller.hgo_epsilon=1e-6", "--quiet", "--out",
                   str(tmp_path / "c"), "--expect", "overall.peak_control >= 0"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "expect pass: fptfc: overall.peak_control >= 0" in text
    line = next(x for x in text.splitlines() if x.startswith("expect FAIL: ppc_hgo:"))
    assert "not judged: the run is incomplete (diverged" in line


def test_check_strict_and_run_warn_on_failed_preconditions(tmp_path, capsys, restore_signals):
    # a leakage below the bound of Theorem 4.3: check prints it as FAIL
    weak = ["--set", "network.alpha=[0.001, 0.001]"]
    assert cli.main(["check", str(PAPER)] + weak) == 0
    assert "[FAIL] alpha_{m,n} > ||N^T Y^{-1}||^2 / 2" in capsys.readouterr().out
    assert cli.main(["check", str(PAPER), "--strict"] + weak) == 3
    capsys.readouterr()
    assert cli.main(["check", str(PAPER), "--strict"]) == 0
    assert cli.main(["check", str(SWARM), "--strict"]) == 0
    capsys.readouterr()
    assert cli.main(["run", str(PAPER), "--out", str(tmp_path / "o"), "--horizon", "0.01"]
                    + weak + QUICK) == 0
    err = capsys.readouterr().err
    assert "warning: precondition not satisfied: alpha_{m,n}" in err


def test_version(capsys):
    from importlib import metadata

    with pytest.raises(SystemExit) as info:
        cli.main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"fptfc-mj {metadata.version('fptfc-mj')}"


def test_every_null_number_of_a_sensor_attack_run_has_a_reason(tmp_path, restore_signals):
    """A sensor attack injects no actuator signal: the attack's gain and deviations (filled
    in from the attack-free run) were null with no reason in null_reasons."""
    import json

    out = tmp_path / "run"
    assert cli.main(["run", str(PAPER), "--out", str(out), "--horizon", "0.05",
                     "--set", "attacks=[{kind: bias, target: sensor, robots: [4], "
                     "amplitude: 0.1, start: 0.01, stop: 0.04}]", "--no-video",
                     "--no-figures", "--quiet"]) == 0          # the report's attack-free run
    m = json.loads((out / "metrics.json").read_text())
    assert m["overall"]["max_attack_deviation"] is None
    for key, value in m["overall"].items():
        if value is None:
            assert f"overall.{key}" in m["null_reasons"], key
    assert m["null_reasons"]["overall.attack_gain"].startswith(
        "the run's actuator attack signal omega is zero throughout")


def test_a_one_step_run_is_said_to_cover_its_step(tmp_path, restore_signals):
    """A run of one control step covers dt: its reasons said 'horizon 0 s' and its
    simulated time was 0."""
    import json

    out = tmp_path / "run"
    assert cli.main(["run", str(PAPER), "--out", str(out), "--horizon", "0.001"] + QUICK) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["timing"]["simulated_seconds"] == 0.001
    assert m["null_reasons"]["overall.rms_pos_error_after_T_phi"] == (
        "after T_phi: horizon 0.001 s ends at or before T_phi = 2 s")
