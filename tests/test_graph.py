import numpy as np
import pytest

from fptfc_mj.method import graph

PAPER_A = np.array([
    [0, 0, 0, 0, 0, 0, 0],
    [0.8, 0, 0.7, 0, 0, 0, 0],
    [0.6, 0, 0, 0.9, 0, 0, 0],
    [0, 0.5, 0, 0, 0.3, 0, 0],
    [0, 0, 0.4, 0, 0, 0.2, 0],
    [0, 0, 0, 0.6, 0, 0, 0.55],
    [0, 0, 0, 0, 0.95, 0, 0],
])


def test_normalised_matrices_by_hand():
    g = graph.matrices(PAPER_A, normalize=True)
    # Row sums by hand: 0, 1.5, 1.5, 0.8, 0.6, 1.15, 0.95.
    F = np.array([
        [1, 0, 0, 0, 0, 0, 0],
        [-0.8 / 1.5, 1, -0.7 / 1.5, 0, 0, 0, 0],
        [-0.6 / 1.5, 0, 1, -0.9 / 1.5, 0, 0, 0],
        [0, -0.5 / 0.8, 0, 1, -0.3 / 0.8, 0, 0],
        [0, 0, -0.4 / 0.6, 0, 1, -0.2 / 0.6, 0],
        [0, 0, 0, -0.6 / 1.15, 0, 1, -0.55 / 1.15],
        [0, 0, 0, 0, -1, 0, 1],
    ])
    np.testing.assert_allclose(g.F, F, atol=1e-15)
    np.testing.assert_array_equal(np.diag(g.pinning), [1, 0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(g.laplacian.sum(axis=1), [0, 0, 0, 0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(g.F_inv @ F, np.eye(7), atol=1e-12)
    np.testing.assert_allclose(g.degree, [0, 1.5, 1.5, 0.8, 0.6, 1.15, 0.95])


def test_as_given_matrices_by_hand():
    g = graph.matrices(PAPER_A, normalize=False)
    expected_L = np.diag([0, 1.5, 1.5, 0.8, 0.6, 1.15, 0.95]) - PAPER_A
    np.testing.assert_allclose(g.laplacian, expected_L)
    np.testing.assert_allclose(g.F, expected_L + np.diag([1, 0, 0, 0, 0, 0, 0]))


def test_spanning_tree():
    assert graph.rooted_spanning_tree(PAPER_A)
    broken = PAPER_A.copy()
    broken[6] = 0           # follower 7 hears nobody: now pinned itself, still rooted
    assert graph.rooted_spanning_tree(broken)
    cut = PAPER_A.copy()
    cut[:, :] = 0
    cut[1, 2] = 1           # 2 hears 3, 3 hears 2: a cycle with no pinned root
    cut[2, 1] = 1
    cut[3:, 0] = 1
    assert not graph.rooted_spanning_tree(cut)


def test_not_square_rejected():
    with pytest.raises(ValueError):
        graph.matrices(np.zeros((2, 3)))
