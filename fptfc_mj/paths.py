"""Where the project's files live: assets, shipped scenarios and the lock, found as package data.

Installed from a wheel they are package data inside the package (``fptfc_mj/assets``,
``fptfc_mj/scenarios``, ``fptfc_mj/lock.txt``), found through :mod:`importlib.resources`. In
a checkout of the repository (an editable install, or the package imported by path)
``assets/`` and ``scenarios/`` are top-level folders beside the package; pyproject.toml's
``package-dir`` maps them into the wheel. Nothing is looked up relative to site-packages or
the working folder. A file the installation should hold and does not is an
:class:`~fptfc_mj.errors.InstallationError` (exit 7).
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from fptfc_mj.errors import InstallationError, ScenarioError

PACKAGE = Path(str(resources.files("fptfc_mj")))
"""The package's folder (``.../fptfc_mj``)."""
ROOT = PACKAGE.parent
"""The repository root in a checkout (in an installed wheel: the folder holding the package,
where nothing of the project's is looked up)."""
CHECKOUT = ROOT if (ROOT / "pyproject.toml").is_file() and (ROOT / "setup.py").is_file() \
    else None
"""The repository root when the package runs from a checkout, else None."""


def _data_folder(name: str) -> Path:
    """``name`` (assets, scenarios) as installed: package data of a wheel, else the checkout's
    top-level folder. When neither exists, the path a wheel would have (errors name it)."""
    packaged = PACKAGE / name
    if packaged.is_dir() or CHECKOUT is None:
        return packaged
    return CHECKOUT / name


ASSETS = _data_folder("assets")
"""The robots' and the arena's MJCF (one folder per model)."""
SCENARIOS = _data_folder("scenarios")
"""The shipped scenarios (``*.yaml``), sweeps (``sweeps/``) and tune files (``tune/``)."""
LOCK = PACKAGE / "lock.txt"
"""The pinned versions the test suite passed with (a pip constraints file; docs/ci.md)."""


def _missing(what: str, path: Path) -> InstallationError:
    return InstallationError(f"the installation has no {what} {str(path)!r}; reinstall "
                             "fptfc-mj (pip install --force-reinstall fptfc-mj, or pip install "
                             "-e . in a checkout)")


def asset(*parts: str) -> Path:
    """Path of a file under :data:`ASSETS`; InstallationError naming what exists when absent."""
    path = ASSETS.joinpath(*parts)
    if not path.is_file():
        if not ASSETS.is_dir():
            raise _missing("assets folder", ASSETS)
        have = sorted(p.name for p in ASSETS.iterdir() if p.is_dir() and p.name[0] != "_")
        raise InstallationError(f"the installation has no asset {'/'.join(parts)!r} under "
                                f"{ASSETS}; assets are: {have}; reinstall fptfc-mj")
    return path


def lock_file() -> Path:
    """:data:`LOCK`; InstallationError when the installation lacks it."""
    if not LOCK.is_file():
        raise _missing("lock file", LOCK)
    return LOCK


NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
"""What a built-in scenario's name looks like (its file's stem; no folder, no suffix)."""


def builtin_scenarios() -> dict[str, Path]:
    """The shipped scenarios by name: ``{stem: path}`` of ``SCENARIOS/*.yaml``, sorted."""
    if not SCENARIOS.is_dir():
        raise _missing("scenarios folder", SCENARIOS)
    return {p.stem: p for p in sorted(SCENARIOS.glob("*.yaml")) if NAME.fullmatch(p.stem)}


STUDY_FOLDERS = {"sweep": "sweeps", "tune": "tune"}
"""Where the shipped study files of each kind lie, under :data:`SCENARIOS`."""


def study_file(arg: str | Path, what: str) -> Path:
    """The ``what`` ("sweep", "tune") file an argument names, as :func:`scenario_file` names
    a scenario: a bare name (``tphi``) is the shipped file of that name
    (``scenarios/sweeps/tphi.yaml``)."""
    folder = SCENARIOS / STUDY_FOLDERS[what]
    return _file_or_shipped(arg, lambda: {p.stem: p for p in sorted(folder.glob("*.yaml"))
                                          if NAME.fullmatch(p.stem)},
                            lambda shipped: f"no {what} file {str(arg)!r} and no shipped "
                            f"{what} file of that name; shipped: {', '.join(shipped) or 'none'}")


def scenario_file(arg: str | Path) -> Path:
    """The scenario file an argument names: an existing file as given, else a bare name
    (``paper``: no folder, no suffix) as the shipped scenario of that name.

    Anything else comes back unchanged, for the reader to refuse with its own message; a
    bare name that is no shipped scenario is a ScenarioError listing those that are.
    """
    return _file_or_shipped(arg, builtin_scenarios,
                            lambda shipped: f"no scenario file {str(arg)!r} and no shipped "
                            f"scenario of that name; shipped: {', '.join(shipped)} "
                            "(fptfc-mj scenarios lists them)")


def _file_or_shipped(arg: str | Path, shipped, missing) -> Path:
    """``arg`` as a path where it is a file or no bare name; else the shipped file of that
    name (``shipped()``: {name: path}); else a folder of that name as given (the reader says
    so); else ScenarioError ``missing(shipped)``."""
    if isinstance(arg, str) and not arg:   # Path("") is the working folder
        raise ScenarioError("", f"an empty name; {missing(shipped())}")
    path = Path(arg)
    text = str(arg)
    if path.is_file() or not NAME.fullmatch(text):
        return path
    found = shipped()
    if text in found:
        return found[text]
    if path.is_dir():
        return path   # a folder of that name and no such file: the reader says so
    raise ScenarioError("", missing(found))
