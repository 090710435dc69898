"""Outputs unchanged: short reruns of every shipped scenario against the arrays stored in
tests/data/reference_*.npz, made before the stepping core and the compiled path changed
(tests/data/make_reference.py says how and at which commit).

The stored rows are every ``stride``-th control step of a longer run; a shorter horizon
reruns a prefix of it (the signals, attack schedules and seeded draws are causal), compared
to 1e-10 wherever the stored value is finite and NaN where it is NaN.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from fptfc_mj import paths
from fptfc_mj.scenario import load

sys.path.insert(0, str(paths.ROOT / "tests" / "data"))
from make_reference import CASES, KEYS  # noqa: E402

#: scenario -> horizon of the rerun, s (a prefix of the stored run)
SHORT = {"paper": 1.2, "paper_realistic": 3.0, "swarm_100": 0.2, "swarm_1000": 0.3}


def run_arrays(sc) -> dict[str, np.ndarray]:
    """The trajectory arrays of one run of ``sc`` through the package's stepping core."""
    import fptfc_mj

    if hasattr(fptfc_mj, "Simulation"):
        return fptfc_mj.Simulation(sc).run().arrays
    from fptfc_mj.sim.loop import StepLoop

    return StepLoop(sc).run().arrays


#: (scenario, path): every scenario on the numpy path; on the compiled path all but
#: paper_realistic, whose MuJoCo friction and contact solve turns the compiled step's
#: rounding differences (1e-14 in mu) into 1e-4 in u_cmd within 25 steps (measured)
CASES_RUN = [
    ("paper", "numpy"), ("paper_realistic", "numpy"), ("swarm_100", "numpy"),
    ("paper", "compiled"), ("swarm_100", "compiled"),
    pytest.param("paper_realistic", "compiled", marks=pytest.mark.xfail(
        strict=True, reason="rounding differences amplified by the friction/contact solve")),
    pytest.param("swarm_1000", "numpy", marks=pytest.mark.slow),   # ~30 s to build
    pytest.param("swarm_1000", "compiled", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("name", "path"), CASES_RUN)
def test_rerun_matches_reference(name, path, monkeypatch):
    from fptfc_mj.method import _compile

    if path == "compiled" and _compile.numba is None:
        pytest.skip("numba is not installed")
    monkeypatch.setenv(_compile.ENV, "1" if path == "compiled" else "0")
    overrides, stride = CASES[name]
    sc = load(paths.SCENARIOS / f"{name}.yaml", [*overrides, f"horizon={SHORT[name]}"])
    arrays = run_arrays(sc)
    ref = np.load(paths.ROOT / "tests" / "data" / f"reference_{name}.npz")
    for key in KEYS:
        # the stored "vel" is the velocity state, logged as "s1" since "vel" became the
        # physical velocity
        got = np.asarray(arrays["s1" if key == "vel" and "s1" in arrays else key])[::stride]
        assert got.shape[0] >= 2, f"{name}: the rerun is too short to compare"
        np.testing.assert_allclose(got, ref[key][:got.shape[0]], rtol=0, atol=1e-10,
                                   equal_nan=True, err_msg=f"{name}: {key}")
