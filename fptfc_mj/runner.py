"""Run a scenario end to end: step loop, then trajectory, model, metrics, video, figures,
REPORT.md and manifest, published atomically into the output folder."""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path

from fptfc_mj.output import files, log, manifest, metrics
from fptfc_mj.scenario import Scenario
from fptfc_mj.sim.loop import StepLoop


@dataclass
class RunOutcome:
    folder: Path
    complete: bool
    error: str | None
    metrics: dict
    video: dict | None


T_PHI_FACTORS = (0.5, 1.0, 1.5, 2.0)
"""Fig. 8's prescribed times, as multiples of the scenario's T_phi."""


def attack_free(sc: Scenario) -> Scenario:
    """The same scenario without its attacks (the reference of metrics.attack_effect)."""
    return dataclasses.replace(sc, attacks=())


def attack_reference(sc: Scenario, arrays: dict, scene=None) -> dict:
    """Run ``sc`` without its attacks and return metrics.attack_effect of ``arrays`` against
    it ({} when ``sc`` has no attack). ``scene``: the compiled scene of ``sc`` to reuse."""
    if not sc.attacks:
        return {}
    clean = StepLoop(attack_free(sc), scene).run()
    return metrics.attack_effect(arrays, clean.arrays, sc)


def t_phi_variants(sc: Scenario, arrays: dict | None = None, *, factors=T_PHI_FACTORS,
                   scene=None) -> list[tuple[float, dict, Scenario]]:
    """Short runs of ``sc`` differing only in T_phi (Fig. 8): T_phi x ``factors``, each over
    min(horizon, largest T_phi + 3 s), stepped together as one batch. ``arrays`` (a run of
    ``sc`` itself) stands in for the factor 1 run, cut to the same horizon. ``scene``: the
    compiled scene of ``sc`` to reuse."""
    T0 = sc.performance.T_phi
    values = [T0 * f for f in factors]
    dt = sc.physics.timestep * sc.physics.control_divisor
    horizon = min(sc.horizon, max(values) + 3.0)
    horizon = max(dt, round(horizon / dt) * dt)
    out: list = []
    todo = []
    for T in values:
        if arrays is not None and T == T0:
            n = int(round(horizon / dt))
            sub = {k: (v[:n] if getattr(v, "ndim", 0) and v.shape[0] == arrays["t"].size
                       else v) for k, v in arrays.items()}
            out.append((T, sub, sc))
            continue
        v = dataclasses.replace(sc, horizon=horizon, performance=dataclasses.replace(
            sc.performance, T_phi=T))
        todo.append(len(out))
        out.append((T, None, v))
    if todo:  # the variants share one scene: one batch on mujoco.batch
        runs = StepLoop([out[i][2] for i in todo], scene).run_all()
        for i, r in zip(todo, runs):
            out[i] = (out[i][0], r.arrays, out[i][2])
    return out


def run(sc: Scenario, out: Path, *, video: bool = True, figures: bool = True,
        report: bool = True, progress: bool = True, stop_flag=None, source: str | None = None,
        overrides: list[str] = ()) -> RunOutcome:
    """Simulate ``sc`` and write its outputs to ``out`` (see README, "Outputs").

    With ``report``, REPORT.md judges the paper's claims; when the scenario has attacks this
    takes one more run without them (the attack's effect is the difference). With
    ``figures``, Figures 1-16 go to ``out/figures/`` (Fig. 8 takes short T_phi variants).
    """
    loop = StepLoop(sc)
    bar = _bar(loop.K, progress, "simulate")
    done = [0]

    def tick(n: int) -> None:
        bar.update(n - done[0]) if bar else None
        done[0] = n

    result = loop.run(progress=tick if bar else None, stop_flag=stop_flag)
    if bar:
        bar.close()
    staging = files.staging_dir(out)
    try:
        log.save(staging / "trajectory.npz", result.arrays)
        files.write_text(staging / "model.xml", result.scene.xml)
        m = metrics.compute(result.arrays, sc, loop_seconds=result.loop_seconds,
                            complete=result.complete, error=result.error)
        if report and result.complete:
            m["overall"].update(attack_reference(sc, result.arrays, result.scene))
        stats = None
        if video:
            from fptfc_mj.output.video import write_video

            v = sc.video
            frames = int(result.arrays["t"].size * loop.dt * v.fps)
            vbar = _bar(frames, progress, "render")
            stats = write_video(staging / f"{sc.name}.mp4", result.scene.xml, result.arrays,
                                width=v.width, height=v.height, fps=v.fps, camera=v.camera,
                                trail=v.trail, horizon=sc.horizon,
                                progress=(lambda n: vbar.update(1)) if vbar else None)
            if vbar:
                vbar.close()
            m["timing"]["video"] = stats
        if figures:
            from fptfc_mj.output import figures as figs

            variants = (t_phi_variants(sc, result.arrays, scene=result.scene)
                        if result.complete else None)
            figs.draw_all(result.arrays, sc, staging / "figures", variants=variants)
        files.write_json(staging / "metrics.json", m)
        if report:
            from fptfc_mj.output import report as rep

            rep.write(staging / "REPORT.md", m,
                      title=f"Claims of the paper on '{sc.name}' ({sc.controller.kind})")
        files.write_json(staging / "manifest.json", manifest.build(
            sc, staging, source=source, overrides=list(overrides), complete=result.complete))
        folder = files.publish(staging, out, complete=result.complete)
    except BaseException:
        import shutil

        shutil.rmtree(staging, ignore_errors=True)
        raise
    return RunOutcome(folder, result.complete, result.error, m, stats)


def _bar(total: int, enabled: bool, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step" if desc == "simulate" else "frame",
                file=sys.stderr, dynamic_ncols=True, leave=False, disable=None)
