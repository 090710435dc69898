"""The ``fptfc-mj`` command line. Thin: sub-command discovery, exit codes, one-line errors.

Each sub-command is a module of :mod:`fptfc_mj.commands`.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import fptfc_mj  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
from fptfc_mj import commands
from fptfc_mj.commands.common import EXIT_USAGE
from fptfc_mj.errors import OutputError, ScenarioError


def _commands() -> dict:
    found = {}
    for info in pkgutil.iter_modules(commands.__path__):
        module = importlib.import_module(f"fptfc_mj.commands.{info.name}")
        if hasattr(module, "main") and hasattr(module, "add_arguments"):
            found[info.name.replace("_", "-")] = module
    return dict(sorted(found.items()))


def _parser(found: dict) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fptfc-mj", description="MuJoCo testbed for finite-time "
                                "prescribed-performance formation control under FDI attacks")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in found.items():
        module.add_arguments(sub.add_parser(name, help=module.HELP, description=module.HELP))
    return p


def main(argv: list[str] | None = None) -> int:
    found = _commands()
    args = _parser(found).parse_args(argv)
    try:
        return found[args.command].main(args)
    except (ScenarioError, OutputError) as exc:
        print(f"fptfc-mj: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("fptfc-mj: interrupted; nothing written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
