"""The compiled path against the numpy path: each scalar-form equation's twin on numbers, and
whole runs of 1000 steps of every controller with every attack kind, equal to 1e-10."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from fptfc_mj import controllers
from fptfc_mj.method import (
    _compile,
    consensus,
    control,
    dynamics,
    eso,
    observer,
    rbf,
    sliding_mode,
)
from tests.conftest import paper_with
from tests.test_reference import run_arrays

needs_numba = pytest.mark.skipif(_compile.numba is None, reason="numba is not installed")

#: every attack kind at once, on different followers, targets and windows within 1 s
ATTACKS = (
    "attacks=["
    "{kind: sinusoid, robots: [4], amplitude: 0.5, frequency: 20.0, start: 0.1, stop: 0.6},"
    "{kind: ramp, robots: [6], axes: [y], amplitude: 2.0, start: 0.3, stop: 0.5},"
    "{kind: bernoulli, robots: [8], amplitude: 0.4, period: 0.05, start: 0.2, stop: 0.8},"
    "{kind: replay, robots: [9], record_start: 0.05, record_stop: 0.15, start: 0.4,"
    " stop: 0.5},"
    "{kind: bias, target: sensor, robots: [5], amplitude: 0.05, start: 0.2, stop: 0.5},"
    "{kind: noise, target: sensor, robots: [7], amplitude: 0.01, start: 0.1, stop: 0.9},"
    "{kind: delay, target: broadcast, robots: [5], delay: 0.02, start: 0.3, stop: 0.7},"
    "{kind: drop, target: broadcast, robots: [6], probability: 0.3, start: 0.5, stop: 0.9},"
    "{kind: sinusoid, target: broadcast, state: velocity, robots: [3], amplitude: 0.1,"
    " frequency: 5.0, start: 0.6, stop: 1.0}]")

SCALAR = [control.received_error, control.sliding_surface, control.transform,
          control.transform_gain, control.envelope_rate, control.feedback,
          control.equivalent_rest, control.prescribed_reaching, control.damping_term,
          control.nn_cancellation, observer.observer_rhs, observer.weight_rate, rbf.feature,
          consensus.linear_input, sliding_mode.sig_power, sliding_mode.reaching_law,
          eso.eso_rhs, eso.disturbance_rejection, dynamics.terms]


@needs_numba
@pytest.mark.parametrize("fn", SCALAR, ids=lambda f: f.__name__)
def test_each_compiled_twin_equals_its_equation(fn):
    rng = np.random.default_rng(1)
    arity = len(inspect.signature(fn).parameters)
    for _ in range(5):
        args = tuple(float(x) for x in rng.uniform(0.1, 0.9, arity))
        np.testing.assert_allclose(fn.jit(*args), fn(*args), rtol=1e-14, atol=0)



@needs_numba
def test_the_feature_twin_skips_only_exact_zeros():
    """rbf.decay's twin returns 0.0 without calling exp beyond EXP_ZERO: bit for bit what
    the compiled exp itself gives, across the cut and far beyond it (numpy's vector exp
    differs from the scalar one by an ulp at most)."""
    q = np.concatenate([np.linspace(0.0, 800.0, 4001), rbf.EXP_ZERO + np.array([-1e-9, 0.0,
                        1e-9]), np.geomspace(800.0, 1e12, 50)])
    plain = _compile.numba.njit(lambda n, d: np.exp(-(n / d)))
    expected = np.array([plain(float(v), 1.0) for v in q])
    assert expected[q > rbf.EXP_ZERO].max() == 0.0 and expected[q < 740].min() > 0.0
    np.testing.assert_array_equal([rbf.decay.jit(float(v), 1.0) for v in q], expected)
    np.testing.assert_allclose(expected, rbf.decay(q, 1.0), rtol=1e-15, atol=0)
    # the division skipped too: numerators within a few ulps of CUT * den on either side,
    # for denominators of every scale (the paper's 2 c^2 = 8e-4 among them), and the ones
    # where the shortcut is off (subnormal, infinite, NaN; a zero width is refused)
    for den in (8e-4, 1.0, 3.7e5, 1e-290, 1e290, 1e-310, np.inf):
        cut = rbf.CUT * den if np.isfinite(rbf.CUT * den) else 1e300
        nums = [cut, rbf.EXP_ZERO * den, 0.5 * den, 0.0, np.inf, np.nan]
        nums += [cut * (1.0 + s * 2.0**-52) for s in range(-8, 9)]
        nums += [rbf.EXP_ZERO * den * (1.0 + s * 2.0**-52) for s in range(-8, 9)]
        for n in nums:
            got, want = rbf.decay.jit(float(n), float(den)), plain(float(n), float(den))
            assert got == want or (np.isnan(got) and np.isnan(want)), (n, den, got, want)
    s0 = np.array([0.0, 0.01, 0.05, 0.5, 3.0, -8.0, 24.0])
    for c in (0.0, 8.0, -24.0):
        got = [rbf.feature.jit(float(a), float(a) * 0.5, c, 0.02) for a in s0]
        np.testing.assert_allclose(got, rbf.feature(s0, s0 * 0.5, c, 0.02), rtol=1e-15,
                                   atol=0)

@needs_numba
def test_numba_is_imported_on_first_use_only(tmp_path):
    """Importing every equation, controller, the plant, the core, its stages and the
    compiled driver loads no numba; the first call of a twin does, and then every stand-in
    among the package's modules is numba's dispatcher (the kernels compile against those)."""
    import json
    import os
    import subprocess
    import sys

    from fptfc_mj import paths

    code = """if True:
        import json, sys
        import fptfc_mj.sim.core, fptfc_mj.sim.compiled, fptfc_mj.controllers.baselines
        from fptfc_mj.method import _compile, control, rbf
        before = "numba" in sys.modules
        value = control.sliding_surface.jit(0.25, 0.5, 5.0)
        pending = [f"{name}.{key}" for name, mod in list(sys.modules.items())
                   if name.startswith("fptfc_mj") for key, v in vars(mod).items()
                   if isinstance(v, _compile.Pending)
                   or isinstance(getattr(v, "jit", None), _compile.Pending)]
        kinds = {type(fptfc_mj.sim.plant._physics_stage).__name__,
                 type(rbf.decay.jit).__name__, type(fptfc_mj.sim.stages._check).__name__,
                 type(_compile.twins.transform).__name__}
        print(json.dumps([before, "numba" in sys.modules, value, pending, sorted(kinds)]))
    """
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT))
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    before, after, value, pending, kinds = json.loads(proc.stdout.splitlines()[-1])
    assert before is False and after is True
    assert value == control.sliding_surface(0.25, 0.5, 5.0)
    assert pending == [] and kinds == ["CPUDispatcher"]


def test_the_auto_policy_reads_the_scenario_alone(monkeypatch):
    """compiled="auto": a run of fewer than AUTO_COMPILED_STEPS physics steps takes the
    numpy path (plant, controller and leaders alike), whatever the batch; FPTFC_MJ_JIT=1
    makes it the compiled path, FPTFC_MJ_JIT=0 makes every choice the numpy path."""
    from fptfc_mj.sim import core

    monkeypatch.delenv(_compile.ENV, raising=False)
    n = core.AUTO_COMPILED_STEPS
    short = paper_with(f"horizon={(n - 1) * 0.001:.3f}")
    long = paper_with(f"horizon={n * 0.001:.3f}")
    compiled, why = core.compiled_path(short, "auto")
    assert not compiled and why.startswith(f"a short run ({n - 1} physics steps < {n}")
    assert core.compiled_path(long, "auto") == (_compile.enabled(), None if
                                                _compile.enabled() else
                                                "the compiled path is off")
    assert core.compiled_path(long, False) == (False, "compiled=False")
    for batch in (1, 3):
        sim = core.Simulation(short, batch=batch, compiled="auto")
        assert sim.stepping == "staged: " + why
        assert not (sim.compiled or sim.plant.compiled or sim.controller.compiled
                    or sim.leaders.compiled)
    with pytest.raises(ValueError, match="compiled must be"):
        core.compiled_path(long, "yes")
    if _compile.enabled():
        monkeypatch.setenv(_compile.ENV, "1")
        assert core.compiled_path(short, "auto") == (True, None)
    monkeypatch.setenv(_compile.ENV, "0")
    assert core.compiled_path(long, True) == (False, "the compiled path is off")


def test_a_short_auto_run_is_the_numpy_run(monkeypatch):
    """The numpy path that "auto" takes is the one compiled=False (and FPTFC_MJ_JIT=0)
    take: the same arrays, bit for bit."""
    from fptfc_mj.sim.core import Simulation

    monkeypatch.delenv(_compile.ENV, raising=False)
    sc = paper_with("horizon=0.3", ATTACKS)
    auto = Simulation(sc, compiled="auto").run().arrays
    plain = Simulation(sc, compiled=False).run().arrays
    assert auto.keys() == plain.keys()
    for key in auto:
        assert np.array_equal(auto[key], plain[key],
                              equal_nan=auto[key].dtype.kind == "f"), key


def test_without_numba_the_twins_are_absent(monkeypatch):
    monkeypatch.setattr(_compile, "numba", None)
    assert not _compile.enabled()
    assert _compile.scalar(lambda x: x).jit is None
    assert _compile.kernel(lambda x: x) is None


def _has_compiled_path(kind: str) -> bool:
    sc = paper_with(f"controller.kind={kind}")
    return hasattr(controllers.make(sc, 7), "compiled")



def _assert_equal_runs(fast: dict, plain: dict) -> None:
    """Every logged array of the two runs equal: floats to 1e-10, the rest exactly."""
    for key, value in plain.items():
        value = np.asarray(value)
        if value.dtype.kind == "f":
            np.testing.assert_allclose(fast[key], value, rtol=0, atol=1e-10, equal_nan=True,
                                       err_msg=key)
        else:
            np.testing.assert_array_equal(fast[key], value, err_msg=key)


@needs_numba
@pytest.mark.parametrize("kind", controllers.KINDS)
def test_compiled_run_equals_numpy_run(kind, monkeypatch):
    if not _has_compiled_path(kind):
        pytest.skip(f"controller {kind!r} has no compiled path yet")
    sc = paper_with("horizon=1.0", f"controller.kind={kind}", ATTACKS)
    monkeypatch.setenv(_compile.ENV, "0")
    plain = run_arrays(sc)
    monkeypatch.setenv(_compile.ENV, "1")
    fast = run_arrays(sc)
    assert plain["t"].size == 1000
    assert np.any(plain["attack_active"] & 1) and np.any(plain["attack_active"] & 2)
    assert np.any(plain["attack_active"] & 4)
    _assert_equal_runs(fast, plain)


@needs_numba
@pytest.mark.parametrize("realistic", [False, True], ids=["paper", "realistic"])
def test_plant_kernel_writes_the_inputs_the_numpy_plant_writes(realistic, monkeypatch):
    """Per-variant nonlinearities (two variants with different r1, r2), the friction
    feed-forward of paper_realistic: the ctrl vector after actuate, both paths."""
    from fptfc_mj.scenario import load
    from fptfc_mj.sim import plant as plant_mod
    from fptfc_mj.sim.model import build_scene

    base = ("paper_realistic" if realistic else "paper") + ".yaml"
    from fptfc_mj import paths

    variants = [load(paths.SCENARIOS / base),
                load(paths.SCENARIOS / base, ["nonlinearity.r1={vel: 0.5, sin_vel: -0.2}"])]
    scene = build_scene(variants[0])
    rng = np.random.default_rng(3)
    ctrl = {}
    for flag in ("0", "1"):
        monkeypatch.setenv(_compile.ENV, flag)
        p = plant_mod.MujocoPlant(variants, scene)
        p.reset()
        assert p.compiled == (flag == "1")
        u = rng.uniform(-1, 1, (2, len(scene.names), 2))
        rng = np.random.default_rng(3)
        p.actuate(u)
        p.step(2)
        p.actuate(u)
        ctrl[flag] = np.array(p._ctrl)
    np.testing.assert_allclose(ctrl["1"], ctrl["0"], rtol=0, atol=1e-12)


@needs_numba
def test_compiled_swarm_run_equals_numpy_run(monkeypatch):
    """A knn swarm with the global F^{-1} (the sparse LU: the compiled solve against
    SuperLU's), with and without received states (a broadcast attack), 300 steps."""
    from fptfc_mj import paths
    from fptfc_mj.scenario import load

    sc = load(paths.SCENARIOS / "swarm_100.yaml", [
        "swarm.followers=40", "swarm.topology=knn", "swarm.k=3", "horizon=0.3",
        "attacks=[{kind: sinusoid, robots: [5], amplitude: 0.5, frequency: 5.0, start: 0.05,"
        " stop: 0.25}, {kind: delay, target: broadcast, robots: [9, 20], delay: 0.01,"
        " start: 0.1, stop: 0.2}]"])
    monkeypatch.setenv(_compile.ENV, "0")
    plain = run_arrays(sc)
    monkeypatch.setenv(_compile.ENV, "1")
    fast = run_arrays(sc)
    assert plain["t"].size == 300 and np.any(plain["attack_active"] & 4)
    _assert_equal_runs(fast, plain)
