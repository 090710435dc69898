"""The import contract: arrows between the package's layers only point down.

An AST walk over every module of fptfc_mj (imports inside functions included) maps each
import of the package to its layer and fails on a forbidden arrow, naming the file, line
and both modules. The rules (docs/api.md, "Layers"):

- method/ imports no other layer of the package, and neither mujoco nor dm_control;
- scenario/ knows no controller, attack, simulator, output or study (no mujoco either);
- controllers and attacks know no simulator, output or study, and no mujoco;
- sim/ knows no output, study, command or CLI;
- output/ reads logs and model.xml: no sim/, controllers, attacks, studies, commands;
- studies/ know no command or CLI; commands/ never import cli.py; nothing imports cli.py;
- the neutral modules (errors, paths, registry, trajectory, mjsetup, stage) import none
  of the layers.
"""

from __future__ import annotations

import ast
from pathlib import Path

import fptfc_mj

PACKAGE = Path(fptfc_mj.__file__).resolve().parent
NEUTRAL = {"errors", "paths", "registry", "trajectory", "mjsetup", "stage", "__init__"}
LAYERS = ("method", "scenario", "controllers", "attacks", "sim", "output", "studies",
          "envs", "viewer", "commands", "cli")
FORBIDDEN = {
    "method": set(LAYERS) - {"method"} | {"mujoco", "dm_control"},
    "scenario": {"controllers", "attacks", "sim", "output", "studies", "envs", "viewer",
                 "commands", "cli", "mujoco", "dm_control"},
    "controllers": {"sim", "output", "studies", "envs", "viewer", "commands", "cli",
                    "mujoco", "dm_control", "attacks"},
    "attacks": {"controllers", "sim", "output", "studies", "envs", "viewer", "commands",
                "cli", "mujoco", "dm_control"},
    "sim": {"output", "studies", "envs", "viewer", "commands", "cli"},
    "output": {"sim", "controllers", "attacks", "studies", "envs", "viewer", "commands",
               "cli"},
    "studies": {"envs", "viewer", "commands", "cli"},
    "envs": {"studies", "commands", "cli", "viewer"},
    "viewer": {"commands", "cli"},
    "commands": {"cli"},
    "neutral": set(LAYERS) | {"dm_control"},
}


def layer_of(module: str) -> str | None:
    """The layer of a dotted module name of the package (None: not the package's)."""
    parts = module.split(".")
    if parts[0] in ("mujoco", "dm_control"):
        return parts[0]
    if parts[0] != "fptfc_mj":
        return None
    if len(parts) == 1:
        return "neutral"
    head = parts[1]
    return "neutral" if head in NEUTRAL else head


def imports(path: Path, text: str | None = None):
    """(line, imported module) of every import in ``path`` (or in ``text`` as if it were
    that file), relative ones resolved."""
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    here = list(rel.parts)
    if here[-1] == "__init__":
        here = here[:-1]
    source = path.read_text() if text is None else text
    for node in ast.walk(ast.parse(source, str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + (path.name == "__init__.py")]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            yield node.lineno, module
            for alias in node.names:   # `from fptfc_mj import sim` imports the subpackage
                yield node.lineno, f"{module}.{alias.name}"


def violations(planted: dict[Path, str] | None = None) -> list[str]:
    """Every forbidden arrow; ``planted`` adds modules (path -> source) to the walk."""
    found = []
    planted = planted or {}
    for path in sorted(PACKAGE.rglob("*.py")) + sorted(planted):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        mine = layer_of(".".join(rel.parts))
        if path.name == "__init__.py" and len(rel.parts) == 2:
            continue                           # the package's lazy public face is exempt
        for line, module in imports(path, planted.get(path)):
            target = layer_of(module)
            if target is None or target == "neutral" or target == mine:
                continue
            if target in FORBIDDEN.get(mine, set()) or target == "cli":
                found.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {mine} imports "
                             f"{module} ({target})")
    return sorted(set(found))


def test_no_arrow_points_back_up():
    assert violations() == []


def test_the_contract_catches_an_upward_arrow():
    """A planted module of method/ importing sim/ inside a function, and one of output/
    importing sim/ relatively, are caught."""
    found = violations({
        PACKAGE / "method" / "_planted.py": "def f():\n    from fptfc_mj.sim import core\n",
        PACKAGE / "output" / "_planted.py": "from ..sim import plant\n"})
    assert "fptfc_mj/method/_planted.py:2: method imports fptfc_mj.sim.core (sim)" in found
    assert "fptfc_mj/output/_planted.py:1: output imports fptfc_mj.sim (sim)" in found
