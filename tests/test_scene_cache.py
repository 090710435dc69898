"""The composed-scene cache (fptfc_mj.sim.model.cached_scene): a kept scene is the composed
one, string for string; a damaged or unwritable cache is composed around; the key moves
with what the composition reads."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fptfc_mj import paths
from fptfc_mj.scenario import load
from fptfc_mj.sim import model


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv(model.SCENE_CACHE_ENV, raising=False)
    return tmp_path / "cache" / "fptfc-mj" / "scenes"


def _composed(sc, monkeypatch):
    monkeypatch.setenv(model.SCENE_CACHE_ENV, "0")
    try:
        return model.build_scene(sc)
    finally:
        monkeypatch.delenv(model.SCENE_CACHE_ENV)


@pytest.mark.parametrize("name", ["paper.yaml", "paper_realistic.yaml"])
def test_a_kept_scene_is_the_composed_one(name, cache, monkeypatch):
    sc = load(paths.SCENARIOS / name)
    fresh = _composed(sc, monkeypatch)
    assert not cache.exists()
    first, kept = model.build_scene(sc), model.build_scene(sc)
    assert len(list(cache.glob("*.json"))) == 1
    for scene in (first, kept):
        assert scene.xml == fresh.xml and scene.names == fresh.names
        np.testing.assert_array_equal(scene.roles, fresh.roles)
        assert scene.model.nq == fresh.model.nq and scene.model.nu == fresh.model.nu
        np.testing.assert_array_equal(scene.model.key_qpos, fresh.model.key_qpos)


def test_the_key_follows_what_the_composition_reads(cache):
    sc = load(paths.SCENARIOS / "paper.yaml")
    model.build_scene(sc)
    model.build_scene(dataclasses.replace(sc, robots=dataclasses.replace(sc.robots,
                                                                          radius=0.12)))
    model.build_scene(dataclasses.replace(sc, seed=7))   # not read by the composer
    assert len(list(cache.glob("*.json"))) == 2


def test_a_damaged_kept_scene_is_composed_again(cache, monkeypatch):
    sc = load(paths.SCENARIOS / "paper.yaml")
    model.build_scene(sc)
    (kept,) = cache.glob("*.json")
    for damage in ('{"xml": "<mujoco><broken', "not json", json.dumps({"names": []})):
        kept.write_text(damage)
        scene = model.build_scene(sc)
        assert scene.xml == _composed(sc, monkeypatch).xml
        assert json.loads(kept.read_text())["xml"] == scene.xml     # replaced


def test_an_unwritable_cache_composes_each_time(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")                      # a file where the cache folder would be
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    sc = load(paths.SCENARIOS / "paper.yaml")
    assert model.build_scene(sc).xml == _composed(sc, monkeypatch).xml
    assert blocker.read_text() == "x"


def test_a_kept_scene_spares_the_composer(cache):
    """The second run of a scene imports no dm_control (its import and the composition
    are most of a run's start-up besides the compiled kernels)."""
    sc = load(paths.SCENARIOS / "paper.yaml")
    model.build_scene(sc)
    code = ("import sys\nfrom fptfc_mj.scenario import load\nfrom fptfc_mj.sim.model import "
            f"build_scene\nbuild_scene(load({str(paths.SCENARIOS / 'paper.yaml')!r}))\n"
            "print('dm_control' in sys.modules)")
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "False"
