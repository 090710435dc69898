"""Every metric comes from the trajectory: recomputed by plain loops, and moved by
perturbing the arrays it is computed from."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fptfc_mj.method import graph
from fptfc_mj.output import metrics
from fptfc_mj.scenario import signals
from tests.short_run import short_run


def _copy(arrays):
    return {k: np.array(v, copy=True) for k, v in arrays.items()}


def test_metrics_recomputed_by_a_plain_loop():
    """Independent plain-Python recomputation of the headline numbers."""
    sc, a = short_run()
    m = metrics.compute(a, sc)["overall"]
    fi = [i for i, r in enumerate(a["roles"]) if r == 1]
    t = a["t"]
    offs = signals.formation_offsets(sc, t)
    T_phi, theta_T = sc.performance.T_phi, sc.performance.theta_T
    worst, worst_hat, u_peak, u_sq, u_n, clipped = 0.0, 0.0, 0.0, 0.0, 0, 0
    for k in range(t.size):
        for i in fi:
            dx = [a["pos"][k, i, v] - a["leader"][k, 0, v] - offs[k, i, 0, v] for v in (0, 1)]
            dh = [a["pos_hat"][k, i, v] - a["leader"][k, 0, v] - offs[k, i, 0, v]
                  for v in (0, 1)]
            if t[k] >= T_phi:
                worst = max(worst, math.hypot(*dx))
                worst_hat = max(worst_hat, math.hypot(*dh))
            u = math.hypot(*a["u_cmd"][k, i])
            u_peak, u_sq, u_n = max(u_peak, u), u_sq + u * u, u_n + 1
            clipped += bool(a["clipped"][k, i].any())
    assert m["max_pos_error_after_T_phi"] == pytest.approx(worst, rel=1e-12)
    assert m["max_pos_error_hat_after_T_phi"] == pytest.approx(worst_hat, rel=1e-12)
    assert m["peak_control"] == pytest.approx(u_peak, rel=1e-12)
    assert m["rms_control"] == pytest.approx(math.sqrt(u_sq / u_n), rel=1e-12)
    assert m["envelope_violations_estimated"] == clipped
    # convergence time: last sample outside |sigma_hat| <= theta_T, plus one step
    last_out = None
    for k in range(t.size):
        if any(abs(a["sigma_hat"][k, i, v]) > theta_T for i in fi for v in (0, 1)):
            last_out = k
    expected = t[0] if last_out is None else t[last_out + 1]
    assert m["convergence_time_estimated"] == pytest.approx(expected)
    # the true sliding variable, by (4.17)/(4.19) written out neighbour by neighbour: on
    # the physical motion (pos and its rate vel) and on the velocity state s1
    g = graph.matrices(np.array(sc.graph.adjacency))
    k, j = t.size - 1, 3
    e = metrics.errors(a, sc)
    for reading, velocity in (("sigma", "vel"), ("sigma_s1", "s1")):
        s = 0.0
        for tau, key in ((0, "pos"), (1, velocity)):
            x = [a[key][k, fi[n], 0] - offs[k, fi[n], tau, 0] for n in range(len(fi))]
            err = sum(g.weights[j, n] * (x[j] - x[n]) for n in range(len(fi)))
            err += g.pinning[j, j] * (x[j] - a["leader"][k, tau, 0])
            s += (sc.controller.gamma if tau == 0 else 1.0) * err
        assert e[reading][k, j, 0] == pytest.approx(s, rel=1e-9, abs=1e-12), reading
    # the readings differ by F r1 on the paper's plant (4.1): the body moves at s1 + r1
    assert np.abs(e["sigma"] - e["sigma_s1"]).max() > 0.1


def test_the_physical_reading_is_the_rate_of_the_position_error():
    """b_m,1 = d/dt b_m,0 on the physical reading (Remark 4.1), by finite differences of
    the logged positions; on s1 it is off by -r_m,1 (4.1), computed by hand."""
    sc, a = short_run()
    e = metrics.errors(a, sc)
    dt = sc.physics.timestep
    rate = np.diff(e["b0"], axis=0) / dt                  # MuJoCo: pos moves by dt vel(k+1)
    # the reference's finite difference is off its rate by at most dt / 2 max |acceleration|
    fi = a["roles"] == 1
    acc = a["leader"][:, None, 2] + signals.formation_offsets(sc, a["t"])[:, fi, 2]
    np.testing.assert_allclose(rate, e["b1"][1:], rtol=0,
                               atol=0.5 * dt * np.abs(acc).max() * 1.01)
    pos, s1 = a["pos"][:, fi], a["s1"][:, fi]
    r1 = 0.3 * np.cos(s1) + 0.9 * np.cos(pos)             # the paper's r_m,1, Sec. 5
    # over the step from t_k the servo drives the body to s1 + r1 at t_k, with the lag
    # m a / kv (a the body's acceleration); the first step starts from rest
    gap = (e["b1"] - e["b1_s1"])[2:] + (s1[2:] - s1[1:-1])          # vel(k+1) - s1(k)
    lag = sc.robots.mass / sc.physics.servo_gain * np.abs(np.diff(a["vel"][:, fi], axis=0)
                                                          / dt).max()
    np.testing.assert_allclose(gap, r1[1:-1], rtol=0, atol=1.5 * lag + 1e-9)


def test_without_the_drift_the_nn_error_is_measured_against_zero():
    """A wheeled robot with loop.drifts: none has no r_m,n: the metrics' r is 0 and zeta is
    -r_hat, whatever the scenario's nonlinearity says."""
    sc, a = short_run()
    wheeled = dataclasses.replace(sc, robots=dataclasses.replace(
        sc.robots, model="omni3", omni3=dataclasses.replace(
            sc.robots.omni3, loop=dataclasses.replace(sc.robots.omni3.loop, drifts="none"))))
    assert np.abs(metrics.errors(a, sc)["r"]).max() > 0.1
    e = metrics.errors(a, wheeled)
    fi = a["roles"] == 1
    assert np.abs(e["r"]).max() == 0.0
    np.testing.assert_array_equal(e["zeta"], -a["r_hat"][:, fi])
    o = metrics.compute(a, wheeled)["overall"]
    assert o["rms_drift_r1_after_T_phi"] == 0.0 and o["rms_drift_r2_after_T_phi"] == 0.0


def test_observer_models_effect_names_each_model():
    sc, a = short_run()
    clean, flipped = _copy(a), _copy(a)
    fi = np.where(a["roles"] == 1)[0]
    clean["pos"][:, fi] -= 0.02
    flipped["pos"][:, fi] -= 0.015
    out = metrics.observer_models_effect(a, flipped, clean, sc)
    assert sc.observer.sees_attack
    assert out["max_attack_deviation_matched_observer"] == pytest.approx(0.02 * np.sqrt(2))
    assert out["max_attack_deviation_unmatched_observer"] == pytest.approx(0.005 * np.sqrt(2))
    unmatched = dataclasses.replace(sc, observer=dataclasses.replace(sc.observer,
                                                                      sees_attack=False))
    swapped = metrics.observer_models_effect(a, flipped, clean, unmatched)
    assert swapped["max_attack_deviation_unmatched_observer"] == pytest.approx(
        0.02 * np.sqrt(2))


@pytest.mark.parametrize("array, key", [
    ("pos", "max_pos_error_after_T_phi"),
    ("pos_hat", "max_pos_error_hat_after_T_phi"),
    ("pos_hat", "max_observer_pos_error_after_T_phi"),
    ("vel", "max_vel_error_after_T_phi"),
    ("s1", "max_vel_error_s1_after_T_phi"),
    ("s1", "max_observer_vel_error_after_T_phi"),
    ("vel", "max_abs_sigma_after_T_phi"),
    ("s1", "max_abs_sigma_s1_after_T_phi"),
    ("u_cmd", "peak_control"),
    ("r_hat", "max_nn_error_zeta1"),
])
def test_perturbing_the_trajectory_moves_the_metric(array, key):
    sc, a = short_run()
    before = metrics.compute(a, sc)["overall"][key]
    b = _copy(a)
    k = int(np.searchsorted(b["t"], 0.5))
    i = int(np.where(b["roles"] == 1)[0][2])
    b[array][k, i] += 500.0
    after = metrics.compute(b, sc)["overall"][key]
    assert after > before + 100.0


def test_perturbing_clipped_and_sigma_moves_counts_and_convergence():
    sc, a = short_run()
    m0 = metrics.compute(a, sc)["overall"]
    b = _copy(a)
    i = int(np.where(b["roles"] == 1)[0][0])
    b["clipped"][10, i, 0] = not b["clipped"][10, i, 0]
    b["sigma_hat"][-2, i, 1] = 50.0
    m1 = metrics.compute(b, sc)["overall"]
    assert abs(m1["envelope_violations_estimated"] - m0["envelope_violations_estimated"]) == 1
    assert m1["convergence_time_estimated"] == pytest.approx(b["t"][-1])


def test_attack_effect_against_a_plain_loop():
    """attack_effect from two trajectories: the attacked one and a copy with a known shift of
    the positions stands in for the attack-free run."""
    sc, a = short_run()
    clean = _copy(a)
    fi = np.where(a["roles"] == 1)[0]
    rng = np.random.default_rng(0)
    shift = rng.normal(size=clean["pos"][:, fi].shape) * 0.01
    clean["pos"][:, fi] -= shift
    out = metrics.attack_effect(a, clean, sc)
    num = math.sqrt(sum(float(x) ** 2 for x in shift.ravel()))
    den = math.sqrt(sum(float(x) ** 2 for x in a["attack"][:, fi].ravel()))
    assert out["attack_gain"] == pytest.approx(num / den, rel=1e-10)
    assert out["max_attack_deviation"] == pytest.approx(np.linalg.norm(shift, axis=-1).max())
    assert out["attack_gain_hat"] == 0.0                     # estimates untouched
    no_attack = _copy(a)
    no_attack["attack"][:] = 0.0
    assert metrics.attack_effect(no_attack, clean, sc)["attack_gain"] is None


def test_formation_spacing_of_the_paper_ring(paper):
    """Eight slots 45 degrees apart on a 0.5 m ring around robot 1: the nearest two are a
    chord 2 r sin(pi/8) apart (nearer than the 0.5 m to the centre)."""
    t = np.linspace(0.0, 3.0, 31)
    assert metrics.formation_spacing(paper, t) == pytest.approx(np.sin(np.pi / 8), rel=1e-9)
    wide = dataclasses.replace(paper, formation=dataclasses.replace(
        paper.formation, offset=("2*cos(pi/4*(m - 2))", "2*sin(pi/4*(m - 2))")))
    assert metrics.formation_spacing(wide, t) == pytest.approx(4 * np.sin(np.pi / 8))


def _spacing_by_loops(sc, t) -> float:
    """The smallest distance between two desired positions s_0,0 + l_m, a plain loop over
    samples and pairs (the reference position included, as the definition reads)."""
    lead = signals.leader_reference(sc, t)[:, 0]
    offs = signals.formation_offsets(sc, t)[:, :, 0]
    best = math.inf
    for k in range(t.size):
        p = [(float(lead[k, 0] + o[0]), float(lead[k, 1] + o[1])) for o in offs[k]]
        for i in range(len(p)):
            for j in range(i + 1, len(p)):
                best = min(best, math.hypot(p[i][0] - p[j][0], p[i][1] - p[j][1]))
    return best


@pytest.mark.parametrize("scenario,sets", [
    ("paper.yaml", ()),                                        # 9 robots: every pair
    ("swarm_100.yaml", ()),                                    # 101 on a turning ring: trees
    ("swarm_100.yaml", ("swarm.shape=grid", "swarm.topology=ring")),   # a fixed grid
])
def test_formation_spacing_equals_a_plain_loop(scenario, sets):
    from fptfc_mj import paths
    from fptfc_mj.scenario import load

    sc = load(paths.SCENARIOS / scenario, list(sets))
    t = np.linspace(0.0, 4.0, 9)
    assert metrics.formation_spacing(sc, t) == pytest.approx(_spacing_by_loops(sc, t),
                                                             rel=1e-12)
    offsets = signals.formation_offsets(sc, t)[:, :, 0]
    assert metrics.formation_spacing(sc, t, offsets) == metrics.formation_spacing(sc, t)


def test_formation_spacing_of_a_run_comes_from_its_logged_offsets():
    sc, a = short_run()
    assert metrics.compute(a, sc)["overall"]["formation_spacing"] == \
        metrics.formation_spacing(sc, a["t"])


def test_the_two_component_helpers_are_numpys_reductions_bit_for_bit():
    """metrics' norm, all, any and max over the (x, y) axis, written as elementwise
    operations, against np.linalg.norm and the reductions, with NaN, inf and signed
    zeros among the values."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(500, 7, 2)) * rng.choice([1e-160, 1.0, 1e150], size=(500, 7, 2))
    x[::17, :, 0] = np.nan
    x[::23, 3, 1] = np.inf
    x[::29, 2] = [-0.0, 0.0]
    np.testing.assert_array_equal(metrics._norm(x), np.linalg.norm(x, axis=-1))
    np.testing.assert_array_equal(metrics._larger(np.abs(x)), np.abs(x).max(axis=-1))
    flags = x > 0.3
    np.testing.assert_array_equal(metrics._both(flags), flags.all(axis=-1))
    np.testing.assert_array_equal(metrics._either(flags), flags.any(axis=-1))
    assert metrics._followers(np.array([0, 0, 1, 1, 1])) == slice(2, 5)
    np.testing.assert_array_equal(metrics._followers(np.array([1, 0, 1])), [0, 2])


def test_the_signal_tables_over_a_run_grid_outlive_tables_over_other_grids(monkeypatch):
    """A run evaluates the formation and the reference over its grid (the cross-check,
    the core, the metrics) with other grids between (the checks'): the run's tables are
    kept, most recently used first, each equal to a fresh evaluation and read-only; the
    cache holds at most its byte and entry limits."""
    from fptfc_mj.scenario import load
    from fptfc_mj.scenario.derived import derived

    monkeypatch.setattr(signals, "_cache", {})
    sc = load("paper", ["horizon=4"])
    t = derived(sc).t
    offs, lead = signals.formation_offsets(sc, t), signals.leader_reference(sc, t)
    for n in range(1, 7):                                 # six other grids, two tables each
        grid = np.linspace(0.0, 1.0, n)
        signals.formation_offsets(sc, grid)
        signals.leader_reference(sc, grid)
    assert signals.formation_offsets(sc, t.copy()) is offs
    assert signals.leader_reference(sc, t) is lead
    np.testing.assert_array_equal(offs, signals.formation_offsets.__wrapped__(sc, t),
                                  strict=True)
    assert not offs.flags.writeable
    monkeypatch.setattr(signals, "CACHE_TOTAL_BYTES", offs.nbytes + lead.nbytes)
    for n in range(20, 40):
        signals.formation_offsets(sc, np.linspace(0.0, 1.0, n))
        held = list(signals._cache.values())
        assert len(held) <= signals.CACHE_ENTRIES
        assert sum(v.nbytes for v in held) <= signals.CACHE_TOTAL_BYTES


def test_formation_spacing_is_the_plain_loops_minimum_bit_for_bit_across_chunks(monkeypatch):
    """The pairwise path, chunked (a chunk of a few samples), against a plain loop of
    sqrt(dx^2 + dy^2) over every sample and pair of the offsets: the same float, exactly."""
    rng = np.random.default_rng(5)
    offsets = rng.normal(size=(37, 6, 2))
    best = math.inf
    for k in range(offsets.shape[0]):
        for i in range(6):
            for j in range(i + 1, 6):
                dx = float(offsets[k, i, 0]) - float(offsets[k, j, 0])
                dy = float(offsets[k, i, 1]) - float(offsets[k, j, 1])
                best = min(best, math.sqrt(dx * dx + dy * dy))
    for chunk in (2**22, 15 * 4, 15):            # every sample at once; 4 samples; 1 sample
        monkeypatch.setattr(metrics, "SPACING_CHUNK", chunk)
        assert metrics.formation_spacing(None, None, offsets) == best


def test_a_phase_of_contiguous_samples_is_a_view_of_the_same_values():
    """metrics' phase selection: a slice where the mask is one run of samples (the same
    values, in the same order, as the mask selects), the mask itself otherwise."""
    t = np.arange(100) * 0.1
    x = np.random.default_rng(2).normal(size=(100, 7))
    for mask in (t >= 2.0, (t >= 2.0) & (t < 5.0), t < 9.95, t >= 0.0):
        sel = metrics._samples(mask)
        assert isinstance(sel, slice)
        np.testing.assert_array_equal(x[sel], x[mask], strict=True)
    gaps = (t < 2.0) | (t >= 5.0)
    assert metrics._samples(gaps) is gaps
    assert metrics._samples(np.zeros(100, bool)).dtype == bool


def _first(arrays, n):
    """The first ``n`` samples of a run's arrays (a shorter horizon's run)."""
    K = arrays["t"].size
    return {k: (np.array(v[:n]) if getattr(v, "ndim", 0) and v.shape[0] == K else v)
            for k, v in arrays.items()}


def test_a_run_that_ends_by_T_phi_has_no_verdict_on_converging_within_it():
    """`run paper --horizon 1.5` (T_phi = 2 s): converged_within_T_phi_estimated was true
    and _true false, where REPORT.md says the convergence claim is not measured (no sample
    at or after T_phi)."""
    sc, a = short_run()
    n = int(np.searchsorted(a["t"], sc.performance.T_phi))   # every sample before T_phi
    m = metrics.compute(_first(a, n), sc)
    for sfx in ("estimated", "true", "true_s1"):
        key = f"converged_within_T_phi_{sfx}"
        assert m["overall"][key] is None
        assert m["null_reasons"][f"overall.{key}"].startswith("after T_phi: horizon")
    full = metrics.compute(a, sc)["overall"]
    assert all(isinstance(full[f"converged_within_T_phi_{s}"], bool)
               for s in ("estimated", "true", "true_s1"))


def test_a_controller_without_networks_says_so_for_its_null_nn_errors():
    """`run paper --set controller.kind=linear` (no networks, r_hat NaN throughout): the NN
    errors were null as 'not finite', and REPORT.md's NN claims read 'not finite'."""
    sc, a = short_run()
    b = _copy(a)
    b["r_hat"][:] = np.nan
    why = metrics.compute(b, sc)["null_reasons"]
    none = "this controller has no neural network"
    for key in ("max_nn_error_zeta1", "rms_nn_error_zeta2_after_T_phi"):
        assert why[f"overall.{key}"] == none
    assert why["followers.follower_3.max_nn_error_zeta1"] == none
    assert "overall.max_nn_error_zeta1" not in metrics.compute(a, sc)["null_reasons"]


def test_an_attack_ratio_without_samples_in_the_attack_says_the_run_ends_before_it():
    """`run paper --horizon 3` (attack from 5 s): attack_error_ratio was null as 'no attack
    signal in the run, or its reference run is missing'."""
    sc, a = short_run()
    start = min(x.start for x in sc.attacks)
    n = int(np.searchsorted(a["t"], start))                  # after T_phi, before the attack
    assert a["t"][n - 1] >= sc.performance.T_phi
    why = metrics.compute(_first(a, n), sc)["null_reasons"]
    for sfx in ("", "_hat"):
        assert why[f"overall.attack_error_ratio{sfx}"] == why[
            "overall.rms_pos_error_during_attack"]
        assert why[f"overall.attack_error_ratio{sfx}"].startswith("during the attack:")
