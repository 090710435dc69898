"""Pieces the sub-commands share: exit codes, ``--set``, scenario loading, interrupts."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
EXIT_EXPECTATION = 3
"""An expectation (run, compare, sweep) or, with check --strict, a precondition failed."""
EXIT_OUTPUT = 4
"""An output could not be written: the disk is full or another I/O error (one line)."""
EXIT_CLUSTER = 5
"""The Ray cluster of --address could not be reached within its bounded wait."""
EXIT_VIDEO = 6
"""The MP4 could not be rendered (no working EGL); every other output was written and
metrics.json says why under timing.video.failed."""
EXIT_INSTALL = 7
"""The installation is incomplete: a file it ships (an asset, a shipped scenario, the lock)
is missing."""


SCENARIO_HELP = "scenario YAML file, or a shipped scenario's name (fptfc-mj scenarios)"


def add_set_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY.PATH=VALUE",
                   help="override a scenario value, YAML syntax (repeatable)")


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--executor``, ``--workers`` and ``--address`` of the commands that run batches
    (sweep, tune); :func:`executor_options` checks them."""
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local: worker processes on this machine; ray: Ray tasks")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (local) or CPUs of a local Ray instance "
                        "(default: the machine's CPU count)")
    p.add_argument("--address", default=None,
                   help="Ray cluster address host:port for ray.init, with --executor ray "
                   "(default: start a local instance); an address that does not answer in "
                   "10 s exits 5")


def executor_options(args) -> int:
    """The worker count of ``--workers`` (default: the CPU count), and a malformed
    ``--address`` (or one without ``--executor ray``) refused; ScenarioError (exit 2)
    naming the flag. Reaching the cluster is :func:`check_cluster`, called once the inputs
    are known good."""
    from fptfc_mj.errors import ScenarioError
    from fptfc_mj.studies.sweep import engine

    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ScenarioError("--workers", "expected an integer >= 1")
    if args.address is not None:
        engine.parse_address(args.address)
        if args.executor != "ray":   # ignored, the batches ran here while a cluster waited
            raise ScenarioError("--address", "names a Ray cluster, which only --executor ray "
                                "uses; add --executor ray or drop --address")
    return workers


def check_cluster(args) -> None:
    """With ``--executor ray --address``: a bounded wait for the cluster (ClusterError,
    exit 5), before anything is written."""
    if args.executor == "ray" and args.address is not None:
        from fptfc_mj.studies.sweep import engine

        engine.check_address(args.address)


def add_expect_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--expect", dest="expect", action="append", default=[],
                   metavar="'KEY OP VALUE'",
                   help="a bound on a metric, e.g. 'overall.max_pos_error_after_T_phi < 0.5' "
                   "(repeatable; added to the scenario's expect list); a failed one exits 3")
    p.add_argument("--junit", type=Path, metavar="PATH",
                   help="write the expectations as a JUnit XML report to PATH")


def expectations(args, sc=None) -> list:
    """The scenario's ``expect`` list and ``--expect``, parsed (ScenarioError if not)."""
    from fptfc_mj.studies import expect

    out = expect.parse_all(list(sc.expect) if sc is not None else [], "expect")
    wheres = [f"expect[{i}]" for i in range(len(out))]
    out += [expect.parse(t, "--expect") for t in getattr(args, "expect", []) or []]
    wheres += ["--expect"] * (len(out) - len(wheres))
    if sc is not None and out:
        expect.check_names([e.key for e in out], wheres, sc)
    expect.check_junit_path(getattr(args, "junit", None))
    return out


def report_expectations(args, results: list, suite: str) -> bool:
    """Print each result as pass/fail, write --junit; whether all passed."""
    from fptfc_mj.studies import expect

    for r in results:
        print(expect.format_result(r))
    if getattr(args, "junit", None) is not None:
        expect.write_junit(args.junit, results, suite)
    return all(r.passed for r in results)


def destination(out, default: Path, *, kind: str | None = None) -> Path:
    """The checked output folder (``--out`` or ``default``): OutputError before any work
    when it cannot be used (fptfc_mj.output.files.check_destination)."""
    from fptfc_mj.output import files

    return files.check_destination(default if out is None else out, kind=kind)


def add_figure_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--figure-format", default="png", metavar="FORMATS",
                   help="comma-separated figure formats among png, pdf, svg (default png)")
    p.add_argument("--dpi", type=int, default=None,
                   help="resolution of the PNG figures, dots per inch (default 150)")


def figure_options(args) -> tuple[tuple[str, ...], int]:
    """(formats, dpi) of ``--figure-format`` and ``--dpi``; ScenarioError naming the flag."""
    from fptfc_mj.errors import ScenarioError
    from fptfc_mj.output.figures import DPI, parse_formats

    try:
        formats = parse_formats(args.figure_format)
    except ValueError as exc:
        raise ScenarioError("--figure-format", str(exc).split(": ", 1)[-1]) from None
    dpi = DPI if args.dpi is None else args.dpi
    if not 20 <= dpi <= 1200:
        raise ScenarioError("--dpi", f"expected 20 <= dpi <= 1200, got {dpi}")
    return formats, dpi


def load_scenario(args):
    """The scenario of ``args.scenario`` with ``--set`` (and ``--horizon``) applied; a shipped
    scenario's bare name (``paper``) is replaced in ``args`` by its file
    (:func:`fptfc_mj.paths.scenario_file`), so the command records the file it ran."""
    from fptfc_mj import paths
    from fptfc_mj.scenario import load

    args.scenario = paths.scenario_file(args.scenario)
    overrides = [*(getattr(args, "overrides", []) or []), *horizon_override(args)]
    return load(args.scenario, overrides), overrides


def horizon_override(args) -> list[str]:
    """``--horizon`` as the override ``horizon=...`` (none without it); ScenarioError naming
    the option when it is not a finite number (the scenario's own checks judge the rest)."""
    import math

    from fptfc_mj.errors import ScenarioError

    h = getattr(args, "horizon", None)
    if h is None:
        return []
    if not math.isfinite(h):
        raise ScenarioError("--horizon", f"expected a finite number > 0, got {h:g}")
    return [f"horizon={h!r}"]


def note_lock() -> None:
    """One line on stderr when the installed versions differ from the lock
    (:func:`fptfc_mj.output.manifest.lock_note`); nothing when they are the locked ones."""
    import sys

    from fptfc_mj.output import manifest

    note = manifest.lock_note()
    if note:
        print(note, file=sys.stderr)


class Interrupted(KeyboardInterrupt):
    """A signal that stopped a command before it had anything to write (``signum``: which;
    the command exits 128 + it)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class StopFlag:
    """SIGINT / SIGTERM set a flag the step loop polls, so a run ends cleanly.

    The first signal ends the simulation at the step it is in; the outputs of what ran are
    written (its MP4 and figures included), marked ``complete: false``, and the command
    exits 128 + that signal's number (130 for SIGINT, 143 for SIGTERM). A second signal
    ends the output stage at hand (the MP4, the figures' and report's extra runs) and keeps
    the rest. A third raises KeyboardInterrupt: the run stops at once and writes nothing.
    Once the simulation has ended (:meth:`simulation_ended`), the first signal counts as the
    second, so the next one is the third.

    With ``until_polled``, a signal before the step loop first asks (while the scene is
    built: a swarm's MJCF takes a minute) raises :class:`Interrupted` at once, as nothing
    would be written anyway.
    """

    def __init__(self, *, until_polled: bool = False):
        self.signum: int | None = None
        self.count = 0
        self.polled = not until_polled
        self.abandon_at = 3

    def __call__(self) -> bool:
        self.polled = True
        return self.count > 0

    def install(self) -> StopFlag:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.count += 1
        if self.signum is None:
            self.signum = signum
        if not self.polled:
            raise Interrupted(signum)
        if self.count >= self.abandon_at:
            raise KeyboardInterrupt

    def simulation_ended(self) -> None:
        """The simulation is over: with no signal during it, the next signal is the second
        (it skips what is still to come) and the one after it the third."""
        if self.count == 0:
            self.abandon_at = 2

    def published(self) -> None:
        """The outputs are in place: a signal from now on only sets the exit code (there is
        nothing left to abandon)."""
        self.abandon_at = math.inf

    def exit_code(self) -> int | None:
        """128 + the first signal's number, or None when no signal came."""
        return None if self.signum is None else 128 + self.signum


@contextlib.contextmanager
def signals_raise(*, keep_ignored: bool = False):
    """Within: SIGINT and SIGTERM raise :class:`Interrupted` at once and are remembered in
    the :class:`StopFlag` yielded, for a command that never polls (a SIGTERM would kill it
    and leave its staging folder; a Ctrl-C raised inside a weakref callback is dropped by
    Python, so :func:`publish_staged` asks the flag). The handlers before are put back
    after; with ``keep_ignored`` a SIGINT ignored before (a background job's) stays so."""
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    stop = StopFlag(until_polled=True).install()
    if keep_ignored and previous[signal.SIGINT] == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def publish_staged(out: Path, kind: str, stop: StopFlag, fill):
    """``fill(staging)`` into a staging folder of ``out``, then the folder published whole
    as ``out``: (the published folder, what ``fill`` returned). On any exception, and on a
    signal ``stop`` saw whose exception Python dropped (:class:`Interrupted`), the staging
    folder is removed and nothing is published."""
    import shutil

    from fptfc_mj.output import files

    staging = files.staging_dir(out, kind=kind)
    try:
        filled = fill(staging)
        if stop.signum is not None:
            raise Interrupted(stop.signum)
        return files.publish(staging, out, complete=True), filled
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def fmt(x, reason: str | None = None, unit: str = "") -> str:
    """``x`` to 3 significant digits with its unit, or "n/a" and why (no unit)."""
    if x is None:
        return f"n/a ({reason})" if reason else "n/a"
    return f"{x:.3g}{' ' + unit if unit else ''}"
