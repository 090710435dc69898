"""Table 1 (numeric): one row per controller, every number from that run's metrics.json.

The paper's Table 1 compares in words ("Fast", "Small", "Satisfied", "Strong"); here each
word is a measured column, true and estimated side by side (estimated: from the observer
states; true: from the robots' states). See docs/baselines.md for the definitions.
"""

from __future__ import annotations

import csv
import io

# (header, metrics key under "overall", unit)
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("conv. time est.", "convergence_time_estimated", "s"),
    ("conv. time true", "convergence_time_true", "s"),
    ("max pos. err. after T_phi est.", "max_pos_error_hat_after_T_phi", "m"),
    ("max pos. err. after T_phi true", "max_pos_error_after_T_phi", "m"),
    ("envelope violations est.", "envelope_violations_estimated", "samples"),
    ("envelope violations true", "envelope_exits_true", "samples"),
    ("RMS err. before attack est.", "rms_pos_error_hat_before_attack", "m"),
    ("RMS err. before attack true", "rms_pos_error_before_attack", "m"),
    ("RMS err. during attack est.", "rms_pos_error_hat_during_attack", "m"),
    ("RMS err. during attack true", "rms_pos_error_during_attack", "m"),
    ("RMS err. after attack est.", "rms_pos_error_hat_after_attack", "m"),
    ("RMS err. after attack true", "rms_pos_error_after_attack", "m"),
    ("attack gain est.", "attack_gain_hat", "s^2"),
    ("attack gain true", "attack_gain", "s^2"),
    ("max attack deviation true", "max_attack_deviation", "m"),
    ("peak control", "peak_control", "m/s^2"),
    ("RMS control", "rms_control", "m/s^2"),
    ("RMS observer pos. err. after T_phi", "rms_observer_pos_error_after_T_phi", "m"),
    ("RMS observer vel. err. after T_phi", "rms_observer_vel_error_after_T_phi", "m/s"),
)


def rows(results: list[tuple[str, dict]]) -> list[list]:
    """[controller, value per column] for each (controller, metrics) pair; None if absent."""
    return [[name] + [m["overall"].get(key) for _, key, _ in COLUMNS] for name, m in results]


def to_csv(results: list[tuple[str, dict]]) -> str:
    """CSV with a header naming each column and its unit; empty cells for n/a."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["controller"] + [f"{h} ({u})" for h, _, u in COLUMNS])
    for row in rows(results):
        w.writerow([row[0]] + ["" if v is None else repr(v) for v in row[1:]])
    return buf.getvalue()


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, int):
        return str(v)
    return f"{v:.3g}"


def to_markdown(results: list[tuple[str, dict]], *, title: str, notes: list[str] = ()) -> str:
    """Table 1 as Markdown, transposed (one column per controller) to stay readable."""
    names = [n for n, _ in results]
    table = rows(results)
    lines = [f"# {title}", "", "| measure | unit | " + " | ".join(names) + " |",
             "|---|---|" + "---|" * len(names)]
    for c, (header, _, unit) in enumerate(COLUMNS):
        lines.append(f"| {header} | {unit} | " + " | ".join(_fmt(r[c + 1]) for r in table)
                     + " |")
    lines += [""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(lines)
