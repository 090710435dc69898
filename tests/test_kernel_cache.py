"""The compiled kernels' cache (fptfc_mj.method._kcache): a damaged entry is compiled again
with one warning line, an unwritable folder falls back with one line, and nothing is ever
written beside the sources. Each case runs a small kernel of the package's in a fresh
process, as a run would."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[1]

PROBE = textwrap.dedent("""
    from fptfc_mj.method import _compile, _kcache

    numba = _compile.numba   # numba loaded as a run loads it: the guard installed first

    _kcache.SCOPE += ("__main__",)   # this script's kernel is guarded as the package's are

    def probe(x):
        return x * 2.0 + 1.0

    print(numba.njit(cache=True)(probe)(2.0))
""")


def _run(tmp_path: Path, cache: Path) -> subprocess.CompletedProcess:
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(cache),
           "FPTFC_MJ_JIT": "1"}
    return subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=240)


def _entries(cache: Path, suffix: str) -> list[Path]:
    return sorted(p for p in cache.rglob(f"*probe-*{suffix}"))


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


@pytest.mark.parametrize("damage", ["index", "data", "empty index"])
def test_a_damaged_entry_is_compiled_again_with_one_line(tmp_path, damage):
    cache = tmp_path / "cache"
    first = _run(tmp_path, cache)
    assert first.returncode == 0, first.stderr
    assert first.stdout.strip() == "5.0"
    (index,), (data,) = _entries(cache, ".nbi"), _entries(cache, ".nbc")
    if damage == "index":
        index.write_bytes(b"garbage, not a pickle")
    elif damage == "empty index":
        index.write_bytes(b"")
    else:
        data.write_bytes(data.read_bytes()[: len(data.read_bytes()) // 2])
    hurt = _run(tmp_path, cache)
    assert hurt.returncode == 0, hurt.stderr
    assert hurt.stdout.strip() == "5.0"
    (line,) = _lines(hurt.stderr)
    assert "damaged kernel cache entry" in line and str(cache) in line
    healed = _run(tmp_path, cache)          # rewritten: the next process loads it quietly
    assert (healed.returncode, healed.stdout.strip(), healed.stderr) == (0, "5.0", "")


def test_an_unwritable_folder_falls_back_and_writes_nothing_beside_the_sources(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    done = _run(tmp_path, blocker / "cache")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "5.0"
    (line,) = _lines(done.stderr)
    assert "cannot be written" in line and "temporary" in line
    beside = [p for p in [*tmp_path.rglob("*.nbi"), *tmp_path.rglob("*.nbc"),
                          *ROOT.joinpath("fptfc_mj").rglob("*.nbi")]]
    assert beside == []


PLUGIN_KERNEL = textwrap.dedent("""
    from typing import NamedTuple

    import numpy as np

    import fptfc_mj
    from plughelp import value


    class View(NamedTuple):
        a: np.ndarray


    @fptfc_mj.kernel
    def write(k, bus, view):
        view.a[0] = value()
        return 0
""")

PLUGIN_RUN = textwrap.dedent("""
    import numpy as np

    from fptfc_mj.method import _compile
    from fptfc_mj.sim.compiled import compose
    from fptfc_mj.stage import Kernel, make_bus

    _compile.numba   # loaded as a run loads it, before the plug-in's module
    import plugk

    kernels = [[Kernel(plugk.write, plugk.View(np.zeros(1)))]]
    program = compose(kernels, set())
    (segment,) = program.bind(make_bus(1, 2, 1), program.views(kernels))
    segment(0, 1)
    print(kernels[0][0].view.a[0])
""")


def test_a_plugin_kernel_whose_helper_in_another_file_changed_is_compiled_again(tmp_path):
    """A plug-in's kernel calls a compiled helper of another of its files: after an edit of
    that file the pipeline's entry is a new one, not the cached build of the old helper
    (numba checks a cached function against its own file only; the entry's digest named the
    kernel's file alone, and a second run printed 1.0)."""
    (tmp_path / "plugk.py").write_text(PLUGIN_KERNEL)
    helper = tmp_path / "plughelp.py"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)]),
           "XDG_CACHE_HOME": str(tmp_path / "cache"), "FPTFC_MJ_JIT": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    printed = []
    for value in ("1.0", "2.0"):
        helper.write_text(f"import numba\n\n\n@numba.njit(cache=True)\ndef value():\n"
                          f"    return {value}\n")
        done = subprocess.run([sys.executable, "-c", PLUGIN_RUN], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=240)
        assert done.returncode == 0, done.stderr
        printed.append(done.stdout.split()[-1])
    assert printed == ["1.0", "2.0"]
