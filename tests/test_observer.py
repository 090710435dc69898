import numpy as np
import pytest
import scipy.linalg

from fptfc_mj.method import observer, rbf


@pytest.mark.parametrize("y1, y2", [(1.0, 50.0), (0.3, 2.0), (4.0, 0.5)])
def test_lyapunov_R_against_scipys_solve(y1, y2):
    """The Kronecker solve of (4.5) against scipy's Bartels-Stewart solve, and the
    equation itself: A^T R + R A = -S."""
    A = observer.error_matrix(y1, y2)
    S = np.array([[2.0, 0.3], [0.3, 1.0]])
    R = observer.lyapunov_R(A, S)
    np.testing.assert_allclose(R, scipy.linalg.solve_continuous_lyapunov(A.T, -S),
                               rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(A.T @ R + R @ A, -S, rtol=0, atol=1e-12)
    np.testing.assert_allclose(R, R.T, rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(R) > 0)
    np.testing.assert_allclose(observer.lyapunov_R(A),
                               scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(2)),
                               rtol=1e-12, atol=1e-14)


def test_observer_poles_are_the_papers():
    eig = np.linalg.eigvals(observer.error_matrix(1.0, 50.0))
    np.testing.assert_allclose(sorted(eig.imag), [-np.sqrt(49.75), np.sqrt(49.75)])
    np.testing.assert_allclose(eig.real, [-0.5, -0.5])


def test_weight_gain_is_one_over_y1():
    assert observer.weight_gain(4.0, 50.0) == 0.25


def test_observer_error_follows_linear_error_system():
    """Plant without nonlinearity and a network that outputs 0: (4.9) is E' = A E exactly,
    so Euler-stepped plant and observer give E_k = (I + dt A)^k E_0 and approach expm(A t)."""
    y1, y2, dt, n = 1.0, 50.0, 1e-4, 20000
    rng = np.random.default_rng(3)
    s0, s1 = rng.normal(size=(1, 3, 2)), rng.normal(size=(1, 3, 2))
    h0, h1 = np.zeros_like(s0), np.zeros_like(s1)
    E0 = np.stack([s0 - h0, s1 - h1])
    zero = np.zeros_like(s0)
    for k in range(n):
        u = np.sin(0.01 * k) * np.ones_like(s0)
        d0, d1 = observer.observer_rhs(h0, h1, s0, u, zero, zero, y1=y1, y2=y2)
        s0, s1 = s0 + dt * s1, s1 + dt * u
        h0, h1 = h0 + dt * d0, h1 + dt * d1
    A = observer.error_matrix(y1, y2)
    E = np.stack([s0 - h0, s1 - h1])
    flat = E0.reshape(2, -1)
    np.testing.assert_allclose(E.reshape(2, -1),
                               np.linalg.matrix_power(np.eye(2) + dt * A, n) @ flat, atol=1e-10)
    # Euler's global error on this oscillator is O(dt): about 0.5 % here.
    np.testing.assert_allclose(E.reshape(2, -1), scipy.linalg.expm(A * n * dt) @ flat,
                               rtol=1e-2, atol=1e-3)


def test_weight_law_closed_form():
    """Constant innovation and features: beta' = c - alpha beta, beta(t) = c/alpha (1 - e^-at)."""
    feats = rbf.features(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.array([0.0, 0.01]), 0.02)
    innovation = np.full((1, 1, 2), 0.3)
    beta = np.zeros((1, 1, 2, 2))
    dt, n, alpha, xi, gain = 1e-4, 10000, 2.8, 1.5, 1.0
    for _ in range(n):
        beta = beta + dt * observer.weight_rhs(beta, feats, innovation, xi=xi, alpha=alpha,
                                               gain=gain)
    c = xi * gain * 0.3 * feats
    np.testing.assert_allclose(beta, c / alpha * (1 - np.exp(-alpha * n * dt)), rtol=2e-4)


def test_rbf_features_closed_form():
    f = rbf.features(np.array([[[0.01, 8.0]]]), np.array([[[0.0, 8.0]]]),
                     np.array([0.0, 8.0]), 0.02)
    np.testing.assert_allclose(f[0, 0, 0], [np.exp(-0.0001 / 0.0008), np.exp(-128 / 0.0008)])
    np.testing.assert_allclose(f[0, 0, 1], [0.0, 1.0])
    w = np.array([[[[2.0, 3.0], [1.0, -1.0]]]])
    np.testing.assert_allclose(rbf.output(w, f)[0, 0], [2.0 * f[0, 0, 0, 0], -1.0])
