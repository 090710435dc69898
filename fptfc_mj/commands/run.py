"""fptfc-mj run: simulate a scenario, write MP4, metrics, trajectory, model, figures,
REPORT.md and manifest."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fptfc_mj.commands import common

HELP = "simulate a scenario; writes MP4, metrics, trajectory, figures, REPORT.md"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help=common.SCENARIO_HELP)
    p.add_argument("--out", type=Path, help="output folder (default renders/<name>/)")
    p.add_argument("--horizon", type=float, help="simulated time, s (overrides horizon)")
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument("--plant", default="mujoco",
                   help="mujoco: the physical robots (default); ode: the paper's (4.1) "
                   "integrated in numpy with the same step and hold; or a registered plant")
    p.add_argument("--no-figures", action="store_true",
                   help="skip Figures 1-16 (and the short T_phi runs of Fig. 8)")
    p.add_argument("--no-report", action="store_true",
                   help="skip REPORT.md (and the attack-free reference run it takes)")
    common.add_figure_arguments(p)
    common.add_set_argument(p)
    common.add_expect_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def warn_preconditions(sc) -> None:
    """Each failed precondition of the theory and each demand beyond the robots' actuation
    budget as a warning on stderr (before simulating), as ``check`` prints them."""
    from fptfc_mj.studies import checks

    report = checks.analyse(sc)
    for c in report.conditions:
        if not c.satisfied:
            print(f"fptfc-mj: warning: precondition not satisfied: {c.name} ({c.source}): "
                  f"{c.detail}", file=sys.stderr)
    if report.budget is not None:
        for w in report.budget.warnings():
            print(f"fptfc-mj: warning: {w}", file=sys.stderr)


def main(args) -> int:
    from fptfc_mj.studies.feedback import Feedback

    Feedback(not args.quiet).status("loading the simulator and the scenario")
    from fptfc_mj.studies import expect, runner

    stop = common.StopFlag(until_polled=True).install()
    sc, overrides = common.load_scenario(args)
    from fptfc_mj.errors import ScenarioError
    from fptfc_mj.sim import plants

    plants.factory(sc, args.plant)          # an unknown plant is bad input, before any work
    conflict = None if args.no_video else plants.camera_conflict(sc, args.plant)
    if conflict is not None:
        raise ScenarioError(*conflict)
    runner.check_horizon(sc)
    expectations = common.expectations(args, sc)
    formats, dpi = common.figure_options(args)
    out = common.destination(args.out, Path("renders") / sc.name)
    expect.check_junit_path(getattr(args, "junit", None), out)   # a report inside: foreign
    warn_preconditions(sc)
    common.note_lock()
    if not args.quiet:
        print(f"fptfc-mj: simulating {sc.name!r} for {sc.horizon:g} s into {out}/ (Ctrl-C "
              "stops it and keeps what ran)", file=sys.stderr, flush=True)
    outcome = runner.run(sc, out, video=not args.no_video, figures=not args.no_figures,
                         report=not args.no_report, progress=not args.quiet,
                         stop_flag=stop, source=str(args.scenario), overrides=overrides,
                         plant=args.plant, expectations=expectations,
                         figure_formats=formats, dpi=dpi)
    stop.published()
    m = outcome.metrics
    o, why = m["overall"], m.get("null_reasons", {})
    video_failed = (outcome.video or {}).get("failed")
    if video_failed:
        print(f"fptfc-mj: MP4 not written: {video_failed}; every other output is in "
              f"{outcome.folder}/", file=sys.stderr)
    passed = common.report_expectations(args, outcome.expectations, f"run.{sc.name}")
    if outcome.complete:
        key = "max_pos_error_after_T_phi"
        print(f"wrote {outcome.folder}/ — max position error after T_phi: true "
              f"{common.fmt(o[key], why.get('overall.' + key), 'm')}, estimated "
              f"{common.fmt(o['max_pos_error_hat_after_T_phi'], unit='m')}; envelope "
              f"violations (estimated) {o['envelope_violations_estimated']}")
        if stop.exit_code():         # a signal after the folder was published
            return stop.exit_code()
        if not passed:
            return common.EXIT_EXPECTATION
        return common.EXIT_VIDEO if video_failed else common.EXIT_OK
    print(f"fptfc-mj: run incomplete: {outcome.error}; partial outputs in {outcome.folder}/ "
          f"(complete: false)", file=sys.stderr)
    return stop.exit_code() or common.EXIT_FAILED
