"""The public API's arguments (fptfc_mj.sim.arguments through Simulation, load_scenario and
the plug-in factories): every wrong value is refused with an error naming the argument,
before anything is stepped; nothing is coerced, reshaped or broadcast."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import fptfc_mj
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.schema import SEED_MAX
from fptfc_mj.sim import arguments

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

#: anything that is not an int (bools are not counted as ints)
NOT_INT = st.one_of(st.floats(allow_nan=True), st.text(max_size=4), st.booleans(),
                    st.none(), st.lists(st.integers(), max_size=2),
                    st.sampled_from([np.float64(2.0), "3", b"1", 2.5, 1j]))
NOT_BOOL = st.one_of(st.integers(), st.floats(), st.text(max_size=4), st.none(),
                     st.sampled_from(["no", "yes", "False", 0, 1, [True]]))


@pytest.fixture(scope="module")
def sc():
    return fptfc_mj.load_scenario("paper", ["horizon=0.05"])


@pytest.fixture(scope="module")
def sim(sc):
    return fptfc_mj.Simulation(sc, fused=False)


def _refused(call, name: str):
    with pytest.raises((TypeError, ValueError)) as err:
        call()
    assert name in str(err.value).split(":")[0] or str(err.value).startswith(name), err.value
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("name, high", [("batch", arguments.BATCH_MAX),
                                        ("threads", arguments.THREADS_MAX)])
@SETTINGS
@given(data=st.data())
def test_counts_are_bounded_ints(sc, name, high, data):
    bad = data.draw(st.one_of(NOT_INT, st.integers(max_value=0),
                              st.integers(min_value=high + 1)))
    _refused(lambda: fptfc_mj.Simulation(sc, **{name: bad}), name)


@SETTINGS
@given(bad=NOT_BOOL)
def test_fused_is_a_bool(sc, bad):
    _refused(lambda: fptfc_mj.Simulation(sc, fused=bad), "fused")


@pytest.mark.parametrize("source", ["scenarios/paper.yaml", "paper", b"paper", {"horizon": 1}])
def test_a_path_or_dict_in_place_of_a_scenario_says_to_load_it(source):
    from pathlib import Path

    for value in (source, Path(source) if isinstance(source, str) else source):
        with pytest.raises(TypeError, match="scenarios: .*load_scenario"):
            fptfc_mj.Simulation(value)


def test_a_sequence_holding_something_else_names_its_index(sc):
    with pytest.raises(TypeError, match=r"scenarios\[1\] must be a Scenario"):
        fptfc_mj.Simulation([sc, "paper"])


@SETTINGS
@given(bad=st.one_of(NOT_INT, st.integers(max_value=-1)))
def test_step_takes_a_count_and_steps_nothing_otherwise(sim, bad):
    k = sim.k
    _refused(lambda: sim.step(bad), "n")
    assert sim.k == k


@SETTINGS
@given(shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=1, max_side=8))
def test_commit_takes_exact_shapes_only(sim, shape):
    sim.reset()
    for name, right in (("mu", (sim.B, sim.N, 2)), ("omega", (sim.B, sim.R, 2))):
        if tuple(shape) == right:
            continue
        value = np.zeros(shape)
        _refused(lambda name=name, value=value: sim.commit(**{name: value}), name)
        assert sim.k == 0 and sim._pending is None     # nothing prepared nor stepped


def test_commit_refuses_what_is_not_numbers(sim):
    sim.reset()
    _refused(lambda: sim.commit(mu=[["a", "b"]]), "mu")
    _refused(lambda: sim.commit(omega=[[1.0, 2.0], [3.0]]), "omega")


@SETTINGS
@given(bad=st.one_of(NOT_INT.filter(lambda v: v is not None),
                     st.integers(min_value=SEED_MAX + 1), st.integers(max_value=-1)))
def test_reset_takes_a_seed_the_scenario_takes(sim, bad):
    _refused(lambda: sim.reset(seed=bad), "seed")


def test_reset_takes_the_schema_bounds(sim):
    sim.reset(seed=SEED_MAX)
    assert sim.sc.seed == SEED_MAX
    sim.reset(seed=0)


def test_a_scene_of_another_scenario_is_refused(sc):
    first = fptfc_mj.Simulation(sc, fused=False)
    other = fptfc_mj.load_scenario("paper", ["horizon=0.05", "physics.timestep=0.0005"])
    with pytest.raises(ValueError, match="^scene "):
        fptfc_mj.Simulation(other, scene=first.scene)
    swarm = fptfc_mj.load_scenario("swarm_100", ["horizon=0.05"])
    copied = dataclasses.replace(first.scene)          # a scene no Simulation built
    with pytest.raises(ValueError, match="^scene holds other robots"):
        fptfc_mj.Simulation(swarm, scene=copied)
    with pytest.raises(TypeError, match="^scene must be a scene"):
        fptfc_mj.Simulation(sc, scene="paper")
    fptfc_mj.Simulation(sc, scene=first.scene)        # its own scene is reused
    shorter = fptfc_mj.load_scenario("paper", ["horizon=0.02"])
    fptfc_mj.Simulation(shorter, scene=first.scene)   # by a shorter run of the same robots


@SETTINGS
@given(bad=st.one_of(st.text(min_size=1, max_size=12), st.binary(min_size=1, max_size=4),
                     st.lists(st.integers(), min_size=1, max_size=2), st.integers()))
def test_load_scenario_overrides_are_a_list_of_strings(bad):
    with pytest.raises(TypeError, match=r"^overrides"):
        fptfc_mj.load_scenario("paper", bad)


def test_one_override_string_is_not_read_character_by_character():
    with pytest.raises(TypeError, match=r"\['horizon=1'\]"):
        fptfc_mj.load_scenario("paper", overrides="horizon=1")
    assert fptfc_mj.load_scenario("paper", overrides=["horizon=1"]).horizon == 1.0


def test_a_controller_whose_command_has_the_wrong_shape_is_named(sc):
    from fptfc_mj.controllers import builtin

    def factory(scenario, followers):
        controller = builtin.BUILTIN["fptfc"](scenario, followers)
        right = controller.command
        controller.command = lambda ref, received=None: right(ref, received)[0, 0]
        return controller

    fptfc_mj.register_controller("returns_one_row", factory)
    bad = fptfc_mj.load_scenario("paper", ["horizon=0.05", "controller.kind=returns_one_row"])
    sim = fptfc_mj.Simulation(bad, fused=False)
    with pytest.raises(ValueError, match="'returns_one_row' returned a command of shape "
                       r"\(2,\), expected an array of shape \(1, 7, 2\)"):
        sim.step(1)


def _wrapped(name, **replace):
    """A registered fptfc controller with some of its methods replaced (each given the
    controller's own method as ``right``)."""
    from fptfc_mj.controllers import builtin

    def factory(scenario, followers):
        controller = builtin.BUILTIN["fptfc"](scenario, followers)
        for method, make in replace.items():
            setattr(controller, method, make(getattr(controller, method)))
        return controller

    fptfc_mj.register_controller(name, factory)
    return fptfc_mj.load_scenario("paper", ["horizon=0.05", f"controller.kind={name}"])


@pytest.mark.parametrize("dtype", [complex, object, bool])
def test_a_controller_whose_command_is_not_real_numbers_is_named(dtype):
    # a complex command lost its imaginary part with a warning; an object array was taken,
    # a boolean one too (True read as 1 m/s²; commit(mu=...) refuses booleans)
    bad = _wrapped(f"returns_{dtype.__name__}", command=lambda right: (
        lambda ref, received=None: right(ref, received).astype(dtype)))
    with pytest.raises(ValueError, match=rf"'returns_{dtype.__name__}' returned a command "
                                         rf"of dtype {np.dtype(dtype)}, expected real"):
        fptfc_mj.Simulation(bad, fused=False).step(1)


def test_a_controller_reporting_telemetry_the_log_lacks_is_named():
    # it was a bare KeyError: 'my_gain'
    bad = _wrapped("reports_my_gain", telemetry=lambda right: (
        lambda: {**right(), "my_gain": np.zeros(3)}))
    with pytest.raises(ValueError, match=r"'reports_my_gain' reported telemetry 'my_gain', "
                                         r"which the trajectory log has no array for"):
        fptfc_mj.Simulation(bad, fused=False).step(1)


def test_a_controller_cannot_write_into_the_runs_tables_through_its_reference():
    # a write into ref.leader changed the leaders' reference, the log and every later run
    seen = []

    def command(right):
        def writes(ref, received=None):
            for name in ("leader", "offset", "rho", "rho_dot"):
                try:
                    getattr(ref, name)[...] += 1.0
                except ValueError as e:
                    seen.append((name, str(e)))
            return right(ref, received)
        return writes

    sim = fptfc_mj.Simulation(_wrapped("writes_its_reference", command=command), fused=False)
    before = sim.leader_ref.copy(), sim.rho.copy(), sim.rho_dot.copy(), sim.offsets(0).copy()
    sim.step(2)
    assert seen == [(n, "output array is read-only") for n in ("leader", "offset", "rho",
                                                               "rho_dot")] * 2
    for was, now in zip(before, (sim.leader_ref, sim.rho, sim.rho_dot, sim.offsets(0))):
        np.testing.assert_array_equal(was, now)


@pytest.mark.parametrize("made", [None, object(), 3])
def test_factories_returning_a_wrong_object_name_the_plugin(sc, made):
    fptfc_mj.register_plant("makes_wrong", lambda *args, **kwargs: made)
    with pytest.raises(ScenarioError, match="--plant: the plant factory 'makes_wrong' "
                       "returned .*, which lacks scene"):
        fptfc_mj.Simulation(sc, plant="makes_wrong")
    fptfc_mj.register_controller("makes_wrong", lambda scenario, followers: made)
    bad = fptfc_mj.load_scenario("paper", ["horizon=0.05", "controller.kind=makes_wrong"])
    with pytest.raises(ScenarioError, match="controller.kind: the controller factory "
                       "'makes_wrong' returned"):
        fptfc_mj.Simulation(bad)
