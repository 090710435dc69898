"""Graph matrices of Sec. 2.1: normalised adjacency, Laplacian L, pinning C, F = L + C."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fptfc_mj.method import _compile

# scipy.sparse (~0.3 s to import) only where a graph is kept sparse: imported by the
# functions that need it, so that the dense graphs of small formations never load it


@dataclass(frozen=True)
class GraphMatrices:
    """The followers' graph. All matrices are (followers, followers).

    Attributes:
        weights: the adjacency actually used, \\bar{A} (normalised) or A (as given).
        laplacian: L.
        pinning: C = diag(c_m), c_m = 1 when follower m has no in-neighbour (Sec. 2.1).
        F: L + C.
        F_inv: F^{-1}.
        degree: d_m, the in-degree (row sum) of the weights as given.
    """

    weights: np.ndarray
    laplacian: np.ndarray
    pinning: np.ndarray
    F: np.ndarray
    F_inv: np.ndarray
    degree: np.ndarray


def matrices(adjacency: np.ndarray, *, normalize: bool = True) -> GraphMatrices:
    """L, C and F = L + C of Sec. 2.1.

    With ``normalize`` the weights are \\bar{e}_{mn} = e_{mn} / sum_k e_{mk} where the row sum
    is non-zero, \\bar{D} = diag(1 where d_m != 0) and L = \\bar{D} - \\bar{A}, exactly as Sec. 2.1
    defines them. Without it, the weights are used as given and L = diag(d_m) - A, the
    Laplacian for which the neighbour-sum form of (4.17) and its matrix form agree.

    Args:
        adjacency: (N, N) non-negative weights, row m listing whom follower m hears.
        normalize: apply Sec. 2.1's row normalisation.
    """
    a = np.asarray(adjacency, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"adjacency must be square, got shape {a.shape}")
    degree = a.sum(axis=1)
    has_in = degree != 0
    if normalize:
        weights = np.where(has_in[:, None], a / np.where(has_in, degree, 1.0)[:, None], a)
        d = has_in.astype(float)
    else:
        weights = a
        d = degree
    laplacian = np.diag(d) - weights
    pinning = np.diag((~has_in).astype(float))
    F = laplacian + pinning
    return GraphMatrices(weights, laplacian, pinning, F, np.linalg.inv(F), degree)


def unreached(adjacency: np.ndarray) -> np.ndarray:
    """Indices of the followers not reachable from a pinned follower (those with c_m = 1).

    An edge n -> m exists when adjacency[m, n] > 0 (follower m hears n). The pinned
    followers hear the leader, so an empty result means the graph has a spanning tree
    rooted at the leader (Sec. 2.1).
    """
    a = np.asarray(adjacency, dtype=float)
    reached = a.sum(axis=1) == 0
    frontier = reached.copy()
    while frontier.any():
        new = (a[:, frontier] > 0).any(axis=1) & ~reached
        reached |= new
        frontier = new
    return np.where(~reached)[0]


def rooted_spanning_tree(adjacency: np.ndarray) -> bool:
    """Whether every follower is reachable from the pinned followers (see :func:`unreached`).

    This is the condition under which F = L + C is non-singular for non-negative weights.
    """
    return unreached(adjacency).size == 0


# --------------------------------------------------------------------------- sparse graphs
#
# For swarms the same matrices are kept sparse, so that every graph operation of a control
# step costs O(edges): F acts through a CSR product and the global reading of F^{-1} in
# (4.29) through a sparse LU solve (scipy.sparse.linalg.splu) instead of a dense inverse.
# Both act on (..., N, 2) arrays exactly as a dense F does with ``F @ x``.


def _on_robot_axis(fn, x: np.ndarray) -> np.ndarray:
    """Apply the (N, M) -> (N, M) map ``fn`` along the robot axis (-2) of ``x``."""
    x = np.asarray(x, dtype=float)
    moved = np.moveaxis(x, -2, 0)
    out = fn(np.ascontiguousarray(moved.reshape(moved.shape[0], -1)))
    return np.moveaxis(np.asarray(out).reshape(moved.shape), 0, -2)


class SparseOperator:
    """A sparse (N, N) matrix acting as ``F @ x`` on (..., N, 2) arrays."""

    def __init__(self, matrix):
        import scipy.sparse

        self.matrix = scipy.sparse.csr_array(matrix)
        self.shape = self.matrix.shape

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        return _on_robot_axis(self.matrix.__matmul__, x)

    def diagonal(self) -> np.ndarray:
        return self.matrix.diagonal()

    def sum(self, axis: int) -> np.ndarray:
        return np.asarray(self.matrix.sum(axis=axis)).ravel()

    def toarray(self) -> np.ndarray:
        return self.matrix.toarray()


class SparseInverse:
    """F^{-1} as a sparse LU factorisation: ``F_inv @ x`` solves F y = x (scipy's SuperLU);
    :meth:`solve` does the same in compiled code from the same factors."""

    def __init__(self, matrix):
        import scipy.sparse
        import scipy.sparse.linalg

        # minimum degree on F^T + F: 11 000 entries in each factor for the 1000-follower knn
        # swarm against COLAMD's 17 000, and a solve 1.2x (SuperLU) to 1.5x (compiled) faster
        self.lu = scipy.sparse.linalg.splu(scipy.sparse.csc_matrix(matrix),
                                           permc_spec="MMD_AT_PLUS_A")
        self.shape = matrix.shape
        self._factors = None

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        return _on_robot_axis(self.lu.solve, x)

    def factors(self) -> tuple[np.ndarray, ...]:
        """The factors as arrays for :func:`lu_solve` (see :func:`lu_arrays`), made once."""
        if self._factors is None:
            self._factors = lu_arrays(self.lu)
        return self._factors

    def solve(self, x: np.ndarray) -> np.ndarray:
        """F^{-1} x for x (B, N, 2): :func:`lu_solve` (compiled; needs numba)."""
        x = np.ascontiguousarray(x, dtype=float)
        if x.ndim != 3 or x.shape[1:] != (self.shape[0], 2):
            raise ValueError(f"solve takes (batch, {self.shape[0]}, 2), got {x.shape}")
        return lu_solve(x, *self.factors())


def lu_arrays(lu) -> tuple[np.ndarray, ...]:
    """A ``scipy.sparse.linalg.splu`` factorisation Pr F Pc = L U as the arrays of
    :func:`lu_solve`: (perm_r, perm_c, L's strictly lower part in CSR (indptr, indices,
    data), U's strictly upper part in CSR, U's diagonal). L's unit diagonal is implied (SuperLU
    stores it as ones)."""
    import scipy.sparse

    lower = scipy.sparse.csr_array(scipy.sparse.tril(lu.L, -1))
    upper = scipy.sparse.csr_array(scipy.sparse.triu(lu.U, 1))
    if not np.array_equal(lu.L.diagonal(), np.ones(lu.shape[0])):
        raise ValueError("the LU factor L has no unit diagonal")
    for m in (lower, upper):
        m.sort_indices()
    i64 = np.int64
    return (lu.perm_r.astype(i64), lu.perm_c.astype(i64),
            lower.indptr.astype(i64), lower.indices.astype(i64), lower.data.astype(float),
            upper.indptr.astype(i64), upper.indices.astype(i64), upper.data.astype(float),
            np.ascontiguousarray(lu.U.diagonal(), dtype=float))


@_compile.kernel
def lu_solve(x, perm_r, perm_c, Lp, Li, Lx, Up, Ui, Ux, Ud):
    """y = F^{-1} x along the robot axis of x (B, N, 2), from the factors of
    :func:`lu_arrays` (Pr F Pc = L U): z = Pr x, forward substitution with L, back
    substitution with U, y = Pc z. Row-oriented, both axes' sums carried together (two
    independent chains: 1.5x faster than one per axis here); equal to SuperLU's solve up to
    rounding (~1e-15 relative)."""
    B, N = x.shape[0], x.shape[1]
    y = np.empty((B, N, 2))
    z = np.empty((N, 2))
    for b in range(B):
        for i in range(N):
            z[perm_r[i], 0] = x[b, i, 0]
            z[perm_r[i], 1] = x[b, i, 1]
        for i in range(N):                        # L z' = z, unit diagonal
            a0 = z[i, 0]
            a1 = z[i, 1]
            for e in range(Lp[i], Lp[i + 1]):
                a0 -= Lx[e] * z[Li[e], 0]
                a1 -= Lx[e] * z[Li[e], 1]
            z[i, 0] = a0
            z[i, 1] = a1
        for i in range(N - 1, -1, -1):            # U z'' = z'
            a0 = z[i, 0]
            a1 = z[i, 1]
            for e in range(Up[i], Up[i + 1]):
                a0 -= Ux[e] * z[Ui[e], 0]
                a1 -= Ux[e] * z[Ui[e], 1]
            z[i, 0] = a0 / Ud[i]
            z[i, 1] = a1 / Ud[i]
        for i in range(N):
            y[b, i, 0] = z[perm_c[i], 0]
            y[b, i, 1] = z[perm_c[i], 1]
    return y


def sparse_matrices(count: int, edges: np.ndarray, *, normalize: bool = True) -> GraphMatrices:
    """:func:`matrices` of the graph given as an edge list, kept sparse.

    Args:
        count: N, the number of followers.
        edges: (E, 3) rows (m, n, w): follower m hears follower n with weight w, 0-based.
        normalize: apply Sec. 2.1's row normalisation.

    Returns:
        GraphMatrices whose ``weights``, ``laplacian``, ``pinning`` are CSR arrays, ``F`` a
        :class:`SparseOperator` and ``F_inv`` a :class:`SparseInverse`.
    """
    import scipy.sparse

    e = np.asarray(edges, dtype=float).reshape(-1, 3)
    rows, cols, w = e[:, 0].astype(int), e[:, 1].astype(int), e[:, 2]
    a = scipy.sparse.csr_array((w, (rows, cols)), shape=(count, count))
    degree = np.asarray(a.sum(axis=1)).ravel()
    has_in = degree != 0
    if normalize:
        scale = np.where(has_in, 1.0 / np.where(has_in, degree, 1.0), 1.0)
        weights = scipy.sparse.csr_array(scipy.sparse.diags_array(scale) @ a)
        d = has_in.astype(float)
    else:
        weights, d = a, degree
    laplacian = scipy.sparse.csr_array(scipy.sparse.diags_array(d) - weights)
    pinning = scipy.sparse.csr_array(scipy.sparse.diags_array((~has_in).astype(float)))
    F = scipy.sparse.csr_array(laplacian + pinning)
    weights, laplacian, pinning, F = (_frozen(m) for m in (weights, laplacian, pinning, F))
    return GraphMatrices(weights, laplacian, pinning, SparseOperator(F), SparseInverse(F), degree)


def _frozen(m):
    """``m`` in canonical form (each row's columns sorted, no duplicates) with read-only
    buffers: the scenario's matrices are cached and shared, and scipy canonicalises a CSR in
    place on a read such as ``abs(m)``, which would reorder the terms of every later row sum
    (the compiled products add a row in stored order)."""
    m.sum_duplicates()
    for a in (m.indptr, m.indices, m.data):
        a.flags.writeable = False
    return m


def reached_from_pinned(count: int, edges: np.ndarray) -> np.ndarray:
    """(N,) bool: which followers the pinned ones (no in-neighbour) reach; edge list form
    of :func:`rooted_spanning_tree` (edges 0-based (m, n, w): m hears n)."""
    import scipy.sparse
    import scipy.sparse.csgraph

    e = np.asarray(edges, dtype=float).reshape(-1, 3)
    rows, cols = e[:, 0].astype(int), e[:, 1].astype(int)
    pinned = np.ones(count, bool)
    pinned[rows] = False
    # a virtual root (index count) links to every pinned follower; edge n -> m if m hears n
    src = np.concatenate([cols, np.full(pinned.sum(), count)])
    dst = np.concatenate([rows, np.where(pinned)[0]])
    g = scipy.sparse.csr_array((np.ones(src.size), (src, dst)), shape=(count + 1, count + 1))
    order = scipy.sparse.csgraph.breadth_first_order(g, count, directed=True,
                                                     return_predecessors=False)
    reached = np.zeros(count + 1, bool)
    reached[order] = True
    return reached[:count]


def csr_arrays(matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(indptr, indices, data) of ``matrix`` for a compiled graph product, or None where it
    is not a matrix (a :class:`SparseInverse`, which only solves).

    A dense array keeps every entry, zeros included, so that a compiled row sum adds the
    same terms as ``F @ x`` does.
    """
    if isinstance(matrix, SparseInverse):
        return None
    if isinstance(matrix, SparseOperator):
        m = matrix.matrix
        return (m.indptr.astype(np.int64), m.indices.astype(np.int64),
                m.data.astype(float))
    a = np.asarray(matrix, dtype=float)
    n, k = a.shape
    return (np.arange(0, n * k + 1, k, dtype=np.int64), np.tile(np.arange(k, dtype=np.int64), n),
            np.ascontiguousarray(a).ravel())
