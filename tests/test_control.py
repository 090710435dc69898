import numpy as np

from fptfc_mj.method import control, graph
from tests.test_graph import PAPER_A


def test_consensus_error_matches_neighbour_sum_form():
    """(4.17): matrix form against the neighbour-by-neighbour sum, a plain loop."""
    g = graph.matrices(PAPER_A)
    rng = np.random.default_rng(0)
    x, x0, off = rng.normal(size=(2, 7, 2)), rng.normal(size=(2, 1, 2)), rng.normal(size=(2, 7, 2))
    e = control.consensus_error(g.F, x, x0, off)
    a, c = g.weights, np.diag(g.pinning)
    for b in range(2):
        for m in range(7):
            s = sum(a[m, n] * (x[b, m] - off[b, m] - x[b, n] + off[b, n]) for n in range(7))
            s = s + c[m] * (x[b, m] - x0[b, 0] - off[b, m])
            np.testing.assert_allclose(e[b, m], s, atol=1e-14)


def test_transform_is_guarded_and_counts_clips():
    sigma = np.array([[[0.0, 0.5], [1.0, -3.0]]])
    bar, eps, clipped = control.transform(sigma, 1.0, 1e-6)
    assert np.isfinite(eps).all()
    np.testing.assert_array_equal(clipped, [[[False, False], [True, True]]])
    np.testing.assert_allclose(eps[0, 0], [0.0, np.log(3.0)])
    np.testing.assert_allclose(bar, sigma)


def test_control_law_gives_the_designed_sliding_dynamics():
    """With zero NN weights, substituting (4.29) into (4.18) must give
    d sigma/dt = -K sigma - varrho eps (the cancellation behind (4.30)). The derivative is
    built from the observer (4.7) and the reference derivatives, independently of (4.29)."""
    from fptfc_mj.method import observer

    g = graph.matrices(PAPER_A)
    rng = np.random.default_rng(1)
    B, N = 3, 7
    s0h, s1h, w = (rng.normal(size=(B, N, 2)) for _ in range(3))
    lead = rng.normal(size=(B, 3, 2))
    off = rng.normal(size=(B, N, 3, 2))
    gamma, varrho, rho, rho_dot, y1, y2 = 5.0, 1.5, 9.0, -4.5, 1.0, 50.0
    zeros_w = np.zeros((B, N, 2, 7))
    feats = rng.uniform(size=(B, N, 2, 7))
    e0 = control.consensus_error(g.F, s0h, lead[:, None, 0], off[:, :, 0])
    e1 = control.consensus_error(g.F, s1h, lead[:, None, 1], off[:, :, 1])
    sigma = control.sliding_surface(e0, e1, gamma)
    _, eps, _ = control.transform(sigma, rho, 1e-9)
    K = control.envelope_rate(rho, rho_dot)
    mu = control.control_law(
        eps=eps, e1=e1, sigma=sigma, h2=control.formation_term(g.F, off[:, :, 2]),
        innovation=w - s0h, s0_acc=lead[:, None, 2], beta1=zeros_w, beta2=zeros_w,
        feats=feats, F_inv=g.F_inv, gamma=gamma, chi1=10.0, chi2=10.0, varrho=varrho, K=K,
        y1=y1, y2=y2)
    zero = np.zeros_like(s0h)
    d0, d1 = observer.observer_rhs(s0h, s1h, w, mu, zero, zero, y1=y1, y2=y2)
    de0 = g.F @ (d0 - lead[:, None, 1] - off[:, :, 1])
    de1 = g.F @ (d1 - lead[:, None, 2] - off[:, :, 2])
    np.testing.assert_allclose(gamma * de0 + de1, -K * sigma - varrho * eps, atol=1e-10)


def test_received_form_equals_matrix_form_when_delivered_unchanged():
    g = graph.matrices(PAPER_A)
    rng = np.random.default_rng(4)
    x, x0, off = rng.normal(size=(2, 7, 2)), rng.normal(size=(2, 1, 2)), rng.normal(size=(2, 7, 2))
    np.testing.assert_allclose(control.consensus_error(g.F, x, x0, off, x),
                               control.consensus_error(g.F, x, x0, off), atol=1e-14)
    # A stale copy of follower 3's state changes only its out-neighbours' errors.
    recv = x.copy()
    recv[:, 2] += 1.0
    changed = ~np.isclose(control.consensus_error(g.F, x, x0, off, recv),
                          control.consensus_error(g.F, x, x0, off)).all(axis=(0, 2))
    np.testing.assert_array_equal(changed, g.weights[:, 2] > 0)
