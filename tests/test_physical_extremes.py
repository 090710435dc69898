"""Physically extreme and degenerate scenario values: refused naming the key, stopped as a
divergence naming what diverged, or run with ``check`` warning about the precondition that
fails; never a traceback, a MuJoCo crash or a hang."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import warnings

import numpy as np
import pytest

from fptfc_mj import paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import load
from fptfc_mj.sim.core import Simulation
from fptfc_mj.studies import budget, checks
from tests.conftest import PAPER, error_lines, paper_with

SWARM = paths.SCENARIOS / "swarm_100.yaml"


@contextlib.contextmanager
def within(seconds: int):
    """Fails the test (instead of hanging it) when the block takes longer than ``seconds``."""
    def late(*_):
        raise TimeoutError(f"took more than {seconds} s")

    saved = signal.signal(signal.SIGALRM, late)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, saved)


@pytest.mark.parametrize("value", ["network.width=1e-300", "performance.T_phi=1e-300"])
def test_a_diverging_run_is_one_line_naming_it_and_no_numpy_warnings(tmp_path, value):
    """network.width 1e-300: the features divide 0 by 0 at t = 0; T_phi 1e-300 s: rho_dot
    overflows. The run stops, says so in one line, leaves complete: false, and numpy's
    RuntimeWarnings stay off the terminal."""
    env = dict(os.environ, PYTHONPATH=str(paths.ROOT), MUJOCO_GL="egl")
    p = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "run", str(PAPER), "--no-video",
                        "--no-figures", "--no-report", "--quiet", "--out", str(tmp_path / "o"),
                        "--horizon", "0.05", "--set", value],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert p.returncode == 1, p.stderr
    lines = error_lines(p.stderr)
    assert len(lines) == 1 and "diverged at t = 0.0000 s: non-finite control input" in lines[0]
    assert "RuntimeWarning" not in p.stderr and "Traceback" not in p.stderr
    manifest = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert manifest["complete"] is False
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_a_single_run_diverging_warns_nothing_through_numpy():
    sc = paper_with("horizon=0.05", "network.width=1e-300")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = Simulation(sc).run()
    assert not result.complete and "non-finite control input" in result.error


def test_a_bernoulli_period_beyond_the_run_draws_once():
    """period 1e300 s is in range (>= 0): one draw for the whole window (was an OverflowError
    from an integer too large for the step arithmetic, and a traceback from run)."""
    base = ("horizon=0.05", "attacks[0].start=0", "attacks[0].kind=bernoulli",
            "attacks[0].probability=1")
    huge = Simulation(paper_with(*base, "attacks[0].period=1e300")).run()
    hour = Simulation(paper_with(*base, "attacks[0].period=3600")).run()
    assert huge.complete
    assert np.array_equal(huge.arrays["attack"], hour.arrays["attack"])
    assert np.abs(huge.arrays["attack"]).max() == 0.5


def test_a_replay_recording_far_beyond_the_horizon_is_not_buffered():
    """A recording window of 1e7 s (the replay starting after the horizon) was a 75 GiB
    array and a MemoryError traceback."""
    sc = paper_with("horizon=0.05", "attacks[0].kind=replay", "attacks[0].record_start=0",
                    "attacks[0].record_stop=1e7", "attacks[0].start=1e7",
                    "attacks[0].stop=2e7")
    assert Simulation(sc).run().complete


@pytest.mark.parametrize("delay", [
    ("attacks[0].start=0", "attacks[0].kind=delay", "attacks[0].target=broadcast",
     "attacks[0].delay=3600"),
    ("realism.delay.latency=3600",)])
def test_an_hour_of_delay_at_a_microsecond_step_buffers_only_the_run(delay):
    """3600 s is in range; at 1 us control steps it was 3.6e9 buffered states (751 GiB) and
    a MemoryError traceback. A delay longer than the run delivers the first broadcast."""
    sc = paper_with("horizon=0.0005", "physics.timestep=1e-6", *delay)
    sim = Simulation(sc)
    assert sim.run().complete


def test_a_tiny_diffdrive_offset_does_not_hang_the_budget():
    """offset 1e-300 m: the heading's midpoint steps were T / (d / 20 v), ~1e301 of them
    (check and run's pre-run warnings never returned). The heading settles on the desired
    velocity's direction."""
    sc = load(paths.SCENARIOS / "paper_diffdrive.yaml",
              ["horizon=0.1", "robots.diffdrive.offset=1e-300"])
    t = budget.sample_times(sc)
    with within(20):
        psi = budget.path_heading(sc, t, np.zeros(9))
        checks.analyse(sc)
    _, v, _ = budget._reference(sc, t)
    moving = np.hypot(v[..., 0], v[..., 1]) > 0
    assert np.allclose(psi[moving], np.arctan2(v[..., 1], v[..., 0])[moving])


def test_check_flags_an_exponential_rho_that_dips_and_rises():
    """theta0 < 1: rho(t) falls below theta_T before T_phi and rises back (negative for
    theta_T under the dip); sigma(0) inside rho(0), nothing else flagged it."""
    sc = paper_with("horizon=0.1", "performance.theta0=0.5", "performance.theta_T=10")
    report = checks.analyse(sc)
    failed = [c.name for c in report.conditions if not c.satisfied]
    assert failed == ["rho(t) positive and non-increasing"]
    negative = paper_with("horizon=0.1", "performance.theta0=1e-3", "performance.theta_T=0.1")
    cond = checks.performance_condition(negative)
    assert not cond.satisfied and "min rho = -0.1" in cond.detail
    assert checks.performance_condition(paper_with("horizon=0.1")).satisfied


def test_check_of_a_marginal_observer_says_no_nan_and_warns_nothing_through_numpy():
    """y2 = 1e-300: a pole at 0 (as computed). The Euler bound was '0 / 0 = nan s' with a
    RuntimeWarning, the decay 'exp(--0 t)'."""
    sc = paper_with("horizon=0.1", "observer.y2=1e-300")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = checks.analyse(sc)
    text = checks.format_report(sc, report, "y2")
    assert "nan" not in text and "--0" not in text
    assert "stable for no dt" in text


def test_a_swarm_of_one_follower_loads():
    """followers >= 1 is the range; one follower (no edges) was refused naming
    graph.adjacency."""
    sc = load(SWARM, ["swarm.followers=1", "attacks=[]", "horizon=0.05"])
    assert len(sc.robots.initial_position) == 2 and sc.graph.adjacency == ((0.0,),)


@pytest.mark.parametrize("key, value", [("swarm.rate", "1e300"), ("swarm.spacing", "1e307")])
def test_a_swarm_number_that_overflows_names_its_key(key, value):
    """was formation.acceleration[0]: unknown name 'inf' in the generated expression."""
    with pytest.raises(ScenarioError) as e:
        load(SWARM, [f"{key}={value}"])
    assert e.value.path == key


def test_robots_starting_on_one_point_with_collisions_name_the_start():
    """was 'use a radius below 0 m' (no positive radius fixes it)."""
    with pytest.raises(ScenarioError) as e:
        paper_with("realism.collisions={}", "robots.initial_position[5]=[-2.3, 0.0]")
    assert e.value.path == "robots.initial_position[5]"
    assert "robot 6 starts where robot 2 does" in str(e.value)


def test_a_run_that_fails_before_its_first_sample_still_writes_its_metrics(tmp_path,
                                                                           monkeypatch):
    """An exception in the first step (a plant's, a plug-in's) leaves no sample: the
    formation spacing of no samples was inf, and metrics.json failed to write (a traceback
    from run). It is the slots' spacing at t = 0 now."""
    import fptfc_mj

    def fails(self, k_end):
        raise RuntimeError("the plant failed")

    monkeypatch.setattr(Simulation, "_advance", fails)
    out = fptfc_mj.run_scenario(paper_with("horizon=0.05"), tmp_path / "o", video=False,
                                figures=False, report=False)
    assert not out.complete and "RuntimeError: the plant failed" in out.error
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["complete"] is False and m["overall"]["formation_spacing"] > 0
