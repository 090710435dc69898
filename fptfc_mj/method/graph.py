"""Graph matrices of Sec. 2.1: normalised adjacency, Laplacian L, pinning C, F = L + C."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
