#!/usr/bin/env python3
"""Refresh the lock, fptfc_mj/lock.txt: the exact versions of every dependency of fptfc-mj and
of its extras (test, envs, ray), resolved transitively.

    python3 tools/lock.py && .ci/run     # refresh the lock, then test a fresh venv through it
    python3 tools/lock.py --check        # the installed versions that differ from the lock

The refresh asks pip to resolve ``.[test,envs,ray]`` as on an empty machine (``pip install
--dry-run --ignore-installed --report``: nothing is installed) and writes each resolved
distribution as ``name==version``: the newest versions pyproject.toml's ranges allow today,
for the interpreter that runs this script (the lock says which). ``.ci/run`` then installs
through the new lock and runs the suite; commit the lock when it passes. The lock is a pip
constraints file, so it pins what gets installed without installing what is not asked for.
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import re
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LOCK = ROOT / "fptfc_mj" / "lock.txt"
EXTRAS = "test,envs,ray"
PIN = re.compile(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)")


def canonical(name: str) -> str:
    """A distribution name as pip compares them (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def resolve() -> dict[str, str]:
    """``{name: version}`` of what ``pip install .[test,envs,ray]`` would install on an empty
    environment of this interpreter, fptfc-mj itself left out."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        subprocess.run([sys.executable, "-m", "pip", "install", "--dry-run",
                        "--ignore-installed", "--quiet", "--report", str(report),
                        f".[{EXTRAS}]"], cwd=ROOT, check=True)
        items = json.loads(report.read_text())["install"]
    pins = {item["metadata"]["name"]: item["metadata"]["version"] for item in items}
    return {name: pins[name] for name in sorted(pins, key=canonical)
            if canonical(name) != "fptfc-mj"}


def header() -> str:
    py = platform.python_version()
    impl, today = platform.python_implementation(), datetime.date.today().isoformat()
    return f"""\
# The lock: exact versions of every dependency of fptfc-mj and of its extras test, envs and
# ray, resolved transitively; the test suite passed with them. A pip constraints file:
#     pip install -e '.[test]' -c fptfc_mj/lock.txt
# pyproject.toml keeps the ranges. Refresh and test: python3 tools/lock.py && .ci/run
# (docs/ci.md). `fptfc-mj run` says in one line when the installed versions differ.
# Made by tools/lock.py on {today} for {impl} {py} on {platform.system()} {platform.machine()}:
# python: {".".join(py.split(".")[:2])}
# platform: {platform.system()} {platform.machine()}
"""


def read_lock() -> dict[str, str]:
    """``{canonical name: version}`` pinned by the lock."""
    pins = {}
    for line in LOCK.read_text(encoding="utf-8").splitlines():
        m = PIN.match(line)
        if m:
            pins[canonical(m.group(1))] = m.group(2)
    return pins


def check() -> int:
    """Print each installed distribution whose version differs from the lock (a pinned one
    that is not installed is not a difference: an extra may be left out). Returns how many
    differ."""
    pins = read_lock()
    seen = {}
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        if name and canonical(name) in pins:
            seen[canonical(name)] = (name, dist.version)
    diff = [(name, have, pins[key]) for key, (name, have) in sorted(seen.items())
            if have != pins[key]]
    for name, have, want in diff:
        print(f"{name} {have} (locked {want})")
    print(f"{len(diff)} of {len(seen)} installed locked distributions differ from "
          f"{LOCK.relative_to(ROOT)}")
    return len(diff)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--check", action="store_true",
                   help="print the installed versions that differ from the lock; write nothing")
    args = p.parse_args(argv)
    if args.check:
        check()
        return 0
    pins = resolve()
    LOCK.write_text(header() + "".join(f"{n}=={v}\n" for n, v in pins.items()),
                    encoding="utf-8")
    print(f"wrote {LOCK.relative_to(ROOT)}: {len(pins)} distributions "
          f"(mujoco {pins.get('mujoco')}, numpy {pins.get('numpy')}); now run .ci/run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
