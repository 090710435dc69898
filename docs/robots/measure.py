"""Regenerate the numbers, the figure and the frames of docs/robots.md (about 15 minutes).

    .venv/bin/python docs/robots/measure.py [OUT_DIR]

Runs the paper's example (20 s) on the ODE model (4.1), the slide robot, omni3 and
diffdrive (each with the paper's r1, r2 as forces and without them), the two feasible
wheeled scenarios (scenarios/omni3_feasible.yaml, diffdrive_feasible.yaml), and an open-loop
replay of the slide robot's recorded input on each plant against a tight solve of (4.1). Writes
results.json, robots_error.png and a frame of each run's video into OUT_DIR (default
docs/robots/).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np

import fptfc_mj
from fptfc_mj import paths
from fptfc_mj.output import metrics
from fptfc_mj.output.video import render_still
from fptfc_mj.studies.validation import reference_solution, replay

OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
S = paths.SCENARIOS
CASES = [
    ("ode (4.1)", S / "paper.yaml", [], "ode"),
    ("slide", S / "paper.yaml", [], "mujoco"),
    ("omni3", S / "paper_omni3.yaml", [], "mujoco"),
    ("omni3, no r1 r2", S / "paper_omni3.yaml", ["robots.omni3.loop.drifts=none"], "mujoco"),
    ("diffdrive", S / "paper_diffdrive.yaml", [], "mujoco"),
    ("diffdrive, no r1 r2", S / "paper_diffdrive.yaml", ["robots.diffdrive.loop.drifts=none"],
     "mujoco"),
    ("omni3_feasible", S / "omni3_feasible.yaml", [], "mujoco"),
    ("diffdrive_feasible", S / "diffdrive_feasible.yaml", [], "mujoco"),
]
FEASIBLE = ("omni3_feasible", "diffdrive_feasible")
"""Scenarios of their own (not the paper's example): no ODE departure, no open-loop replay."""
OPEN_LOOP_S = 1.0
FRAME_T = 10.0


def formation_error(a: dict) -> np.ndarray:
    """(K,) worst follower's true position error |s0 - (leader + offset)|, m."""
    fi = a["roles"] == 1
    e = a["pos"][:, fi] - (a["leader"][:, None, 0] + a["offset"][:, fi])
    return np.linalg.norm(e, axis=-1).max(axis=1)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    results, curves, runs = {}, {}, {}
    for label, path, over, plant in CASES:
        sc = fptfc_mj.load_scenario(path, over)
        start = time.perf_counter()
        sim = fptfc_mj.Simulation(sc, plant=plant)
        res = sim.run()
        seconds = time.perf_counter() - start
        full = metrics.compute(res.arrays, sc)
        m = full["overall"]
        row = {k: m[k] for k in ("max_pos_error_after_T_phi", "rms_pos_error_after_T_phi",
                                 "max_pos_error_hat_after_T_phi",
                                 "rms_pos_error_hat_after_T_phi",
                                 "envelope_violations_estimated", "envelope_exits_true",
                                 "envelope_exits_true_s1", "convergence_time_true",
                                 "convergence_time_true_s1", "peak_control",
                                 "max_observer_pos_error_after_T_phi")}
        row["contact_samples"] = full["contacts"]["samples_with_contact"]
        row["complete"] = res.complete
        row["seconds"] = round(seconds, 1)
        p = sim.plant
        if hasattr(p, "peak_torque"):
            row["peak_wheel_torque"] = float(p.peak_torque.max())
            row["stall_torque"] = p.tau_s
            row["peak_wheel_slip"] = float(p.peak_slip.max())
        results[label] = row
        curves[label] = (res.arrays["t"], formation_error(res.arrays))
        runs[label] = (sc, res)
        print(label, json.dumps(row), flush=True)
    ode_pos = runs["ode (4.1)"][1].arrays["pos"]
    for label, (_, res) in runs.items():
        results[label]["closed_loop_departure_from_ode"] = None if label in FEASIBLE else float(
            np.abs(res.arrays["pos"] - ode_pos).max())
    _open_loop(runs["slide"], results)
    (OUT / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    _figure(curves)
    for label in ("slide", "omni3", "diffdrive"):
        sc, res = runs[label]
        camera = "overhead" if label == "slide" else "chase"
        img = render_still(res.scene.xml, res.arrays, FRAME_T, width=480, height=270,
                           camera=camera, horizon=sc.horizon)
        iio.imwrite(OUT / f"frame_{label}.png", img)


def _open_loop(slide_run, results: dict) -> None:
    """Each plant from the paper's initial state for OPEN_LOOP_S against a tight solve of
    (4.1) (with the paper's r1, r2, or with none for the 'no r1 r2' rows), under three
    inputs: the slide robot's recorded closed-loop input (|u| up to 157 m/s^2), a feasible
    one (1 m/s^2 turning at 2 rad/s, every robot) and none."""
    slide_sc, slide = slide_run
    dt = slide_sc.physics.timestep
    K = int(round(OPEN_LOOP_S / dt))
    R = len(slide_sc.robots.initial_position)
    t = np.arange(K) * dt
    feasible = np.repeat(np.stack([np.sin(2 * t), np.cos(2 * t)], axis=1)[:, None], R, axis=1)
    inputs = {"recorded": slide.arrays["u_applied"][:K], "feasible": feasible,
              "zero": np.zeros((K, R, 2))}
    for label, path, over, plant in CASES:
        if label in FEASIBLE:
            continue
        sc = fptfc_mj.load_scenario(path, over + ["realism.collisions=null"])
        ref_over = ["nonlinearity.r1={}", "nonlinearity.r2={}"] if "no r1" in label else []
        ref_sc = fptfc_mj.load_scenario(S / "paper.yaml", ref_over)
        out = {}
        for name, u in inputs.items():
            r0, _ = reference_solution(ref_sc, u, dt)
            s0, _ = replay(sc, plant, u, 1)
            out[name] = float(np.abs(s0 - r0).max())
        results[label]["open_loop_departure_1s"] = out
        print(label, "open loop", out, flush=True)


def _figure(curves: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 3.2), dpi=100)
    for label, (t, e) in curves.items():
        ax.semilogy(t, np.maximum(e, 1e-4), lw=1.0, label=label)
    ax.axvline(2.0, color="0.5", lw=0.8, ls=":")
    ax.axvspan(5.0, 10.0, color="red", alpha=0.06, lw=0)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("worst follower |true error| (m)")
    ax.set_title("paper scenario, by plant (T_phi dotted, FDI window shaded)", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(OUT / "robots_error.png")
    plt.close(fig)


if __name__ == "__main__":
    main()
