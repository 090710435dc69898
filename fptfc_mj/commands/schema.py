"""fptfc-mj schema: print the scenario reference (docs/scenario.md) built from the schema."""

from __future__ import annotations

import argparse

HELP = "print the scenario reference (every key: type, unit, default, meaning) as Markdown"


def add_arguments(p: argparse.ArgumentParser) -> None:
    pass


def main(args) -> int:
    from fptfc_mj.scenario import reference

    print(reference.markdown(), end="")
    return 0
