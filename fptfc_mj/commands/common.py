"""Pieces the sub-commands share: exit codes, ``--set``, scenario loading, interrupts."""

from __future__ import annotations

import argparse
import signal

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def add_set_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY.PATH=VALUE",
                   help="override a scenario value, YAML syntax (repeatable)")


def load_scenario(args):
    """The scenario of ``args.scenario`` with ``--set`` (and ``--horizon``) applied."""
    from fptfc_mj.scenario import load

    overrides = list(getattr(args, "overrides", []) or [])
    if getattr(args, "horizon", None) is not None:
        overrides.append(f"horizon={args.horizon!r}")
    return load(args.scenario, overrides), overrides


class StopFlag:
    """SIGINT / SIGTERM set a flag the step loop polls, so a run ends cleanly: the outputs so
    far are written, marked ``complete: false``, and the command exits 128 + the signal's
    number (130 for SIGINT, 143 for SIGTERM). A second signal while the first is being
    handled raises KeyboardInterrupt: the run stops at once and writes nothing."""

    def __init__(self):
        self.signum: int | None = None

    def __call__(self) -> bool:
        return self.signum is not None

    def install(self) -> StopFlag:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    def exit_code(self) -> int | None:
        """128 + the signal number, or None when no signal came."""
        return None if self.signum is None else 128 + self.signum


def fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"
