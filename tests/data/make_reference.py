"""Regenerate tests/data/reference_*.npz: short runs of every shipped scenario, kept so that
later changes to the stepping core can be held to the outputs as they were.

Run from the repository root: ``python tests/data/make_reference.py [NAME ...] [--force]``
(it runs the numpy path, ``FPTFC_MJ_JIT=0``). Each file holds every ``stride``-th row of
:data:`KEYS` and, under ``record``, a JSON text of the versions and the machine it was made on
(:func:`record`), which tests/test_reference.py reads to decide where an exact comparison is
possible.

A file is only overwritten when its arrays stay within 1e-10 of the stored ones (the record
is what changes); ``--force`` overwrites anyway, which defeats the files' purpose unless the
reason is written here. History:

- made at commit 4614242 with the two loops of that time (StepLoop, before the stepping core
  was unified); the unified core reproduces them to 1e-10. Their machine or versions are not
  recorded: on this project's machines (CPython 3.11, numpy 2.4.6, no AVX-512) the command at
  t = 0 already differs from them in the last bit (1.4e-14), and mujoco 4.0.1 and 4.1.0 alike.
- regenerated to add the record (mujoco 4.1.0, numpy 2.4.6, the lock of 2026-12-18): paper,
  swarm_100 and swarm_1000 equal to the old arrays within 1e-10. paper_realistic with
  ``--force``: its contact and friction solve grows that last bit into 0.07-0.1 m by t = 3 s
  on every version available (4.0.1 and 4.1.0), so the old arrays could not be met exactly
  anywhere; the new ones equal them at t = 0 (1.4e-14) and within 1.6e-5 of each array's
  peak at t = 0.25 s, the comparison test_reference.py makes across versions.
- ``vel`` is stored as ``s1``: the paper's velocity state s1 (the servo activation on the
  slide robots), what the trajectory's ``vel`` held; a run that logs ``s1`` apart from the
  robots' physical velocity is compared on ``s1``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

import fptfc_mj  # noqa: F401  (EGL before mujoco)

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
#: scenario -> (overrides, row stride of the stored rows)
CASES = {
    "paper": (["horizon=6.0", "attacks[0].start=1.0", "attacks[0].stop=3.0"], 25),
    "paper_realistic": (["horizon=6.0"], 25),
    "swarm_100": (["horizon=1.0"], 50),
    "swarm_1000": (["horizon=0.3"], 50),
}
KEYS = ("pos", "s1", "pos_hat", "vel_hat", "u_cmd", "u_applied", "attack", "sigma_bar")
"""The stored arrays. ``s1`` is the paper's velocity state (files made before it had its own
name store it as ``vel``)."""
RECORD = "record"
"""The key of the version record in each file (a 0-d string array holding JSON)."""
TOLERANCE = 1e-10


def state(arrays, key: str) -> np.ndarray:
    """The run's array stored under ``key``: ``s1`` (or a stored ``vel``) is the run's
    ``s1`` where it logs one, else its ``vel`` (which held s1 before)."""
    if key in ("s1", "vel"):
        key = "s1" if "s1" in arrays else "vel"
    return np.asarray(arrays[key])


def record() -> dict:
    """The versions and the machine a reference is made (or rerun) with."""
    from fptfc_mj.output import manifest

    return {"versions": manifest.versions(), "platform": manifest.platform_info()}


def reference(name: str) -> dict[str, np.ndarray]:
    from fptfc_mj.scenario import load
    from fptfc_mj.sim.core import Simulation

    overrides, stride = CASES[name]
    sc = load(ROOT / "scenarios" / f"{name}.yaml", overrides)
    arrays = Simulation(sc, compiled=True).run().arrays
    return {k: state(arrays, k)[::stride] for k in KEYS}


def stored(path: Path) -> tuple[dict[str, np.ndarray], dict | None]:
    """The arrays of a reference file (``vel`` of an older one named ``s1``) and its record
    (None in a file made before records)."""
    with np.load(path) as data:
        arrays = {("s1" if k == "vel" else k): data[k] for k in data.files if k != RECORD}
        rec = json.loads(str(data[RECORD])) if RECORD in data.files else None
    return arrays, rec


def largest_difference(new: dict[str, np.ndarray], old: dict[str, np.ndarray]) -> dict:
    """``{key: max |new - old|}`` over the rows both have (NaN where both are NaN is equal)."""
    out = {}
    for k in KEYS:
        n = min(len(new[k]), len(old[k]))
        d = np.abs(new[k][:n] - old[k][:n])
        both_nan = np.isnan(new[k][:n]) & np.isnan(old[k][:n])
        out[k] = float(np.nanmax(np.where(both_nan, 0.0, np.nan_to_num(d, nan=np.inf))))
    return out


def main(argv: list[str]) -> int:
    import os

    from fptfc_mj.method import _compile

    os.environ[_compile.ENV] = "0"  # the numpy path: the one compared exactly
    force = "--force" in argv
    names = [a for a in argv if a != "--force"] or list(CASES)
    for name in names:
        path = HERE / f"reference_{name}.npz"
        new = reference(name)
        if path.exists():
            diff = largest_difference(new, stored(path)[0])
            worst = max(diff.values())
            print(f"{name}: largest difference from the stored arrays {worst:.3g} "
                  f"({max(diff, key=diff.get)})")
            if worst > TOLERANCE and not force:
                print(f"{name}: not written (over {TOLERANCE:g}; --force overwrites, and "
                      "this file's docstring must say why)")
                continue
        np.savez_compressed(path, **new, **{RECORD: np.array(json.dumps(record()))})
        print(name, "written")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
