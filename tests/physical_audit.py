"""The true-error claims of a run folder recomputed with plain numpy, independently of
``fptfc_mj.output.metrics``: from ``trajectory.npz`` and the scenario's own numbers alone.

    python -m tests.physical_audit RUN_FOLDER SCENARIO.yaml

The physical reading: the formation error b0 = pos - s_00 - l_0 and its rate b1 = d b0/dt
by finite differences of the logged positions (the robots' motion, nothing of the plant's
state); sigma = gamma F b0 + F b1 with F = L + C written out from the adjacency (Sec. 2.1,
rows normalised); rho(t) of Sec. 5 written out. The s1 reading replaces b1 by the logged
velocity state s1 minus the reference's rates.
"""

from __future__ import annotations

import sys

import numpy as np
import yaml


def f_matrix(adjacency, normalize: bool) -> np.ndarray:
    """F = L + C of Sec. 2.1, written out."""
    A = np.array(adjacency, float)
    rows = A.sum(axis=1)
    if normalize:
        A = np.where(rows[:, None] > 0, A / np.where(rows > 0, rows, 1.0)[:, None], 0.0)
    deg = A.sum(axis=1)
    pinned = (rows == 0).astype(float)
    return np.diag(deg) - A + np.diag(pinned)


def rho_sec5(t: np.ndarray, theta0: float, theta_T: float, T: float, b: float) -> np.ndarray:
    """The Sec. 5 performance function, written out."""
    out = np.full_like(t, theta_T)
    a = t < T
    ta = t[a]
    out[a] = (theta0 - ta / T) * b ** (1.0 - T / (T - ta)) + theta_T
    return out


def audit(folder, scenario_path) -> dict:
    """Per reading ('physical', 's1'): exits of sigma from +-rho (follower-samples), the
    time from which every follower stays inside +-theta_T, max |sigma| after T_phi per
    follower, and max |b0| after T_phi (m)."""
    with np.load(f"{folder}/trajectory.npz") as z:
        a = {k: z[k] for k in z.files}
    spec = yaml.safe_load(open(scenario_path))
    perf, ctl, graph = spec["performance"], spec["controller"], spec["graph"]
    fi = np.flatnonzero(a["roles"] == 1)
    t = a["t"]
    dt = t[1] - t[0]
    lead = a["leader"]                                            # (K, 3, 2)
    b0 = a["pos"][:, fi] - lead[:, None, 0] - a["offset"][:, fi]  # (K, N, 2)
    F = f_matrix(graph["adjacency"], graph.get("normalize", True))
    rates = {"physical": np.gradient(b0, dt, axis=0)}
    if "s1" in a:
        # the offsets' rate l_1 by finite differences of the logged l_0 (Remark 4.1)
        l1 = np.gradient(a["offset"][:, fi], dt, axis=0)
        rates["s1"] = a["s1"][:, fi] - lead[:, None, 1] - l1
    rho = rho_sec5(t, perf["theta0"], perf["theta_T"], perf["T_phi"], perf["base"])
    theta_T, T_phi = perf["theta_T"], perf["T_phi"]
    after = t >= T_phi
    out = {"max_b0_after_T_phi": float(np.linalg.norm(b0[after], axis=-1).max())}
    names = [str(n) for n in a["names"][fi]]
    # skip the first and last samples: one-sided differences there
    inner = np.zeros(t.size, bool)
    inner[1:-1] = True
    for reading, b1 in rates.items():
        sigma = ctl["gamma"] * np.einsum("mn,knv->kmv", F, b0) + np.einsum("mn,knv->kmv", F,
                                                                          b1)
        exits = (np.abs(sigma) >= rho[:, None, None]).any(axis=-1) & inner[:, None]
        inside = (np.abs(sigma) <= theta_T).all(axis=-1) | ~inner[:, None]
        into = []
        for j in range(len(fi)):
            out_idx = np.flatnonzero(~inside[:, j])
            into.append(None if not inside[-2, j] else
                        float(t[0] if out_idx.size == 0 else t[out_idx[-1] + 1]))
        mask = after & inner
        out[reading] = {
            "exits": int(exits.sum()),
            "into_theta_T": dict(zip(names, into)),
            "max_abs_sigma_after_T_phi": dict(zip(
                names, np.abs(sigma[mask]).max(axis=(0, 2)).tolist())),
        }
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(audit(sys.argv[1], sys.argv[2]), indent=1))
