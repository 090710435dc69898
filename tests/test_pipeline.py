"""The compiled driver (fptfc_mj/sim/compiled.py, composed from the stages' kernels)
against the staged driver (every stage's numpy apply): the same arrays, bit for bit, for a
single run (one compiled call per chunk, MuJoCo stepped through its C entry points), a batch
of differing variants (a native MuJoCo batch step between compiled segments), divergence and
MuJoCo warnings; and a stage without a kernel makes its run staged, named."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

import fptfc_mj
from fptfc_mj.method import _compile
from fptfc_mj.sim import plant as plant_lib
from fptfc_mj.sim import stages
from fptfc_mj.stage import CHUNK, GO, LONG_CHUNK, STOP, Kernel, chunk_for
from tests.conftest import compiled_simulation as Simulation
from tests.conftest import paper_with

pytestmark = pytest.mark.skipif(not _compile.enabled(), reason="the kernels are compiled")

# the paper's attack (two followers, both axes) and a second one, inside a short horizon
ATTACKS = ("attacks=[{kind: sinusoid, robots: [4, 7], axes: [x, y], amplitude: 0.5, "
           "frequency: 2.0, start: 0.1, stop: 0.4}, {kind: ramp, robots: [7, 9], axes: [y], "
           "amplitude: -3.0, start: 0.2, stop: 0.6}, {kind: bias, robots: [5], axes: [x], "
           "amplitude: 0.7, start: 0.3, stop: 0.5}]")


def _equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        nan = a[key].dtype.kind == "f"
        assert np.array_equal(a[key], b[key], equal_nan=nan), key


def _pair(variants, **kw):
    f, s = Simulation(variants, **kw), Simulation(variants, fused=False, **kw)
    assert f.stepping == "compiled" and s.stepping == "staged: fused=False"
    return f, s


def test_a_single_run_compiled_equals_the_stages():
    sc = paper_with("horizon=0.7", ATTACKS, "controller.limit=30.0",
                    "physics.control_divisor=2")
    f, s = _pair(sc)
    a, b = f.run(), s.run()
    assert a.complete and b.complete
    _equal(a.arrays, b.arrays)
    assert np.abs(a.arrays["attack"]).max() > 0.5      # the attacks acted
    # and the state left behind is the same: a step further by each driver
    for sim in (f, s):
        sim.reset()
        sim.step(333)
    _equal(f.arrays(), s.arrays())
    np.testing.assert_array_equal(f.controller.beta1, s.controller.beta1)


def test_without_the_c_entry_points_a_single_run_is_staged_and_named(monkeypatch):
    monkeypatch.setattr(plant_lib, "_C", None)
    sim = Simulation(paper_with("horizon=0.05"))
    assert sim.stepping == ("staged: plant.sense: MujocoPlant: libmujoco's C entry points are "
                            "not found next to the bindings")
    assert sim.run().complete


def test_step_n_and_prepare_commit_mix_with_compiled_runs():
    sc = paper_with("horizon=0.3", ATTACKS)
    f, s = _pair(sc)
    f.step(7)
    p = f.prepare()                 # the two-phase step stays staged
    f.commit(mu=p.mu * 0.5)
    f.step(120)
    s.step(7)
    p = s.prepare()
    s.commit(mu=p.mu * 0.5)
    s.step(120)
    assert f.k == s.k == 128
    _equal(f.arrays(), s.arrays())


def test_a_batch_of_variants_compiled_equals_the_stages():
    variants = [paper_with("horizon=0.5", ATTACKS, "performance.T_phi=0.3"),
                paper_with("horizon=0.5", "performance.T_phi=2.0", "controller.limit=20.0"),
                paper_with("horizon=0.5", ATTACKS, "observer.sees_attack=false",
                           "nonlinearity.r2.pos=-2.0")]
    f, s = _pair(variants)
    for a, b in zip(f.run(), s.run()):
        assert a.complete and b.complete
        _equal(a.arrays, b.arrays)


def test_a_diverging_variant_stops_alone_and_is_named_as_staged():
    bad = ("attacks=[{kind: bias, robots: [4], amplitude: 1.0e308, start: 0.05, "
           "stop: 0.2}]")
    variants = [paper_with("horizon=0.2"), paper_with("horizon=0.2", bad),
                paper_with("horizon=0.2")]
    f, s = _pair(variants)
    got, want = f.run(), s.run()
    assert not got[1].complete and got[1].error == want[1].error
    assert "follower_4" in got[1].error and got[0].complete and got[2].complete
    for a, b in zip(got, want):
        _equal(a.arrays, b.arrays)
    single_f, single_s = _pair(variants[1])
    a, b = single_f.run(), single_s.run()
    assert not a.complete and a.error == b.error
    _equal(a.arrays, b.arrays)


def test_a_mujoco_warning_ends_a_compiled_run_as_it_ends_a_staged_one():
    # a velocity command far beyond what the solver integrates: MuJoCo flags bad QACC/QVEL
    sc = paper_with("horizon=0.2", "attacks=[{kind: bias, robots: [6], amplitude: 1.0e150, "
                    "start: 0.05, stop: 0.2}]")
    f, s = _pair(sc)
    a, b = f.run(), s.run()
    assert not b.complete
    assert a.error == b.error
    _equal(a.arrays, b.arrays)


def test_a_mujoco_warning_in_a_batch_stops_that_variant_alone():
    """The batch's native step: the variant whose counters grew stops, named as staged;
    the others run on."""
    fine = paper_with("horizon=0.2")
    bad = paper_with("horizon=0.2", "attacks=[{kind: bias, robots: [6], amplitude: 1.0e150, "
                     "start: 0.05, stop: 0.2}]")
    f, s = _pair([fine, bad, fine])
    assert f.stepping == "compiled"
    got, want = f.run(), s.run()
    assert "MuJoCo warning" in want[1].error and got[1].error == want[1].error
    assert got[0].complete and got[2].complete
    for a, b in zip(got, want):
        _equal(a.arrays, b.arrays)


@pytest.mark.parametrize("override, why", [
    ("controller.kind=linear", "staged: observe: LinearController offers no kernel"),
])
def test_a_stage_without_a_kernel_names_itself_and_steps_staged(override, why):
    sim = Simulation(paper_with("horizon=0.05", override))
    assert sim.stepping.startswith(why)
    assert sim.run().complete


def test_a_replaced_apply_or_a_planted_stage_keeps_a_run_staged(monkeypatch):
    """A stage whose apply is replaced (on a subclass or the instance) has no kernel: its
    kernel would not mirror what runs. A stage added without a kernel makes the run staged,
    named, and it runs at every step."""
    sc = paper_with("horizon=0.05")

    class Probed(stages.Limit):
        def apply(self, k, bus):
            return super().apply(k, bus)

    sim = Simulation(sc)
    sim.pipeline[sim.pipeline.index(next(s for s in sim.pipeline if s.name == "limit"))] = \
        Probed(sim)
    assert sim.stepping == "staged: limit: Probed.apply replaces the apply its kernel mirrors"

    sim = Simulation(sc)
    seen = []
    original = sim.pipeline[-1].apply
    monkeypatch.setattr(sim.pipeline[-1], "apply", lambda k, bus: seen.append(k) or
                        original(k, bus))
    assert sim.stepping.startswith("staged: leaders.advance: ")

    class Planted(stages.CoreStage):
        name, phase = "planted", "after"

        def apply(self, k, bus):
            seen.append(-k)

    sim = Simulation(sc)
    sim.pipeline.append(Planted(sim))
    assert sim.stepping == "staged: planted: it offers no compiled kernel"
    seen.clear()
    assert sim.run().complete and seen == [-k for k in range(sim.K)]
    monkeypatch.setenv(_compile.ENV, "0")
    assert Simulation(sc).stepping == "staged: the compiled path is off"


class _Counts(NamedTuple):
    seen: np.ndarray
    scale: float
    rows: tuple


@fptfc_mj.kernel
def _count(k, bus, view):
    view.seen[k] = view.scale * k + view.rows[1][0] + bus.alive.shape[0] - 1
    return GO


@fptfc_mj.kernel
def _half(k, bus, view):
    return 0.5


@fptfc_mj.kernel
def _raise_at_3(k, bus, view):
    if k == 3:
        raise ValueError("planted kernel: step 3")
    return GO


class _Planted(stages.CoreStage):
    name, phase = "planted", "after"

    def __init__(self, sim, fn):
        super().__init__(sim)
        self.fn = fn
        self.view = _Counts(np.full(sim.K, -1.0), 2.5, (np.zeros(1), np.array([0.25])))

    def apply(self, k, bus):
        self.view.seen[k] = self.view.scale * k + 0.25

    def kernel(self, ctx):
        return Kernel(self.fn, self.view)


def test_a_planted_stage_with_a_kernel_runs_compiled_through_its_address():
    """A stage added with a kernel (a view of arrays, a float and a nested tuple) runs
    compiled, its kernel called at every step through its by-reference entry; a kernel that
    returns a float is refused by name, and one that raises stops the run with its
    exception, marked with the stage's name."""
    sc = paper_with("horizon=0.05")
    sim = Simulation(sc)
    planted = _Planted(sim, _count)
    sim.pipeline.append(planted)
    assert sim.stepping == "compiled"
    assert sim.run().complete
    assert np.array_equal(planted.view.seen, 2.5 * np.arange(sim.K) + 0.25)

    sim = Simulation(sc)
    sim.pipeline.append(_Planted(sim, _half))
    with pytest.raises(TypeError, match=r"kernel tests\.test_pipeline\._half returns "
                                        r"float64: a kernel returns an int"):
        sim.run()

    sim = Simulation(sc)
    planted = _Planted(sim, _raise_at_3)
    sim.pipeline.append(planted)
    with pytest.raises(ValueError, match="planted kernel: step 3") as got:
        sim.run()
    # numba says not which kernel raised: the run's error names the user's stages
    assert got.value.raised_in == "stage 'planted' (kernel tests.test_pipeline._raise_at_3) raised"
    assert got.value.raised_in in got.value.__notes__


def _divide(k, bus, view):
    view.seen[k] = view.scale / (view.scale * 0.0)
    return GO


def test_a_kernel_keeps_its_own_compile_options_inlined_in_its_entry():
    """The entry inlines its kernel (a call would copy the whole bus and view onto the
    stack at every step); the kernel's own options still hold there: with numpy's error
    model a division by zero is inf, where the default model raises ZeroDivisionError."""
    numba = _compile._load()
    for options, raised in (({"error_model": "numpy"}, None), ({}, ZeroDivisionError)):
        sim = Simulation(paper_with("horizon=0.01"))
        planted = _Planted(sim, numba.njit(**options)(_divide))
        sim.pipeline.append(planted)
        assert sim.stepping == "compiled"
        if raised is None:
            assert sim.run().complete
            assert np.isposinf(planted.view.seen).all()
        else:
            with pytest.raises(raised):
                sim.run()


class _At(NamedTuple):
    at: int
    status: int


@fptfc_mj.kernel
def _status_at(k, bus, view):
    if k == view.at:
        return view.status
    return GO


class _Stopper(stages.CoreStage):
    """STOP (or another status) at step ``at``, from its apply and its kernel alike."""

    name, phase = "stopper", "commit"

    def __init__(self, sim, at, status=STOP):
        super().__init__(sim)
        self.view = _At(at, status)

    def apply(self, k, bus):
        return STOP if k == self.view.at else None

    def kernel(self, ctx):
        return Kernel(_status_at, self.view)


def _insert(sim, stage, before="plant.actuate"):
    sim.pipeline.insert([s.name for s in sim.pipeline].index(before), stage)
    return stage


@pytest.mark.parametrize("batch", [1, 2])
def test_a_stage_that_returns_stop_ends_the_run_after_that_step_on_both_drivers(batch):
    """STOP at step 20 from a stage inside the step: the step completes and the run ends
    there, every variant named as stopped by the stage, the two drivers bit for bit (a
    single run's one compiled segment, and a batch's segments around the native physics)."""
    sc = paper_with("horizon=0.1")
    runs = []
    for fused in (True, False):
        sim = Simulation(sc, batch=batch, fused=fused)
        _insert(sim, _Stopper(sim, 20))
        assert sim.stepping == ("compiled" if fused else "staged: fused=False")
        sim.run()
        assert sim.k == 21 and not sim.alive.any()
        assert sim.errors == ["stage 'stopper' stopped the run after t = 0.0200 s"] * batch
        runs.append(sim.arrays())
    _equal(*runs)
    assert np.isfinite(runs[0]["pos"]).all()       # step 20 was logged and stepped


def test_a_kernel_status_no_driver_knows_is_refused_by_its_stage():
    sim = Simulation(paper_with("horizon=0.1"))
    _insert(sim, _Stopper(sim, 7, status=7))
    with pytest.raises(ValueError, match=r"^stage 'stopper': its kernel returned 7 at step 7; "
                                         r"a kernel returns GO \(0\), RERUN \(1\) or STOP"):
        sim.run()
    assert not sim.alive.any() and "returned 7" in sim.errors[0]


@fptfc_mj.kernel
def _two_arguments(k, bus):
    return GO


@fptfc_mj.kernel
def _unknown_field(k, bus, view):
    return view.nothing


def _plain(k, bus, view):
    return GO


@pytest.mark.parametrize("fn, said", [
    (_two_arguments, r"_two_arguments does not compile as fn\(k, bus, view\) -> int on its "
                     r"stage's view: \"TypeError: too many positional arguments\""),
    (_unknown_field, r"_unknown_field does not compile .*: Unknown attribute 'nothing'"),
    (_plain, r"_plain is a plain function: a kernel is compiled, decorated with "
             r"@fptfc_mj.kernel"),
    (42, r"^stage 'stopper': kernel\(\) returned Kernel\(fn=42"),
])
def test_a_malformed_kernel_is_refused_in_one_line_naming_it(fn, said):
    sim = Simulation(paper_with("horizon=0.05"))
    stage = _insert(sim, _Stopper(sim, 3))
    stage.kernel = lambda ctx: Kernel(fn, stage.view)
    with pytest.raises(TypeError, match=said) as got:
        sim.run()
    assert "\n" not in str(got.value)


@pytest.mark.parametrize("view, said", [
    ({"at": 3, "status": STOP}, "is a dict, not a NamedTuple"),
    ((3, STOP), "is a tuple, not a NamedTuple"),
    (_Counts(np.zeros(3), 1.0, ([0.0, 1.0], np.zeros(1))), "holds view.rows[0], a list"),
    (_Counts(np.zeros(3, object), 1.0, ()), "holds view.seen, an array of object"),
])
def test_a_view_numba_cannot_take_by_reference_is_refused_naming_the_stage(view, said):
    """A list in a view was packed wrongly (the kernel's first write raised IndexError:
    setitem out of range), an object array failed with a bare AssertionError and a dict
    with numba's 'Cannot determine Numba type', none naming the stage."""
    sim = Simulation(paper_with("horizon=0.05"))
    stage = _insert(sim, _Stopper(sim, 3))
    stage.kernel = lambda ctx: Kernel(_status_at, view)
    with pytest.raises(TypeError) as got:
        sim.run()
    assert str(got.value) == (
        f"stage 'stopper': the view of its kernel '_status_at' {said}; a view is a NamedTuple "
        "of arrays, numbers and tuples of them (no list, dict, set or object array)")


def test_stages_a_user_added_or_removed_stay_so_across_reset():
    """reset() (and run() after steps) rebuilds the pipeline's own stages; a stage the user
    inserted stays in its place (the same object), one they removed stays out."""
    sim = Simulation(paper_with("horizon=0.05"))
    stopper = _insert(sim, _Stopper(sim, 30))
    sim.pipeline.remove(next(s for s in sim.pipeline if s.name == "leaders.advance"))
    names = [s.name for s in sim.pipeline]
    old = list(sim.pipeline)
    sim.step(5)
    sim.reset()
    assert [s.name for s in sim.pipeline] == names
    assert sim.pipeline[names.index("stopper")] is stopper
    assert all(new is not was for new, was in zip(sim.pipeline, old) if was is not stopper)
    sim.run()
    assert sim.k == 31 and "stopper" in sim.errors[0]


def test_a_compiled_run_is_chunked_as_its_tables():
    """The driver runs chunk-aligned calls: a run's first step alone, then to each
    multiple of its chunk (the paper's nine robots: LONG_CHUNK; 100 robot-steps of physics
    a control step and more: the largest divisor of CHUNK whose call moves at most
    CALL_WORK robot-steps)."""
    chunk = LONG_CHUNK
    sim = Simulation(paper_with(f"horizon={(2 * chunk + 7) * 0.001:.3f}"))
    assert sim.chunk == chunk and chunk % CHUNK == 0
    calls = []
    advance = sim._driver.advance
    sim._driver.advance = lambda k0, k1: calls.append((k0, k1)) or advance(k0, k1)
    assert sim.run().complete
    assert calls == [(0, 1), (1, chunk), (chunk, 2 * chunk), (2 * chunk, 2 * chunk + 7)]
    # by hand: 256 x 9 = 2304 robot-steps a control step, 500 of them 1.15e6 > 2^20, 250
    # of them 5.8e5; 256 x 101 = 25 856: 40 steps at most, so 25; 1001 x 2 x 500 = 1.001e6
    assert [chunk_for(1, 9, 1), chunk_for(1, 9, 10), chunk_for(1, 101, 1),
            chunk_for(256, 9, 1), chunk_for(256, 101, 1), chunk_for(1, 1001, 2),
            chunk_for(4096, 1001, 2)] == [chunk, chunk, CHUNK, 250, 25, CHUNK, 1]


def test_a_batchs_outputs_do_not_depend_on_its_chunks():
    """paper_realistic's tables (sensor noise, packet loss, delay) across three of their
    500-step blocks, two variants: compiled calls of 2000, 125 and 7 steps (7 divides no
    block) give the same arrays, bit for bit."""
    from fptfc_mj import paths
    from fptfc_mj.scenario import load

    variants = [load(paths.SCENARIOS / "paper_realistic.yaml", ["horizon=1.2", f"seed={s}"])
                for s in (0, 1)]
    got = []
    for chunk in (2000, 125, 7):
        sim = Simulation(variants, compiled=True)
        assert sim.stepping == "compiled"
        sim.chunk = chunk
        calls = []
        advance = sim._driver.advance
        sim._driver.advance = (lambda k0, k1, calls=calls, advance=advance:
                               calls.append((k0, k1)) or advance(k0, k1))
        assert all(r.complete for r in sim.run())
        assert max(k1 - k0 for k0, k1 in calls) == min(chunk, sim.K - 1)
        got.append(sim.arrays())
    for other in got[1:]:
        assert other.keys() == got[0].keys()
        for key in got[0]:
            a, b = np.asarray(other[key]), np.asarray(got[0][key])
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), key


def test_a_sparse_swarm_compiled_equals_the_stages():
    """graph.edges: F^{-1} is the compiled LU solve inside the controller's kernel."""
    from fptfc_mj import paths
    from fptfc_mj.scenario import load

    sc = load(paths.SCENARIOS / "swarm_1000.yaml",
              ["swarm.followers=40", "horizon=0.08", "physics.control_divisor=1",
               "attacks=[{kind: sinusoid, robots: [12, 30], amplitude: 0.5, frequency: 2.0, "
               "start: 0.02, stop: 0.06}]"])
    f, s = _pair(sc)
    a, b = f.run(), s.run()
    assert a.complete and b.complete
    _equal(a.arrays, b.arrays)
