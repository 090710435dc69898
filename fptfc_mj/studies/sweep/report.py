"""A sweep's summary: results.csv, results.md and plots of each metric against each key."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import numpy as np

from fptfc_mj.output import files
from fptfc_mj.studies.sweep.spec import Sweep

FIXED = ("id", "status", "error")


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True)
    return str(value)


def columns(sweep: Sweep, records: list[dict]) -> list[str]:
    """id, status, error, the swept keys, then every metric column (sorted)."""
    metric_keys = sorted({k for r in records for k in r.get("metrics", {}) if k not in FIXED})
    return list(FIXED) + list(sweep.keys) + metric_keys


def write_csv(path: Path, sweep: Sweep, records: list[dict]) -> None:
    """One row per variant: its id, status, error, parameters and every metric."""
    cols = columns(sweep, records)
    metric_cols = cols[len(FIXED) + len(sweep.keys):]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for r in records:
        # by place, not by name: a swept key can be named as a metric column is (a grid over
        # `controller` and metrics.json's `controller`), and the metric showed the params
        writer.writerow([_text(r.get(c)) for c in FIXED]
                        + [_text(r["params"].get(k)) for k in sweep.keys]
                        + [_text(r.get("metrics", {}).get(m)) for m in metric_cols])
    files.write_text(path, buf.getvalue())


def write_markdown(path: Path, sweep: Sweep, records: list[dict], summary: str) -> None:
    """A readable table: parameters, status and the plotted metrics."""
    metric_cols = [m for m in sweep.plot]
    head = list(sweep.keys) + ["status"] + metric_cols
    lines = [f"# Sweep `{sweep.name}`", "", f"Base scenario: `{sweep.base_path.name}`"
             + (f", with {', '.join(f'`{s}`' for s in sweep.fixed)}" if sweep.fixed else "")
             + ".", "", summary, "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in records:
        cells = [_text(r["params"].get(k)) for k in sweep.keys] + [r["status"]]
        for m in metric_cols:
            v = r.get("metrics", {}).get(m)
            cells.append(f"{v:.4g}" if isinstance(v, float) else _text(v))
        lines.append("| " + " | ".join(cells) + " |")
    failed = [r for r in records if r["status"] != "ok"]
    if failed:
        lines += ["", "## Not ok", ""]
        lines += [f"- `{r['id']}` ({r['status']}): {r['error']}" for r in failed]
    lines += ["", "Every metric of every variant is in `results.csv`; plots: `plot_*.png`.", ""]
    files.write_text(path, "\n".join(lines))


def write_plots(out: Path, sweep: Sweep, records: list[dict]) -> list[Path]:
    """One figure per swept key: each plotted metric against that key's values (every
    variant a point; the line joins the means over the other keys)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    ok = [r for r in records if r["status"] == "ok"]
    for key in sweep.keys:
        values = [r["params"].get(key) for r in ok]
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        labels = sorted({_text(v) for v in values}) if not numeric else None
        fig, axes = plt.subplots(len(sweep.plot), 1, figsize=(6.4, 2.2 * len(sweep.plot)),
                                 sharex=True, squeeze=False)
        for ax, metric in zip(axes[:, 0], sweep.plot):
            ys = [r["metrics"].get(metric) for r in ok]
            pts = [(v, y) for v, y in zip(values, ys) if isinstance(y, (int, float))]
            if numeric:
                xs = [float(v) for v, _ in pts]
            else:
                xs = [labels.index(_text(v)) for v, _ in pts]
            yv = [float(y) for _, y in pts]
            ax.plot(xs, yv, "o", alpha=0.6, color="tab:blue")
            if xs:
                ux = sorted(set(xs))
                means = [np.mean([y for x, y in zip(xs, yv) if x == u]) for u in ux]
                ax.plot(ux, means, "-", color="tab:blue")
            ax.set_ylabel(metric.replace("overall.", ""), fontsize=7)
            ax.grid(alpha=0.3)
        bottom = axes[-1, 0]
        bottom.set_xlabel(key)
        if not numeric:
            bottom.set_xticks(range(len(labels)))
            bottom.set_xticklabels(labels, rotation=20, fontsize=7)
        fig.suptitle(f"{sweep.name}: metrics against {key}", fontsize=9)
        fig.tight_layout()
        path = Path(out) / plot_name(key)
        files.write_via(path, lambda p, fig=fig: fig.savefig(p, format="png", dpi=110,
                                                             metadata={"Software": None}))
        plt.close(fig)
        written.append(path)
    return written


def plot_name(key: str) -> str:
    """The file name of the plot against swept ``key``."""
    return f"plot_{re.sub(r'[^A-Za-z0-9_.-]+', '_', key)}.png"


def output_names(sweep: Sweep) -> list[str]:
    """Every file :func:`write_all` writes, relative to the sweep folder."""
    return ["results.csv", "results.md"] + [plot_name(k) for k in sweep.keys]


def stale_plots(entries, sweep: Sweep) -> list[str]:
    """The plots among a sweep folder's listed ``entries`` that ``sweep`` does not draw:
    those against a key an earlier sweep file into the folder swept (left in place, they
    showed beside results.md variants they no longer described)."""
    wanted = set(output_names(sweep))
    return sorted(e for e in entries
                  if re.fullmatch(r"plot_[^/]*\.png", e) and e not in wanted)


def write_all(out: Path, sweep: Sweep, records: list[dict], summary: str) -> None:
    write_csv(Path(out) / "results.csv", sweep, records)
    write_markdown(Path(out) / "results.md", sweep, records, summary)
    write_plots(out, sweep, records)
