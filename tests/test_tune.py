"""fptfc-mj tune: the tune file, the searched value, resume and determinism, the outputs."""

from __future__ import annotations

import csv
import math
import re

import pytest

from fptfc_mj import cli, paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import load as load_scenario
from fptfc_mj.studies import tune as tuning

TINY = """name: tiny
set: [horizon=0.3, performance.T_phi=0.1]
space:
  observer.y2: {{range: [50.0, 3000.0], log: true}}
  observer.start_at_sensed: {{choice: [false, true]}}
  controller.gamma: {{range: [2.0, 8.0]}}
objective: {{minimize: overall.max_pos_error_after_T_phi}}
constraints:
  overall.envelope_violations_estimated: {{max: 0}}
  overall.peak_control: {{max: 200.0}}
trials: {trials}
batch: 2
seed: 3
"""


def _write(tmp_path, text: str, name: str = "t.yaml"):
    path = tmp_path / name
    path.write_text(f"base: {paths.SCENARIOS / 'paper.yaml'}\n" + text)
    return path


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def _stable(row: dict) -> dict:
    return {k: v for k, v in row.items() if not k.startswith("timing.")}


def test_three_trials_resume_and_determinism(tmp_path, restore_signals):
    whole = _write(tmp_path, TINY.format(trials=3))
    a = tmp_path / "a"
    assert cli.main(["tune", str(whole), "--out", str(a), "--workers", "1", "--quiet"]) == 0
    for name in ("trials.csv", "best.yaml", "tune.md", "history.png", "importance.png"):
        assert (a / name).is_file(), name
    rows = _rows(a / "trials.csv")
    assert [r["trial"] for r in rows] == ["0", "1", "2"]
    head = (a / "trials.csv").read_text().splitlines()[0].split(",")
    assert len(head) == len(set(head)), "a column twice (metrics.json's error was)"
    # the searched value from the row's own metric columns (a second path to evaluate())
    for r in rows:
        obj = float(r["overall.max_pos_error_after_T_phi"])
        v1 = max(0.0, float(r["overall.envelope_violations_estimated"]) - 0.0) / 1.0
        v2 = max(0.0, float(r["overall.peak_control"]) - 200.0) / 200.0
        share = v1 / (1 + v1) + v2 / (1 + v2)
        assert float(r["value"]) == pytest.approx(obj + 1000.0 * share)
        assert r["feasible"] == str(v1 == 0 and v2 == 0)
    # best.yaml loads and is the base with the best row's parameters
    best = min(rows, key=lambda r: (r["feasible"] != "True", float(r["value"])))
    sc = load_scenario(a / "best.yaml")
    assert sc.observer.y2 == float(best["observer.y2"])
    assert sc.controller.gamma == float(best["controller.gamma"])
    assert str(sc.observer.start_at_sensed).lower() == best["observer.start_at_sensed"]
    assert sc.horizon == 0.3 and sc.performance.T_phi == 0.1
    assert f"Trial {best['trial']} " in (a / "tune.md").read_text()

    # the same file in two runs (2 trials, then 3), with a batch cut short in between
    b = tmp_path / "b"
    part = _write(tmp_path, TINY.format(trials=2), "t2.yaml")
    assert cli.main(["tune", str(part), "--out", str(b), "--workers", "1", "--quiet"]) == 0
    assert len(_rows(b / "trials.csv")) == 2
    study, _ = tuning.open_study(tuning.load(whole), b)
    study.ask()                                        # a trial left running, as by a kill
    assert cli.main(["tune", str(whole), "--out", str(b), "--workers", "1", "--quiet"]) == 0
    assert [_stable(r) for r in _rows(b / "trials.csv")] == [_stable(r) for r in rows]
    assert (b / "best.yaml").read_text() == (a / "best.yaml").read_text()
    # another seed in the same folder is another study: refused, nothing changed
    other = _write(tmp_path, TINY.format(trials=3).replace("seed: 3", "seed: 4"), "t3.yaml")
    assert cli.main(["tune", str(other), "--out", str(b), "--workers", "1", "--quiet"]) == 2
    renamed = _write(tmp_path, TINY.format(trials=3).replace("name: tiny", "name: other"),
                     "t4.yaml")
    assert cli.main(["tune", str(renamed), "--out", str(b), "--workers", "1", "--quiet"]) == 2
    assert [_stable(r) for r in _rows(b / "trials.csv")] == [_stable(r) for r in rows]
    # best.yaml edited since the tune wrote it is the user's: a rerun refuses, keeps it
    with (b / "best.yaml").open("a") as f:
        f.write("# my note\n")
    kept = (b / "best.yaml").read_text()
    assert cli.main(["tune", str(whole), "--out", str(b), "--workers", "1", "--quiet"]) == 2
    assert (b / "best.yaml").read_text() == kept


def test_searched_value_by_hand():
    t = tuning.load(_write_tmp(TINY.format(trials=3)))
    rec = {"status": "ok", "metrics": {"overall.max_pos_error_after_T_phi": 0.25,
                                       "overall.envelope_violations_estimated": 3,
                                       "overall.peak_control": 250.0}}
    ev = tuning.evaluate(t, rec)
    # 3 samples past 0 (unit scale): 3, share 3/4; 50 past 200 in units of 200: 0.25, share 0.2
    assert ev.violations == {"overall.envelope_violations_estimated": 3.0,
                             "overall.peak_control": 0.25}
    assert ev.value == pytest.approx(0.25 + 1000.0 * 0.95) and not ev.feasible
    rec["metrics"]["overall.max_pos_error_after_T_phi"] = None        # T_phi never reached
    assert tuning.evaluate(t, rec).value == pytest.approx(1000.0 * (1 + 0.95))
    rec["metrics"]["overall.peak_control"] = None                     # missing: violates fully
    assert tuning.evaluate(t, rec).value == pytest.approx(1000.0 * (1 + 0.75 + 1))
    diverged = {"status": "diverged", "metrics": {}}
    assert tuning.evaluate(t, diverged).value == pytest.approx(1000.0 * (1 + 2 + 1))
    assert tuning.Bound("m", 1.0, None).violation(-3.0) == 4.0
    assert tuning.Bound("m", None, -10.0).violation(-5.0) == 0.5
    assert math.isinf(tuning.Bound("m", None, 0.0).violation(float("nan")))


def _write_tmp(text: str):
    import tempfile
    from pathlib import Path

    d = Path(tempfile.mkdtemp())
    return _write(d, text)


GOOD = {"name": "name: bad\n", "set": "set: [horizon=0.01]\n",
        "space": "space:\n  observer.y2: {range: [50.0, 3000.0]}\n",
        "objective": "objective: {minimize: overall.peak_control}\n", "trials": "trials: 2\n"}
BAD = [  # (the lines that replace GOOD's, None: drop that key), the message
    ({"objective": None}, "objective: required key is missing"),
    ({"colour": "colour: red\n"}, "colour: unknown key"),
    ({"space": "space:\n  observer.y2: {range: [3000.0, 50.0]}\n"},
     "space.observer.y2.range: expected [low, high] with low < high"),
    ({"space": "space:\n  observer.y2: {range: [0.0, 50.0], log: true}\n"},
     "a log range needs low > 0"),
    ({"space": "space:\n  observer.y2: {ranges: [1.0, 2.0]}\n"}, "space.observer.y2"),
    ({"space": "space:\n  observer.y2: {range: [-5.0, 50.0]}\n"},
     "makes an invalid scenario"),
    ({"space": "space:\n  observer.why: {range: [1.0, 2.0]}\n"}, "space.observer.why"),
    ({"space": "space:\n  observer.sees_attack: {choice: [true, false]}\n",
      "sampler": "sampler: cmaes\n"}, "cmaes searches float ranges only"),
    ({"sampler": "sampler: grid\n"}, "unknown sampler 'grid'"),
    ({"constraints": "constraints:\n  overall.peak_control: {below: 3}\n"},
     "constraints.overall.peak_control.below: unknown key"),
    ({"trials": "trials: 0\n"}, "trials: expected an integer in 1..10000"),
    ({"objective": "objective: {minimize: overall.no_such_metric}\n"},
     "no metric 'overall.no_such_metric'"),
    ({"set": "set: [horizon=-1]\n"}, "horizon"),
    # a horizon with no control step in it: run refuses it, so every trial failed
    ({"set": "set: [horizon=1.0e-9]\n"}, "horizon: 1e-09 s holds no control step"),
    ({"space": "space:\n  horizon: {choice: [0.01, 1.0e-9]}\n"},
     "space.horizon: 1e-09 makes an invalid scenario: horizon: 1e-09 s holds no control step"),
    # sizes and weights that made the search hang (every value NaN, asked again for ever;
    # a batch of 10**9 asks): refused at the key
    ({"penalty": "penalty: .nan\n"}, "penalty: expected a finite number in (0, 1e+12], got nan"),
    ({"penalty": "penalty: .inf\n"}, "penalty: expected a finite number in (0, 1e+12], got inf"),
    ({"penalty": "penalty: 1.0e+300\n"}, "penalty: expected a finite number"),
    ({"trials": "trials: 1000000000\nbatch: 1000000000\n"},
     "trials: expected an integer in 1..10000, got 1000000000"),
    ({"batch": "batch: 1000000000\n"}, "batch: expected an integer in 1..256"),
    ({"space": "space:\n  seed: {range: [0, 1000000000000000000000000000000]}\n"},
     "space.seed.range: expected [low, high] with low < high; 1000000000000000000000000000000"),
    # metrics that are not numbers: refused before any work, not a TypeError after it
    ({"objective": "objective: {minimize: contacts.robots}\n"},
     "objective.minimize: contacts.robots is not a number in metrics.json (it is str"),
    ({"constraints": "constraints:\n  controller: {max: 1}\n"},
     "constraints.controller: controller is not a number in metrics.json"),
    ({"objective": "objective: {minimize: timing.loop_seconds}\n"},
     "objective.minimize: timing.loop_seconds is a measurement of the machine"),
]


@pytest.mark.parametrize("change, message", BAD)
def test_bad_tune_files_are_one_line_exit_2_and_write_nothing(tmp_path, capsys, change,
                                                              message, restore_signals):
    parts = {**GOOD, **change}
    path = _write(tmp_path, "".join(v for v in parts.values() if v is not None))
    out = tmp_path / "out"
    assert cli.main(["tune", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_out_must_be_a_tune_folder(tmp_path, capsys, restore_signals):
    path = _write(tmp_path, "".join(GOOD.values()))
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    assert cli.main(["tune", str(path), "--out", str(mine), "--quiet"]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]


def test_load_errors_name_the_key_path(tmp_path):
    path = _write(tmp_path, "name: x\nspace: {controller.gamma: {choice: []}}\n"
                  "objective: {minimize: overall.peak_control}\ntrials: 1\n")
    with pytest.raises(ScenarioError, match=r"space\.controller\.gamma\.choice"):
        tuning.load(path)
    dup = tmp_path / "dup.yaml"
    dup.write_text("name: x\nname: y\n")
    with pytest.raises(ScenarioError, match="duplicate key"):
        tuning.load(dup)


def test_sampler_choice():
    t = tuning.load(_write_tmp(TINY.format(trials=3)))
    assert type(tuning.sampler(t, 0)).__name__ == "TPESampler"
    only_floats = TINY.format(trials=3).replace(
        "  observer.start_at_sensed: {choice: [false, true]}\n", "")
    t = tuning.load(_write_tmp(only_floats))
    assert type(tuning.sampler(t, 0)).__name__ == "CmaEsSampler"


@pytest.mark.slow
def test_ray_executor_gives_the_local_trials(tmp_path, restore_signals):
    pytest.importorskip("ray")
    path = _write(tmp_path, TINY.format(trials=2))
    runs = {}
    for executor in ("local", "ray"):
        out = tmp_path / executor
        assert cli.main(["tune", str(path), "--executor", executor, "--workers", "2",
                         "--out", str(out), "--quiet"]) == 0
        runs[executor] = [_stable(r) for r in _rows(out / "trials.csv")]
    assert runs["local"] == runs["ray"] and len(runs["ray"]) == 2


@pytest.mark.slow
def test_paper_observer_search_meets_every_claim(tmp_path, restore_signals):
    """The shipped search, end to end (2-13 min on 2 shared cores): on the robots' physical
    motion its best trial meets every constraint (the paper's claims, estimated and true)
    and its max true error is no larger than that of paper_tuned.yaml's four changes run over
    the search's own horizon."""
    import json

    out = tmp_path / "tune"
    assert cli.main(["tune", str(paths.SCENARIOS / "tune" / "paper_observer.yaml"), "--out",
                     str(out), "--quiet"]) == 0
    rows = _rows(out / "trials.csv")
    row = next(r for r in rows if f"Best trial {r['trial']} " in (out / "best.yaml").read_text())
    assert row["feasible"].lower() == "true"
    assert row["overall.envelope_exits_true"] == "0"
    assert float(row["overall.convergence_time_true"]) <= 2.0
    assert row["overall.envelope_violations_estimated"] == "0"
    tuned = tmp_path / "tuned"
    assert cli.main(["run", str(paths.SCENARIOS / "paper_tuned.yaml"), "--set", "horizon=12.0",
                     "--no-video", "--no-figures", "--no-report", "--quiet", "--out",
                     str(tuned)]) == 0
    m = json.loads((tuned / "metrics.json").read_text())["overall"]
    assert float(row["overall.max_pos_error_after_T_phi"]) <= m["max_pos_error_after_T_phi"]
    assert "Trial " in (out / "tune.md").read_text() and "(feasible)" in (
        out / "tune.md").read_text()


@pytest.mark.slow
def test_paper_tuned_report_says_what_holds_on_the_true_error(tmp_path, restore_signals):
    """The true-error verdicts hold on the physical motion, recomputed from the run folder
    by plain numpy (tests/physical_audit.py, which does not use the metrics); on the
    velocity state s1 the pinned follower (robot 3) stays ~r1 off (docs/tuning.md)."""
    import json

    from tests.physical_audit import audit

    out = tmp_path / "run"
    assert cli.main(["run", str(paths.SCENARIOS / "paper_tuned.yaml"), "--no-video",
                     "--no-figures", "--quiet", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    o, f = m["overall"], m["followers"]
    half = 0.5 * o["formation_spacing"]
    assert o["envelope_violations_estimated"] == 0 and o["convergence_time_estimated"] <= 2.0
    assert o["max_pos_error_after_T_phi"] <= half
    independent = audit(out, paths.SCENARIOS / "paper_tuned.yaml")
    phys, s1 = independent["physical"], independent["s1"]
    assert phys["exits"] == 0 == o["envelope_exits_true"]
    assert max(phys["into_theta_T"].values()) <= 2.0 and o["convergence_time_true"] <= 2.0
    assert abs(max(phys["into_theta_T"].values()) - o["convergence_time_true"]) <= 0.01
    for name, v in f.items():     # central differences against the logged rate: O(dt a)
        assert abs(phys["max_abs_sigma_after_T_phi"][name]
                   - v["max_abs_sigma_after_T_phi"]) <= 0.02, name
    assert independent["max_b0_after_T_phi"] == pytest.approx(o["max_pos_error_after_T_phi"])
    # on s1 only the pinned follower's sigma leaves the envelope (docs/tuning.md, point 3)
    assert s1["exits"] > 0 and s1["into_theta_T"]["follower_3"] is None
    assert abs(s1["exits"] - o["envelope_exits_true_s1"]) <= 0.001 * s1["exits"] + 2
    assert f["follower_3"]["envelope_exits_true_s1"] == o["envelope_exits_true_s1"]
    text = (out / "REPORT.md").read_text()
    for claim in ("PPC satisfied", "Convergence within T_phi", "Small max formation error"):
        assert re.search(rf"\| {claim}[^\n]*\| \*\*holds\*\* \|", text), claim
    assert "3 of 3 hold" in text and "the innovation rejects it" in text
    assert "by follower: follower_3 " in text and "not by T_phi: follower_3;" in text


FLOATS = """name: floats
set: [horizon=0.1, performance.T_phi=0.05]
space:
  observer.y2: {range: [50.0, 3000.0], log: true}
  controller.gamma: {range: [2.0, 8.0]}
objective: {minimize: overall.max_pos_error_after_T_phi}
constraints:
  overall.peak_control: {max: 200.0}
trials: 6
batch: 2
seed: 3
"""
"""A float-only space: sampler auto is CMA-ES (the batch after the first tells a generation)."""


@pytest.fixture(scope="module")
def floats_run(tmp_path_factory):
    """An uninterrupted 6-trial CMA-ES tune: (tune file, folder)."""
    import signal

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    tmp = tmp_path_factory.mktemp("floats")
    path = _write(tmp, FLOATS)
    assert cli.main(["tune", str(path), "--out", str(tmp / "a"), "--workers", "1",
                     "--quiet"]) == 0
    for s, handler in saved.items():
        signal.signal(s, handler)
    return path, tmp / "a"


def _glued(data: bytes) -> bytes:
    """A cut last line with the next append glued onto it (what Optuna's own reader then
    let happen: every later open failed)."""
    lines = data.splitlines(keepends=True)
    return b"".join(lines[:-2]) + lines[-2][:-30] + lines[-1]


def _inside(data: bytes) -> bytes:
    lines = data.splitlines(keepends=True)
    mid = len(lines) * 2 // 3
    return b"".join(lines[:mid]) + b'{"op_code": 6, "trial_id": \n' + b"".join(lines[mid + 1:])


JOURNAL_DAMAGE = {"a cut last line": lambda d: d[:-40], "a cut line appended to": _glued,
                  "a damaged line inside": _inside,
                  "damage from the first line": lambda d: b"\x00" + d[1:]}


def _copy_of(floats_run, tmp_path):
    """(tune file, the uninterrupted folder, a copy of it, the copy's journal)."""
    import shutil

    from fptfc_mj.studies.tune import journal

    path, whole = floats_run
    out = tmp_path / "b"
    shutil.copytree(whole, out)
    return path, whole, out, out / journal.JOURNAL


@pytest.mark.parametrize("damage", JOURNAL_DAMAGE)
def test_a_damaged_journal_is_recovered_and_the_rerun_equals_an_uninterrupted_run(
        tmp_path, capsys, floats_run, damage, restore_signals):
    path, whole, out, j = _copy_of(floats_run, tmp_path)
    j.write_bytes(JOURNAL_DAMAGE[damage](j.read_bytes()))
    capsys.readouterr()
    assert cli.main(["tune", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "was cut or damaged at line" in err[0] and \
        "complete trials (the study rebuilt from them)" in err[0], err
    assert [_stable(r) for r in _rows(out / "trials.csv")] == \
        [_stable(r) for r in _rows(whole / "trials.csv")]
    assert (out / "best.yaml").read_text() == (whole / "best.yaml").read_text()
    loaded = tuning.journal.load(j)                     # whole again, numbered as asked
    assert not loaded.damaged and [t.number for t in loaded.trials] == list(range(6))
    assert [t.user_attrs["index"] for t in loaded.trials] == list(range(6))
    capsys.readouterr()
    assert cli.main(["tune", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert capsys.readouterr().err == ""         # nothing left to recover


def _edit_trial(data: bytes, pattern: str, new: str, trial: int = 2) -> bytes:
    """The journal with ``pattern`` replaced by ``new`` in the first line of trial
    ``trial`` that has it (an edit that leaves every line whole JSON)."""
    lines = data.decode().splitlines(keepends=True)
    for i, line in enumerate(lines):
        if f'"trial_id":{trial},' in line and re.search(pattern, line):
            lines[i] = re.sub(pattern, new, line, count=1)
            return "".join(lines).encode()
    raise AssertionError(f"no line of trial {trial} has {pattern}")


JOURNAL_EDITS = {  # an edit each, and what the line says of trial 2
    "a told value made NaN": (r'"values":\[[^\]]*\]', '"values":[NaN]',
                              "has a told value that is not finite (nan)"),
    "a told value made another number": (r'"values":\[[^\]]*\]', '"values":[1e-9]',
                                         "has a told result that does not match its digest"),
    "a parameter outside its range": (r'"param_value_internal":[^,]*,',
                                      '"param_value_internal":1e308,',
                                      "has space.observer.y2 = 1e+308, outside the space"),
    "params unlike the parameters": (r'"controller.gamma":[0-9.e+-]+\}',
                                     '"controller.gamma":7.5}',
                                     "has params that are not those of its parameters"),
}


@pytest.mark.parametrize("edit", JOURNAL_EDITS)
def test_an_edited_told_result_is_not_trusted_and_the_rerun_equals_an_uninterrupted_run(
        tmp_path, capsys, floats_run, edit, restore_signals):
    # each edit left the journal whole JSON: it was taken, and changed the best trial
    # and best.yaml without a word (a NaN, a smaller value, a parameter of 1e308)
    path, whole, out, j = _copy_of(floats_run, tmp_path)
    pattern, new, said = JOURNAL_EDITS[edit]
    j.write_bytes(_edit_trial(j.read_bytes(), pattern, new))
    assert not tuning.journal.load(j).damaged                  # the replay alone cannot see it
    capsys.readouterr()
    assert cli.main(["tune", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"study.journal: trial 2 {said}, not trusted from its batch " \
        "on; recovered 2 complete trials" in err[0], err
    assert [_stable(r) for r in _rows(out / "trials.csv")] == \
        [_stable(r) for r in _rows(whole / "trials.csv")]
    assert (out / "best.yaml").read_text() == (whole / "best.yaml").read_text()


def test_a_study_of_an_earlier_version_without_digests_resumes_as_it_is(
        tmp_path, capsys, floats_run, restore_signals):
    path, whole, out, j = _copy_of(floats_run, tmp_path)
    lines = j.read_bytes().splitlines(keepends=True)
    kept = [x for x in lines if b'"user_attr":{"digest":' not in x]
    assert len(kept) == len(lines) - 6                  # one digest per trial
    j.write_bytes(b"".join(kept))
    capsys.readouterr()
    assert cli.main(["tune", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert capsys.readouterr().err == ""                # nothing recovered, nothing rerun
    assert j.read_bytes().startswith(b"".join(kept))     # not rebuilt: appended to only
    assert [_stable(r) for r in _rows(out / "trials.csv")] == \
        [_stable(r) for r in _rows(whole / "trials.csv")]


def test_an_installation_without_its_assets_is_exit_7_before_anything_is_written(
        tmp_path, monkeypatch, capsys):
    """The probe run's failure read as a missing metric: 'no metric ... overall metrics
    are: ' (an empty list), exit 2. It is the installation's line, exit 7."""
    path = _write(tmp_path, TINY.format(trials=2))
    monkeypatch.setattr(paths, "ASSETS", tmp_path / "no-assets")
    out = tmp_path / "out"
    rc = cli.main(["tune", str(path), "--workers", "1", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 7 and err.count("\n") == 1 and "no assets folder" in err, err
    assert not out.exists()
