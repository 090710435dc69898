"""What the benchmarks need of the stepping core, in one place: build a scene, run one
scenario or a batch of variants, and time each stage of the step.

Stage times of a staged run come from wrapping each pipeline stage's ``apply`` with a
counter for one extra run; the wrappers cost ~0.3 µs per call, so the run that gives the
loop's own cost is made without them. A compiled run (``Simulation.stepping`` "compiled")
calls no ``apply``: each stage's kernels are timed alone instead, a program of that stage
only run over the horizon's first steps (``kernels_us``), beside the staged twin's profile.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

import contextlib
import dataclasses
import time
from collections import defaultdict

import mujoco
import numpy as np

import fptfc_mj  # noqa: F401
from fptfc_mj import mjsetup
from fptfc_mj.sim.core import Simulation
from fptfc_mj.sim.model import build_scene

__all__ = ["build_scene", "physics_only", "run_arrays", "run_batched", "run_single"]

class _Timer:
    """Seconds spent in each wrapped method, by label."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, obj, name: str, label: str) -> None:
        fn = getattr(obj, name)
        seconds = self.seconds

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                seconds[label] += time.perf_counter() - start

        setattr(obj, name, timed)


def _profile(sim: Simulation) -> dict[str, float]:
    """µs per control step of each stage's ``apply``: a staged run with every stage timed."""
    timer = _Timer()
    for stage in sim.pipeline:
        timer.wrap(stage, "apply", stage.name)
    sim.run()
    return {k: 1e6 * v / sim.K for k, v in sorted(timer.seconds.items())}


def kernel_profile(sim: Simulation, steps: int = 2000) -> dict[str, float]:
    """µs per control step of each stage's kernels alone (a program of that stage only,
    chunk by chunk over steps 0 .. ``steps``-1 of a fresh reset, the first step of each
    stage untimed; the states they reach mean nothing), MuJoCo's profiling timers off as in
    the simulation's stepping."""
    from fptfc_mj.sim.compiled import compose
    from fptfc_mj.stage import CHUNK, first_without_kernel

    steps = min(steps, sim.K)
    times: dict[str, float] = defaultdict(float)
    for i in range(len(sim.pipeline)):
        sim.reset()
        for c0 in range(0, steps, CHUNK):
            c1 = min(c0 + CHUNK, steps)
            ctx = sim._driver.context(c0, c1)
            for stage in sim.pipeline:
                stage.ready(c0, c1)
            kernels, missing = first_without_kernel(sim.pipeline, ctx)
            stage = sim.pipeline[i]
            if missing is not None:
                return {}
            if stage.native or not kernels[i]:
                break
            only = [kernels[j] if j == i else [] for j in range(len(kernels))]
            program = compose(only, set())
            segment = program.bind(sim.bus, program.views(only))[0]
            with mjsetup.untimed():      # as the simulation steps
                if c0 == 0:
                    segment(0, 1)
                    c0 = 1
                start = time.perf_counter()
                segment(c0, c1)
                times[stage.name] += time.perf_counter() - start
    sim.reset()
    return {name: 1e6 * t / max(steps - 1, 1) for name, t in times.items()}


def run_single(sc, scene=None, *, profile: bool = False) -> dict:
    """One run of ``sc`` at batch 1: µs per control step of the loop (no video), its
    model.xml, the number of control and physics steps, and with ``profile`` µs per control
    step of each stage (a second, instrumented run). A short run first warms the compiled
    kernels (the cache load stays out of the figures, as the reset's compile does)."""
    short = dataclasses.replace(sc, horizon=10 * sc.physics.timestep
                                * sc.physics.control_divisor)
    warm = Simulation(short, scene=scene, compiled=True)
    warm.run()
    scene = warm.scene
    sim = Simulation(sc, scene=scene, compiled=True)
    result = sim.run()
    out = {"us_per_step": 1e6 * result.loop_seconds / sim.K, "xml": result.scene.xml,
           "steps": sim.K, "physics_steps": sim.K * sim.div, "complete": result.complete,
           "stepping": sim.stepping}
    if profile:
        out.update(_staged(sim.stepping, lambda: Simulation(sc, scene=scene, fused=False,
                                                                   compiled=True)))
        if sim.stepping == "compiled":
            out["kernels_us"] = kernel_profile(sim)
    return out


def _staged(stepping: str, make) -> dict:
    """A compiled run's staged twin, timed (its loop, then per stage: what the compiled
    driver saves and where the stages' apply spend), or a staged run's stage profile."""
    if stepping != "compiled":
        return {"stages_us": _profile(make())}
    sim = make()
    sim.run()
    return {"staged_us_per_step": 1e6 * sim.loop_seconds / sim.K, "stages_us": _profile(make())}


def run_batched(variants, scene, *, profile: bool = False, block="default") -> dict:
    """One batched run of ``variants``: seconds of the loop, and with ``profile`` µs per
    batch step of each stage (a second, instrumented run); warmed as :func:`run_single`.
    ``block``: the simulation's (variants a block where it steps a block at a time; None:
    every variant in every call); its own default otherwise."""
    short = [dataclasses.replace(v, horizon=10 * v.physics.timestep
                                 * v.physics.control_divisor) for v in variants]
    Simulation(short, scene=scene, compiled=True).run()
    sim = Simulation(variants, scene=scene, compiled=True)
    if block != "default":
        sim.block = block
    sim.run()
    out = {"seconds": sim.loop_seconds, "steps": sim.K, "stepping": sim.stepping,
           "blocked": sim.blocked, "block": sim.block}
    if profile:
        out.update(_staged(sim.stepping, lambda: Simulation(variants, scene=scene,
                                                            fused=False, compiled=True)))
        if sim.stepping == "compiled":
            out["kernels_us"] = kernel_profile(sim)
    return out


def run_arrays(sc) -> tuple[dict, str]:
    """(trajectory arrays, model.xml) of one run of ``sc``."""
    result = Simulation(sc, compiled=True).run()
    return result.arrays, result.scene.xml


def physics_only(xml: str, steps: int, *, timers: bool = False) -> float:
    """µs per mj_step of the model, ctrl held at a fixed random value, stepped in MuJoCo's
    own C loop (``nstep``): no Python call per step, the floor a compiled loop is held to (a
    Python loop of ``mj_step`` calls adds ~0.6 µs a step, 8 % of the paper's).

    MuJoCo's profiling timers are off, as the simulation steps (:func:`fptfc_mj.mjsetup.
    untimed`): the same physics work. ``timers``: with the clock the bindings install by
    default (12-13 % more for the paper's model), ``mj_step`` as a bare script calls it."""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.ctrl[:] = np.random.default_rng(0).uniform(-1, 1, model.nu)
    with contextlib.nullcontext() if timers else mjsetup.untimed():
        start = time.perf_counter()
        mujoco.mj_step(model, data, nstep=steps)
        return 1e6 * (time.perf_counter() - start) / steps
