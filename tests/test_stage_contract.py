"""The stage contract (fptfc_mj/stage.py): every stage's kernel does what its numpy apply
does, bit for bit, and every shipped scenario steps compiled.

Two simulations of a scenario step in lockstep, one stage at a time: before each stage both
buses get the same random values (so each stage is held to its apply on inputs no run
produces, not only on the ones the stages before it leave; the sensed positions hold from
the observers' reading to their command, as within a step), then one runs the stage's
``apply`` and the other its kernels alone (a program of that stage only, from
:mod:`fptfc_mj.sim.compiled`); after it the buses, the logs, the controllers' and the
leaders' states and the plant's MuJoCo state must be equal. A native stage (a batch's MuJoCo
step) runs its apply in both.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from fptfc_mj import paths
from fptfc_mj.method import _compile
from fptfc_mj.scenario import load
from fptfc_mj.sim import stages
from fptfc_mj.sim.compiled import compose
from fptfc_mj.sim.datas import Datas
from fptfc_mj.stage import GO, RERUN
from tests.conftest import compiled_simulation as Simulation
from tests.conftest import paper_with

pytestmark = pytest.mark.skipif(not _compile.enabled(), reason="the kernels are compiled")

ATTACKS = ("attacks=[{kind: sinusoid, robots: [4, 7], axes: [x, y], amplitude: 0.5, "
           "frequency: 2.0, start: 0.0, stop: 0.4}, {kind: bias, robots: [5], axes: [x], "
           "amplitude: 0.7, start: 0.0, stop: 0.5}]")

SHIPPED = [pytest.param(n, marks=pytest.mark.slow) if n == "swarm_1000" else n
           for n in sorted(p.stem for p in paths.SCENARIOS.glob("*.yaml"))]
"""(swarm_1000's scene takes ~40 s to build: its pipeline is swarm_100's, in the default
run)"""


def _state(sim) -> dict[str, np.ndarray]:
    """Everything a stage may change: the bus, the log, the controllers' and leaders'
    states, the plant's MuJoCo state."""
    out = {f"bus.{k}": v for k, v in sim.bus._asdict().items()}
    out.update({f"log.{k}": v for k, v in sim.log.arrays.items()})
    out["log.steps"] = np.asarray(sim.log.steps)
    for i, g in enumerate(sim.groups):     # the controllers' state (not their scratch)
        for _, name in stages.ESTIMATES:
            if hasattr(g.controller, name):
                out[f"controller{i}.{name}"] = getattr(g.controller, name)
    out["leaders.v_cmd"] = sim.leaders.v_cmd
    datas = getattr(sim.plant, "data", None)
    datas = datas if isinstance(datas, list) else [datas]
    store = getattr(sim.plant, "sim", None)
    if isinstance(store, Datas):     # a batch's: its (B, n) rows and each variant's MjData
        out.update({f"rows.{n}": v for n, v in store.rows._asdict().items()})
        datas = store.datas
    for j, d in enumerate(x for x in datas if x is not None):
        for field in ("qpos", "qvel", "act", "ctrl", "sensordata"):
            out[f"mj{j}.{field}"] = getattr(d, field)
    return out


def _same(a: dict, b: dict, where: str) -> None:
    assert a.keys() == b.keys(), where
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), \
            f"{where}: {key}"


def _randomise(sim, rng: np.random.Generator, draw: dict, frozen) -> None:
    for name, value in sim.bus._asdict().items():
        if name in ("alive", "block") or name in frozen:   # the driver's, not a stage's
            continue
        if name not in draw:
            draw[name] = (rng.integers(0, 8, value.shape).astype(value.dtype)
                          if value.dtype == np.uint8 else rng.normal(0, 0.5, value.shape))
        value[...] = draw[name]


def _lockstep(sc, steps: int, seed: int = 7) -> None:
    staged, compiled = Simulation(sc, fused=False), Simulation(sc)
    assert compiled.stepping == "compiled", compiled.stepping
    rng = np.random.default_rng(seed)
    for k in range(steps):
        ctx = compiled._driver.context(k, k + 1)
        for a, b in zip(staged.pipeline, compiled.pipeline):
            a.ready(k, k + 1)
            b.ready(k, k + 1)
        frozen = {"alive"}
        for a, b in zip(staged.pipeline, compiled.pipeline):
            draw: dict = {}
            _randomise(staged, rng, draw, frozen)
            _randomise(compiled, rng, draw, frozen)
            if a.name == "observe":   # an observer's reading holds until it commands
                frozen.add("w")
            where = f"step {k}, stage {a.name}"
            if b.native:
                a.apply(k, staged.bus)
                b.apply(k, compiled.bus)
            else:
                kernels = b.kernel_for(ctx)
                assert kernels is not None, f"{where}: {b.why}"
                only = [kernels if s is b else [] for s in compiled.pipeline]
                program = compose(only, set())
                if program.segments:
                    status, _, _ = program.call(0, k, k + 1, compiled.bus,
                                                program.views(only))
                    b.sync()
                else:
                    status = 0
                got = a.apply(k, staged.bus)
                assert status in (0, 2) and (got is None) == (status == 0) or status == 2, \
                    f"{where}: kernel status {status}, apply {got}"
            _same(_state(staged), _state(compiled), where)


@pytest.mark.parametrize("overrides", [
    ["horizon=0.05", ATTACKS, "controller.limit=2.0"],
    ["horizon=0.06", "physics.control_divisor=3", "observer.sees_attack=false", ATTACKS],
    ["horizon=0.05", "observer.start_at_sensed=true"],
], ids=["paper-attacked-limited", "divisor-blind-observer", "start-at-sensed"])
def test_each_stage_kernel_equals_its_apply_on_random_inputs(overrides):
    _lockstep(paper_with(*overrides), steps=4)


def test_each_stage_of_a_batch_equals_its_apply():
    variants = [paper_with("horizon=0.05", ATTACKS), paper_with("horizon=0.05",
                                                               "controller.limit=3.0")]
    _lockstep(variants, steps=3)


def test_a_sparse_graph_stage_equals_its_apply():
    sc = load(paths.SCENARIOS / "swarm_1000.yaml", [
        "swarm.followers=30", "horizon=0.01", "physics.control_divisor=1",
        "attacks=[{kind: sinusoid, robots: [12, 30], amplitude: 0.5, frequency: 2.0, "
        "start: 0.0, stop: 0.06}]"])
    _lockstep(sc, steps=2)


@pytest.mark.parametrize("overrides", [["horizon=0.01"], ["horizon=0.01", "controller.kind=adrc"]],
                         ids=["fptfc", "adrc"])
def test_the_compiled_check_stops_wherever_one_value_is_not_finite(overrides):
    """The check kernel's four partial sums against the stage's own test
    (``Check.nonfinite``): one value at a time in every array the check reads made NaN,
    infinite or too large to square, and both must stop; every value finite, neither."""
    sim = Simulation(paper_with(*overrides))
    check = next(s for s in sim.pipeline if s.name == "check")
    kernels = check.kernel_for(sim._driver.context(0, 1))
    only = [kernels if s is check else [] for s in sim.pipeline]
    program = compose(only, set())
    views = program.views(only)
    c = sim.groups[0].controller
    read = [getattr(sim.bus, n) for n in ("s0", "s1", "w", "u")]
    read += [getattr(c, a) for _, a in stages.ESTIMATES if hasattr(c, a)]
    rng = np.random.default_rng(3)
    for x in read:
        x[...] = rng.normal(0, 1e3, x.shape)

    def both():
        return program.call(0, 0, 1, sim.bus, views)[0], check.nonfinite(sim.bus)

    assert both() == (GO, None)
    poisoned = 0
    for x in read:
        flat = x.reshape(-1)
        assert np.shares_memory(flat, x)
        for i in range(flat.size):
            for bad in (np.nan, -np.inf, 1.0e155):
                keep, flat[i] = flat[i], bad
                status, named = both()
                flat[i] = keep
                assert status == RERUN and named is not None, (i, bad)
                poisoned += 1
    assert poisoned == 3 * sum(x.size for x in read) and poisoned > 3 * 4 * 18
    assert both() == (GO, None)


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_steps_compiled(name):
    sc = load(paths.SCENARIOS / f"{name}.yaml", ["horizon=0.05"])
    sim = Simulation(sc)
    assert sim.stepping == "compiled"


@pytest.mark.parametrize("how", ["file", "stdin"])
def test_the_stage_example_of_the_api_docs_runs_compiled(how, tmp_path):
    """docs/api.md's stage and kernel example, saved as a script and run, or piped on
    stdin (where numba has no file to cache its kernel by: it compiles uncached, saying so,
    instead of failing every Simulation as "the plant plug-in 'slide' failed", and leaving
    nothing in the cache): a stage added with its kernel keeps the run compiled."""
    import re
    import subprocess
    import sys

    text = (paths.ROOT / "docs" / "api.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S)
                 if "class ScaleInput" in b)
    script = tmp_path / "stage_example.py"
    script.write_text(block)
    if how == "stdin":   # and where its entry lies
        script.write_text(block + "\nfrom fptfc_mj.sim import compiled\n"
                          "print(compiled._entry(scale_input).__file__)\n")
    cmd = [sys.executable, str(script)] if how == "file" else [sys.executable, "-"]
    with open(script) as stdin:
        proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600,
                              stdin=stdin if how == "stdin" else subprocess.DEVNULL,
                              env=dict(os.environ, PYTHONPATH=str(paths.ROOT)))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout.split()
    if how == "stdin":
        assert "the kernel 'scale_input' cannot be cached (its source is <stdin>" in \
            proc.stderr
        # its entry is the process's own, gone with it: in the cache, each run left a file
        entry = Path(out.pop())
        assert entry.name.startswith("kernel_") and not entry.exists()
        assert entry.parent.name.startswith("fptfc-mj-entries-")
    assert out == ["compiled", "True"]


PLUGIN = '''
from typing import NamedTuple
import numpy as np
import fptfc_mj
from fptfc_mj.sim import stages

GAIN = {gain}


@fptfc_mj.kernel
def gain():
    return GAIN


@fptfc_mj.kernel
def _mark(k, bus, view):
    view.out[k] = gain() * k
    return 0


class Out(NamedTuple):
    out: np.ndarray


class Mark(stages.CoreStage):
    name, phase = "mark", "after"

    def __init__(self, sim):
        super().__init__(sim)
        self.view = Out(np.zeros(sim.K))

    def apply(self, k, bus):
        self.view.out[k] = GAIN * k

    def kernel(self, ctx):
        return fptfc_mj.Kernel(_mark, self.view)
'''

MAIN = '''
import fptfc_mj
from plugin_stage import Mark

sim = fptfc_mj.Simulation(fptfc_mj.load_scenario("paper", ["horizon=0.01"]), compiled=True)
mark = Mark(sim)
sim.pipeline.append(mark)
sim.run()
print(sim.stepping, mark.view.out[-1])
'''


def test_a_plugin_kernel_follows_an_edit_of_a_helper_beside_it(tmp_path):
    """A plug-in module's kernel (its compiled entry cached across processes) calls a
    helper of its file: an edit of that helper alone, not of the kernel, is seen by the
    next process; a process without the plug-in finds the cache whole."""
    import subprocess
    import sys

    (tmp_path / "main.py").write_text(MAIN)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(paths.ROOT), str(tmp_path)]))
    seen = []
    for value in (2.0, 3.0):
        (tmp_path / "plugin_stage.py").write_text(PLUGIN.format(gain=value))
        proc = subprocess.run([sys.executable, "main.py"], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        seen.append(proc.stdout.split())
    assert seen == [["compiled", "18.0"], ["compiled", "27.0"]]
    # the plug-in's view class lives in its own kernel's cache index: a process that cannot
    # import it loads every other build undamaged
    other = tmp_path / "elsewhere"
    other.mkdir()
    proc = subprocess.run(
        [sys.executable, "-c", "import fptfc_mj; s = fptfc_mj.Simulation(fptfc_mj."
         "load_scenario('paper', ['horizon=0.01']), compiled=True); s.run(); "
         "print(s.stepping)"], cwd=other, capture_output=True, text=True, timeout=600,
        env=dict(os.environ, PYTHONPATH=str(paths.ROOT)))
    assert proc.returncode == 0 and proc.stdout.split() == ["compiled"], proc.stderr
    assert "damaged" not in proc.stderr, proc.stderr
