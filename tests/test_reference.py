"""Outputs unchanged: short reruns of every shipped scenario against the arrays stored in
tests/data/reference_*.npz (tests/data/make_reference.py says how, when and with which
versions; each file records them).

The stored rows are every ``stride``-th control step of a longer run; a shorter horizon
reruns a prefix of it (the signals, attack schedules and seeded draws are causal), compared
to 1e-10 wherever the stored value is finite and NaN where it is NaN. That holds across
engine versions for every scenario but one:

paper_realistic (collisions, floor friction, saturation) amplifies a difference in the last
bit — a MuJoCo release's contact solve, numpy's SIMD on another CPU, the compiled path's
operation order — into 0.07-0.1 m of position by t = 3 s (measured: mujoco 4.0.1 against
4.1.0, and the compiled path against numpy). So it is compared exactly (3 s, every row) only
where the rerun's engine is the one its record names (same Python, mujoco, dm_control, numpy,
scipy and numba, same machine: the README's promise), on the numpy path. Elsewhere the
version-stable comparison is the start of the run, before the amplification:

- t = 0 to 1e-10: the scene built, sensed (noise and bias drawn), observed, controlled,
  attacked and limited once, before any contact step has rounded anything;
- t = 0.25 s (25 control steps, 250 contact steps) within :data:`ROUNDING` of each array's
  peak. Measured at 0.25 s against the stored arrays: mujoco 4.0.1 and 4.1.0 1.6e-5, the
  compiled path 7.6e-5 (rounding amplified for 25 steps); every change of the scene's physics
  or sensing tried 1.0e-3 or more: packet loss off 1.0e-3, servo bandwidth 50 -> 40 rad/s
  1.4e-2, latency 20 -> 10 ms 1.3e-2, floor friction 0.08 -> 0.06 1.8e-2, mass 0.7 -> 0.65 kg
  6.6e-2, sensor bias off 6.5e-2, noise off 0.35, another seed 0.12-0.54, force limit 4.0 N
  0.17. So 3e-4 passes what rounding does and fails what a changed stage, effect or seed
  does, whichever version runs it.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from fptfc_mj import paths
from fptfc_mj.scenario import load

sys.path.insert(0, str(paths.ROOT / "tests" / "data"))
from make_reference import CASES, HERE, KEYS, record, state, stored  # noqa: E402

#: scenario -> horizon of the rerun, s (a prefix of the stored run)
SHORT = {"paper": 1.2, "paper_realistic": 3.0, "swarm_100": 0.2, "swarm_1000": 0.3}
CHAOTIC = {"paper_realistic"}
"""Scenarios compared exactly only on their record's engine (the module's docstring)."""
ENGINE = ("python", "mujoco", "dm-control", "numpy", "scipy", "numba")
"""The versions that decide the last bit of a rerun (with the record's platform)."""
ROUNDING = 3e-4
"""Across engines, the largest difference at the second stored row (t = 0.25 s) of a chaotic
scene, relative to each array's peak over the first two rows (the docstring's numbers)."""
EXACT = 1e-10


def run_arrays(sc) -> dict[str, np.ndarray]:
    """The trajectory arrays of one run of ``sc`` through the package's stepping core."""
    import fptfc_mj

    if hasattr(fptfc_mj, "Simulation"):   # the compiled path, as the arrays were made
        return fptfc_mj.Simulation(sc, compiled=True).run().arrays
    from fptfc_mj.sim.loop import StepLoop

    return StepLoop(sc).run().arrays


def same_engine(rec: dict | None) -> bool:
    """Whether this process runs the engine ``rec`` (a reference's record) was made with."""
    if rec is None:
        return False
    now = record()
    return (all(rec["versions"].get(k) == now["versions"].get(k) for k in ENGINE)
            and rec["platform"] == now["platform"])


def first_rows(name: str) -> float:
    """A horizon, s, that reruns the first two stored rows of ``name`` (t = 0 and one stride)."""
    overrides, stride = CASES[name]
    physics = load(paths.SCENARIOS / f"{name}.yaml", overrides).physics
    return round((stride + 1) * physics.timestep * physics.control_divisor, 9)


#: (scenario, path): every scenario on the numpy and on the compiled path
CASES_RUN = [
    ("paper", "numpy"), ("paper_realistic", "numpy"), ("swarm_100", "numpy"),
    ("paper", "compiled"), ("swarm_100", "compiled"), ("paper_realistic", "compiled"),
    pytest.param("swarm_1000", "numpy", marks=pytest.mark.slow),   # ~30 s to build
    pytest.param("swarm_1000", "compiled", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("name", "path"), CASES_RUN)
def test_rerun_matches_reference(name, path, monkeypatch):
    from fptfc_mj.method import _compile

    if path == "compiled" and _compile.numba is None:
        pytest.skip("numba is not installed")
    monkeypatch.setenv(_compile.ENV, "1" if path == "compiled" else "0")
    ref, rec = stored(HERE / f"reference_{name}.npz")
    overrides, stride = CASES[name]
    exact = name not in CHAOTIC or (path == "numpy" and same_engine(rec))
    horizon = SHORT[name] if exact else first_rows(name)
    sc = load(paths.SCENARIOS / f"{name}.yaml", [*overrides, f"horizon={horizon}"])
    arrays = run_arrays(sc)
    for key in KEYS:
        got = state(arrays, key)[::stride]
        want = ref[key]
        assert got.shape[0] >= 2, f"{name}: the rerun is too short to compare"
        if exact:
            np.testing.assert_allclose(got, want[:got.shape[0]], rtol=0, atol=EXACT,
                                       equal_nan=True, err_msg=f"{name}: {key}")
            continue
        np.testing.assert_allclose(got[0], want[0], rtol=0, atol=EXACT, equal_nan=True,
                                   err_msg=f"{name}: {key} at t = 0")
        peak = float(np.nanmax(np.abs(want[:2])))
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=ROUNDING * peak,
                                   equal_nan=True,
                                   err_msg=f"{name}: {key} at row 1 (another engine: "
                                   f"{ROUNDING:g} of its peak {peak:.3g})")


def test_every_reference_records_its_engine():
    """Each stored file says what made it, so a rerun can tell whether it may match bit for
    bit; a record that names no engine version would make the exact comparison vacuous."""
    for name in CASES:
        _, rec = stored(HERE / f"reference_{name}.npz")
        assert rec is not None, name
        assert all(rec["versions"].get(k) for k in ENGINE if k != "numba"), (name, rec)
        assert rec["platform"]["machine"], (name, rec)


def test_the_prefix_comparison_fails_a_changed_effect(monkeypatch):
    """The across-engines comparison of paper_realistic can fail: the weakest change tried
    (packet loss off) lands at 0.25 s more than ROUNDING from the stored arrays."""
    from fptfc_mj.method import _compile

    monkeypatch.setenv(_compile.ENV, "0")
    ref, _ = stored(HERE / "reference_paper_realistic.npz")
    overrides, stride = CASES["paper_realistic"]
    sc = load(paths.SCENARIOS / "paper_realistic.yaml",
              [*overrides, f"horizon={first_rows('paper_realistic')}",
               "realism.packet_loss.probability=0.0"])
    arrays = run_arrays(sc)
    worst = max(float(np.nanmax(np.abs(state(arrays, k)[::stride][1] - ref[k][1])))
                / (float(np.nanmax(np.abs(ref[k][:2]))) or 1.0) for k in KEYS)
    assert worst > ROUNDING
