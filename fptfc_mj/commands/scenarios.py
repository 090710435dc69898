"""fptfc-mj scenarios: the shipped scenarios, one line each; with a name, that scenario's file."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

HELP = ("list the shipped scenarios (each runs by name: fptfc-mj run paper); with a name, "
        "print its YAML to copy and edit")

WIDTH = 110
"""Descriptions are cut to fit this many characters per line."""

DIRECTIVE = re.compile(r"(yaml-language-server|\$schema|vim?)\s*:|-\*-.*-\*-")
"""A comment line meant for an editor (the schema the YAML language server checks the file
against, an Emacs or Vim mode line), not for the reader: no part of the description."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", nargs="?", help="a shipped scenario's name: print its file")


def describe(path: Path) -> str:
    """A scenario file's one-line description: the first sentence of its leading comment
    (the comment lines before the first blank one, editor directives skipped), or its
    ``name`` when it has none."""
    words: list[str] = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        text = line.lstrip("#").strip()
        if DIRECTIVE.match(text):
            continue
        if not text:
            break
        words.append(text)
    comment = " ".join(words)
    # a sentence ends at ". " before a capital ("Sec. 5" goes on)
    first = re.split(r"(?<=\.)\s+(?=[A-Z])", comment, maxsplit=1)[0]
    return first or path.stem


def main(args) -> int:
    from fptfc_mj import paths
    from fptfc_mj.errors import ScenarioError

    shipped = paths.builtin_scenarios()
    if args.name is not None:
        if args.name not in shipped:
            raise ScenarioError("name", f"no shipped scenario {args.name!r}; shipped: "
                                f"{', '.join(shipped)}")
        print(shipped[args.name].read_text(encoding="utf-8"), end="")
        return 0
    pad = max(map(len, shipped), default=0) + 2
    for name, path in shipped.items():
        print(f"{name:<{pad}}{fit(describe(path), WIDTH - pad)}")
    return 0


def fit(text: str, width: int) -> str:
    """``text`` in at most ``width`` characters: without its parentheses, then up to its
    first ": ", then cut at a word and marked with an ellipsis."""
    if len(text) > width:
        text = re.sub(r" \([^()]*\)", "", text)
    if len(text) > width:
        text = text.split(": ", 1)[0]
    if len(text) > width:
        text = text[:width - 1].rsplit(" ", 1)[0] + "…"
    return text
