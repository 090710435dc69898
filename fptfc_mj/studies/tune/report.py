"""A tune's outputs beside its study: trials.csv, best.yaml, history.png, importance.png and
tune.md (the search, the best trial, which constraints bind)."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np

from fptfc_mj.output import files
from fptfc_mj.scenario.yamlio import read_yaml
from fptfc_mj.studies.tune.search import best, rank
from fptfc_mj.studies.tune.spec import Tune
from fptfc_mj.studies.tune.study import completed, kind

FILES = ("trials.csv", "best.yaml", "tune.md", "history.png", "importance.png")
"""Every file :func:`write_all` writes into the tune folder."""


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (bool, list, dict, tuple)):
        return json.dumps(value, sort_keys=True)
    return str(value)


def _num(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else _text(value)


def check_study_kept(out: Path) -> None:
    """OutputError when ``out`` holds trials.csv with trials but no study (``study.journal``
    missing or empty): the search would start again and replace the only record of them."""
    from fptfc_mj.errors import OutputError
    from fptfc_mj.studies.tune.journal import JOURNAL

    out = Path(out)
    try:
        if (out / JOURNAL).stat().st_size > 0:
            return
    except FileNotFoundError:
        pass
    try:
        with open(out / "trials.csv", encoding="utf-8", errors="replace") as f:
            rows = sum(1 for _ in f) - 1
    except (FileNotFoundError, IsADirectoryError):
        return
    if rows > 0:
        raise OutputError(f"{str(out)!r} holds trials.csv ({rows} rows) but not their study "
                          f"({JOURNAL} is missing or empty), which a rerun resumes: the search "
                          "would start again and replace trials.csv; move it away to start "
                          "again, or give another --out")


def write_csv(path: Path, tune: Tune, trials: list) -> None:
    """One row per complete trial: index, status, value, feasibility, the objective, the
    parameters, each constraint's violation, then every metric (sorted)."""
    import csv
    import io

    fixed = ["trial", "status", "error", "value", "feasible", "objective"]
    # metrics.json's `error` is the trial's (its column was there twice)
    metric_keys = sorted({k for t in trials for k in t.user_attrs.get("metrics", {})}
                         - set(fixed))
    head = (fixed + list(tune.keys)
            + [f"violation:{c.metric}" for c in tune.constraints] + metric_keys)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for t in trials:
        u = t.user_attrs
        w.writerow([u["index"], u["status"], _text(u.get("error")), repr(t.value),
                    u.get("feasible"), _text(u.get("objective"))]
                   + [_text(u["params"].get(k)) for k in tune.keys]
                   + [_text(u["violations"].get(c.metric)) for c in tune.constraints]
                   + [_text(u["metrics"].get(k)) for k in metric_keys])
    files.write_text(path, buf.getvalue())


def best_scenario_text(tune: Tune, trial) -> str:
    """best.yaml: the base scenario with ``set`` and the best trial's parameters, checked to
    load; a header says where it came from."""
    import yaml

    from fptfc_mj.scenario import from_dict

    params = trial.user_attrs["params"]
    data = tune.scenario_data(params)
    from_dict(data)
    head = [f"# Best trial {trial.user_attrs['index']} of tune '{tune.name}' "
            f"({tune.path.name}), seed {tune.seed}.",
            f"# Base {tune.base_path.name}"
            + (f" with {', '.join(tune.fixed)}" if tune.fixed else "") + "; changed:"]
    head += [f"#   {k} = {_text(v)}" for k, v in params.items()]
    head.append(f"# {tune.objective} = {_num(trial.user_attrs.get('objective'))}; feasible: "
                f"{str(trial.user_attrs.get('feasible')).lower()}")
    text = "\n".join(head) + "\n" + yaml.safe_dump(data, sort_keys=False,
                                                   default_flow_style=None, width=100)
    from_dict(read_yaml(text, "best.yaml"))
    return text


def importances(study, tune: Tune) -> dict[str, float] | None:
    """PED-ANOVA importance of each key for the searched value: how much each key's
    distribution among the best 10 % of trials differs from its distribution over all trials
    (Optuna's PedAnovaImportanceEvaluator, which needs no scikit-learn); None with too few
    trials."""
    import optuna

    if len(completed(study)) < 2 or len(tune.space) < 1:
        return None
    try:
        with warnings.catch_warnings():   # "importances will be equal": the plot shows it
            warnings.simplefilter("ignore", UserWarning)
            evaluator = optuna.importance.PedAnovaImportanceEvaluator()
            return dict(optuna.importance.get_param_importances(study, evaluator=evaluator))
    except (RuntimeError, ValueError, ZeroDivisionError):
        return None


def write_plots(out: Path, tune: Tune, trials: list, imp: dict | None) -> None:
    """history.png (objective per trial, feasible filled, the best trial so far by the rule of
    :func:`best`) and
    importance.png (PED-ANOVA importance per key)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    xs = [t.user_attrs["index"] for t in trials]
    ys = [t.user_attrs.get("objective") for t in trials]
    feas = [bool(t.user_attrs.get("feasible")) for t in trials]
    for flag, style, label in ((True, "o", "feasible"), (False, "x", "violates a constraint")):
        pts = [(x, y) for x, y, f in zip(xs, ys, feas) if f == flag and y is not None]
        if pts:
            ax.plot(*zip(*pts), style, color="tab:blue" if flag else "tab:red", label=label,
                    alpha=0.8)
    run_best = [best(trials[:i + 1]).user_attrs.get("objective") for i in range(len(trials))]
    if any(v is not None for v in run_best):
        ax.step(xs, [np.nan if v is None else v for v in run_best], where="post",
                color="black", label="best so far (feasible first, else smallest value)")
    ax.set_xlabel("trial")
    ax.set_ylabel(tune.objective.replace("overall.", ""))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no trial has a value of the objective", ha="center",
                va="center", transform=ax.transAxes)
    ax.set_title(f"tune {tune.name}: {'minimise' if tune.sign > 0 else 'maximise'} "
                 f"{tune.objective}", fontsize=9)
    fig.tight_layout()
    files.write_via(Path(out) / "history.png",
                    lambda p: fig.savefig(p, format="png", dpi=110, metadata={"Software": None}))
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.4, 0.5 + 0.45 * max(1, len(tune.space))))
    if imp:
        names = list(imp)[::-1]
        ax.barh(names, [imp[n] for n in names], color="tab:blue")
        ax.set_xlabel("PED-ANOVA importance for the searched value")
    else:
        ax.text(0.5, 0.5, "too few trials for an importance estimate", ha="center",
                va="center", transform=ax.transAxes)
        ax.set_axis_off()
    ax.set_title(f"tune {tune.name}: parameter importance", fontsize=9)
    fig.tight_layout()
    files.write_via(Path(out) / "importance.png",
                    lambda p: fig.savefig(p, format="png", dpi=110, metadata={"Software": None}))
    plt.close(fig)


def summary_text(tune: Tune, trials: list, imp: dict | None, note: str) -> str:
    """tune.md: the search, the best trial and which constraints bind."""
    lines = [f"# Tune `{tune.name}`", "",
             f"Base scenario `{tune.base_path.name}`"
             + (f" with {', '.join(f'`{s}`' for s in tune.fixed)}" if tune.fixed else "")
             + f"; sampler {kind(tune)}, seed {tune.seed}, "
             + (f"{len(trials)} of {tune.trials} trials" if len(trials) <= tune.trials else
                f"{len(trials)} trials (the file asks for {tune.trials}: a lowered `trials` "
                "keeps every trial the study has)")
             + f" in batches of {tune.batch}. {note}", "", "## Space", "",
             "| key | distribution |", "|---|---|"]
    for k in tune.space:
        if k.choices is not None:
            d = "choice of " + ", ".join(f"`{_text(c)}`" for c in k.choices)
        else:
            d = (f"{'integer' if k.integer else 'float'} in [{k.low:g}, {k.high:g}]"
                 + (", log scale" if k.log else ""))
        lines.append(f"| `{k.path}` | {d} |")
    lines += ["", f"Objective: {'minimise' if tune.sign > 0 else 'maximise'} "
              f"`{tune.objective}`. Constraints: "
              + (", ".join(f"`{c.text()}`" for c in tune.constraints) or "none") + ".", ""]
    top = best(trials)
    if top is None:
        return "\n".join(lines + ["No trial has finished yet.", ""])
    u = top.user_attrs
    feasible = [t for t in trials if t.user_attrs.get("feasible")]
    status = ("feasible" if u.get("feasible") else
              "no trial is feasible; this one has the smallest searched value")
    if not measured(trials):
        status = (f"no trial has a value of `{tune.objective}` (null in metrics.json in every "
                  "trial that ran: an after-T_phi metric of a horizon that ends at or before "
                  "T_phi?), so the search compared nothing; this one has the smallest "
                  "searched value")
    if not ran(top):
        status = f"every trial failed; this one: {u.get('error')}"
    lines += ["## Best trial", "",
              f"Trial {u['index']} ({status}): `{tune.objective}` = "
              f"{_num(u.get('objective')) or 'n/a'}."
              + (" Written as `best.yaml`." if found(trials) else " No `best.yaml`."), "",
              "| key | value |", "|---|---|"]
    lines += [f"| `{k}` | `{_text(u['params'].get(k))}` |" for k in tune.keys]
    if tune.constraints:
        lines += ["", "| constraint | best trial | trials meeting it | closest any trial came |",
                  "|---|---|---|---|"]
    binding = []
    for c in tune.constraints:
        ok = [t for t in trials if t.user_attrs["status"] == "ok"
              and t.user_attrs["violations"].get(c.metric) == 0.0]
        vals = [t.user_attrs["metrics"].get(c.metric) for t in trials]
        vals = [v for v in vals if isinstance(v, (int, float)) and math.isfinite(v)]
        closest = (min(vals) if c.high is not None else max(vals)) if vals else None
        mine = u["metrics"].get(c.metric)
        lines.append(f"| `{c.text()}` | {_num(mine)} "
                     f"({'met' if u['violations'].get(c.metric) == 0.0 else 'violated'}) | "
                     f"{len(ok)} of {len(trials)} | {_num(closest)} |")
        if not ok:
            binding.append(c)
    lines.append("")
    if not feasible and not tune.constraints and ran(top) and measured(trials):
        lines += ["No trial ran to the end (status ok) with a value of the objective, so "
                  "none is feasible.", ""]
    elif not feasible and not tune.constraints:   # feasible is then: ran to the end
        lines += ["No trial ran to the end (status ok), so none is feasible.", ""]
    elif not feasible:
        lines += ["No trial met every constraint. "
                  + ("Never met by any trial (the binding claims): "
                     + ", ".join(f"`{c.text()}`" for c in binding) + "."
                     if binding else "Each constraint was met by some trial, never all at "
                     "once."), ""]
    if imp:
        lines += ["## Importance (PED-ANOVA, for the searched value)", "",
                  "| key | importance |", "|---|---|"]
        lines += [f"| `{k}` | {v:.3f} |" for k, v in imp.items()]
        lines.append("")
    ranked = sorted(trials, key=rank)[:10]
    head = ["trial", "feasible", "objective"] + list(tune.keys)
    lines += ["## Ten best trials", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for t in ranked:
        a = t.user_attrs
        cells = [str(a["index"]), str(bool(a.get("feasible"))).lower(),
                 _num(a.get("objective"))] + [_num(a["params"].get(k)) for k in tune.keys]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Every trial with every metric: `trials.csv`; `history.png`, "
              "`importance.png`; the study itself: `study.journal` (a rerun resumes it).", ""]
    return "\n".join(lines)


def ran(trial) -> bool:
    """Whether a trial was simulated (ok or diverged): one that failed may be an invalid
    scenario (a searched horizon that is no whole number of steps), with no best.yaml."""
    return trial is not None and trial.user_attrs["status"] != "failed"


def measured(trials: list) -> bool:
    """Whether some trial has a value of the objective: where none has (null in every
    metrics.json), the search compared nothing, and there is no best.yaml."""
    return any(t.user_attrs.get("objective") is not None for t in trials)


def found(trials: list) -> bool:
    """Whether the search found a best trial worth writing as best.yaml: one that ran, of
    a search where some trial has a value of the objective."""
    return ran(best(trials)) and measured(trials)


def write_all(out: Path, tune: Tune, study, trials: list, note: str) -> None:
    """Every file of :data:`FILES` (best.yaml only once a trial has run; an earlier one is
    removed until then: a study rebuilt from fewer trials or started again)."""
    out = Path(out)
    write_csv(out / "trials.csv", tune, trials)
    top = best(trials)
    if found(trials):
        files.write_text(out / "best.yaml", best_scenario_text(tune, top))
    else:
        (out / "best.yaml").unlink(missing_ok=True)
    imp = importances(study, tune)
    write_plots(out, tune, trials, imp)
    files.write_text(out / "tune.md", summary_text(tune, trials, imp, note))
