"""The search: ask a batch of trials, simulate them as variants of a sweep, tell the values.

Batches: the optimiser (Optuna, :func:`.study.sampler`) is asked for ``batch`` trials at
once (TPE with a constant liar; CMA-ES with population ``batch``); the trials become
variants and run through the sweep engine's public entry (``engine.plan`` and
``engine.execute``: those that share a scene step together in one batched ``Simulation``,
at most as many as fit in the engine's memory bound; ``local`` or ``ray`` executors); then
every result is told. Each told value is finite (:func:`.objective.evaluate`), so every
batch adds its trials and the search ends after ``trials`` of them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fptfc_mj.studies.tune.objective import evaluate
from fptfc_mj.studies.tune.spec import Tune
from fptfc_mj.studies.tune.study import (
    completed,
    next_batch,
    open_study,
    result_digest,
    sampler,
)


@dataclass
class Outcome:
    """What :func:`run` did.

    Attributes:
        trials: the study's complete trials (Optuna FrozenTrials), in order.
        study: the Optuna study (for the report's importances).
        ran: trials this run simulated; ``resumed``: complete trials it found.
        seconds: its wall time; ``stopped``: fewer than ``tune.trials`` are complete.
        note: what was recovered from the journal ('' when nothing was).
    """

    trials: list = field(default_factory=list)
    study: object = None
    ran: int = 0
    resumed: int = 0
    seconds: float = 0.0
    stopped: bool = False
    note: str = ""


def run(tune: Tune, out: Path, *, executor: str = "local", workers: int = 1,
        address: str | None = None, stop=lambda: False, progress=None, say=None) -> Outcome:
    """Ask, simulate and tell batches until ``tune.trials`` trials are complete.

    ``stop()`` is polled between batches; ``progress(done, total)`` after each; ``say``
    gets the journal's recovery line (:func:`~fptfc_mj.studies.tune.study.open_study`).
    The caller holds the folder's writer lock.
    """
    import optuna

    from fptfc_mj.studies.sweep import engine

    engine.check_executor(executor)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    study, note = open_study(tune, out, say)
    outcome = Outcome(study=study, resumed=len(completed(study)), note=note)
    dists = {k.path: k.distribution() for k in tune.space}
    start = time.perf_counter()
    while not stop():
        done = completed(study)
        if len(done) >= tune.trials:
            break
        b = next_batch(done, tune)
        study.sampler = sampler(tune, b)
        n = min(tune.batch, tune.trials - len(done))
        # the cmaes package divides by zero (harmlessly: its weights take the finite bound)
        # setting up a population below 4; nothing else in an ask divides
        with np.errstate(divide="ignore"):
            asked = [study.ask(dists) for _ in range(n)]
        variants = []
        for i, trial in enumerate(asked):
            params = {k.path: k.value(trial.params[k.path]) for k in tune.space}
            for key, value in (("index", len(done) + i), ("batch", b), ("batch_size", n),
                               ("params", _plain(params))):
                trial.set_user_attr(key, value)
            variants.append(engine.Variant(f"trial{len(done) + i:05d}", params))
        records: dict[str, dict] = {}

        def on_done(recs: list[dict], records=records) -> None:
            for r in recs:
                records[r["id"]] = r

        engine.execute(engine.plan(tune, variants, workers), on_done, executor=executor,
                       workers=workers, address=address)
        for trial, v in zip(asked, variants):
            ev = evaluate(tune, records[v.id])
            for key, value in (("status", ev.record["status"]),
                               ("error", ev.record.get("error")),
                               ("objective", ev.objective),
                               ("violations", _plain(ev.violations)),
                               ("feasible", ev.feasible),
                               ("metrics", _plain(ev.record.get("metrics", {})))):
                trial.set_user_attr(key, value)
            # the told result as the journal will hold it, so that a resume sees an edit
            trial.set_user_attr("digest", result_digest(ev.value, trial.params,
                                                        trial.user_attrs))
            told = study.tell(trial, ev.value)
            if told.state != optuna.trial.TrialState.COMPLETE:   # cannot be: the value is
                raise RuntimeError(f"trial {told.number} was not told its value "  # finite
                                   f"{ev.value!r}")
        outcome.ran += n
        if progress is not None:
            progress(len(completed(study)), tune.trials)
    outcome.seconds = time.perf_counter() - start
    outcome.trials = sorted(completed(study), key=lambda t: t.user_attrs["index"])
    outcome.stopped = len(outcome.trials) < tune.trials
    return outcome


def _plain(x):
    """JSON-safe plain data: non-finite floats become None, tuples lists, keys and other
    objects text."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if x is None or isinstance(x, (bool, int, str)):
        return x
    return str(x)


def best(trials: list):
    """The feasible trial with the smallest value, else the one of those that ran to the end
    (status ok), else of those that ran (diverged), else of all (failed: an invalid scenario,
    an error); ties: the earlier trial. A failed trial's value can be below an ok one's (an
    objective beyond ``penalty``), and it is best only where no trial ran."""
    if not trials:
        return None
    return min(trials, key=rank)


def rank(trial) -> tuple:
    """The order of :func:`best`: feasible, ok, diverged, failed; then the value and index."""
    u = trial.user_attrs
    return (not u.get("feasible"), u.get("status") != "ok", u.get("status") == "failed",
            trial.value, u["index"])
