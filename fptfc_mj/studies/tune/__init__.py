"""Tuning: a seeded, resumable search over scenario keys for the best metrics.json values.

One idea per module:

- :mod:`.spec`: the tune file (format in its docstring), read as strictly as a scenario.
- :mod:`.objective`: the searched value of a trial; the metrics an objective may name.
- :mod:`.study`: the Optuna study and its samplers; reopened exactly where an
  uninterrupted run would be (whole batches only, seeds from (seed, batch)).
- :mod:`.journal`: ``study.journal`` read so that a cut or damaged write is recovered.
- :mod:`.search`: ask a batch, simulate it through the sweep engine, tell it.
- :mod:`.report`: trials.csv, best.yaml, plots, tune.md.

The folder: absent, empty or one a tune wrote (``files.OwnedFolder``), no file of it a
link, and one tune writing it at a time (:mod:`fptfc_mj.studies.sweep.folder`).
"""

from __future__ import annotations

from fptfc_mj.studies.sweep.folder import LOCK_FILE
from fptfc_mj.studies.tune import journal, report
from fptfc_mj.studies.tune.objective import Evaluation, check_metrics, evaluate, probe
from fptfc_mj.studies.tune.report import write_all
from fptfc_mj.studies.tune.search import Outcome, best, run
from fptfc_mj.studies.tune.spec import Bound, Key, Tune, load
from fptfc_mj.studies.tune.study import completed, open_study, sampler

OUTPUT_FILES = journal.FILES + report.FILES + (LOCK_FILE,)
"""Every file a tune writes into its folder (each listed in its marker before it is
written)."""

__all__ = ["OUTPUT_FILES", "Bound", "Evaluation", "Key", "Outcome", "Tune", "best",
           "check_metrics", "completed", "evaluate", "load", "open_study", "probe", "run",
           "sampler", "write_all"]
