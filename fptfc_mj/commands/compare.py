"""fptfc-mj compare: run several controllers on one scenario; Table 1, formations, REPORT."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fptfc_mj.commands import common

HELP = ("run several controllers on one scenario; writes table1.md/.csv, formations.png "
        "(each --expect is judged on every controller's metrics)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help=common.SCENARIO_HELP)
    p.add_argument("--controllers", help="comma-separated controller kinds, any registered "
                   "(default: the project's seven)")
    p.add_argument("--out", type=Path, help="output folder (default renders/<name>_compare/)")
    p.add_argument("--horizon", type=float, help="simulated time, s (overrides horizon)")
    common.add_figure_arguments(p)
    common.add_set_argument(p)
    common.add_expect_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress output")


def main(args) -> int:
    from fptfc_mj import registry
    from fptfc_mj.controllers import KINDS
    from fptfc_mj.errors import ScenarioError
    from fptfc_mj.studies import comparison, expect, runner

    sc, overrides = common.load_scenario(args)
    runner.check_horizon(sc)
    formats, dpi = common.figure_options(args)
    kinds = list(KINDS) if args.controllers is None else [
        k.strip() for k in args.controllers.split(",")]
    if not any(kinds):  # "" or " , ": no name at all
        kinds = []
    elif "" in kinds:   # a name left out between commas (as --figure-format refuses it)
        raise ScenarioError("--controllers", f"{args.controllers!r} has an empty entry; "
                            "give each controller's name once, separated by commas")
    for i, k in enumerate(kinds):
        registry.controllers.get(k, key="--controllers")
        if k in kinds[:i]:
            raise ScenarioError("--controllers", f"{k!r} is given twice (each controller "
                                "runs once: its folder and its column are named by it)")
    if not kinds:
        raise ScenarioError("--controllers", "no controller given; registered controllers "
                            f"are: {', '.join(registry.controllers.names())}")
    expectations = common.expectations(args, sc)
    out = common.destination(args.out, Path("renders") / f"{sc.name}_compare", kind="compare")
    expect.check_junit_path(getattr(args, "junit", None), out)   # a report inside: foreign
    stop = common.StopFlag()
    stop.install()
    result = comparison.compare(sc, kinds, out, progress=not args.quiet, stop_flag=stop,
                                source=str(args.scenario), overrides=overrides,
                                figure_formats=formats, dpi=dpi)
    judged = [r for kind, m in result.results for r in expect.judge_all(expectations, m, kind)]
    passed = common.report_expectations(args, judged, f"compare.{sc.name}")
    if result.complete:
        print(f"wrote {result.folder}/ — table1.md, table1.csv, formations.png, REPORT.md "
              f"({len(kinds)} controllers)")
        return common.EXIT_OK if passed else common.EXIT_EXPECTATION
    print(f"fptfc-mj: compare incomplete: {result.error}; partial outputs in "
          f"{result.folder}/", file=sys.stderr)
    return 128 + stop.signum if stop.signum is not None else common.EXIT_FAILED
