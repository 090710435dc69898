import numpy as np
import scipy.linalg

from fptfc_mj.method import observer, rbf


def test_lyapunov_R_against_kronecker_solve():
    A = observer.error_matrix(1.0, 50.0)
    S = np.array([[2.0, 0.3], [0.3, 1.0]])
    R = observer.lyapunov_R(A, S)
    # Second code path: vec(A^T R + R A) = (I (x) A^T + A^T (x) I) vec(R) = -vec(S).
    M = np.kron(np.eye(2), A.T) + np.kron(A.T, np.eye(2))
    R2 = np.linalg.solve(M, -S.flatten(order="F")).reshape(2, 2, order="F")
    np.testing.assert_allclose(R, R2, rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(R) > 0)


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
