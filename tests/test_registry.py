"""Plug-ins (fptfc_mj.registry): imported only when their name is asked for, isolated (a
plug-in whose import raises, exits or is interrupted breaks only its own name, with one
line naming it), and what a plug-in's factory returns checked against the protocol."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fptfc_mj.errors import ScenarioError
from fptfc_mj.registry import Registry

ROOT = Path(__file__).resolve().parents[1]

MODULES = {
    "plug_fine": "def factory(*args):\n    return Made()\n\n"
                 "class Made:\n    def delta(self):\n        return 0\n",
    "plug_exits": "import sys\nsys.exit(3)\n",
    "plug_interrupts": "raise KeyboardInterrupt\n",
    "plug_raises": "raise ImportError('a missing dependency')\n",
    "plug_value": "factory = 3\n",
    "plug_none": "def factory(*args):\n    return None\n",
    "plug_fails": "def factory(*args):\n    raise ValueError('bad gain')\n",
}


def _install(folder: Path, group: str) -> None:
    """The plug-in modules and a distribution declaring them in ``group``."""
    for name, text in MODULES.items():
        (folder / f"{name}.py").write_text(text)
    dist = folder / "plugs-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: plugs\nVersion: 1.0\n")
    lines = [f"{name.removeprefix('plug_')} = {name}:factory" for name in MODULES]
    (dist / "entry_points.txt").write_text(f"[{group}]\n" + "\n".join(lines) + "\n")


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    _install(tmp_path, "fptfc_mj.test_plugins")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in MODULES:
        monkeypatch.delitem(sys.modules, name, raising=False)
    return Registry("attack kind", "fptfc_mj.test_plugins", (), "attacks.kind", ("delta",))


def test_plugins_are_listed_without_being_imported(plugins):
    assert set(plugins.names()) == {name.removeprefix("plug_") for name in MODULES}
    assert "exits" in plugins
    assert not any(name in sys.modules for name in MODULES)


@pytest.mark.parametrize("name, why", [("exits", "SystemExit: 3"),
                                       ("interrupts", "KeyboardInterrupt"),
                                       ("raises", "ImportError: a missing dependency"),
                                       ("value", "not callable")])
def test_a_broken_plugin_fails_alone_with_one_line_naming_it(plugins, name, why):
    with pytest.raises(ScenarioError) as err:
        plugins.get(name, key="attacks[0].kind")
    text = str(err.value)
    assert "\n" not in text and text.startswith("attacks[0].kind: ")
    assert f"{name!r}" in text and f"plug_{name}:factory" in text and why in text
    assert plugins.make("fine").delta() == 0           # the others are unaffected
    with pytest.raises(ScenarioError):                 # and it stays broken, still one line
        plugins.get(name)


@pytest.mark.parametrize("name, why", [("none", "returned NoneType, which lacks delta"),
                                       ("fails", "failed: ValueError: bad gain")])
def test_what_a_plugin_factory_makes_is_checked(plugins, name, why):
    with pytest.raises(ScenarioError) as err:
        plugins.make(name)
    assert f"{name!r}" in str(err.value) and why in str(err.value)


def test_unknown_names_list_every_plugin(plugins):
    with pytest.raises(ScenarioError, match="unknown attack kind 'nope'.*exits"):
        plugins.get("nope")


def test_a_broken_controller_plugin_breaks_no_other_run(tmp_path):
    _install(tmp_path, "fptfc_mj.controllers")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}

    def check(*extra):
        return subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "check", "paper",
                               *extra], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=240)

    assert check().returncode == 0
    for name in ("exits", "interrupts"):
        done = check("--set", f"controller.kind={name}")
        assert done.returncode == 2, done.stderr
        (line,) = done.stderr.strip().splitlines()
        assert line.startswith("fptfc-mj: ") or "controller.kind" in line
        assert "controller.kind" in line and f"plug_{name}" in line


def test_a_builtin_name_is_not_taken_by_a_decorator_nor_an_entry_point(tmp_path):
    """register_controller("fptfc", ...) replaced the paper's controller for the process:
    its runs recorded controller.kind fptfc (and REPORT.md judged the paper's claims) for
    the user's code. An entry point under a built-in name is never loaded."""
    import fptfc_mj
    from fptfc_mj import registry

    with pytest.raises(ValueError, match=r"^'fptfc' is the project's own controller; register "
                                         r"yours under another name"):
        fptfc_mj.register_controller("fptfc", lambda scenario, n: None)
    with pytest.raises(ValueError, match="'ode' is the project's own plant"):
        fptfc_mj.register_plant("ode", lambda *args, **kwargs: None)
    assert not registry.controllers.plugin("fptfc")
    assert registry.controllers.get("fptfc").__module__.startswith("fptfc_mj.")


def test_a_builtin_attack_kind_is_not_taken_by_a_decorator_nor_an_entry_point(plugins):
    """register_attack("sinusoid", ...) was accepted and never used (the built-in kinds are
    the attack stage's own code, not registered factories): the user's code silently did
    not run. Their names are reserved as a registered built-in's are."""
    import fptfc_mj
    from fptfc_mj.scenario.schema import ATTACK_KINDS

    for kind in ATTACK_KINDS:
        with pytest.raises(ValueError, match=f"^'{kind}' is the project's own attack kind"):
            fptfc_mj.register_attack(kind, lambda *args: None)
    plugins.reserve(["value"])      # an entry point under a reserved name is never listed
    assert "value" not in plugins.names() and "value" not in plugins
