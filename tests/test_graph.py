import numpy as np
import pytest
import scipy.sparse

from fptfc_mj.method import _compile, graph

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


needs_numba = pytest.mark.skipif(_compile.numba is None, reason="numba is not installed")


def _pivoting_matrix(n: int, seed: int) -> scipy.sparse.csr_array:
    """A sparse non-symmetric (n, n) matrix whose LU needs row pivoting (small diagonal)."""
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(0, n, 4 * n), rng.integers(0, n, 4 * n)
    a = scipy.sparse.csr_array((rng.uniform(0.0, 1.0, 4 * n), (rows, cols)), shape=(n, n))
    return scipy.sparse.csr_array(a + scipy.sparse.diags_array(rng.uniform(1e-3, 1e-2, n))
                                  + scipy.sparse.diags_array(np.ones(n - 1), offsets=1))


@needs_numba
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_lu_solve_equals_scipys_solve(seed):
    """The compiled substitutions with SuperLU's factors against SuperLU's own solve and a
    dense solve, on a matrix whose factors permute both rows and columns."""
    a = _pivoting_matrix(300, seed)
    inv = graph.SparseInverse(a)
    assert not np.array_equal(inv.lu.perm_r, np.arange(300))
    assert not np.array_equal(inv.lu.perm_c, np.arange(300))
    x = np.random.default_rng(seed + 10).normal(size=(3, 300, 2))
    got = inv.solve(x)
    scale = np.abs(got).max()
    np.testing.assert_allclose(got, inv @ x, rtol=0, atol=1e-12 * scale)
    dense = np.linalg.solve(a.toarray(), np.moveaxis(x, 1, 0).reshape(300, -1))
    np.testing.assert_allclose(got, np.moveaxis(dense.reshape(300, 3, 2), 0, 1), rtol=0,
                               atol=1e-10 * scale)
    with pytest.raises(ValueError, match="solve takes"):
        inv.solve(x[..., :1])


@needs_numba
def test_compiled_lu_solve_of_a_swarm_graph():
    """F^{-1} of a generated 1000-follower knn swarm (as scenarios/swarm_1000.yaml): the
    compiled solve equals SuperLU's to 1e-12 and F times it gives x back."""
    from fptfc_mj.scenario.schema import Swarm
    from fptfc_mj.scenario.swarm import edges, shape_expressions, slot_positions

    sw = Swarm(followers=1000, topology="knn", k=4, shape="grid", spacing=0.3, seed=0)
    pairs = edges(sw, slot_positions(sw, shape_expressions(sw)[0]))
    g = graph.sparse_matrices(1000, np.column_stack([pairs, np.ones(len(pairs))]))
    x = np.random.default_rng(2).normal(size=(1, 1000, 2))
    got = g.F_inv.solve(x)
    np.testing.assert_allclose(got, g.F_inv @ x, rtol=0, atol=1e-12 * np.abs(got).max())
    np.testing.assert_allclose(g.F @ got, x, rtol=0, atol=1e-10)


def test_sparse_matrices_are_canonical_and_no_read_changes_them():
    """graph_matrices is cached, so one object serves check and run: scipy's abs() and
    sum_duplicates() sort a CSR's indices in place, which reordered the compiled row sums of
    every later run of the process (swarm_100 moved by 1e-13 once check read |F|)."""
    rng = np.random.default_rng(3)
    pairs = [(m, n) for m in range(1, 40) for n in rng.choice(m, size=min(m, 3), replace=False)]
    e = np.array([(m, n, 1.0) for m, n in pairs])[rng.permutation(len(pairs))]
    g = graph.sparse_matrices(40, e)
    for m in (g.weights, g.laplacian, g.pinning, g.F.matrix):
        before = [m.indptr.copy(), m.indices.copy(), m.data.copy()]
        for i in range(m.shape[0]):
            row = m.indices[m.indptr[i]:m.indptr[i + 1]]
            assert (np.diff(row) > 0).all()                 # sorted, no duplicates
        abs(m).sum(axis=1)
        m.sum_duplicates()
        assert all((a == b).all() for a, b in zip(before, (m.indptr, m.indices, m.data)))
        assert not any(a.flags.writeable for a in (m.indptr, m.indices, m.data))


def test_the_cached_dense_matrices_are_read_only():
    """derived.graph_matrices is cached and shared by check, the core and the figures, so
    an in-place write would change every later run of the process: it raises instead."""
    from fptfc_mj.scenario import load
    from fptfc_mj.scenario.derived import graph_matrices

    g = graph_matrices(load("paper"))
    for name in ("weights", "laplacian", "pinning", "F", "F_inv", "degree"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(g, name)[0, ...] = 0.0
