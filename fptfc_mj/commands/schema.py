"""fptfc-mj schema: print the scenario reference (docs/scenario.md) built from the schema,
or (``--json``) the JSON Schema of the scenario file (docs/scenario.schema.json)."""

from __future__ import annotations

import argparse

HELP = ("print the scenario reference (every key: type, unit, default, meaning) as Markdown, "
        "or with --json the scenario file's JSON Schema (for editors)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true",
                   help="print the JSON Schema (draft 2020-12) of a scenario file, as "
                   "docs/scenario.schema.json holds it")


def main(args) -> int:
    if args.json:
        from fptfc_mj.scenario import json_schema

        print(json_schema.text(), end="")
        return 0
    from fptfc_mj.scenario import reference

    print(reference.markdown(), end="")
    return 0
