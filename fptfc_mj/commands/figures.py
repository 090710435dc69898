"""fptfc-mj figures: the paper's Figures 1-16 from a saved run folder."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from fptfc_mj.commands import common

KEPT_ON_OUTPUT_ERROR = "nothing was published (the figures drawn before, if any, are kept)"
HELP = "draw the paper's Figures 1-16 from a run folder (trajectory.npz + manifest.json)"
MIN_SAMPLES = 1
"""Samples a run folder needs for its figures (an empty log has nothing to draw)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", type=Path, help="a folder written by 'fptfc-mj run'")
    p.add_argument("--out", type=Path, help="where the PNGs go (default RUN_DIR/figures/)")
    p.add_argument("--no-variants", action="store_true",
                   help="Fig. 8 from this run's T_phi only (no short T_phi runs)")
    p.add_argument("--only", help="comma-separated figure numbers to draw (default 1-16)")
    common.add_figure_arguments(p)


def load_run(folder: Path):
    """(arrays, scenario) of a run folder, validated (fptfc_mj.output.rundir)."""
    from fptfc_mj.output import rundir

    run = rundir.read(folder)
    return run.arrays, run.scenario


def main(args) -> int:
    from fptfc_mj.errors import ScenarioError
    from fptfc_mj.output import figures, files, rundir
    from fptfc_mj.studies import companions

    only = None
    if args.only is not None:   # given: an empty list is refused, not taken as "all"
        try:
            only = [int(x) for x in args.only.split(",")]
        except ValueError:
            only = [0]
        if not only or any(n not in figures.NAMES for n in only):
            print(f"fptfc-mj: error: --only: figure numbers are 1-16, got {args.only!r}",
                  file=sys.stderr)
            return common.EXIT_USAGE
    formats, dpi = common.figure_options(args)
    folder = args.run_dir
    out = common.destination(args.out, Path(folder) / "figures", kind="figures")
    run = rundir.read(folder)
    arrays, sc = run.arrays, run.scenario
    if arrays["t"].size < MIN_SAMPLES:
        raise ScenarioError(f"{folder}/trajectory.npz: t", f"{arrays['t'].size} sample(s); the "
                            f"figures need at least {MIN_SAMPLES}")
    from fptfc_mj.scenario.derived import derived

    # true or false (rundir.check_keys); an older manifest's has none: its samples say
    recorded = run.manifest.get("complete", True)
    complete = recorded and int(arrays["steps"]) * derived(sc).dt >= sc.horizon - 1e-9
    skip = args.no_variants or not complete or (only is not None and 8 not in only)
    with common.signals_raise() as stop:
        variants = None if skip else companions.t_phi_variants(sc, arrays)

        def fill(staging: Path) -> list:
            if only is not None and out.is_dir():  # keep the figures not redrawn
                for name in files.listing(out):
                    src = out / name
                    if not name.endswith("/") and src.is_file() and not src.is_symlink():
                        (staging / name).parent.mkdir(parents=True, exist_ok=True)
                        shutil.copyfile(src, staging / name)
            return figures.draw_all(arrays, sc, staging, variants=variants, only=only,
                                    formats=formats, dpi=dpi, complete=recorded)

        published, paths = common.publish_staged(out, "figures", stop, fill)
    print(f"wrote {len(paths)} figures to {published}/")
    return common.EXIT_OK
