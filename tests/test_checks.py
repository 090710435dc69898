"""Preconditions of `fptfc-mj check` against independent computations; generated scenarios."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fptfc_mj import cli
from fptfc_mj.errors import ScenarioError
from fptfc_mj.method import observer
from fptfc_mj.scenario import from_dict, to_dict
from fptfc_mj.studies import checks
from tests.conftest import PAPER, paper_with
from tests.scenario_walk import SCHEMA_ROOT, get, present, walk


def test_observer_poles_and_alpha_bound_by_hand(paper):
    report = checks.analyse(paper)
    A = observer.error_matrix(1.0, 50.0)
    # lambda^2 + y1 lambda + y2 = 0: -1/2 +- i sqrt(199)/2
    np.testing.assert_allclose(sorted(np.linalg.eigvals(A).imag), [-np.sqrt(199) / 2,
                                                                    np.sqrt(199) / 2])
    assert observer.gain_norm_sq(2.0, 50.0) == 0.25            # 1 / y1^2
    by_name = {c.name: c for c in report.conditions}
    assert "bound 0.5 " in by_name["alpha_{m,n} > ||N^T Y^{-1}||^2 / 2"].detail
    assert report.all_satisfied


def test_K1_against_a_kronecker_lyapunov_solve():
    y1, y2, s, alpha, xi = 3.0, 20.0, 10.0, np.array([0.2, 1.0]), 2.0
    A = observer.error_matrix(y1, y2)
    # vec(A^T R + R A) = (I kron A^T + A^T kron I) vec(R) (column-major), a second solver
    M = np.kron(np.eye(2), A.T) + np.kron(A.T, np.eye(2))
    R = np.linalg.solve(M, -s * np.eye(2).ravel(order="F")).reshape(2, 2, order="F")
    obs = 0.5 * (s - 5.0) / np.linalg.eigvalsh(R).max()
    weights = (2 * alpha - 1 / y1**2) / (2 / xi)
    k1, o, w = observer.rate_K1(A, s * np.eye(2), alpha, xi, y1, y2)
    np.testing.assert_allclose([o, *w, k1], [obs, *weights, min(obs, weights.min())],
                               rtol=1e-12)


def test_initial_sigma_is_the_loops_first_logged_sigma_hat():
    from fptfc_mj.sim.core import Simulation

    sc = paper_with("horizon=0.002", "observer.initial_position=0.3",
                    "observer.initial_velocity=-0.2")
    sigma0, rho0 = checks.initial_sigma(sc)
    arrays = Simulation(sc).run().arrays
    fi = np.where(arrays["roles"] == 1)[0]
    np.testing.assert_allclose(sigma0, arrays["sigma_hat"][0, fi], rtol=1e-12, atol=1e-12)
    assert rho0 == arrays["rho"][0] == 9.0


@pytest.mark.parametrize("overrides", [
    ("observer.start_at_sensed=true",),                 # estimates at the sensed positions
    ("observer.start_at_sensed=true", "realism.sensor={noise_std: 0.0, bias: [0.1, -0.2]}"),
])
def test_initial_sigma_honours_start_at_sensed(overrides):
    """check judged |sigma_hat(0)| < rho(0) on the zero estimates even when the run starts
    them at the sensed positions; both must now agree with the run's first row."""
    from fptfc_mj.sim.core import Simulation

    sc = paper_with("horizon=0.002", *overrides)
    sigma0, _ = checks.initial_sigma(sc)
    arrays = Simulation(sc).run().arrays
    fi = np.where(arrays["roles"] == 1)[0]
    np.testing.assert_allclose(sigma0, arrays["sigma_hat"][0, fi], rtol=1e-12, atol=1e-12)
    report = checks.analyse(sc)
    envelope = [c for c in report.conditions if c.name.startswith("|sigma_hat(0)|")][0]
    assert envelope.satisfied == bool((np.abs(arrays["sigma_hat"][0, fi]) < 9.0).all())


def test_check_works_on_sparse_graphs_and_agrees_with_the_run():
    from fptfc_mj import paths
    from fptfc_mj.scenario import load
    from fptfc_mj.sim.core import Simulation

    sc = load(paths.SCENARIOS / "swarm_100.yaml", ["horizon=0.002"])
    assert cli.main(["check", str(paths.SCENARIOS / "swarm_100.yaml")]) == 0
    sigma0, _ = checks.initial_sigma(sc)
    arrays = Simulation(sc).run().arrays
    fi = np.where(arrays["roles"] == 1)[0]
    np.testing.assert_allclose(sigma0, arrays["sigma_hat"][0, fi], rtol=1e-12, atol=1e-12)


def test_check_exit_codes_and_marks(capsys):
    assert cli.main(["check", str(PAPER)]) == 0
    out = capsys.readouterr().out
    assert out.count("[ok  ]") == 8 and "FAIL" not in out and "eigenvalues of F" in out
    assert cli.main(["check", str(PAPER), "--set", "network.alpha=[0.3, 2.8]", "--set",
                     "observer.initial_position=5"]) == 0
    out = capsys.readouterr().out
    assert "[FAIL] alpha_{m,n}" in out and "[FAIL] K_1 > 0" in out
    assert "[FAIL] |sigma_hat(0)| < rho(0)" in out and "warning: 3 precondition(s)" in out
    assert cli.main(["check", str(PAPER), "--set", "network.alpha=[0, 2.8]"]) == 2


def test_derivative_consistency_of_the_given_signals(capsys):
    assert max(checks.derivative_mismatch(paper_with("horizon=2")).values()) < 1e-5
    sc = paper_with("horizon=2", "formation.velocity[0]=0")           # l_1 is not dl_0/dt
    mismatch = checks.derivative_mismatch(sc)
    # d/dt 0.5 cos(1.2 t + p) peaks at 0.6 against a given 0; scale max(1, 0.6) = 1
    assert mismatch["formation.velocity"] == pytest.approx(0.6, rel=1e-4)
    assert mismatch["leader.velocity"] < 1e-5
    assert not checks.derivatives_condition(sc).satisfied
    cli.main(["check", str(PAPER), "--set", "leader.acceleration[0]=0"])
    assert "[FAIL] velocities and accelerations" in capsys.readouterr().out


# ------------------------------------------------------------ generated scenarios

EXPRESSIONS_T = ["0", "sin(t)", "2*cos(0.5*t) - 1", "t/10", "exp(-t)", "sqrt(1 + t**2)"]
EXPRESSIONS_TM = ["0", "0.5*cos(t + m)", "m/10", "sin(t)*m", "maximum(t, m) - m"]
positive = st.floats(0.01, 100.0)


@st.composite
def valid_scenarios(draw):
    R = draw(st.integers(2, 6))
    leaders = sorted(draw(st.lists(st.integers(1, R), min_size=1, max_size=R - 1,
                                   unique=True)))
    N = R - len(leaders)
    adj = [[0.0] * N for _ in range(N)]
    for i in range(1, N):                      # a tree from follower 1 (pinned), then extras
        parent = draw(st.integers(0, i - 1))
        adj[i][parent] = draw(st.floats(0.1, 2.0))
        for j in range(N):
            if j not in (i, parent) and draw(st.booleans()):
                adj[i][j] = draw(st.floats(0.0, 2.0))
    divisor = draw(st.sampled_from([1, 2, 5]))
    dt = draw(st.sampled_from([0.001, 0.002, 0.0005]))
    expr_t = st.sampled_from(EXPRESSIONS_T)
    expr_tm = st.sampled_from(EXPRESSIONS_TM)
    return {
        "name": draw(st.from_regex(r"[A-Za-z0-9][A-Za-z0-9._-]{0,20}", fullmatch=True)),
        "horizon": draw(st.integers(1, 40)) * dt * divisor,
        "robots": {"initial_position": [[draw(st.floats(-3, 3)), draw(st.floats(-3, 3))]
                                        for _ in range(R)], "leaders": leaders},
        "leader": {k: [draw(expr_t), draw(expr_t)] for k in ("position", "velocity",
                                                             "acceleration")},
        "formation": {k: [draw(expr_tm), draw(expr_tm)] for k in ("offset", "velocity",
                                                                 "acceleration")},
        "graph": {"adjacency": adj, "normalize": draw(st.booleans())},
        "observer": {"y1": draw(positive), "y2": draw(positive),
                     "initial_position": draw(st.floats(-2, 2))},
        "network": {"centers": draw(st.lists(st.floats(-20, 20), min_size=1, max_size=5)),
                    "width": draw(positive), "alpha": [draw(positive), draw(positive)]},
        "performance": {"form": draw(st.sampled_from(["exponential", "power"])),
                        "theta0": draw(positive), "theta_T": draw(positive),
                        "T_phi": draw(positive)},
        "controller": {"gamma": draw(positive), "chi": [draw(positive), draw(positive)],
                       "varrho": draw(positive)},
        "physics": {"timestep": dt, "control_divisor": divisor},
        "seed": draw(st.integers(0, 2**63 - 1)),
    }


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_scenarios())
def test_generated_valid_scenarios_load_and_check(data):
    sc = from_dict(data)
    assert from_dict(to_dict(sc)) == sc
    report = checks.analyse(sc)
    assert len(report.conditions) == 8
    text = checks.format_report(sc, report, "generated")
    assert "nan" not in text.replace(repr(sc.name), "").lower()


junk = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30),
                 st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
                 st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=5),
                                                                      st.integers(), max_size=2))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_scenarios(), st.data())
def test_generated_broken_scenarios_give_scenario_errors_only(data, draw):
    leaves = [leaf for leaf in walk(SCHEMA_ROOT, data) if present(data, leaf.tokens)]
    leaf = draw.draw(st.sampled_from(leaves))
    action = draw.draw(st.sampled_from(["replace", "unknown", "delete"]))
    broken = copy.deepcopy(data)
    parent, key = get(broken, leaf.tokens[:-1]), leaf.tokens[-1]
    if action == "replace":
        parent[key] = draw.draw(junk)
        try:
            from_dict(broken)                   # junk may happen to be valid ("1" for 1.0)
        except ScenarioError as exc:
            assert "\n" not in str(exc)
        return
    if action == "unknown" or not leaf.is_field:
        (parent if isinstance(parent, dict) else broken)["zz_" + str(key)] = 1
    else:
        del parent[key]
        if not leaf.required:
            try:
                from_dict(broken)
            except ScenarioError:
                pass
            return
    with pytest.raises(ScenarioError):
        from_dict(broken)


def test_numerically_singular_F_is_refused_with_its_key():
    """Weights 1e-300 keep the graph connected but make F = L + C singular in floats."""
    adj = [[0.0] * 7 for _ in range(7)]
    for i in range(1, 7):
        adj[i][i - 1] = 1e-300
    with pytest.raises(ScenarioError, match=r"graph.adjacency: F = L \+ C is numerically"):
        paper_with("graph.normalize=false", f"graph.adjacency={adj}")


# ------------------------------------------------------------ observer diagnostics


def test_observer_diagnostics_of_the_paper_by_hand(paper):
    d = checks.observer_diagnostics(paper)
    # s^2 + s + 50: -1/2 +- i sqrt(199)/2, omega_n = sqrt(50), damping 1 / (2 sqrt(50))
    np.testing.assert_allclose(d.poles, [-0.5 - 1j * np.sqrt(199) / 2,
                                         -0.5 + 1j * np.sqrt(199) / 2], rtol=1e-12)
    assert d.natural_frequency == pytest.approx(np.sqrt(50))
    assert d.damping == pytest.approx(1 / (2 * np.sqrt(50)))
    assert d.settling_time == pytest.approx(np.log(50) / 0.5)          # 7.82 s
    assert d.initial_error == 2.6                                      # robot 9, estimate 0
    assert d.error_at_T_phi == pytest.approx(2.6 * np.exp(-1.0))
    # adjacent slots of the 0.5 m octagon: 2 * 0.5 * sin(pi / 8) apart
    assert d.half_spacing == pytest.approx(0.5 * np.sin(np.pi / 8), rel=1e-6)
    assert d.coverage_fraction < 0.01 and len(d.warnings) == 4
    # forward Euler at 1 ms: |1 + 0.001 (-0.5 + 7.053 i)|^2 = 0.9995^2 + 0.007053^2
    assert d.step_radius == pytest.approx(np.sqrt(0.9995**2 + 199 / 4 * 1e-6))
    # at 10 ms a pole at -2.61 + 53.4 i leaves the unit circle: |0.974 + 0.534 i| = 1.11
    d = checks.observer_diagnostics(paper_with("observer.y1=5.22", "observer.y2=2854",
                                               "physics.control_divisor=10"))
    lam = complex(-2.61, np.sqrt(2854 - 2.61**2))
    assert d.step_radius == pytest.approx(abs(1 + 0.01 * lam)) and d.step_radius > 1.1
    assert any("is unstable" in w for w in d.warnings)
    sc = paper_with("observer.y1=42", "observer.y2=900", "observer.start_at_sensed=true")
    d = checks.observer_diagnostics(sc)
    assert d.damping == pytest.approx(0.7) and d.initial_error == 0.0
    assert d.settling_time == pytest.approx(np.log(50) / 21)
    assert not any("decays" in w or "damping" in w for w in d.warnings)


STILL = ("leader.position=['0', '0']", "leader.velocity=['0', '0']",
         "leader.acceleration=['0', '0']", "formation.offset=['0', '0']",
         "formation.velocity=['0', '0']", "formation.acceleration=['0', '0']",
         "robots.initial_position=" + str([[0.0, 0.0]] * 9))


def test_sigma_shift_and_coverage_on_a_still_formation_by_hand():
    # every expected state is (0, 0): r1 = 0.9 cos 0 + 0.3 cos 0 = 1.2, r2 = -0.3 cos 0 = -0.3;
    # the same v = (gamma + y1) / y2 r2 - r1 for every follower, so F v = C 1 v: only the
    # pinned follower (robot 3) is shifted, by |6/50 (-0.3) - 1.2| = 1.236
    d = checks.observer_diagnostics(paper_with(*STILL))
    assert d.sigma_shift == pytest.approx(6 / 50 * 0.3 + 1.2)
    assert d.sigma_shift_at[0] == 3
    assert d.steady_position_error == pytest.approx(0.3 / 50)
    assert d.coverage == 1.0 and d.coverage_fraction == 1.0 and d.initial_error == 0.0
    # damping; every robot shares one slot (half spacing 0 < 0.006 m); the sigma shift
    assert d.half_spacing == 0.0 and len(d.warnings) == 3
    # initial weights 1.2 at the centre (0, 0) (the others are ~0 there): zeta_1 = 0,
    # zeta_2 = -0.3 - 1.2 = -1.5, shift 6/50 * 1.5 = 0.18 < theta_T
    d = checks.observer_diagnostics(paper_with(*STILL, "network.initial_weight=1.2"))
    assert d.sigma_shift == pytest.approx(6 / 50 * 1.5)
    assert not any("sigma_hat by" in w for w in d.warnings)
    # width 0.02 at a state 0.1 off the centre: exp(-0.01 / 0.0008) ~ 4e-6, not covered
    d = checks.observer_diagnostics(paper_with(*STILL[:6], "robots.initial_position="
                                               + str([[0.1, 0.1]] * 9)))
    assert d.coverage == 1.0 and d.coverage_fraction < 1.0


def test_check_prints_the_observer_section_and_its_warnings(capsys):
    assert cli.main(["check", str(PAPER)]) == 0
    out = capsys.readouterr().out
    assert "poles -0.5-7.053i, -0.5+7.053i" in out and "damping ratio 0.0707" in out
    assert out.count("warning: ") == 4 and "silent where the run goes" in out
