"""Sweep files, the engine (batches, records, resume, failures), reports and executors."""

from __future__ import annotations

import csv
import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from fptfc_mj import cli, paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.output import metrics
from fptfc_mj.sim.core import Simulation
from fptfc_mj.studies.sweep import engine, records, spec
from tests.conftest import paper_with


def _write(tmp_path, text: str):
    path = tmp_path / "s.yaml"
    path.write_text(f"base: {paths.SCENARIOS / 'paper.yaml'}\n" + text)
    return path


TINY = """name: tiny
set: [horizon=0.05]
grid:
  performance.T_phi: [1.0, 3.0]
  attacks[0].kind: [sinusoid, ramp]
plot: [overall.peak_control]
"""


def test_grid_is_the_product_and_ids_are_stable(tmp_path):
    s = spec.load(_write(tmp_path, TINY))
    assert [v.params for v in s.variants] == [
        {"performance.T_phi": 1.0, "attacks[0].kind": "sinusoid"},
        {"performance.T_phi": 1.0, "attacks[0].kind": "ramp"},
        {"performance.T_phi": 3.0, "attacks[0].kind": "sinusoid"},
        {"performance.T_phi": 3.0, "attacks[0].kind": "ramp"}]
    assert [v.id for v in spec.load(_write(tmp_path, TINY)).variants] == \
        [v.id for v in s.variants]
    data = s.scenario_data(s.variants[1].params)
    assert data["horizon"] == 0.05 and data["attacks"][0]["kind"] == "ramp"


def test_sample_is_seeded(tmp_path):
    text = """name: r
sample:
  count: 6
  seed: 5
  keys:
    controller.gamma: {uniform: [2.0, 8.0]}
    seed: {integers: [0, 100]}
    attacks[0].robots: {choice: [[4], [7]]}
"""
    a = spec.load(_write(tmp_path, text))
    b = spec.load(_write(tmp_path, text))
    assert [v.params for v in a.variants] == [v.params for v in b.variants]
    gammas = [v.params["controller.gamma"] for v in a.variants]
    assert len(set(gammas)) == 6 and all(2.0 <= g < 8.0 for g in gammas)
    assert all(v.params["attacks[0].robots"] in ([4], [7]) for v in a.variants)
    c = spec.load(_write(tmp_path, text.replace("seed: 5", "seed: 6")))
    assert [v.params for v in c.variants] != [v.params for v in a.variants]


@pytest.mark.parametrize("text, where", [
    ("name: x\ngrid: {a.b: []}\n", "grid.a.b"),
    ("name: x\ngrids: {}\n", "grids"),
    ("name: x\nsample: {count: 2, keys: {seed: {integers: [0, 9]}}}\n", "sample.seed"),
    ("name: x\nsample: {count: 2, seed: 1, keys: {seed: {normal: [0, 9]}}}\n",
     "sample.keys.seed"),
    ("name: x\nbatch: 0\ngrid: {seed: [1]}\n", "batch"),
])
def test_bad_sweep_files_name_the_key(tmp_path, text, where):
    with pytest.raises(ScenarioError) as err:
        spec.load(_write(tmp_path, text))
    assert err.value.path == where


@pytest.mark.parametrize("args, text, where", [
    (["--horizon", "1e-9"], TINY, "set"),
    ([], TINY.replace("horizon=0.05", "horizon=1.0e-9"), "set"),
    ([], TINY.replace("performance.T_phi: [1.0, 3.0]", "horizon: [0.05, 1.0e-9]"),
     "grid.horizon"),
])
def test_a_horizon_with_no_control_step_is_refused_before_anything_is_written(
        tmp_path, capsys, args, text, where):
    # run and check refuse it (exit 2); the sweep ran every variant to a failed record
    out = tmp_path / "out"
    assert cli.main(["sweep", str(_write(tmp_path, text)), "--out", str(out), "--quiet",
                     "--workers", "1", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"error: {where}: " in err, err
    assert "1e-09 s holds no control step" in err and not out.exists()


def test_sweep_rows_equal_single_runs_resume_and_record_failures(tmp_path):
    text = TINY.replace("[1.0, 3.0]", "[1.0, -3.0]")        # T_phi = -3 is invalid
    s = spec.load(_write(tmp_path, text))
    out = tmp_path / "out"
    first = engine.run(s, out, workers=1, progress=False)
    status = [r["status"] for r in first.records]
    assert status == ["ok", "ok", "failed", "failed"]
    assert "performance.T_phi" in first.records[2]["error"]
    # each ok row carries the metrics of an independent single run of that variant
    sc = paper_with("horizon=0.05", "performance.T_phi=1.0", "attacks[0].kind=ramp")
    want = engine.flatten(metrics.compute(Simulation(sc).run().arrays, sc))
    got = first.records[1]["metrics"]
    for key, value in want.items():
        if not key.startswith(engine.TIMING_PREFIX) and isinstance(value, float):
            assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    again = engine.run(s, out, workers=1, progress=False)
    assert (again.ran, again.skipped) == (0, 4)
    retried = engine.run(s, out, workers=1, progress=False, retry_failed=True)
    assert retried.ran == 2


def test_a_plugin_controller_that_raises_is_recorded_failed_naming_it_and_its_error(
        tmp_path):
    """The record's error names the plug-in and keeps the exception's own line (the note
    naming the plug-in, the traceback's last line, had taken its place)."""
    import fptfc_mj
    from fptfc_mj.controllers import builtin

    def factory(scenario, followers):
        controller = builtin.BUILTIN["fptfc"](scenario, followers)

        def command(ref, received=None):
            raise RuntimeError("no weights file")

        controller.command = command
        return controller

    fptfc_mj.register_controller("sweep_raises", factory)
    s = spec.load(_write(tmp_path, "name: raises\nset: [horizon=0.05]\n"
                                   "grid:\n  controller.kind: [sweep_raises]\n"))
    (record,) = engine.run(s, tmp_path / "out", workers=1, progress=False).records
    assert (record["status"], record["error"]) == (
        "failed", "controller.kind: the controller plug-in 'sweep_raises' raised in command(): "
                  "RuntimeError: no weights file")


def test_cli_writes_csv_markdown_and_plots(tmp_path):
    path = _write(tmp_path, TINY)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert "overall.max_pos_error_after_T_phi" in rows[0]
    assert "followers.follower_3.peak_control" in rows[0]
    assert "| performance.T_phi | attacks[0].kind | status |" in (out / "results.md").read_text()
    assert (out / "plot_performance.T_phi.png").stat().st_size > 1000
    assert (out / "plot_attacks_0_.kind.png").exists()
    # a rerun rewrites its summaries; one edited since is the user's: refused, kept
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    with (out / "results.md").open("a") as f:
        f.write("my notes\n")
    kept = (out / "results.md").read_text()
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out), "--quiet"]) == 2
    assert (out / "results.md").read_text() == kept


@pytest.mark.parametrize("values, where", [("[1.0, 1.0]", "grid"), ("[1, 1.0]", "grid")])
def test_repeated_grid_values_are_refused_before_any_variant_runs(tmp_path, values, where):
    # 1 and 1.0 of a float key hash to two ids but are one scenario: both ran, as two rows
    # of the same numbers in results.csv and two points of the plot
    path = _write(tmp_path, f"name: d\nset: [horizon=0.05]\ngrid:\n  performance.T_phi: "
                  f"{values}\n")
    with pytest.raises(ScenarioError) as err:
        spec.resolve(spec.load(path))
    assert err.value.path == where and "the same" in err.value.message, err.value


def test_a_swept_key_named_as_a_metric_column_keeps_the_metric_in_its_column(tmp_path):
    # a grid over `controller` (whole mappings) and metrics.json's `controller` (the kind):
    # both columns of results.csv showed the swept mapping, the metric's value was lost
    from fptfc_mj.studies.sweep import report

    path = _write(tmp_path, "name: c\nset: [horizon=0.05]\ngrid:\n  controller: "
                  "[{kind: fptfc, gamma: 5.0, chi: [10.0, 10.0], varrho: 1.5}]\n")
    sweep = spec.load(path)
    rec = {"id": sweep.variants[0].id, "params": sweep.variants[0].params, "status": "ok",
           "error": None, "metrics": {"controller": "fptfc", "overall.peak_control": 2.0}}
    report.write_csv(tmp_path / "results.csv", sweep, [rec])
    head, row = list(csv.reader((tmp_path / "results.csv").open()))
    assert head == ["id", "status", "error", "controller", "controller", "overall.peak_control"]
    assert json.loads(row[3]) == sweep.variants[0].params["controller"]
    assert row[4:] == ["fptfc", "2.0"]


def test_a_sweep_file_edited_to_sweep_fewer_keys_leaves_no_plot_of_the_old_key(tmp_path):
    """The plot against a key the edited file no longer sweeps was left beside results.md
    (which no longer has that column); it is removed, with its marker entry, and the folder
    stays one a rerun takes."""
    out = tmp_path / "out"
    path = _write(tmp_path, TINY)
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    assert (out / "plot_attacks_0_.kind.png").is_file()
    path.write_text(path.read_text().replace("  attacks[0].kind: [sinusoid, ramp]\n", ""))
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.glob("plot_*")) == ["plot_performance.T_phi.png"]
    marker = json.loads((out / ".fptfc-mj.json").read_text())
    assert "plot_attacks_0_.kind.png" not in marker["files"]
    assert "plot_attacks_0_.kind.png" not in marker["stamps"]
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out), "--quiet"]) == 0


def test_an_installation_without_its_assets_is_exit_7_not_failed_variants(
        tmp_path, monkeypatch, capsys):
    """Every variant was recorded failed (exit 1), and a rerun after reinstalling skipped
    them all as recorded; now the sweep stops at once with the installation's line, exit 7,
    and records nothing a rerun would skip."""
    monkeypatch.setattr(paths, "ASSETS", tmp_path / "no-assets")
    out = tmp_path / "out"
    rc = cli.main(["sweep", str(_write(tmp_path, TINY)), "--workers", "1", "--out", str(out),
                   "--quiet"])
    err = capsys.readouterr().err
    assert rc == 7 and err.count("\n") == 1 and "no assets folder" in err, err
    assert not out.exists()     # exit 7 writes nothing: not even the marker and the lock
    out.mkdir()                 # a folder that was there, empty, is kept as it was
    assert cli.main(["sweep", str(_write(tmp_path, TINY)), "--workers", "1", "--out", str(out),
                     "--quiet"]) == 7
    assert out.is_dir() and not list(out.iterdir())


def _metric_rows(out):
    rows = list(csv.DictReader((out / "results.csv").open()))
    return [{k: v for k, v in r.items() if not k.startswith(engine.TIMING_PREFIX)}
            for r in rows]


def test_ray_gives_the_local_numbers(tmp_path):
    ray = pytest.importorskip("ray")
    path = _write(tmp_path, TINY.replace("horizon=0.05", "horizon=0.02"))
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(tmp_path / "local"),
                     "--quiet"]) == 0
    assert not ray.is_initialized()
    assert cli.main(["sweep", str(path), "--executor", "ray", "--workers", "2", "--out",
                     str(tmp_path / "ray"), "--quiet"]) == 0
    local, remote = _metric_rows(tmp_path / "local"), _metric_rows(tmp_path / "ray")
    assert local == remote and len(local) == 4
    rec = json.loads(next((tmp_path / "ray" / "variants").iterdir()).read_text())
    assert rec["status"] == "ok" and np.isfinite(rec["metrics"]["overall.peak_control"])


def test_joining_ray_keeps_the_commands_sigterm_handler():
    """ray.init makes SIGTERM sys.exit(15): a SIGTERM to a Ray sweep exited 1 with Ray's
    stack dump and no line, not 143 with the records kept. The handler the command had
    before is the one after joining."""
    pytest.importorskip("ray")

    def mine(signum, frame):
        raise KeyboardInterrupt

    before = signal.signal(signal.SIGTERM, mine)
    try:
        engine._run_ray([], 1, lambda records: None, None)
        assert signal.getsignal(signal.SIGTERM) is mine
    finally:
        signal.signal(signal.SIGTERM, before)


def _stable_record(rec: dict) -> dict:
    """A record less what differs between runs of one variant (timing, so the digest)."""
    return {k: ({m: x for m, x in v.items() if not m.startswith(engine.TIMING_PREFIX)}
                if k == "metrics" else v) for k, v in rec.items() if k != "digest"}


def test_a_damaged_record_is_not_trusted_and_its_variant_runs_again(tmp_path, capsys):
    s = spec.load(_write(tmp_path, TINY))
    out = tmp_path / "out"
    engine.run(s, out, workers=1, progress=False)
    ids = [v.id for v in s.variants]
    before = {vid: json.loads(records.record_path(out, vid).read_text()) for vid in ids}
    # an edited number (still valid JSON: the old reader took it), a cut write, a record of
    # an earlier version without a digest; the fourth is left whole
    edited = dict(before[ids[0]])
    edited["metrics"] = {**edited["metrics"], "overall.peak_control": 0.0}
    records.record_path(out, ids[0]).write_text(json.dumps(edited))
    text = records.record_path(out, ids[1]).read_text()
    records.record_path(out, ids[1]).write_text(text[: len(text) // 2])
    legacy = {k: v for k, v in before[ids[2]].items() if k != "digest"}
    records.record_path(out, ids[2]).write_text(json.dumps(legacy))
    capsys.readouterr()
    again = engine.run(s, out, workers=1, progress=False)
    assert (again.ran, again.skipped, again.damaged) == (3, 1, 3)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "3 damaged variant records not trusted, run again" in err[0]
    for vid, why in zip(ids, ("content does not match its digest", "not JSON", "no digest")):
        assert f"variants/{vid}.json ({why}" in err[0]
    for vid in ids:            # rerun: the same numbers as the first run
        rec, why = records.read_record(out, vid)
        assert why is None and _stable_record(rec) == _stable_record(before[vid])


@pytest.mark.parametrize("params", [{"performance.T_phi": "garbage"},
                                    {"performance.T_phi": 3.0, "attacks[0].kind": "ramp"},
                                    {"performance.T_phi": 1, "attacks[0].kind": "sinusoid"}])
def test_a_record_with_another_variants_params_is_not_trusted(tmp_path, capsys, params):
    # the digest is unkeyed: an edit of params that recomputes it passed, the variant was
    # skipped and results.csv showed the edited params beside the numbers of the real ones
    s = spec.load(_write(tmp_path, TINY))
    out = tmp_path / "out"
    engine.run(s, out, workers=1, progress=False)
    first = s.variants[0]
    assert first.params == {"performance.T_phi": 1.0, "attacks[0].kind": "sinusoid"}
    path = records.record_path(out, first.id)
    rec = json.loads(path.read_text())
    before = _stable_record(rec)
    rec["params"] = params
    rec["digest"] = records.digest(rec)
    path.write_text(json.dumps(rec))
    capsys.readouterr()
    again = engine.run(s, out, workers=1, progress=False)
    assert (again.ran, again.skipped, again.damaged) == (1, 3, 1)
    err = capsys.readouterr().err.strip()
    assert f"variants/{first.id}.json (its params are not those of its variant)" in err
    got, why = records.read_record(out, first.id, first.params)
    assert why is None and got["params"] == first.params and _stable_record(got) == before


@pytest.mark.parametrize("edit,why", [
    ({"metrics": {"overall.peak_control": 10**400}}, "beyond a float's range"),
    ({"metrics": {"overall.peak_control": [1, 2]}}, "not a number, text or null"),
    ({"metrics": {"overall.peak_control": {"a": 1}}}, "not a number, text or null"),
    ({"metrics": {"overall.peak_control": "abc"}}, "is text, not a number"),
    ({"metrics": {"followers.3.peak_control": "abc"}}, "is text, not a number"),
    ({"steps": "many"}, "steps are not a count"),
    ({"error": 5}, "error is not text"),
])
def test_a_record_with_values_no_run_writes_is_not_trusted(tmp_path, capsys, edit, why):
    """The digest is unkeyed: a record edited with a value no run writes and its digest
    recomputed was skipped, and the rerun's plots (float(10**400)) or an --expect on it
    ('<' between a list and a number) ended in a traceback, exit 1. Such a record is
    damaged now: its variant runs again, and the sweep finishes."""
    path = _write(tmp_path, TINY)
    s = spec.load(path)
    out = tmp_path / "out"
    engine.run(s, out, workers=1, progress=False)
    first = s.variants[0]
    rec_path = records.record_path(out, first.id)
    rec = json.loads(rec_path.read_text())
    before = _stable_record(rec)
    for key, value in edit.items():
        rec[key] = {**rec[key], **value} if key == "metrics" else value
    rec["digest"] = records.digest(rec)
    rec_path.write_text(json.dumps(rec))
    got, problem = records.read_record(out, first.id, first.params)
    assert got is None and why in problem, problem
    capsys.readouterr()
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet",
                     "--expect", "overall.peak_control < 1e9"]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and f"variants/{first.id}.json (its " in err, err
    got, problem = records.read_record(out, first.id, first.params)
    assert problem is None and _stable_record(got) == before


def test_a_fifo_in_the_lock_files_place_is_refused_not_waited_on(tmp_path):
    """writer.lock replaced by a FIFO: opening it waited for a writer for ever (the sweep
    hung before its first line). One line, exit 2, now; the records are kept."""
    import subprocess
    import sys

    from fptfc_mj.studies.sweep import folder

    path = _write(tmp_path, TINY)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    records_before = sorted((out / "variants").iterdir())
    (out / folder.LOCK_FILE).unlink()
    os.mkfifo(out / folder.LOCK_FILE)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    try:
        done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "sweep", str(path),
                               "--out", str(out), "--quiet"], capture_output=True, text=True,
                              timeout=60, env=env, cwd=tmp_path)
    except subprocess.TimeoutExpired:
        pytest.fail("the sweep waited on the FIFO")
    assert done.returncode == 2, done.stderr
    assert done.stderr == (f"fptfc-mj: error: the lock file '{out / folder.LOCK_FILE}' is "
                           "not a regular file; remove it or give another --out\n")
    assert sorted((out / "variants").iterdir()) == records_before


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_sweep_keeps_its_records_says_so_and_a_rerun_resumes(
        tmp_path, capsys, monkeypatch, restore_signals, signum):
    # the line said "nothing written" while the records stayed; a SIGTERM said nothing
    path = _write(tmp_path, TINY + "batch: 1\n")
    out = tmp_path / "out"
    write = records.write_record
    written = []

    def write_then_signal(*args, **kwargs):
        write(*args, **kwargs)
        written.append(args[1]["id"])
        if len(written) == 2:               # the signal arrives after the second record
            os.kill(os.getpid(), signum)

    monkeypatch.setattr(records, "write_record", write_then_signal)
    cmd = ["sweep", str(path), "--workers", "1", "--out", str(out), "--quiet"]
    before = signal.getsignal(signal.SIGTERM)
    assert cli.main(cmd) == 128 + signum
    assert signal.getsignal(signal.SIGTERM) == before      # the command's handler is gone
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["fptfc-mj: interrupted; the variants recorded so far are kept in the "
                   "folder; rerun the same command to run the rest"]
    assert sorted(p.stem for p in (out / "variants").iterdir()) == sorted(written)
    assert all(records.read_record(out, vid)[1] is None for vid in written)
    monkeypatch.setattr(records, "write_record", write)
    assert cli.main(cmd) == 0
    assert "this run: 2 ran, 2 skipped (already recorded)" in capsys.readouterr().out


def test_a_record_that_is_a_link_is_refused(tmp_path, capsys):
    path = _write(tmp_path, TINY.replace("horizon=0.05", "horizon=0.02"))
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    for name in ("variants/" + next((out / "variants").iterdir()).name, "results.csv"):
        target = tmp_path / "elsewhere.json"
        (out / name).rename(target)
        (out / name).symlink_to(target)
        kept = target.read_bytes()
        capsys.readouterr()
        assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out),
                         "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "a symbolic link" in err[0] and name in err[0], err
        assert target.read_bytes() == kept and (out / name).is_symlink()
        (out / name).unlink()
        target.rename(out / name)


def test_plan_cuts_batches_to_the_memory_bound(tmp_path, monkeypatch):
    from fptfc_mj.scenario.derived import derived

    s = spec.load(_write(tmp_path, TINY.replace("[1.0, 3.0]", "[1.0, 2.0, 3.0]")))
    facts = derived(spec.resolve(s)[0])
    per_variant = engine.PEAK_BYTES_PER_ROBOT_STEP * facts.robots * facts.K
    assert [len(t.ids) for t in engine.plan(s, list(s.variants), 1)] == [6]
    monkeypatch.setattr(engine, "MEMORY_PER_TASK", 4 * per_variant)
    assert [len(t.ids) for t in engine.plan(s, list(s.variants), 1)] == [4, 2]
    monkeypatch.setattr(engine, "MEMORY_PER_TASK", per_variant // 2)   # one at a time
    assert [len(t.ids) for t in engine.plan(s, list(s.variants), 1)] == [1] * 6


@pytest.mark.parametrize("scenario", ["paper.yaml", "paper_realistic.yaml"])
def test_the_memory_bound_covers_a_log(scenario):
    """PEAK_BYTES_PER_ROBOT_STEP holds a variant's log three times over (the log, and the
    copies read back and judged), measured on the slide robots and the omni base."""
    from fptfc_mj.scenario import load
    from fptfc_mj.scenario.derived import derived

    sc = load(paths.SCENARIOS / scenario, ["horizon=0.02"])
    result = Simulation(sc).run()
    steps = int(result.arrays["steps"])
    per = sum(a.nbytes for k, a in result.arrays.items() if k not in ("names", "roles"))
    assert steps == derived(sc).K > 0
    assert 3 * per / (steps * derived(sc).robots) <= engine.PEAK_BYTES_PER_ROBOT_STEP


def test_a_plotted_metric_that_no_variant_has_is_said_with_the_nearest_names():
    from fptfc_mj.commands.sweep import unknown_plots

    records = [{"status": "ok", "metrics": {"overall.rms_control": 1.0, "overall.peak_control":
                                             2.0}},
               {"status": "failed", "error": "x"}]
    assert unknown_plots(("overall.rms_control",), records) == []
    assert unknown_plots(("overall.peak_control", "overall.rms_contrl"), records) == [
        "plot[1]: no variant has a metric 'overall.rms_contrl', so its column and plot are "
        "empty; did you mean overall.rms_control, overall.peak_control?"]
    assert unknown_plots(("overall.zzz",), records) == [
        "plot[0]: no variant has a metric 'overall.zzz', so its column and plot are empty"]
    assert unknown_plots(("overall.zzz",), records[1:]) == []   # nothing ran to tell


@pytest.mark.parametrize("entry", ["timing.loop_seconds", "peak_control", 3])
def test_a_plot_entry_that_is_no_variant_metric_is_named_at_its_index(tmp_path, entry):
    # the whole list was refused at "plot", naming no entry (docs/sweeps.md said a timing.*
    # entry was taken, with a warning when no variant had it)
    path = _write(tmp_path, TINY.replace("plot: [overall.peak_control]",
                                         f"plot: [overall.peak_control, {entry}]"))
    with pytest.raises(ScenarioError) as err:
        spec.load(path)
    assert err.value.path == "plot[1]" and str(entry) in err.value.message, err.value


def test_a_big_sweep_says_it_checks_its_variants_before_the_first_runs(tmp_path, capsys,
                                                                       monkeypatch):
    # 10 000 variants were ~7 minutes of silent pre-validation
    from fptfc_mj.commands import sweep as sweep_command

    path = _write(tmp_path, TINY.replace("horizon=0.05", "horizon=0.02"))
    monkeypatch.setattr(sweep_command, "ANNOUNCE_VARIANTS", 4)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("fptfc-mj: checking the 4 variants before the first runs\n"), err
    monkeypatch.setattr(sweep_command, "ANNOUNCE_VARIANTS", 5)
    assert cli.main(["sweep", str(path), "--workers", "1", "--out", str(out)]) == 0
    assert "checking the" not in capsys.readouterr().err


def test_a_ray_workers_incomplete_installation_is_exit_7_with_its_whole_line():
    """A worker's missing asset came back as a cluster failure (exit 5), its line cut at
    240 characters, where a local sweep's is the installation's line, exit 7."""
    ray = pytest.importorskip("ray")
    from fptfc_mj.errors import ClusterError, InstallationError

    line = "the installation has no assets folder '/node/" + "x" * 300 + "'; reinstall fptfc-mj"
    err = engine.worker_error(ray.exceptions.RayTaskError("run_batch", "Traceback ...",
                                                          InstallationError(line)))
    assert isinstance(err, InstallationError) and str(err) == f"on a Ray worker, {line}"
    other = engine.worker_error(ray.exceptions.RayTaskError("run_batch", "Traceback ...",
                                                            ValueError("boom")))
    assert isinstance(other, ClusterError)


def test_a_ray_workers_failure_blames_a_missing_package_only_when_it_is_missing():
    """The hint 'the node lacks fptfc-mj' came with any worker error whose text named the
    package, as every traceback of a batch does (a missing asset on a worker, say)."""
    missing = ("ray::run_batch()\n  File \"x.py\", line 1\nModuleNotFoundError: No module "
               "named 'fptfc_mj'")
    other = ("ray::run_batch()\n  File \"/site/fptfc_mj/studies/sweep/engine.py\", line 9\n"
             "fptfc_mj.errors.InstallationError: the installation is incomplete")
    assert engine.worker_failure(missing, "RayTaskError") == (
        "a Ray worker could not run a batch: ModuleNotFoundError: No module named 'fptfc_mj' "
        "(the node lacks fptfc-mj: install it on every node, docs/sweeps.md); the variants "
        "finished so far are recorded")
    assert engine.worker_failure(other, "RayTaskError") == (
        "a Ray worker could not run a batch: fptfc_mj.errors.InstallationError: the "
        "installation is incomplete; the variants finished so far are recorded")
    assert engine.worker_failure("", "RayTaskError").startswith(
        "a Ray worker could not run a batch: RayTaskError;")


def test_a_shipped_sweep_or_tune_file_runs_by_its_name(tmp_path, capsys):
    """Scenarios run by name (`run paper`); the shipped sweep and tune files did not (`sweep
    tphi`: "no sweep file 'tphi'"), though a wheel ships them where a user cannot see."""
    from fptfc_mj.studies.tune import spec as tune_spec

    out = tmp_path / "tphi"
    assert cli.main(["sweep", "tphi", "--set", "horizon=0.02", "--out", str(out),
                     "--quiet"]) == 0
    with (out / "results.csv").open() as f:
        assert len(list(csv.DictReader(f))) == 5
    assert tune_spec.load("paper_observer").path == paths.SCENARIOS / "tune" / \
        "paper_observer.yaml"
    for command, kind, shipped in (("sweep", "sweep", "attacks, tphi"),
                                   ("tune", "tune", "omni3_realistic, paper_observer, "
                                                    "paper_observer_realistic")):
        capsys.readouterr()
        assert cli.main([command, "nope", "--out", str(tmp_path / "n")]) == 2
        assert capsys.readouterr().err == (
            f"fptfc-mj: error: no {kind} file 'nope' and no shipped {kind} file of that "
            f"name; shipped: {shipped}\n")
    assert not (tmp_path / "n").exists()
