"""The package as a user installs it: the wheel built from this tree holds the assets, the
shipped scenarios and the lock as package data; installed into a fresh virtual environment
(non-editable, and editable from a copy of the checkout) it runs shipped scenarios by name
from an empty folder; a file missing from an installation is an installation error.

Offline: the wheel is built with this interpreter's setuptools (``--no-build-isolation``) and
installed with ``--no-deps``; the fresh environments see this interpreter's site-packages
for the dependencies through a ``.pth`` file, never the tree under test.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

from fptfc_mj import cli, paths
from fptfc_mj.commands import common
from tests.conftest import error_lines

SOURCES = ("pyproject.toml", "setup.py", "README.md", "LICENSE", "fptfc_mj", "assets",
           "scenarios")
"""What a build of the package reads (an sdist's contents)."""
RUN_FOLDER = {"trajectory.npz", "model.xml", "metrics.json", "manifest.json", "REPORT.md",
              "figures", ".fptfc-mj.json"}


def _setuptools_builds_it() -> str | None:
    """Why this interpreter cannot build the wheel offline (None: it can)."""
    try:
        import setuptools
    except ImportError:
        return "setuptools is not installed"
    major = int(setuptools.__version__.split(".")[0])
    if major < 77:
        return (f"setuptools {setuptools.__version__} < 77 cannot build the SPDX license "
                "field offline (the lock installs 84: pip install -e '.[test]' -c "
                "fptfc_mj/lock.txt)")
    return None


def _copy_sources(dest: Path) -> Path:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    dest.mkdir(parents=True)
    for name in SOURCES:
        src = paths.ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=ignore)
        else:
            shutil.copy2(src, dest / name)
    return dest


def _pip(*args: str, python: Path | None = None) -> None:
    where = ["--python", str(python)] if python else []
    done = subprocess.run([sys.executable, "-m", "pip", *where, "--no-input", "--quiet",
                           "--disable-pip-version-check", *args], capture_output=True,
                          text=True, timeout=600, env=_env())
    assert done.returncode == 0, done.stderr + done.stdout


def _env(**extra: str) -> dict[str, str]:
    """The environment of a user's shell: nothing that points Python at this tree."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "PIP_REQUIRE_VIRTUALENV")}
    env.update(extra)
    return env


def _fresh_venv(where: Path) -> Path:
    """A new virtual environment whose dependencies are this interpreter's site-packages;
    its Python."""
    venv.EnvBuilder(with_pip=False).create(where)
    python = where / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], capture_output=True, text=True,
                          check=True).stdout.strip()
    # this interpreter's site folders, and those its .pth files add, in their order
    ours = [p for p in sys.path if Path(p).name in ("site-packages", "dist-packages")]
    ours += [sysconfig.get_paths()["purelib"]] * (not ours)
    (Path(site) / "_dependencies.pth").write_text("\n".join(dict.fromkeys(ours)) + "\n")
    return python


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    why = _setuptools_builds_it()
    if why:
        pytest.skip(why)
    tmp = tmp_path_factory.mktemp("wheel")
    src = _copy_sources(tmp / "src")
    _pip("wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(tmp / "dist"),
         str(src))
    (built,) = (tmp / "dist").glob("fptfc_mj-*.whl")
    return built


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """The bin folder of a fresh venv with the wheel installed (non-editable)."""
    python = _fresh_venv(tmp_path_factory.mktemp("venv") / "venv")
    _pip("install", "--no-deps", "--no-index", str(wheel), python=python)
    return python.parent


def _run(bin_dir: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``fptfc-mj ARGS`` of ``bin_dir`` in ``cwd``, on the numpy path: a new install's
    compiled kernels would first compile for a minute (the compiled path has its own tests),
    and nothing goes into the user's cache."""
    cache = cwd.parent / "cache"
    return subprocess.run([str(bin_dir / "fptfc-mj"), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=600,
                          env=_env(XDG_CACHE_HOME=str(cache), FPTFC_MJ_JIT="0"))


def test_the_wheel_holds_the_assets_scenarios_lock_and_license(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        lock = z.read("fptfc_mj/lock.txt").decode()
    for folder, into in (("assets", "fptfc_mj/assets"), ("scenarios", "fptfc_mj/scenarios")):
        files = [p for p in (paths.ROOT / folder).rglob("*")
                 if p.is_file() and p.suffix in (".xml", ".yaml", ".md")]
        assert files, folder
        missing = [p for p in files
                   if f"{into}/{p.relative_to(paths.ROOT / folder).as_posix()}" not in names]
        assert not missing, missing
    packages = {p.parent.relative_to(paths.ROOT).as_posix()
                for p in (paths.ROOT / "fptfc_mj").rglob("__init__.py")}
    assert {p for p in packages if f"{p}/__init__.py" not in names} == set()
    assert lock == (paths.ROOT / "fptfc_mj" / "lock.txt").read_text()
    tops = {n.split("/")[0] for n in names} - {"fptfc_mj"}   # nothing beside the package
    assert len(tops) == 1 and tops.pop().endswith(".dist-info"), names
    assert "License-Expression: Apache-2.0" in meta.splitlines()
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)


def test_the_installed_wheel_runs_shipped_scenarios_by_name(installed, tmp_path):
    """From an empty folder, with no checkout in sight: the listing, a check and a short run
    by name, the package and its data found inside the venv."""
    from fptfc_mj.output import manifest

    work = tmp_path / "work"
    work.mkdir()
    where = subprocess.run([str(installed / "python"), "-c", "from fptfc_mj import paths; "
                            "print(paths.PACKAGE, paths.ASSETS, paths.CHECKOUT)"], cwd=work,
                           capture_output=True, text=True, env=_env(), check=True).stdout
    package, assets, checkout = where.split()
    assert Path(package).is_relative_to(installed.parent) and checkout == "None"
    assert Path(assets) == Path(package) / "assets"
    listing = _run(installed, "scenarios", cwd=work)
    assert listing.returncode == 0, listing.stderr
    names = [ln.split()[0] for ln in listing.stdout.splitlines()]
    assert names == sorted(p.stem for p in paths.SCENARIOS.glob("*.yaml"))
    check = _run(installed, "check", "paper_omni3", cwd=work)
    assert check.returncode == 0, check.stderr
    run = _run(installed, "run", "paper", "--horizon", "0.05", "--no-video", "--no-figures",
               "--no-report", "--quiet", cwd=work)
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in work.iterdir()) == ["renders"]
    man = json.loads((work / "renders" / "paper" / "manifest.json").read_text())
    assert man["scenario_file"] == "scenarios/paper.yaml" and man["git_revision"] is None
    assert (man["lock"]["differences"] == {}) == (manifest.LOCK_NOTE not in run.stderr)


@pytest.mark.slow
def test_the_installed_wheel_writes_a_complete_run_folder(installed, tmp_path):
    """The issue's acceptance check: fptfc-mj run paper --horizon 2 --no-video from an empty
    folder writes a complete run folder (figures and REPORT.md included)."""
    work = tmp_path / "work"
    work.mkdir()
    run = _run(installed, "run", "paper", "--horizon", "2", "--no-video", "--quiet", cwd=work)
    assert run.returncode == 0, run.stderr
    out = work / "renders" / "paper"
    assert RUN_FOLDER <= {p.name for p in out.iterdir()}
    assert json.loads((out / "metrics.json").read_text())["complete"] is True
    assert any((out / "figures").glob("*.png"))


def test_an_editable_install_finds_the_checkouts_folders(tmp_path):
    """``pip install -e`` of a checkout (a copy here): the top-level assets/ and scenarios/
    are the ones used, by name, from an empty folder."""
    why = _setuptools_builds_it()
    if why:
        pytest.skip(why)
    src = _copy_sources(tmp_path / "checkout")
    python = _fresh_venv(tmp_path / "venv")
    _pip("install", "--no-deps", "--no-build-isolation", "--no-index", "-e", str(src),
         python=python)
    work = tmp_path / "work"
    work.mkdir()
    where = subprocess.run([str(python), "-c", "from fptfc_mj import paths; "
                            "print(paths.ASSETS, paths.SCENARIOS)"], cwd=work,
                           capture_output=True, text=True, env=_env(), check=True).stdout
    assert where.split() == [str(src / "assets"), str(src / "scenarios")]
    check = _run(python.parent, "check", "paper_omni3", cwd=work)
    assert check.returncode == 0, check.stderr
    assert list(work.iterdir()) == []


def test_a_missing_installation_file_is_exit_7_in_one_line(tmp_path, monkeypatch, capsys,
                                                           restore_signals):
    """An asset, the scenarios or the lock absent from the installation: exit 7, one line
    naming the file, nothing written — not exit 4 (an output could not be written)."""
    from fptfc_mj.output import manifest

    out = tmp_path / "run"
    args = ["run", str(paths.SCENARIOS / "paper.yaml"), "--horizon", "0.05", "--no-video",
            "--no-figures", "--no-report", "--quiet", "--out", str(out)]
    monkeypatch.setattr(paths, "ASSETS", tmp_path / "no-assets")
    assert cli.main(args) == common.EXIT_INSTALL
    err = error_lines(capsys.readouterr().err)
    assert len(err) == 1 and "assets folder" in err[0] and "no-assets" in err[0], err
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()

    monkeypatch.setattr(paths, "SCENARIOS", tmp_path / "no-scenarios")
    assert cli.main(["check", "paper"]) == common.EXIT_INSTALL
    assert "scenarios folder" in capsys.readouterr().err
    monkeypatch.undo()

    manifest.locked.cache_clear()
    monkeypatch.setattr(paths, "LOCK", tmp_path / "lock.txt")
    try:
        assert cli.main(args) == common.EXIT_INSTALL
    finally:
        manifest.locked.cache_clear()
    assert "lock file" in capsys.readouterr().err and not out.exists()
