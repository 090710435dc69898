"""fptfc-mj validate: the ideal plant beside the MuJoCo plant, and the realism ladder."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fptfc_mj.commands import common

HELP = "open-loop fidelity, closed-loop pairing and realism ladder of a scenario"

DEFAULT_OPEN_LOOP = 1.0
"""The open-loop study's simulated time, s, where the horizon is not shorter."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help=common.SCENARIO_HELP)
    p.add_argument("--out", type=Path,
                   help="output folder (default renders/<name>/validation/)")
    p.add_argument("--horizon", type=float, help="simulated time, s (overrides horizon)")
    p.add_argument("--ladder-horizon", type=float,
                   help="simulated time of each ladder row, s (default: the horizon)")
    p.add_argument("--open-loop-horizon", type=float,
                   help="simulated time of the open-loop study, s (default 1, or the "
                        "horizon where that is shorter)")
    common.add_figure_arguments(p)
    common.add_set_argument(p)
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def main(args) -> int:
    from fptfc_mj.errors import ScenarioError
    from fptfc_mj.output import files
    from fptfc_mj.output import validation_report as report_lib
    from fptfc_mj.scenario.crosscheck import whole_steps
    from fptfc_mj.scenario.derived import derived
    from fptfc_mj.studies import validation

    sc, _ = common.load_scenario(args)
    formats, dpi = common.figure_options(args)
    if args.open_loop_horizon is None:
        args.open_loop_horizon = min(DEFAULT_OPEN_LOOP, sc.horizon)
    steps = {"ladder_horizon": (derived(sc).dt, "control"),
             "open_loop_horizon": (sc.physics.timestep, "physics")}
    for key, (every, what) in steps.items():
        value = getattr(args, key)
        if value is None:
            continue
        option = f"--{key.replace('_', '-')}"
        if not 0 < value <= sc.horizon:
            raise ScenarioError(option, f"expected 0 < value <= horizon ({sc.horizon} s), got "
                                f"{value}")
        if round(value / every) < 1 or not whole_steps(value, every):
            raise ScenarioError(option, f"{value} s is not a whole number (at least one) of "
                                f"{what} steps of {every:g} s")
    try:    # before any work: the ladder's rows at its horizon (its control-rate row)
        validation.rungs(sc, horizon=args.ladder_horizon)
    except ScenarioError as err:
        if err.path != "physics.control_divisor":
            raise
        given = args.ladder_horizon is not None
        value = args.ladder_horizon if given else sc.horizon
        div = validation.control_divisor(sc)
        period = div * sc.physics.timestep
        fix = "--ladder-horizon" if given else "a horizon (or --ladder-horizon)"
        raise ScenarioError("--ladder-horizon" if given else "horizon", f"{value} s is not a "
                            "whole number of the realism ladder's control steps: its "
                            f"control-rate row computes the control every {div} physics steps "
                            f"({period:g} s); give {fix} a multiple of {period:g} s") from None
    out = common.destination(args.out, Path("renders") / sc.name / "validation",
                             kind="validation")
    start = time.perf_counter()

    def say(msg: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - start:6.1f} s] {msg}", file=sys.stderr)

    with common.signals_raise(keep_ignored=True) as stop:
        report, series = validation.validate(sc, open_loop_horizon=args.open_loop_horizon,
                                             ladder_horizon=args.ladder_horizon, progress=say)
        report["wall_seconds"] = time.perf_counter() - start
        lh = report["ladder"]["horizon"]
        span = "the full horizon" if lh == sc.horizon else "shorter than the scenario's horizon"
        notes = [f"Ladder rows ran {lh} s each ({span}); the whole validation took "
                 f"{report['wall_seconds']:.0f} s on this machine."]

        def fill(staging: Path) -> None:
            files.write_json(staging / "validation.json", report)
            files.write_text(staging / "validation.md",
                             report_lib.markdown(report, notes=notes, formats=formats))
            report_lib.plots(report, series, staging, formats=formats, dpi=dpi)

        folder, _ = common.publish_staged(out, "validation", stop, fill)
    lad = report["ladder"]
    worst = lad["worst"] if lad["worst"] is not None else f"none ({lad['worst_reason']})"
    print(f"wrote {folder}/ — worst single effect: {worst}; "
          f"{len(lad['rows']) - 1} ladder rows in {report['wall_seconds']:.0f} s")
    stopped = validation.diverged_runs(report)
    if stopped:   # as a run that diverged: the report is whole, the exit code says so
        print(f"fptfc-mj: validate: {len(stopped)} of its runs diverged: "
              f"{'; '.join(stopped)}; validation.md marks what they cover", file=sys.stderr)
        return common.EXIT_FAILED
    return common.EXIT_OK
