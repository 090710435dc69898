"""fptfc-mj check: validate a scenario without simulating; print the theory's preconditions."""

from __future__ import annotations

import argparse

from fptfc_mj.commands import common

HELP = "validate a scenario and report the theory's preconditions (no simulation)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help=common.SCENARIO_HELP)
    p.add_argument("--horizon", type=float, help="simulated time, s (overrides horizon)")
    p.add_argument("--strict", action="store_true",
                   help="exit 3 when a precondition of the theory fails or the actuation "
                   "budget is exceeded (default: a warning)")
    common.add_set_argument(p)


def main(args) -> int:
    """0 when the scenario is valid (a failed precondition or an actuation budget beyond
    the robot's limits is a warning; with --strict it exits 3); an invalid one raises
    ScenarioError, which the CLI turns into one line and exit 2."""
    from fptfc_mj.scenario.derived import check_horizon
    from fptfc_mj.studies import checks

    sc, _ = common.load_scenario(args)
    check_horizon(sc)                      # what run refuses, check refuses
    common.expectations(args, sc)          # parsed, and each metric named one a run has
    report = checks.analyse(sc)
    print(checks.format_report(sc, report, str(args.scenario)))
    if args.strict and not (report.all_satisfied and report.within_budget):
        return common.EXIT_EXPECTATION
    return common.EXIT_OK
