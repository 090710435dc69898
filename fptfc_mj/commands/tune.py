"""fptfc-mj tune: a seeded, resumable Optuna search over scenario keys (docs/tuning.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fptfc_mj.commands import common

HELP = ("search scenario keys for the best metrics (Optuna, batched runs, resumable); "
        "trials.csv, best.yaml, tune.md, plots")
#: what the CLI's exit-4 line says is left when an output cannot be written
KEPT_ON_OUTPUT_ERROR = ("the trials finished before it are kept in the study; rerun the same "
                        "command to resume it")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("tune", help="tune YAML file, or a shipped one's name such as "
                   "paper_observer (see docs/tuning.md)")
    common.add_executor_arguments(p)
    p.add_argument("--out", type=Path, help="output folder (default renders/tune/<name>/)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def main(args) -> int:
    """0 when a trial ran; 1 when every trial failed or none has a value of the objective
    (no best.yaml: as a sweep with a failed variant); 130/143 when stopped (a rerun
    resumes)."""
    import time

    from fptfc_mj.output import files
    from fptfc_mj.studies import tune as tuning
    from fptfc_mj.studies.sweep import folder

    tune = tuning.load(args.tune)
    workers = common.executor_options(args)
    out = common.destination(args.out, Path("renders") / "tune" / tune.name, kind="tune")
    # one tune at a time in a folder, and never through a link: refused at once
    writer = folder.Writer(out, "tune")
    writer.check()
    folder.refuse_links(out, [f for f in tuning.OUTPUT_FILES if f != tuning.journal.OPTUNA_LOCK])
    tuning.report.check_study_kept(out)
    tuning.check_metrics(tune, tuning.probe(tune))      # a three-step run of the base
    common.check_cluster(args)           # a bounded wait, before anything is written
    # absent, empty or a tune folder the project wrote (OutputError, exit 2, otherwise);
    # every file is listed in the folder's marker before it is written
    owned = files.OwnedFolder(out, "tune")
    owned.claim(*tuning.OUTPUT_FILES)
    with writer:
        return _search(args, tune, owned, workers, tuning, time.perf_counter())


def _search(args, tune, owned, workers: int, tuning, start: float) -> int:
    import time

    out = owned.path

    stop = common.StopFlag().install()

    def progress(done: int, total: int) -> None:
        if not args.quiet:
            print(f"tune {tune.name}: {done}/{total} trials, {time.perf_counter() - start:.0f} s",
                  file=sys.stderr)

    try:
        outcome = tuning.run(tune, out, executor=args.executor, workers=workers,
                             address=args.address, stop=stop, progress=progress)
        trials, study = outcome.trials, outcome.study
        note = (f"This run: {outcome.ran} trials in {outcome.seconds:.0f} s ({args.executor}, "
                f"{workers} workers), {outcome.resumed} resumed from the study."
                + (f" Recovered: {outcome.note}." if outcome.note else ""))
        stopped = stop() or outcome.stopped
    except KeyboardInterrupt:       # a worker stopped by the signal: the batch is lost
        study, _ = tuning.open_study(tune, out)
        trials = sorted(tuning.completed(study), key=lambda t: t.user_attrs["index"])
        note = f"This run was stopped after {time.perf_counter() - start:.0f} s."
        stopped = True
    if stopped:
        note += f" Stopped with {len(trials)} of {tune.trials} trials: rerun to resume."
    owned.unseal(*tuning.report.FILES)
    tuning.write_all(out, tune, study, trials, note)
    owned.seal(*tuning.report.FILES)    # a summary edited since is not overwritten by a rerun
    top = tuning.best(trials)
    best_text = ("no trial finished" if top is None else
                 f"best trial {top.user_attrs['index']}: {tune.objective} = "
                 f"{common.fmt(top.user_attrs.get('objective'))}"
                 + ("" if top.user_attrs.get("feasible") else
                    " (no trial feasible)" if tuning.report.measured(trials) else
                    " (no trial has a value of it; no best.yaml)"))
    print(f"wrote {out}/tune.md — {len(trials)} trials; {best_text}; {note}")
    if stopped:
        return stop.exit_code() or 130
    # every trial an invalid scenario or an error, or the objective null in every trial:
    # the search found nothing to use
    return common.EXIT_OK if tuning.report.found(trials) else common.EXIT_FAILED
