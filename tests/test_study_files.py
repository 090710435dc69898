"""Study files (tune and sweep) on arbitrary YAML values: every value at every key either
reads into a study whose sizes and numbers are within the documented bounds, or is one
ScenarioError line naming a key path. Never another exception."""

from __future__ import annotations

import copy
import math

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fptfc_mj import paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.overrides import MAX_MAGNITUDE, is_number
from fptfc_mj.studies.sweep import spec as sweep_spec
from fptfc_mj.studies.tune import spec as tune_spec

PAPER = str(paths.SCENARIOS / "paper.yaml")

SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(-10, 10),
    st.integers(2**53, 2**200), st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3), st.text(max_size=12),
    st.sampled_from(["1e30", "1.0e+30", ".nan", "auto", "tpe", "cmaes", "observer.y2",
                     "overall.peak_control", "contacts.robots", "x" * 300]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=3),
    st.dictionaries(st.one_of(st.text(max_size=8), st.integers(-3, 3),
                              st.sampled_from(["range", "choice", "log", "integer", "max",
                                               "min", "uniform", "integers", "count", "seed",
                                               "keys"])),
                    inner, max_size=3)), max_leaves=6)

TUNE = {"name": "p", "base": PAPER, "set": ["horizon=0.01"],
        "space": {"observer.y2": {"range": [50.0, 3000.0], "log": True},
                  "controller.gamma": {"range": [2, 8], "integer": True},
                  "observer.start_at_sensed": {"choice": [False, True]}},
        "objective": {"minimize": "overall.peak_control"},
        "constraints": {"overall.peak_control": {"max": 200.0, "min": 0}},
        "trials": 4, "batch": 2, "seed": 0, "sampler": "auto", "penalty": 10.0}
TUNE_SPOTS = [(), ("name",), ("set",), ("space",), ("space", "observer.y2"),
              ("space", "observer.y2", "range"), ("space", "observer.y2", "range", 0),
              ("space", "observer.y2", "range", 1), ("space", "observer.y2", "log"),
              ("space", "controller.gamma", "integer"), ("space", "controller.gamma", "range"),
              ("space", "observer.start_at_sensed", "choice"), ("objective",),
              ("objective", "minimize"), ("constraints",),
              ("constraints", "overall.peak_control"),
              ("constraints", "overall.peak_control", "max"), ("trials",), ("batch",),
              ("seed",), ("sampler",), ("penalty",)]

SWEEP = {"name": "s", "base": PAPER, "set": ["horizon=0.01"],
         "grid": {"performance.T_phi": [1.0, 2.0]},
         "sample": {"count": 2, "seed": 0,
                    "keys": {"controller.gamma": {"uniform": [2.0, 8.0]},
                             "seed": {"integers": [0, 100]},
                             "attacks[0].robots": {"choice": [[4], [7]]}}},
         "batch": 4, "plot": ["overall.peak_control"]}
SWEEP_SPOTS = [(), ("name",), ("set",), ("grid",), ("grid", "performance.T_phi"),
               ("grid", "performance.T_phi", 0), ("sample",), ("sample", "count"),
               ("sample", "seed"), ("sample", "keys"), ("sample", "keys", "controller.gamma"),
               ("sample", "keys", "controller.gamma", "uniform"),
               ("sample", "keys", "controller.gamma", "uniform", 1),
               ("sample", "keys", "seed", "integers"),
               ("sample", "keys", "seed", "integers", 1),
               ("sample", "keys", "attacks[0].robots", "choice"), ("batch",), ("plot",)]


def _put(data, spot, value):
    """A copy of ``data`` with the value at ``spot`` (a key path) replaced; () replaces the
    whole file's data."""
    if not spot:
        return value
    out = copy.deepcopy(data)
    node = out
    for key in spot[:-1]:
        node = node[key]
    node[spot[-1]] = value
    return out


def _read(loader, tmp_path, data):
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    try:
        return loader(path), None
    except ScenarioError as exc:
        return None, exc


def test_the_unchanged_files_read(tmp_path):
    assert _read(tune_spec.load, tmp_path, TUNE)[1] is None
    assert _read(sweep_spec.load, tmp_path, SWEEP)[1] is None


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(spot=st.sampled_from(TUNE_SPOTS), value=VALUES)
def test_tune_files_on_any_value(tmp_path_factory, spot, value):
    tmp = tmp_path_factory.mktemp("tune")
    tune, err = _read(tune_spec.load, tmp, _put(TUNE, spot, value))
    if err is not None:
        assert "\n" not in str(err) and err.path is not None
        return
    assert 1 <= tune.trials <= tune_spec.MAX_TRIALS and 1 <= tune.batch <= tune_spec.MAX_BATCH
    assert 0 < tune.penalty <= tune_spec.MAX_PENALTY and math.isfinite(tune.penalty)
    assert tune.sampler in tune_spec.SAMPLERS and 0 <= tune.seed <= tune_spec.MAX_SEED
    for k in tune.space:
        if k.choices is None:
            assert is_number(k.low, limit=MAX_MAGNITUDE) and is_number(k.high,
                                                                       limit=MAX_MAGNITUDE)
            assert k.low < k.high and (not k.log or k.low > 0)
            k.distribution()                        # Optuna accepts it
        else:
            assert len(k.choices) >= 1
    for c in tune.constraints:
        assert all(b is None or is_number(b) for b in (c.low, c.high))
    tune.fingerprint()


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(spot=st.sampled_from(SWEEP_SPOTS), value=VALUES)
def test_sweep_files_on_any_value(tmp_path_factory, spot, value):
    tmp = tmp_path_factory.mktemp("sweep")
    sweep, err = _read(sweep_spec.load, tmp, _put(SWEEP, spot, value))
    if err is not None:
        assert "\n" not in str(err) and err.path is not None
        return
    assert 1 <= len(sweep.variants) <= sweep_spec.MAX_VARIANTS
    assert 1 <= sweep.batch <= 4096
    assert len({v.id for v in sweep.variants}) == len(sweep.variants)
    for v in sweep.variants:
        for x in _leaves(v.params):
            assert not isinstance(x, float) or math.isfinite(x)


def _leaves(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _leaves(v)
    elif isinstance(x, list):
        for v in x:
            yield from _leaves(v)
    else:
        yield x


@pytest.mark.parametrize("bounds, why", [
    ("[0, 1.0e+30]", "1e+30 is not one"),
    ("[0, 1000000000000000000000000000000]", "is not one"),     # an int past float's range
    ("[0, 1e30]", "'1e30' (text, not a number"),                 # YAML 1.1 reads it as text
    ("[0.5, 3]", "0.5 is not one"),                              # integers need whole bounds
    ("[0, .inf]", "inf is not one"),
    ("[3, 3]", "with low < high; got [3, 3]"),
])
def test_sample_integers_bounds_are_one_line_at_the_key(tmp_path, bounds, why):
    path = tmp_path / "s.yaml"
    path.write_text(f"name: s\nbase: {PAPER}\nsample:\n  count: 2\n  seed: 0\n  keys:\n"
                    f"    seed: {{integers: {bounds}}}\n")
    with pytest.raises(ScenarioError) as err:
        sweep_spec.load(path)
    assert err.value.path == "sample.keys.seed.integers" and why in err.value.message


@pytest.mark.parametrize("loader", [sweep_spec.load, tune_spec.load])
def test_a_base_that_is_a_link_loop_is_one_line_at_base(tmp_path, loader):
    # (path.parent / base).resolve() raised RuntimeError("Symlink loop ...") on Python 3.11:
    # a traceback and exit 1 instead of the one line of a base that cannot be read
    (tmp_path / "a.yaml").symlink_to(tmp_path / "b.yaml")
    (tmp_path / "b.yaml").symlink_to(tmp_path / "a.yaml")
    data = copy.deepcopy(SWEEP if loader is sweep_spec.load else TUNE)
    data["base"] = "a.yaml"
    _, err = _read(loader, tmp_path, data)
    assert err is not None and err.path == "base" and "a.yaml" in err.message, err
