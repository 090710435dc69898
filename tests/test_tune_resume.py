"""fptfc-mj tune as real processes: killed and resumed, two at once into one folder, a
folder whose files are links. The numbers are compared with an uninterrupted run."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fptfc_mj import cli, paths
from fptfc_mj.studies import tune as tuning
from fptfc_mj.studies.sweep import folder

SPACE = {"cmaes": "", "tpe": "  observer.start_at_sensed: {choice: [false, true]}\n"}
TEXT = """name: resume
base: {base}
set: [horizon=0.1, performance.T_phi=0.05]
space:
  observer.y2: {{range: [50.0, 3000.0], log: true}}
  controller.gamma: {{range: [2.0, 8.0]}}
{extra}objective: {{minimize: overall.max_pos_error_after_T_phi}}
constraints:
  overall.peak_control: {{max: 200.0}}
trials: 6
batch: 2
seed: 3
"""
"""sampler auto: CMA-ES for the float-only space (the default there), TPE with a choice."""
CREATE_TRIAL = b'"op_code":4,'
"""How Optuna's journal writes a trial's creation (optuna.storages.journal's op code 4)."""


def _file(tmp: Path, sampler: str) -> Path:
    path = tmp / f"{sampler}.yaml"
    path.write_text(TEXT.format(base=paths.SCENARIOS / "paper.yaml", extra=SPACE[sampler]))
    return path


def _stable_rows(out: Path) -> list[dict]:
    """trials.csv less the timing columns (they differ between runs of one trial)."""
    with open(out / "trials.csv") as f:
        return [{k: v for k, v in r.items() if not k.startswith("timing.")}
                for r in csv.DictReader(f)]


def _in_process(path: Path, out: Path) -> int:
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return cli.main(["tune", str(path), "--out", str(out), "--workers", "1", "--quiet"])
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)


def _start(path: Path, out: Path, **popen) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).resolve().parents[1])] + [p for p in os.environ.get(
            "PYTHONPATH", "").split(os.pathsep) if p]))
    return subprocess.Popen([sys.executable, "-m", "fptfc_mj.cli", "tune", str(path), "--out",
                             str(out), "--workers", "1", "--quiet"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def _wait_for_trials(proc: subprocess.Popen, journal: Path, n: int, timeout: float = 240.0):
    """Until the journal holds ``n`` created trials (the process is then inside their
    batch: asking, simulating or telling)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            if journal.read_bytes().count(CREATE_TRIAL) >= n:
                return
        except FileNotFoundError:
            pass
        if proc.poll() is not None:
            pytest.fail(f"the tune ended (exit {proc.returncode}) before trial {n - 1} "
                        f"was asked: {proc.stderr.read()[-400:]}")
        time.sleep(0.005)
    proc.kill()
    pytest.fail(f"no trial {n - 1} within {timeout} s")


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """{sampler: (tune file, folder of an uninterrupted run)}, made when first asked."""
    tmp = tmp_path_factory.mktemp("whole")
    made = {}

    def get(sampler: str):
        if sampler not in made:
            path = _file(tmp, sampler)
            assert _in_process(path, tmp / sampler) == 0
            made[sampler] = path, tmp / sampler
        return made[sampler]
    return get


@pytest.mark.parametrize("sampler, sig", [
    ("cmaes", signal.SIGKILL),
    pytest.param("tpe", signal.SIGKILL, marks=pytest.mark.slow),  # tpe: test_tune's resume
    ("cmaes", signal.SIGTERM)])
def test_a_tune_killed_in_batch_2_resumes_to_the_uninterrupted_trials(
        tmp_path, uninterrupted, sampler, sig):
    """A real ``fptfc-mj tune`` signalled once both trials of its second batch are asked;
    the rerun's trials (parameters, values, every metric) and best.yaml are the
    uninterrupted run's. SIGKILL leaves the batch's trials unfinished and the writer lock's
    file behind (the lock itself died with the process); SIGTERM ends after the batch."""
    path, whole = uninterrupted(sampler)
    out = tmp_path / "b"
    proc = _start(path, out)
    _wait_for_trials(proc, out / tuning.journal.JOURNAL, 4)
    proc.send_signal(sig)
    rc = proc.wait(timeout=240)
    loaded = tuning.journal.load(out / tuning.journal.JOURNAL)
    told = [t for t in loaded.trials if t.state.is_finished()]
    if sig == signal.SIGKILL:
        assert rc == -signal.SIGKILL and len(loaded.trials) == 4 and len(told) < 4
        assert (out / folder.LOCK_FILE).read_text().strip() == str(proc.pid)
    else:
        assert rc == 128 + sig and len(told) == 4, proc.stderr.read()[-400:]
    assert _in_process(path, out) == 0
    assert _stable_rows(out) == _stable_rows(whole)
    assert (out / "best.yaml").read_text() == (whole / "best.yaml").read_text()


def test_two_tunes_into_one_folder_the_second_is_refused_at_once(tmp_path, capsys,
                                                                 uninterrupted):
    path, whole = uninterrupted("cmaes")
    out = tmp_path / "b"
    first = _start(path, out)
    _wait_for_trials(first, out / tuning.journal.JOURNAL, 1)
    capsys.readouterr()
    assert _in_process(path, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{str(out)!r} is being written by another tune (process " \
        f"{first.pid})" in err[0], err
    assert first.wait(timeout=240) == 0, first.stderr.read()[-400:]
    assert _stable_rows(out) == _stable_rows(whole)


@pytest.fixture(scope="module")
def tune_folder(uninterrupted):
    return uninterrupted("cmaes")


@pytest.mark.parametrize("name", [f for f in tuning.OUTPUT_FILES
                                  if f != tuning.journal.OPTUNA_LOCK])
def test_a_file_of_the_folder_that_is_a_link_is_refused(tmp_path, capsys, tune_folder, name):
    """study.journal (or any other file tune writes) as a link to a file outside --out:
    exit 2, one line, the outside file untouched (it was appended through before)."""
    path, whole = tune_folder
    out = tmp_path / "b"
    shutil.copytree(whole, out)
    outside = tmp_path / "outside"
    if (out / name).exists():
        (out / name).rename(outside)
    else:
        outside.write_text("not the project's\n")
    (out / name).symlink_to(outside)
    kept = outside.read_bytes()
    capsys.readouterr()
    assert _in_process(path, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # the journal's link is refused by the tune, a sealed summary's by the folder's marker
    assert len(err) == 1 and (f"{str(out / name)!r} is a symbolic link" in err[0] or
                              f"holds {name!r}, a symbolic link where fptfc-mj wrote a file"
                              in err[0]), err
    assert outside.read_bytes() == kept and (out / name).is_symlink()


def test_a_full_disk_in_batch_2_is_exit_4_and_the_rerun_recovers(tmp_path, uninterrupted):
    """A file-size limit (RLIMIT_FSIZE, as a full disk) that cuts the journal inside the
    second batch's writes: exit 4, one line; the rerun recovers the cut journal in one line
    and ends with the uninterrupted trials."""
    import resource

    path, whole = uninterrupted("cmaes")
    data = (whole / tuning.journal.JOURNAL).read_bytes()
    third = data.index(CREATE_TRIAL, data.index(CREATE_TRIAL, data.index(CREATE_TRIAL) + 1) + 1)
    limit = third + 100                     # inside the third trial's first writes

    def small_disk():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    out = tmp_path / "b"
    proc = _start(path, out, preexec_fn=small_disk)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 4, err[-400:]
    assert err.strip().splitlines()[-1].startswith("fptfc-mj: error: ") and \
        "File too large" in err
    j = out / tuning.journal.JOURNAL
    assert j.stat().st_size == limit and not j.read_bytes().endswith(b"\n")   # a cut line
    rerun = _start(path, out)
    _, err = rerun.communicate(timeout=240)
    assert rerun.returncode == 0, err[-400:]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "study.journal was cut or damaged at line" in lines[0] and \
        "recovered 2 complete trials" in lines[0], lines
    assert _stable_rows(out) == _stable_rows(whole)
