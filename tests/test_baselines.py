"""Every controller on cases with a known answer.

A plain-numpy harness drives the controller objects on the paper's plant (4.1) with Euler
steps (no MuJoCo), so each check is short; one check runs the linear baseline through the
MuJoCo step loop. The known answers are closed forms (matrix exponentials, the reaching law's
solution) or tight solve_ivp solutions of the designed sliding dynamics, never numbers the
code under test produced.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from fptfc_mj import attacks as attack_lib
from fptfc_mj import controllers, registry
from fptfc_mj.controllers.base import Reference
from fptfc_mj.method import consensus, control, eso, graph, observer, sliding_mode
from fptfc_mj.method.dynamics import coefficients, follower_rhs
from fptfc_mj.scenario import robot_numbers, signals
from fptfc_mj.scenario.signals import rho_table
from fptfc_mj.sim.core import Simulation
from tests.conftest import paper_with

STATIC_LEADER = ('leader.position=["0", "0"]', 'leader.velocity=["0", "0"]',
                 'leader.acceleration=["0", "0"]')
LINEAR_PLANT = ("nonlinearity.r1={}", "nonlinearity.r2={}", "attacks=[]")
FINE = ("physics.timestep=0.0001",)
# One follower (robot 2) pinned to the leader (robot 1).
ONE_FOLLOWER = ("robots.initial_position=[[0.0, 0.0], [0.7, -0.4]]", "robots.leaders=[1]",
                "graph.adjacency=[[0.0]]")


def harness(sc, horizon: float):
    """Run ``controller.kind`` of ``sc`` on (4.1) with Euler steps of physics.timestep.

    Returns a dict of (K, N, 2) arrays: s0, s1 (true), s0_hat, s1_hat, sigma_hat, mu, and
    ``t`` (K,), with the same stage order as the step loop (observe, command, attack, plant
    step, controller advance).
    """
    dt = sc.physics.timestep
    K = int(round(horizon / dt))
    t = np.arange(K) * dt
    _, fol = robot_numbers(sc)
    fi = fol - 1
    N = fi.size
    lead = signals.leader_reference(sc, t)
    offs = signals.formation_offsets(sc, t)[:, fi]
    rho, rho_dot = rho_table(sc, t)
    omega = attack_lib.total_signal(sc.attacks, t, len(sc.robots.initial_position))[:, fi]
    c1, c2 = coefficients(sc.nonlinearity.r1), coefficients(sc.nonlinearity.r2)
    ctrl = controllers.make(sc, N)
    ctrl.reset(1)
    s0 = np.array(sc.robots.initial_position, float)[fi][None]
    s1 = np.zeros_like(s0)
    out = {k: np.empty((K, N, 2)) for k in ("s0", "s1", "s0_hat", "s1_hat", "sigma_hat", "mu")}
    for k in range(K):
        if ctrl.needs_true_state:
            ctrl.observe(s0, true_state=(s0, s1))
        else:
            ctrl.observe(s0)
        ref = Reference(leader=lead[k][None], offset=offs[k][None], rho=rho[k],
                        rho_dot=rho_dot[k])
        mu = ctrl.command(ref)
        u = mu + omega[k][None]
        for key, value in (("s0", s0), ("s1", s1), ("s0_hat", ctrl.s0_hat),
                           ("s1_hat", ctrl.s1_hat), ("mu", mu)):
            out[key][k] = value[0]
        out["sigma_hat"][k] = ctrl.telemetry()["sigma_hat"][0]
        d0, d1 = follower_rhs(s0, s1, u, c1, c2)
        ctrl.advance(u if sc.observer.sees_attack else mu, dt)
        s0, s1 = s0 + dt * d0, s1 + dt * d1
    out["t"] = t
    return out


def _sorted(z: np.ndarray) -> np.ndarray:
    """Complex values in a rounding-proof order (real part, then imaginary part)."""
    z = np.asarray(z)
    return z[np.lexsort((np.round(z.imag, 6), np.round(z.real, 6)))]


def test_every_kind_is_registered_and_runs(paper):
    for kind in controllers.KINDS:
        sc = paper_with(f"controller.kind={kind}")
        run = harness(sc, 0.05)
        assert np.isfinite(run["mu"]).all(), kind


def test_linear_baseline_decays_at_the_rate_its_gains_predict():
    """Double integrator, paper graph, Luenberger observer starting at zero: the stacked
    [deviation, its rate, observer error] obeys one linear ODE, d/dt X = A X with
    A = [[0, I, 0, 0], [-k1 M, -k2 M, k1 M, k2 M], [0, 0, -y1 I, I], [0, 0, -y2 I, 0]],
    M = D^{-1} F: its eigenvalues are the roots of s^2 + k2 lambda s + k1 lambda (lambda an
    eigenvalue of M) and the observer's. The run must follow expm(A t) X0."""
    sc = paper_with("controller.kind=linear", *LINEAR_PLANT, *FINE)
    horizon = 1.0
    run = harness(sc, horizon)
    k1, k2 = sc.controller.linear_gains
    y1, y2 = sc.observer.y1, sc.observer.y2
    g = graph.matrices(np.array(sc.graph.adjacency))
    N = g.F.shape[0]
    M = consensus.local_gain(g.F)[:, None] * g.F
    Z, Id = np.zeros((N, N)), np.eye(N)
    A = np.block([[Z, Id, Z, Z], [-k1 * M, -k2 * M, k1 * M, k2 * M],
                  [Z, Z, -y1 * Id, Id], [Z, Z, -y2 * Id, Z]])
    # The closed loop's poles are the controller's and the observer's (separation).
    lam = np.linalg.eigvals(M)
    predicted = np.concatenate([np.roots([1.0, k2 * m, k1 * m]) for m in lam]
                               + [np.linalg.eigvals(observer.error_matrix(y1, y2))] * N)
    np.testing.assert_allclose(_sorted(np.linalg.eigvals(A)), _sorted(predicted), atol=1e-8)
    t = run["t"]
    lead = signals.leader_reference(sc, t)
    offs = signals.formation_offsets(sc, t)[:, 2:]
    dev = run["s0"] - lead[:, None, 0] - offs[:, :, 0]
    vdev = run["s1"] - lead[:, None, 1] - offs[:, :, 1]
    E0, E1 = run["s0"] - run["s0_hat"], run["s1"] - run["s1_hat"]
    X0 = np.concatenate([dev[0], vdev[0], E0[0], E1[0]])            # (4N, 2)
    k = len(t) - 1
    expected = scipy.linalg.expm(A * t[k]) @ X0
    np.testing.assert_allclose(dev[k], expected[:N], atol=2e-3 * np.abs(X0).max())
    np.testing.assert_allclose(E0[k], expected[2 * N:3 * N], atol=2e-3 * np.abs(X0).max())


def test_linear_baseline_through_the_mujoco_loop():
    """The same closed form for a lone pinned follower with exact initial estimates, through
    Simulation and the MuJoCo plant: deviation = first entry of expm([[0, 1], [-k1, -k2]] t) x0."""
    sc = paper_with("controller.kind=linear", *LINEAR_PLANT, *STATIC_LEADER, *ONE_FOLLOWER,
                    "formation.zero_offset=[1, 2]", "observer.initial_position=0.7",
                    "horizon=1.0")
    arrays = Simulation(sc).run().arrays
    k1, k2 = sc.controller.linear_gains
    A = consensus.closed_loop(np.eye(1), k1, k2)
    t = arrays["t"]
    x = np.array([[0.7], [0.0]])
    expected = np.array([(scipy.linalg.expm(A * tk) @ x)[0, 0] for tk in t])
    # x axis only: the y estimate starts 0.4 m off, so y also carries the observer mode.
    np.testing.assert_allclose(arrays["pos"][:, 1, 0], expected, atol=5e-3)
    assert abs(expected[-1]) < 0.2 * 0.7                     # it did decay


def test_benchmark_smc_follows_its_finite_time_reaching_law():
    """The estimated sliding variable of ftsmc obeys d sigma/dt = -k1 sig(sigma)^a - k2 sigma
    whatever the plant does (the law cancels the known observer dynamics): compare with the
    closed form and with the closed-form reaching time."""
    sc = paper_with("controller.kind=ftsmc", *LINEAR_PLANT, *FINE,
                    "controller.smc_gains=[3.0, 3.0]")
    k1, k2 = sc.controller.smc_gains
    a = sc.controller.smc_power
    run = harness(sc, 1.0)
    sig = run["sigma_hat"]
    expected = sliding_mode.reaching_solution(sig[0], run["t"][:, None, None], k1=k1, k2=k2,
                                              a=a)
    np.testing.assert_allclose(sig, expected, atol=2e-3 * np.abs(sig[0]).max())
    T = sliding_mode.reaching_time(sig[0], k1=k1, k2=k2, a=a)
    assert T.max() < 1.0
    assert np.abs(sig[-1]).max() < 1e-4                      # reached in finite time


def _ppc_ode(sigma0, t, sc):
    """Tight solution of d sigma/dt = -K(t) sigma - varrho ln((1 + sigma/rho)/(1 - sigma/rho))."""
    varrho = sc.controller.varrho

    def rhs(tt, s):
        rho, rho_dot = rho_table(sc, np.array(tt))
        bar = s / rho
        return rho_dot / rho * s - varrho * np.log((1 + bar) / (1 - bar))

    sol = solve_ivp(rhs, (0, t[-1]), sigma0.ravel(), t_eval=t, method="LSODA", rtol=1e-10,
                    atol=1e-12)
    return sol.y.T.reshape((t.size,) + sigma0.shape)


PPC_CASES = {
    "fptfc": ("network.centers=[100.0]",),                      # features 0: r_hat = 0
    "fptfc_cancel": ("network.centers=[0.0, 1.0]", "network.width=2.0",
                     "network.initial_weight=0.5"),              # a live network
    "ppc_oracle": (),
    "ppc_hgo": (),
}


@pytest.mark.parametrize("kind", sorted(PPC_CASES))
def test_ppc_laws_give_the_designed_sliding_dynamics(kind):
    """(4.29) (and its variants) make the estimated sliding variable obey
    d sigma/dt = -K sigma - varrho eps (the step behind (4.30)); a tight ODE solve of that
    scalar equation is the known answer, through T_phi and after it."""
    sc = paper_with(f"controller.kind={kind}", *LINEAR_PLANT, *FINE, *STATIC_LEADER,
                    "performance.theta0=30.0", "performance.T_phi=0.5", *PPC_CASES[kind])
    run = harness(sc, 1.0)
    sig = run["sigma_hat"]
    expected = _ppc_ode(sig[0], run["t"], sc)
    np.testing.assert_allclose(sig, expected, atol=2e-3 * np.abs(sig[0]).max())
    assert np.abs(sig[-1]).max() < 0.05 * np.abs(sig[0]).max()


def test_damping_form_differs_from_the_designed_dynamics_with_a_live_network():
    """The same check fails for the damping form when the network output is not zero: the
    cancellation variant is what makes the designed dynamics exact (a test that can fail)."""
    sc = paper_with("controller.kind=fptfc", *LINEAR_PLANT, *FINE, *STATIC_LEADER,
                    "performance.theta0=30.0", "performance.T_phi=0.5",
                    *PPC_CASES["fptfc_cancel"])
    run = harness(sc, 1.0)
    sig = run["sigma_hat"]
    gap = np.abs(sig - _ppc_ode(sig[0], run["t"], sc)).max()
    assert gap > 10 * 2e-3 * np.abs(sig[0]).max()


def test_high_gain_observer_error_is_its_closed_form():
    """Double integrator: the HGO's error obeys E' = A E with A from (a1/eps, a2/eps^2)."""
    sc = paper_with("controller.kind=ppc_hgo", *LINEAR_PLANT, *FINE)
    run = harness(sc, 0.2)
    y1, y2 = observer.high_gain(*sc.controller.hgo_coefficients, sc.controller.hgo_epsilon)
    A = observer.error_matrix(y1, y2)
    np.testing.assert_allclose(np.linalg.eigvals(A), [-1 / 0.02] * 2, rtol=1e-6)
    E = np.stack([run["s0"] - run["s0_hat"], run["s1"] - run["s1_hat"]], axis=1)  # (K,2,N,2)
    k = 100
    # Euler-stepped plant and observer: exactly E_k = (I + dt A)^k E_0 ...
    step = np.linalg.matrix_power(np.eye(2) + sc.physics.timestep * A, k)
    np.testing.assert_allclose(E[k], np.einsum("ij,jnv->inv", step, E[0]), atol=1e-9)
    # ... which approaches the continuous closed form (Euler's O(dt) error, about 1 %).
    expected = np.einsum("ij,jnv->inv", scipy.linalg.expm(A * run["t"][k]), E[0])
    np.testing.assert_allclose(E[k], expected, rtol=2e-2, atol=1e-3 * np.abs(E[0]).max())


def test_adrc_estimates_a_constant_attack_and_removes_its_offset():
    """A constant bias omega = d on a lone pinned follower (double integrator, exact initial
    estimates): the ESO's error is expm(A_e t) [0, 0, d] (A_e from the bandwidth gains), and
    ADRC's position error goes to 0, while the linear baseline settles at d / k1."""
    common = (*LINEAR_PLANT, *STATIC_LEADER, *ONE_FOLLOWER, "formation.zero_offset=[1, 2]",
              "observer.initial_position=0.7",
              'attacks=[{kind: bias, robots: [2], axes: [x], amplitude: 0.8, start: 0.0, '
              'stop: 100.0}]')
    sc = paper_with("controller.kind=adrc", *common)
    horizon = 4.0
    ctrl_probe = controllers.make(sc, 1)
    assert not ctrl_probe.needs_true_state
    run = harness(sc, horizon)
    l1, l2, l3 = eso.bandwidth_gains(sc.controller.eso_bandwidth)
    Ae = eso.error_matrix(l1, l2, l3)
    np.testing.assert_allclose(np.linalg.eigvals(Ae), [-sc.controller.eso_bandwidth] * 3,
                               rtol=1e-4)
    k = 100                                                  # t = 0.1 s
    e_closed = scipy.linalg.expm(Ae * run["t"][k]) @ np.array([0.0, 0.0, 0.8])
    np.testing.assert_allclose(run["s0"][k, 0, 0] - run["s0_hat"][k, 0, 0], e_closed[0],
                               atol=2e-3)
    k1, _ = sc.controller.linear_gains
    assert abs(run["s0"][-1, 0, 0]) < 1e-3                   # ADRC: offset removed
    lin = harness(paper_with("controller.kind=linear", *common), horizon)
    np.testing.assert_allclose(lin["s0"][-1, 0, 0], 0.8 / k1, rtol=2e-2)


def test_oracle_is_handed_the_true_state_only_when_it_asks():
    sc = paper_with("controller.kind=ppc_oracle", "horizon=0.01")
    ctrl = controllers.make(sc, 7)
    assert ctrl.needs_true_state
    ctrl.reset(1)
    with pytest.raises(ValueError):
        ctrl.observe(np.zeros((1, 7, 2)))
    for kind in set(controllers.KINDS) - {"ppc_oracle"}:
        assert not controllers.make(paper_with(f"controller.kind={kind}"), 7).needs_true_state
    arrays = Simulation(sc).run().arrays
    fi = arrays["roles"] == 1
    np.testing.assert_array_equal(arrays["pos_hat"][:, fi], arrays["pos"][:, fi])


@pytest.mark.parametrize("start_at_sensed", [False, True])
@pytest.mark.parametrize("kind", sorted(registry.controllers.names()))
def test_every_controller_starts_its_estimates_where_the_scenario_says(kind, start_at_sensed):
    """Through the step loop (short): with observer.start_at_sensed each follower's first
    position estimate is its first sensed position (the initial position: no sensor effect
    here), without it observer.initial_position; the oracle's is the true state either way.
    A sensor bias tells the sensed position from the true one."""
    sc = paper_with("horizon=0.02", f"controller.kind={kind}",
                    f"observer.start_at_sensed={str(start_at_sensed).lower()}",
                    "observer.initial_position=0.3", "realism.sensor.noise_std=0.0",
                    "realism.sensor.bias=[0.01, -0.02]")
    arrays = Simulation(sc).run().arrays
    fi = arrays["roles"] == 1
    assert int(arrays["steps"]) == arrays["t"].size
    assert np.isfinite(arrays["pos_hat"][:, fi]).all() and np.isfinite(arrays["u_cmd"]).all()
    first = arrays["pos_hat"][0, fi]
    start = np.array(sc.robots.initial_position, float)[fi]
    if kind == "ppc_oracle":
        np.testing.assert_array_equal(arrays["pos_hat"][:, fi], arrays["pos"][:, fi])
    elif start_at_sensed:
        np.testing.assert_allclose(first, start + [0.01, -0.02], rtol=0, atol=1e-12)
    else:
        np.testing.assert_array_equal(first, np.full_like(first, 0.3))


def test_unknown_kind_is_a_scenario_error():
    from fptfc_mj.errors import ScenarioError

    with pytest.raises(ScenarioError, match="controller.kind"):
        paper_with("controller.kind=pid")


def test_reaching_law_closed_form_against_ode():
    """The closed form used above against a tight ODE solve (second code path)."""
    k1, k2, a = 1.0, 3.0, 0.5
    t = np.linspace(0, 0.8, 41)
    sol = solve_ivp(lambda tt, s: -sliding_mode.reaching_law(s, k1=k1, k2=k2, a=a),
                    (0, t[-1]), [2.0], t_eval=t, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(sliding_mode.reaching_solution(np.array(2.0), t, k1=k1, k2=k2,
                                                              a=a), sol.y[0], atol=1e-7)
    _ = control  # the law's pieces are exercised through the controllers above
