"""manifest.json: what produced a run — resolved scenario, seed, versions, platform, how the
versions compare with the lock, revision, hashes.

Reruns are bit-identical for the same scenario, seed, machine and locked versions (README,
"Reproducibility"): ``versions`` and ``platform`` say which, ``lock`` whether the installed
versions are the locked ones (fptfc_mj/lock.txt, :data:`fptfc_mj.paths.LOCK`).
"""

from __future__ import annotations

import functools
import hashlib
import platform
import re
import subprocess
from importlib import metadata
from pathlib import Path

from fptfc_mj import paths
from fptfc_mj.scenario import Scenario, to_dict

PACKAGES = ("fptfc-mj", "mujoco", "dm-control", "numpy", "scipy", "numba", "imageio",
            "imageio-ffmpeg", "pyyaml", "matplotlib")
"""The distributions whose versions a run records (and compares with the lock)."""


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def git_revision() -> str | None:
    """The repository's HEAD (with ``-dirty`` when tracked files differ) when the package
    runs from a checkout; None from an installed wheel, or without git."""
    if paths.CHECKOUT is None:
        return None
    try:
        rev = subprocess.run(["git", "-C", str(paths.CHECKOUT), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(paths.CHECKOUT), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=5)
        return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


@functools.cache
def versions() -> dict[str, str | None]:
    """The Python version and each of :data:`PACKAGES` as installed (None: not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@functools.cache
def platform_info() -> dict[str, str | None]:
    """The machine as far as it decides the last bit of a float: OS, architecture, CPU model
    and the SIMD extensions numpy dispatches to (its transcendental functions round
    differently with and without AVX-512)."""
    cpu = platform.processor() or None
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh
                        if ln.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        from numpy._core._multiarray_umath import (
            __cpu_baseline__,
            __cpu_dispatch__,
            __cpu_features__,
        )

        simd = " ".join(f for f in (*__cpu_baseline__, *__cpu_dispatch__)
                        if __cpu_features__.get(f))
    except ImportError:
        simd = None
    return {"system": platform.system(), "machine": platform.machine(),
            "implementation": platform.python_implementation(), "cpu": cpu,
            "numpy_simd": simd}


def _canonical(name: str) -> str:
    """A distribution name compared the way pip does (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


@functools.cache
def locked() -> dict[str, str]:
    """``{name: version}`` pinned by the lock (names as PEP 503 compares them), with
    ``"python"``: the major.minor version the lock was made on. InstallationError when the
    installation has no lock."""
    out: dict[str, str] = {}
    for line in paths.lock_file().read_text(encoding="utf-8").splitlines():
        made = re.match(r"#\s*python:\s*(\d+\.\d+)", line)
        if made:
            out["python"] = made.group(1)
        pin = re.match(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)", line)
        if pin:
            out[_canonical(pin.group(1))] = pin.group(2)
    return out


def lock_differences() -> dict[str, dict[str, str | None]]:
    """The recorded versions (:func:`versions`, Python as major.minor) that differ from the
    lock: ``{name: {"installed": v, "locked": w}}``; empty on the locked versions. A package
    the lock does not pin (fptfc-mj itself) is not compared."""
    pins = locked()
    out = {}
    for name, have in versions().items():
        key = "python" if name == "python" else _canonical(name)
        if key not in pins:
            continue
        if name == "python" and have is not None:
            have = ".".join(have.split(".")[:2])
        if have != pins[key]:
            out[name] = {"installed": have, "locked": pins[key]}
    return out


LOCK_NOTE = "fptfc-mj: note: installed versions differ from the lock"
"""How :func:`lock_note`'s line begins."""


def lock_note() -> str | None:
    """One line saying how the installed versions differ from the lock (None when they do
    not): outputs are then bit-identical across reruns here, but not with a run on the
    locked versions."""
    diff = lock_differences()
    if not diff:
        return None
    shown = ", ".join(f"{name} {d['installed'] or 'not installed'} (locked {d['locked']})"
                      for name, d in diff.items())
    return (f"{LOCK_NOTE}: {shown}; outputs are bit-identical only with the same versions "
            "(README, Reproducibility)")


def canonical_source(source: str | None) -> str | None:
    """A scenario file's path in one canonical form: POSIX, ``scenarios/...`` for a shipped
    scenario (from a checkout or a wheel alike), relative to the repository root for another
    file inside a checkout, else absolute; ``.``, ``..`` and links resolved."""
    if source is None:
        return None
    try:
        path = Path(source).resolve()
    except (OSError, RuntimeError):
        return Path(source).as_posix()
    bases = [(paths.SCENARIOS.resolve(), "scenarios/")]
    if paths.CHECKOUT is not None:
        bases.append((paths.CHECKOUT.resolve(), ""))
    for base, prefix in bases:
        try:
            return prefix + path.relative_to(base).as_posix()
        except ValueError:
            pass
    return path.as_posix()


def build(sc: Scenario, folder: Path, *, source: str | None, overrides: list[str],
          complete: bool, plant: str = "mujoco", hashed: dict[str, str] | None = None
          ) -> dict:
    """The manifest of the run in ``folder`` (hashes of every file already written).

    ``hashed``: SHA-256 digests (hex) of files of ``folder``, by name, that their writer
    took of the very bytes it wrote (:func:`fptfc_mj.trajectory.save`), so that they are
    not read back; every other file is read and hashed here.
    """
    from fptfc_mj.output.files import MARKER

    hashed = hashed or {}
    files = {p.name: hashed.get(p.name) or sha256(p) for p in sorted(Path(folder).iterdir())
             if p.is_file() and p.name not in ("manifest.json", "metrics.json", MARKER)}
    return {
        "scenario": to_dict(sc),
        "scenario_file": canonical_source(source),
        "overrides": list(overrides),
        "seed": sc.seed,
        "plant": plant,
        "complete": bool(complete),
        "versions": versions(),
        "platform": platform_info(),
        "lock": {"file": "fptfc_mj/lock.txt", "differences": lock_differences()},
        "git_revision": git_revision(),
        "model_sha256": files.get("model.xml"),
        "files_sha256": files,
    }
