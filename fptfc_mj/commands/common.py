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
    """SIGINT / SIGTERM set a flag the step loop polls, so a run ends cleanly."""

    def __init__(self):
        self.signum: int | None = None

    def __call__(self) -> bool:
        return self.signum is not None

    def install(self) -> None:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handle)

    def _handle(self, signum, frame) -> None:
        self.signum = signum


def fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"
