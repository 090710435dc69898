"""fptfc-mj tune used the wrong way over days: a searched key whose inner values are invalid,
a tune file edited between runs, a study started again, a study file given as the base."""

from __future__ import annotations

import shutil

import optuna
import pytest

from fptfc_mj import cli, paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.studies import tune as tuning

TEXT = """name: adv
base: {base}
set: [horizon=0.05, performance.T_phi=0.02]
space:
{space}objective: {{minimize: overall.peak_control}}
trials: {trials}
batch: 2
seed: 1
"""
GAMMA = "  controller.gamma: {range: [2.0, 8.0]}\n"


def _file(tmp_path, name="t.yaml", *, space=GAMMA, trials=2, base=None):
    path = tmp_path / name
    path.write_text(TEXT.format(base=base or paths.SCENARIOS / "paper.yaml", space=space,
                                trials=trials))
    return path


def _tune(path, out) -> int:
    return cli.main(["tune", str(path), "--out", str(out), "--workers", "1", "--quiet"])


def test_every_trial_an_invalid_scenario_is_a_report_and_exit_1(tmp_path, capsys,
                                                              restore_signals):
    # the range's ends are whole numbers of 1 ms steps, the values between them are not:
    # each trial fails as an invalid scenario; best.yaml of one used to end the command in
    # exit 2 after the search, with no tune.md; then it exited 0, though nothing ran
    path = _file(tmp_path, space="  horizon: {range: [0.02, 0.05]}\n")
    out = tmp_path / "out"
    assert _tune(path, out) == 1, capsys.readouterr().err
    assert not (out / "best.yaml").exists()
    text = (out / "tune.md").read_text()
    assert "every trial failed" in text and "not a whole number of physics steps" in text
    assert "No `best.yaml`" in text
    # the file has no constraints: tune.md claims none was met, and has no table of them
    assert "Constraints: none." in text and "| constraint |" not in text
    assert "Each constraint" not in text and "No trial ran to the end" in text


def test_an_objective_null_in_every_trial_is_no_best_trial_and_exit_1(tmp_path, capsys,
                                                                     restore_signals):
    # the horizon ends before T_phi: the after-T_phi objective is null in every trial; the
    # tune said "Trial 0 (feasible): `...` = ." with a best.yaml of trial 0 and exited 0,
    # a search that compared nothing presented as a result
    path = _file(tmp_path)
    path.write_text(path.read_text().replace("performance.T_phi=0.02", "performance.T_phi=1.0")
                    .replace("overall.peak_control", "overall.max_pos_error_after_T_phi"))
    out = tmp_path / "out"
    assert _tune(path, out) == 1, capsys.readouterr().err
    assert "no trial has a value of it" in capsys.readouterr().out
    assert not (out / "best.yaml").exists()
    text = (out / "tune.md").read_text()
    assert "(feasible)" not in text and "No `best.yaml`" in text, text
    assert "no trial has a value of `overall.max_pos_error_after_T_phi`" in text, text
    assert "= n/a." in text, text


def test_a_study_started_again_leaves_no_best_yaml_of_the_old_one(tmp_path, restore_signals):
    path = _file(tmp_path)
    out = tmp_path / "out"
    assert _tune(path, out) == 0 and (out / "best.yaml").is_file()
    (out / tuning.journal.JOURNAL).unlink()          # the study is gone; trials.csv is kept
    tune = tuning.load(path)
    outcome = tuning.run(tune, out, stop=lambda: True)   # stopped before its first batch
    tuning.write_all(out, tune, outcome.study, outcome.trials, "")
    assert not (out / "best.yaml").exists()
    assert "No trial has finished yet." in (out / "tune.md").read_text()


def _trial(index: int, value: float, status: str, feasible: bool = False):
    return optuna.trial.create_trial(value=value, user_attrs={
        "index": index, "status": status, "feasible": feasible})


def test_best_is_a_trial_that_ran_before_one_that_failed():
    # an objective beyond the penalty (peak control 5000 against 1000 * 2 for a failure)
    ok, diverged, failed = (_trial(0, 5000.0, "ok"), _trial(1, 3000.0, "diverged"),
                            _trial(2, 2000.0, "failed"))
    assert tuning.best([ok, diverged, failed]) is ok
    assert tuning.best([diverged, failed]) is diverged
    assert tuning.best([failed]) is failed
    assert tuning.best([ok, _trial(3, 9000.0, "ok", feasible=True)]).user_attrs["index"] == 3


@pytest.mark.parametrize("edit, named", [
    (lambda t: t.replace("[2.0, 8.0]", "[2.0, 9.0]"), "space: "),
    (lambda t: t.replace("peak_control", "rms_control"), "objective: "),
    (lambda t: t.replace("seed: 1", "seed: 2"), "seed: "),
    (lambda t: t.replace("horizon=0.05", "horizon=0.04"), "set: "),
])
def test_a_refused_resume_names_what_changed(tmp_path, capsys, restore_signals, edit, named):
    path = _file(tmp_path)
    out = tmp_path / "out"
    assert _tune(path, out) == 0
    before = (out / "trials.csv").read_bytes()
    path.write_text(edit(path.read_text()))
    capsys.readouterr()
    assert _tune(path, out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"error: {named}" in err, err
    assert "made with another " + named.rstrip(": ") in err, err
    assert (out / "trials.csv").read_bytes() == before


def test_an_edited_base_scenario_is_named(tmp_path, capsys, restore_signals):
    base = tmp_path / "paper.yaml"
    shutil.copy(paths.SCENARIOS / "paper.yaml", base)
    path = _file(tmp_path, base=base)
    out = tmp_path / "out"
    assert _tune(path, out) == 0
    text = base.read_text()
    base.write_text(text.replace("\nseed: 0\n", "\nseed: 77\n", 1))
    capsys.readouterr()
    assert _tune(path, out) == 2
    err = capsys.readouterr().err
    assert "error: base: " in err and "another base (the base scenario's content)" in err
    # a key of the base given twice: its key and its file named, not only the lines
    base.write_text(text + "\nseed: 77\n")
    assert _tune(path, out) == 2
    err = capsys.readouterr().err
    assert "base: duplicate key" in err and f"(seed in '{base}')" in err, err


def test_a_lowered_trials_keeps_the_study_and_says_so(tmp_path, restore_signals):
    out = tmp_path / "out"
    assert _tune(_file(tmp_path, trials=4), out) == 0
    assert _tune(_file(tmp_path, "fewer.yaml", trials=2), out) == 0
    text = (out / "tune.md").read_text()
    assert "4 of 2" not in text and "4 trials (the file asks for 2" in text
    assert len((out / "trials.csv").read_text().splitlines()) == 5


@pytest.mark.parametrize("what", ["tune", "sweep"])
def test_a_study_file_as_the_base_is_named_as_one(tmp_path, capsys, restore_signals, what):
    inner = _file(tmp_path, "inner.yaml") if what == "tune" else tmp_path / "inner.yaml"
    if what == "sweep":
        inner.write_text(f"name: s\nbase: {paths.SCENARIOS / 'paper.yaml'}\n"
                         "grid: {controller.gamma: [2.0, 3.0]}\n")
    path = _file(tmp_path, base=inner)
    out = tmp_path / "out"
    assert _tune(path, out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "error: base: " in err and "is a sweep or tune file" in err, err
    assert not out.exists()


@pytest.mark.parametrize("damage", ["deleted", "emptied"])
def test_a_lost_study_beside_its_trials_csv_is_refused(tmp_path, capsys, restore_signals,
                                                       damage):
    # it started the search again, silently, and replaced trials.csv (a Ctrl-C on the way:
    # with fewer trials than it held)
    path = _file(tmp_path)
    out = tmp_path / "out"
    assert _tune(path, out) == 0
    journal = out / tuning.journal.JOURNAL
    if damage == "deleted":
        journal.unlink()
    else:
        journal.write_bytes(b"")
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    assert _tune(path, out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds trials.csv (2 rows) but not their study" in err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    (out / "trials.csv").unlink()                     # moved away: the search starts again
    assert _tune(path, out) == 0 and len((out / "trials.csv").read_text().splitlines()) == 3


@pytest.mark.parametrize("item", ["horizon", "a..b=1"])
def test_a_malformed_set_item_names_set_not_the_option(tmp_path, item):
    path = _file(tmp_path)
    path.write_text(path.read_text().replace("set: [horizon=0.05, ", f"set: [{item}, "))
    with pytest.raises(ScenarioError) as exc:
        tuning.load(path)
    assert exc.value.path == "set", exc.value
