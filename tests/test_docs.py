"""The documentation as a user follows it: the paths it names exist, the flags it gives a
command are that command's, the modules and names it points to import. (The code blocks
that run are run where their subject is tested: test_run.py, test_stage_contract.py,
test_ci.py, test_examples.py.)"""

from __future__ import annotations

import importlib
import re

import pytest

from fptfc_mj import cli
from fptfc_mj.paths import ROOT

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
TOP = ("docs", "tests", "scenarios", "examples", "fptfc_mj", "benchmarks", "tools", "assets",
       ".ci", ".github")
#: dotted names in the docs that are entry-point groups, not modules
GROUPS = {"fptfc_mj.controllers", "fptfc_mj.attacks", "fptfc_mj.plants"}


def _spans(text: str) -> list[str]:
    """Inline code and the lines of code blocks."""
    blocks = re.findall(r"^```\w*\n(.*?)^```", text, re.S | re.M)
    return re.findall(r"`([^`\n]+)`", text) + [line for b in blocks for line in b.splitlines()]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_link_and_named_path_exists(doc):
    text = doc.read_text()
    missing = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        path = target.partition("#")[0]
        if path and not re.match(r"[a-z]+:", path) and not (doc.parent / path).exists():
            missing.append(target)
    top = "|".join(map(re.escape, TOP))
    for span in re.findall(rf"`((?:{top})/[^`\s]*)`", text):
        path = re.sub(r"[:#].*$", "", span).rstrip(".,;")
        if not re.search(r"[<*…]", path) and not (ROOT / path).exists():
            missing.append(path)
    assert not missing, f"{doc.name} names what is not in the repository: {missing}"


def _flags() -> dict[str, set[str]]:
    sub = next(a for a in cli._parser(cli._commands())._actions
               if hasattr(a, "choices") and isinstance(a.choices, dict))
    return {name: {s for a in p._actions for s in a.option_strings}
            for name, p in sub.choices.items()}


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_flag_given_a_command_is_that_commands(doc):
    flags = _flags()
    names = "|".join(flags)
    wrong = []
    for span in _spans(doc.read_text()):
        m = re.search(rf"(?:fptfc-mj\s+|^)({names})\b(.*)", span)
        if m:
            wrong += [f"{m.group(1)} {f}" for f in re.findall(r"(?<![\w-])--[a-z][\w-]*",
                                                              m.group(2))
                      if f not in flags[m.group(1)]]
    assert not wrong, f"{doc.name} gives flags their command lacks: {wrong}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_dotted_name_imports(doc):
    missing = []
    for name in sorted(set(re.findall(r"\bfptfc_mj(?:\.[A-Za-z_]\w*)+", doc.read_text()))
                       - GROUPS):
        parts = name.split(".")
        for i in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:i]))
                break
            except ImportError:
                continue
        for part in parts[i:]:
            if not hasattr(obj, part):
                missing.append(name)
                break
            obj = getattr(obj, part)
    assert not missing, f"{doc.name} names what fptfc_mj lacks: {missing}"


#: CamelCase names the docs give that are a third party's, not fptfc_mj's
FOREIGN = {"ResetNeeded", "FlattenObservation", "RecordEpisodeStatistics"}


def test_the_foreign_class_names_are_gymnasiums():
    """The class names the docs may give that are not the package's are Gymnasium's."""
    import gymnasium.error
    import gymnasium.wrappers

    assert all(hasattr(gymnasium.wrappers, n) or hasattr(gymnasium.error, n) for n in FOREIGN)


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_class_name_is_in_the_package(doc):
    """A class the docs name in code (`Simulation`, `StepLoop.communicate`) is one the
    package's sources still have (StepLoop was replaced by Simulation; the docs kept it)."""
    words = set()
    for path in (ROOT / "fptfc_mj").rglob("*.py"):
        words.update(re.findall(r"\w+", path.read_text()))
    gone = sorted({name for span in re.findall(r"`([^`\n]+)`", doc.read_text())
                   for name in re.findall(r"(?<![\w.])([A-Z][a-z0-9]+[A-Z]\w*)", span)}
                  - words - FOREIGN)
    assert not gone, f"{doc.name} names classes fptfc_mj lacks: {gone}"


def _python_sources() -> list[tuple[str, str]]:
    """(where, text) of every python code block of the docs and of every example."""
    out = []
    for doc in DOCS:
        blocks = re.findall(r"^```python\n(.*?)^```", doc.read_text(), re.S | re.M)
        out += [(f"{doc.name} block {i}", b) for i, b in enumerate(blocks)]
    return out + [(p.name, p.read_text()) for p in sorted((ROOT / "examples").glob("*.py"))]


def test_the_api_examples_name_scenarios_that_load_from_any_folder():
    """The env examples and docs/envs.md, docs/api.md loaded "scenarios/paper.yaml", a path
    from the repository's root: from any other folder, or from an installed wheel, they
    raised 'no scenario file'. A shipped scenario is named ("paper") or found through
    fptfc_mj.paths."""
    relative = [where for where, text in _python_sources()
                if re.search(r"""["']scenarios/""", text)]
    assert relative == []
