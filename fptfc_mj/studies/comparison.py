"""Run several controllers on one scenario and write Table 1, the formation grid and a
REPORT.md of the paper's claims for each, published atomically into one folder.

Layout: ``<out>/<kind>/`` is a full run folder per controller (trajectory, metrics,
manifest, REPORT.md; no video or figures: ``fptfc-mj figures <out>/<kind>`` draws them);
``<out>/table1.md``, ``table1.csv``, ``formations.png``, ``REPORT.md``, ``manifest.json``.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path

from fptfc_mj import trajectory as log
from fptfc_mj.output import figures, files, manifest, report, table
from fptfc_mj.scenario import Scenario
from fptfc_mj.studies import runner

LABELS = {
    "fptfc": "fptfc (paper, NN damping)", "fptfc_cancel": "fptfc_cancel (NN cancelled)",
    "ftsmc": "ftsmc (benchmark)", "linear": "linear (Ren & Beard)",
    "ppc_oracle": "ppc_oracle (true state)", "adrc": "adrc (ESO)",
    "ppc_hgo": "ppc_hgo (high-gain obs.)",
}
_GRID_ARRAYS = ("t", "pos", "leader", "roles", "names", "steps")


@dataclass
class Comparison:
    folder: Path
    complete: bool
    error: str | None
    results: list[tuple[str, dict]]


def with_kind(sc: Scenario, kind: str) -> Scenario:
    """``sc`` with ``controller.kind`` replaced."""
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, kind=kind))


def compare(sc: Scenario, kinds: list[str], out: Path, *, progress: bool = True,
            stop_flag=None, source: str | None = None,
            overrides: list[str] = (), figure_formats: tuple[str, ...] = ("png",),
            dpi: int | None = None) -> Comparison:
    """Run each controller kind on ``sc`` and write the comparison into ``out`` (plots in
    ``figure_formats`` at ``dpi``)."""
    dpi = figures.DPI if dpi is None else dpi
    staging = files.staging_dir(out, kind="compare")
    results: list[tuple[str, dict]] = []
    grid = []
    error = None
    try:
        for kind in kinds:
            if progress:
                print(f"compare: {kind}", file=sys.stderr)
            sk = with_kind(sc, kind)
            o = runner.run(sk, staging / kind, video=False, figures=False, report=True,
                           progress=progress, stop_flag=stop_flag, source=source,
                           overrides=list(overrides) + [f"controller.kind={kind}"])
            results.append((kind, o.metrics))
            arrays = log.load(o.folder / "trajectory.npz")
            grid.append((LABELS.get(kind, kind), {k: arrays[k] for k in _GRID_ARRAYS}, sk))
            del arrays
            if not o.complete:
                error = f"{kind}: {o.error}"
                break
        notes = [
            f"scenario '{sc.name}', horizon {sc.horizon:g} s, T_phi = "
            f"{sc.performance.T_phi:g} s, theta_T = {sc.performance.theta_T:g}",
            "est. = from the observer states (what the controller sees); true = from the "
            "robots' states",
            "conv. time: first time after which |sigma| <= theta_T on every axis of every "
            "follower to the end (n/a: never)",
            "envelope violations: follower-samples with |sigma| outside rho(t) (est.: the "
            "clipped sigma_bar; true: |sigma| >= rho)",
            "RMS before the attack is over [T_phi, attack start)",
            "attack gain: ||b_attacked - b_attack-free||_2 / ||omega||_2 over the whole run "
            "(L2 over time, followers, axes); max attack deviation: max_t,m of "
            "|b_attacked - b_attack-free|",
            "control: ||mu_m|| (commanded, per follower), peak and RMS over followers and time",
        ]
        ran = [kind for kind, _ in results]
        not_run = [kind for kind in kinds if kind not in ran]
        # a controller whose run stopped early is named so wherever its numbers appear
        shown = [(kind if m.get("complete") else f"{kind} (incomplete)", m)
                 for kind, m in results]
        if error is not None:
            notes.insert(0, f"INCOMPLETE: {error}; its numbers cover what ran"
                         + (f"; not run: {', '.join(not_run)}" if not_run else ""))
        files.write_text(staging / "table1.md", table.to_markdown(
            shown, title=f"Table 1 (measured): {sc.name}", notes=notes))
        files.write_text(staging / "table1.csv", table.to_csv(shown))
        figures.formation_grid(grid, staging / "formations.png", formats=figure_formats,
                               dpi=dpi)
        table.plot(shown, staging / "table1.png", formats=figure_formats, dpi=dpi)
        files.write_text(staging / "REPORT.md", verdict_matrix(shown, sc.name) + (
            "" if error is None else f"\n**Incomplete:** {error}"
            + (f"; not run: {', '.join(not_run)}" if not_run else "") + ".\n"))
        files.write_json(staging / "manifest.json", manifest.build(
            sc, staging, source=source, overrides=list(overrides), complete=error is None)
            | {"controllers": list(kinds), "ran": ran, "not_run": not_run})
        folder = files.publish(staging, out, complete=error is None)
    except BaseException:
        import shutil

        shutil.rmtree(staging, ignore_errors=True)
        raise
    return Comparison(folder, error is None, error, results)


def verdict_matrix(results: list[tuple[str, dict]], name: str) -> str:
    """REPORT.md of a comparison: each claim of the paper (rows) judged for each controller
    (columns); the numbers behind each verdict are in ``<kind>/REPORT.md``."""
    judged = [(kind, report.claims(m)) for kind, m in results]
    if not judged:
        return f"# Claims of the paper on '{name}'\n\nno controller ran\n"
    names = [k for k, _ in judged]
    lines = [f"# Claims of the paper on '{name}', per controller", "",
             "Verdicts computed from each run's metrics (criteria: fptfc_mj/output/report.py; "
             "numbers: `<controller>/REPORT.md`).", "",
             "| claim | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for i, c in enumerate(judged[0][1]):
        cells = [claims[i].verdict for _, claims in judged]
        lines.append(f"| {report.cell(c.claim)} | " + " | ".join(cells) + " |")
    lines.append("")
    for kind, claims in judged:
        lines += [f"## {kind}", ""] + [f"- {report.cell(c.claim)}: **{c.verdict}** — "
                                       f"{c.numbers}" for c in claims] + [""]
    return "\n".join(lines)
