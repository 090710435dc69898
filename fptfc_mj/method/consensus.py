"""Linear consensus formation tracking for double integrators (Ren & Beard form).

The baseline law with local gains only (each follower divides by its own d_m + c_m):

    mu_m = s_{0,2} + l_{m,2} - (k1 e_{m,0} + k2 e_{m,1}) / (d_m + c_m),

with e_{m,tau} the consensus errors (4.17) built from estimated states. On the nominal
double integrator with exact states, the stacked deviation x = s - 1 s_0 - l obeys
d^2x/dt^2 = -D^{-1} F (k1 x + k2 dx/dt), D = diag(d_m + c_m) = diag(F): every eigenvalue lambda
of D^{-1} F gives the pair of roots of s^2 + k2 lambda s + k1 lambda (:func:`closed_loop`).
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.method._compile import scalar


def local_gain(F: np.ndarray) -> np.ndarray:
    """(N,) 1 / (d_m + c_m), the local normalisation; d_m + c_m is the diagonal of F = L + C
    (a dense array or a :class:`fptfc_mj.method.graph.SparseOperator`, a swarm's)."""
    return 1.0 / F.diagonal()


def linear_law(e0, e1, *, s0_acc, offset_acc, inv_degree, k1: float, k2: float):
    """mu = s_{0,2} + l_2 - (k1 e0 + k2 e1) / (d + c) for every follower
    (:func:`linear_input`).

    Args:
        e0, e1: (batch, N, 2) consensus errors (4.17), m and m/s.
        s0_acc: (batch, 1, 2) leader acceleration, m/s^2.
        offset_acc: (batch, N, 2) l_{m,2}, m/s^2.
        inv_degree: (N,) from :func:`local_gain`.
        k1: position gain, 1/s^2. k2: velocity gain, 1/s.
    """
    return linear_input(e0, e1, s0_acc, offset_acc, inv_degree[:, None], k1, k2)


@scalar
def linear_input(e0, e1, s0_acc, offset_acc, inv_degree, k1: float, k2: float):
    """The linear consensus law per follower and axis: s_{0,2} + l_{m,2} - inv_degree
    (k1 e0 + k2 e1), inv_degree = 1 / (d_m + c_m)."""
    return s0_acc + offset_acc - inv_degree * (k1 * e0 + k2 * e1)


def closed_loop(F: np.ndarray, k1: float, k2: float) -> np.ndarray:
    """(2N, 2N) matrix of the nominal closed loop d/dt [x; dx/dt] for one axis, exact states:
    [[0, I], [-k1 M, -k2 M]] with M = D^{-1} F."""
    n = F.shape[0]
    M = local_gain(F)[:, None] * F
    return np.block([[np.zeros((n, n)), np.eye(n)], [-k1 * M, -k2 * M]])
