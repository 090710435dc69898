"""fptfc-mj sweep: run the variants of a sweep file; results.csv, results.md and plots."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from fptfc_mj.commands import common

HELP = "run a sweep (grid or seeded sample over scenario keys); results.csv, results.md, plots"
#: what the CLI's exit-4 line says is left when an output cannot be written
KEPT_ON_OUTPUT_ERROR = ("the variants recorded before it are kept in the folder; rerun the "
                        "same command to run the rest")
ANNOUNCE_VARIANTS = 200
"""Variants from which a sweep says it is checking them before the first runs (about 50 ms
each here: 10 000 variants were minutes of silence)."""

#: what the line of a SIGINT / SIGTERM once the folder is being written says is left
KEPT_ON_INTERRUPT = ("the variants recorded so far are kept in the folder; rerun the same "
                     "command to run the rest")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep", help="sweep YAML file, or a shipped one's name such as tphi "
                   "(see docs/sweeps.md)")
    common.add_executor_arguments(p)
    p.add_argument("--out", type=Path, help="output folder (default renders/sweeps/<name>/)")
    p.add_argument("--horizon", type=float,
                   help="simulated time of every variant, s (overrides horizon)")
    common.add_set_argument(p)
    common.add_expect_arguments(p)
    p.add_argument("--retry-failed", action="store_true",
                   help="rerun variants recorded as failed (finished ones are always skipped)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args) -> int:
    from fptfc_mj.errors import InstallationError
    from fptfc_mj.output import files
    from fptfc_mj.studies import expect
    from fptfc_mj.studies.sweep import engine, folder, report, spec

    overrides = [*(args.overrides or []), *common.horizon_override(args)]
    sweep = spec.load(args.sweep, overrides)
    workers = common.executor_options(args)
    expectations = common.expectations(args, None)
    out = common.destination(args.out, Path("renders") / "sweeps" / sweep.name, kind="sweep")
    expect.check_junit_path(args.junit, out)     # not into the folder: it would be foreign
    if not args.quiet and len(sweep.variants) >= ANNOUNCE_VARIANTS:   # ~50 ms a variant
        print(f"fptfc-mj: checking the {len(sweep.variants)} variants before the first runs",
              file=sys.stderr, flush=True)
    scenarios = spec.resolve(sweep)   # every variant valid before the first runs
    keys = [e.key for e in expectations] + list(sweep.plot)
    wheres = ["--expect"] * len(expectations) + [f"plot[{i}]" for i in range(len(sweep.plot))]
    seen = set()
    for sc in scenarios:
        for i, text in enumerate(sc.expect):
            if (i, text) not in seen:   # the variants' lists, each entry once
                seen.add((i, text))
                keys.append(expect.parse(text, f"expect[{i}]").key)
                wheres.append(f"expect[{i}]")
    # a misspelt metric before any variant runs; and a companion run's (attack_gain): a
    # variant takes none, so its column, plot and expectation were empty or failed after
    expect.check_names(keys, wheres, scenarios, companions=False)
    common.check_cluster(args)           # a bounded wait, before anything is written
    # one sweep at a time in a folder, and no link among its files: refused before any write
    writer = folder.Writer(out, "sweep")
    writer.check()
    folder.refuse_links(out, report.output_names(sweep) + [folder.LOCK_FILE, "variants",
                                                          "variants/*"])
    owned = files.OwnedFolder(out, "sweep")
    owned.claim(folder.LOCK_FILE, *report.output_names(sweep))
    interrupt = _Interrupt()
    try:
        with writer, interrupt:
            outcome = engine.run(sweep, owned, executor=args.executor, workers=workers,
                                 address=args.address, retry_failed=args.retry_failed,
                                 progress=not args.quiet)
            counts = {s: sum(r["status"] == s for r in outcome.records)
                      for s in ("ok", "diverged", "failed")}
            rate = (outcome.variant_steps / outcome.seconds
                    if outcome.seconds > 0 and outcome.ran else 0)
            again = (f", {outcome.damaged} of them over a damaged record"
                     if outcome.damaged else "")
            summary = (f"{len(outcome.records)} variants: {counts['ok']} ok, "
                       f"{counts['diverged']} diverged, {counts['failed']} failed; this run: "
                       f"{outcome.ran} ran{again}, {outcome.skipped} skipped (already "
                       f"recorded), {outcome.seconds:.1f} s, {rate:.0f} variant-steps/s "
                       f"({args.executor}, {workers} workers).")
            owned.unseal(*report.output_names(sweep))
            report.write_all(out, sweep, outcome.records, summary)
            owned.seal(*report.output_names(sweep))   # an edited summary: not overwritten
            owned.discard(*report.stale_plots(owned.entries, sweep))
    except InstallationError:
        owned.withdraw(folder.LOCK_FILE)   # made here, holding its marker and lock only
        raise
    except KeyboardInterrupt:
        # each record is written whole as its batch returns, so what ran is kept (the
        # generic "nothing written" was false) and a rerun skips it
        print(f"fptfc-mj: interrupted; {KEPT_ON_INTERRUPT}", file=sys.stderr)
        return 128 + (interrupt.signum or signal.SIGINT)
    print(f"wrote {out}/results.csv — {summary}")
    for line in unknown_plots(sweep.plot, outcome.records):
        print(f"fptfc-mj: warning: {line}", file=sys.stderr)
    judged = []
    by_id = {r["id"]: r for r in outcome.records}
    for v, sc in zip(sweep.variants, scenarios):
        rec = by_id.get(v.id)
        if rec is None:
            continue
        wanted = expectations + expect.parse_all(sc.expect, "expect")
        judged += expect.judge_all(wanted, unflatten(rec), v.id)
    passed = common.report_expectations(args, judged, f"sweep.{sweep.name}")
    if counts["failed"]:
        return common.EXIT_FAILED
    return common.EXIT_OK if passed else common.EXIT_EXPECTATION


class _Interrupt:
    """While the folder is written, SIGTERM ends the sweep as SIGINT does (a
    KeyboardInterrupt: the records written so far stay), and ``signum`` is the first
    signal, for the exit code (130 / 143). Without it a SIGTERM ended the process with no
    line at all."""

    def __init__(self):
        self.signum: int | None = None
        self.saved: dict = {}

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            previous = signal.getsignal(s)
            if s == signal.SIGINT and previous == signal.SIG_IGN:
                continue            # a background job's ignored SIGINT stays ignored
            self.saved[s] = previous
            signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        for s, handler in self.saved.items():
            signal.signal(s, handler)
        return False


def unknown_plots(plot, records: list[dict]) -> list[str]:
    """One line for each ``plot`` metric that no variant that ran has (a misspelt name: its
    column and plot are empty), with the nearest names."""
    from fptfc_mj.studies.expect import did_you_mean

    ran = [r.get("metrics", {}) for r in records if r.get("metrics")]
    if not ran:
        return []
    known = set().union(*ran)
    return [f"plot[{i}]: no variant has a metric {name!r}, so its column and plot are empty"
            f"{did_you_mean(name, known)}"
            for i, name in enumerate(plot) if name not in known]


def unflatten(rec: dict) -> dict:
    """A sweep record's flat ``a.b.c`` metric columns as metrics.json's nesting."""
    out: dict = {"complete": rec.get("status") == "ok", "error": rec.get("error")}
    for key, value in rec.get("metrics", {}).items():
        head, _, rest = key.partition(".")
        if head == "overall":
            out.setdefault("overall", {})[rest] = value
        elif head == "followers":
            follower, _, name = rest.rpartition(".")
            out.setdefault("followers", {}).setdefault(follower, {})[name] = value
    return out
