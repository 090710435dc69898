"""The lock (fptfc_mj/lock.txt): it pins every dependency pyproject.toml names, within its
ranges, and what those need in turn; `run` says in one line when the installed versions are
not the locked ones, and the manifest records how they differ."""

from __future__ import annotations

import json
import re
from importlib import metadata

import pytest

from fptfc_mj import cli, paths
from fptfc_mj.output import manifest

EXTRAS = ("test", "envs", "ray")


def _pins() -> dict[str, str]:
    return {k: v for k, v in manifest.locked().items() if k != "python"}


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_the_lock_pins_every_dependency_within_its_range():
    tomllib = pytest.importorskip("tomllib")
    from packaging.requirements import Requirement

    project = tomllib.loads((paths.ROOT / "pyproject.toml").read_text())["project"]
    wanted = list(project["dependencies"])
    for extra in EXTRAS:
        wanted += project["optional-dependencies"][extra]
    pins = _pins()
    for text in wanted:
        req = Requirement(text)
        pin = pins.get(_canonical(req.name))
        assert pin is not None, f"{req.name} is not in the lock"
        assert req.specifier.contains(pin, prereleases=True), (text, pin)


def test_the_lock_is_closed_over_what_the_pinned_packages_need():
    """Each pinned distribution installed here needs only pinned distributions (its
    requirements on this platform, extras not asked for left out): the lock is transitive."""
    from packaging.requirements import Requirement

    pins = _pins()
    open_ends, checked = [], 0
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        if not name or _canonical(name) not in pins or dist.version != pins[_canonical(name)]:
            continue
        checked += 1
        for text in dist.requires or []:
            req = Requirement(text)
            if req.marker is not None and not req.marker.evaluate({"extra": ""}):
                continue
            if _canonical(req.name) not in pins:
                open_ends.append(f"{name} needs {req.name}")
    if not checked:
        pytest.skip("no distribution is installed at its locked version here")
    assert not open_ends


def test_the_lock_says_what_it_was_made_on():
    text = paths.lock_file().read_text()
    assert manifest.locked()["python"] == "3.11"
    assert "# platform: Linux x86_64" in text.splitlines()


def test_the_note_names_each_version_that_differs(monkeypatch):
    pins = manifest.locked()
    same = {name: (pins.get(_canonical(name)) if name != "python" else pins["python"] + ".9")
            for name in manifest.versions()}
    monkeypatch.setattr(manifest, "versions", lambda: same)
    assert manifest.lock_differences() == {} and manifest.lock_note() is None
    monkeypatch.setattr(manifest, "versions", lambda: {**same, "numpy": "9.9.9", "python":
                                                       "3.12.1", "scipy": None})
    diff = manifest.lock_differences()
    assert diff == {"numpy": {"installed": "9.9.9", "locked": pins["numpy"]},
                    "python": {"installed": "3.12", "locked": "3.11"},
                    "scipy": {"installed": None, "locked": pins["scipy"]}}
    note = manifest.lock_note()
    assert note.startswith(manifest.LOCK_NOTE) and "\n" not in note
    assert f"numpy 9.9.9 (locked {pins['numpy']})" in note and "scipy not installed" in note


def test_run_says_so_in_one_line_and_the_manifest_records_it(tmp_path, monkeypatch, capsys,
                                                             restore_signals):
    real = manifest.versions()
    monkeypatch.setattr(manifest, "versions", lambda: {**real, "mujoco": "0.0.1"})
    out = tmp_path / "run"
    assert cli.main(["run", "paper", "--horizon", "0.05", "--no-video", "--no-figures",
                     "--no-report", "--quiet", "--out", str(out)]) == 0
    notes = [ln for ln in capsys.readouterr().err.splitlines()
             if ln.startswith(manifest.LOCK_NOTE)]
    assert len(notes) == 1 and "mujoco 0.0.1 (locked " in notes[0]
    man = json.loads((out / "manifest.json").read_text())
    assert man["lock"]["differences"]["mujoco"]["installed"] == "0.0.1"
    assert man["scenario_file"] == "scenarios/paper.yaml"
