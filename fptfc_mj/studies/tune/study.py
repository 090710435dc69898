"""The tune's Optuna study: its samplers, and how it is opened so that a rerun continues
exactly where an uninterrupted run would be.

Determinism: trials are asked in batches; the sampler of batch b is seeded from (seed, b)
(:func:`sampler`), and a study reopened after any interruption holds exactly the batches
that finished whole, numbered as they were (:func:`open_study`). A batch is whole when
every trial it asked was told; the trials of a batch cut short (a SIGKILL, a power cut, the
third Ctrl-C) are dropped and the batch is asked again. Dropping them, rather than marking
them failed as Optuna would, keeps the trial numbers of every later trial those of an
uninterrupted run, and CMA-ES seeds each ask from its trial's number
(``optuna.samplers.CmaEsSampler``: ``randint(1, 2**16) + trial.number``), so a failed trial
left in place shifted every later CMA-ES trial. With the same batches, numbers and seeds,
every sampler (TPE, CMA-ES, the independent first batch) asks what it asked before.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

from fptfc_mj.errors import ScenarioError
from fptfc_mj.studies.tune import journal
from fptfc_mj.studies.tune.spec import Tune


def sampler(tune: Tune, batch_index: int):
    """The Optuna sampler of batch ``batch_index``, seeded from (seed, batch_index)."""
    import optuna

    seed = int(np.random.SeedSequence([tune.seed, batch_index]).generate_state(1)[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if kind(tune) == "cmaes":
            # the first batch has no complete trial to infer the space from: it is sampled
            # independently (seeded), as intended, so Optuna's warning about it is off
            return optuna.samplers.CmaEsSampler(seed=seed, popsize=max(2, tune.batch),
                                                n_startup_trials=0,
                                                warn_independent_sampling=False)
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                          n_startup_trials=max(tune.batch, 8))


def kind(tune: Tune) -> str:
    """The sampler ``auto`` stands for: CMA-ES when every key is a float range, else TPE."""
    if tune.sampler != "auto":
        return tune.sampler
    return "cmaes" if all(k.continuous for k in tune.space) else "tpe"


def batch_of(trial, tune: Tune) -> int:
    """The batch a trial was asked in (studies of earlier versions: from its index)."""
    attrs = trial.user_attrs
    return int(attrs["batch"]) if "batch" in attrs else int(attrs.get("index", 0)) // tune.batch


def next_batch(trials: list, tune: Tune) -> int:
    """The index of the batch after the last whole one in ``trials`` (complete)."""
    return max((batch_of(t, tune) for t in trials), default=-1) + 1


def whole_batches(trials: list, tune: Tune) -> list:
    """The complete trials of every batch all of whose trials are complete, in order."""
    import optuna

    done = optuna.trial.TrialState.COMPLETE
    complete = [t for t in trials if t.state == done]
    count: dict[int, int] = {}
    for t in complete:
        count[batch_of(t, tune)] = count.get(batch_of(t, tune), 0) + 1
    return [t for t in complete if "batch_size" not in t.user_attrs
            or count[batch_of(t, tune)] == int(t.user_attrs["batch_size"])]


def completed(study) -> list:
    """The study's complete trials, in the order they were asked."""
    import optuna

    return [t for t in study.get_trials(deepcopy=False)
            if t.state == optuna.trial.TrialState.COMPLETE]


def open_study(tune: Tune, out: Path, say=None):
    """(study, note): the study in ``out`` (created, or loaded to resume) and a line saying
    what was recovered ('' when nothing was).

    The journal is read as far as it is whole (:func:`journal.load`); ScenarioError,
    before anything is changed, if it holds another tune file's study. When it was damaged
    or holds trials of a batch cut short, it is rebuilt with the whole batches only, and
    ``say(note)`` (default: stderr) tells so.
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    path = Path(out) / journal.JOURNAL
    loaded = journal.load(path)
    names = [s.study_name for s in loaded.studies]
    if names and names != [tune.name]:
        raise ScenarioError("", f"{out} holds the study {names[0]!r}, not {tune.name!r}; give "
                            "another --out")
    if loaded.studies:
        _check_same(tune, out, loaded.studies[0].user_attrs)
    whole = whole_batches(loaded.trials, tune)
    keep, untrusted = trusted(whole, tune)
    note = ""
    if loaded.damaged or len(keep) != len(loaded.trials):
        note = _note(tune, loaded, keep, len(loaded.trials) - len(whole), untrusted)
        # (with no whole study, not even its first line, the study starts again)
        journal.rebuild(path, tune.name, keep,
                        study=loaded.studies[0] if loaded.studies else None)
        (say or (lambda text: print(text, file=sys.stderr)))(note)
    study = optuna.create_study(study_name=tune.name, storage=journal.storage(path),
                                direction="minimize", load_if_exists=True)
    for key, value in (("fingerprint", tune.fingerprint()),
                       ("fingerprints", tune.fingerprints())):
        if study.user_attrs.get(key) is None:
            study.set_user_attr(key, value)
    return study, note


def _check_same(tune: Tune, out: Path, attrs: dict) -> None:
    """ScenarioError, naming the keys that changed, when the study (its user attributes
    ``attrs``) was made from a tune file that differs from ``tune`` in more than ``trials``
    (a study of an earlier version holds the whole fingerprint only: no key named)."""
    mark = attrs.get("fingerprint")
    if mark is None or mark == tune.fingerprint():
        return
    parts = attrs.get("fingerprints")
    changed = [k for k, v in tune.fingerprints().items()
               if parts.get(k) != v] if isinstance(parts, dict) else []
    what = ", ".join("base (the base scenario's content)" if k == "base" else k
                     for k in changed)
    raise ScenarioError(changed[0] if changed else "",
                        (f"{out} holds this tune's study made with another {what}" if changed
                         else f"{out} holds the study of a different tune file")
                        + " (only 'trials' may change between runs); give another --out")


def result_digest(value: float, params: dict, attrs: dict) -> str:
    """SHA-256 of a trial's told ``value``, the optimiser's ``params`` (their external
    values) and its user attributes but ``digest``, in canonical JSON: set as the trial's
    ``digest`` before it is told, so an edited told result in the journal is seen."""
    import hashlib
    import json

    body = {"value": value, "params": params,
            "attrs": {k: v for k, v in attrs.items() if k != "digest"}}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def trusted(trials: list, tune: Tune) -> tuple[list, str]:
    """(the trials of the batches before the first trial the journal cannot vouch for,
    why that one is not trusted: '' when every trial is).

    A replayed trial is trusted when its told value is finite, each parameter is inside
    its range or choice, its ``params`` are the scenario values of those parameters, and
    its ``digest`` matches (a trial of an earlier version has none: the other checks
    only). Anything else is an edit or damage the JSON replay cannot see, and is treated as
    damage is (:func:`open_study`): the study is rebuilt from the batches before it, so
    the trials from there on run again and come out as an uninterrupted run's."""
    for t in trials:
        why = _doubt(t, tune)
        if why:
            b = batch_of(t, tune)
            return ([u for u in trials if batch_of(u, tune) < b],
                    f"trial {t.user_attrs.get('index', t.number)} {why}")
    return trials, ""


def _doubt(trial, tune: Tune) -> str:
    """Why ``trial`` is not trusted ('' when it is); see :func:`trusted`."""
    import math

    from fptfc_mj.studies.tune.search import _plain

    value = trial.value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        return f"has a told value that is not finite ({value!r})"
    for k in tune.space:
        raw = trial.params.get(k.path)
        inside = (isinstance(raw, int) and 0 <= raw < len(k.choices)
                  if k.choices is not None else
                  isinstance(raw, (int, float)) and k.low <= raw <= k.high
                  and (not k.integer or float(raw).is_integer()))
        if isinstance(raw, bool) or not inside:
            return f"has space.{k.path} = {raw!r}, outside the space"
    asked = _plain({k.path: k.value(trial.params[k.path]) for k in tune.space})
    if trial.user_attrs.get("params") != asked:
        return "has params that are not those of its parameters"
    mark = trial.user_attrs.get("digest")
    if mark is not None and mark != result_digest(value, trial.params, trial.user_attrs):
        return "has a told result that does not match its digest"
    return ""


def _note(tune: Tune, loaded: journal.Loaded, keep: list, dropped: int,
          untrusted: str) -> str:
    """One line: what the journal held and what is kept."""
    parts = []
    if loaded.damaged:
        parts.append(f"{journal.JOURNAL} was cut or damaged at line {loaded.bad_line} "
                     f"({loaded.size - loaded.whole} bytes from there on not trusted)")
    if dropped:
        parts.append(f"{dropped} trial{'s' if dropped != 1 else ''} of a batch cut short "
                     "dropped")
    if untrusted:
        parts.append(f"{journal.JOURNAL}: {untrusted}, not trusted from its batch on")
    return (f"tune {tune.name}: {'; '.join(parts)}; recovered {len(keep)} complete trials "
            "(the study rebuilt from them); the rest runs again")
