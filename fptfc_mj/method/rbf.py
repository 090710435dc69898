"""Gaussian RBF features (Sec. 2.4) and the network output (4.8)."""

from __future__ import annotations

import numpy as np

from fptfc_mj.method import _compile
from fptfc_mj.method._compile import scalar

#: exp(-q) rounds to 0.0 in double precision for every q beyond this (exp(-745.14) is half
#: the smallest subnormal, 2^-1075)
EXP_ZERO = 746.0


#: a quotient num / den rounds above EXP_ZERO wherever num > CUT * den (den a normal
#: positive number): CUT's margin of 2^-40 covers the rounding of the product and of the
#: quotient (2^-53 each)
CUT = EXP_ZERO * (1.0 + 2.0**-40)


def decay(num, den):
    """exp(-num / den). Its compiled twin skips the exp call where the result rounds to 0.0
    (num / den > :data:`EXP_ZERO`, where np.exp gives 0.0 too), and the division too where
    num > :data:`CUT` den shows that without it: with the paper's width c = 0.02 ~92% of the
    features of a swarm are such zeros."""
    return np.exp(-(num / den))


def _decay_twin(num, den):
    if num > CUT * den and den > 1e-300:
        return 0.0
    q = num / den
    if q > EXP_ZERO:
        return 0.0
    return np.exp(-q)


decay.jit = _compile.helper(_decay_twin)


@scalar
def feature(s0, s1, center, width):
    """One Gaussian basis function eps_j(s) = exp(-|s - N_j|^2 / (2 c^2)) of Sec. 2.4 at the
    point (s0, s1), centre (N_j, N_j), width c (scalar form: any broadcasting shapes)."""
    d0 = s0 - center
    d1 = s1 - center
    return decay(d0 * d0 + d1 * d1, 2.0 * width * width)


def features(s0: np.ndarray, s1: np.ndarray, centers: np.ndarray, width: float) -> np.ndarray:
    """The features :func:`feature` of every centre, Sec. 2.4.

    The input of each axis' network is that axis' estimated state (s0, s1); centre j is the
    point (N_j, N_j).

    Args:
        s0, s1: (batch, robots, 2) estimated position and velocity.
        centers: (J,) centre values N_j.
        width: c > 0.

    Returns:
        (batch, robots, 2, J) features.
    """
    return feature(s0[..., None], s1[..., None], centers, width)


def output(weights: np.ndarray, feats: np.ndarray) -> np.ndarray:
    """Network output r_hat = beta_hat^T eps, Eq. (4.8) (a sum over centres: the kernels
    write it as their loop over j).

    Args:
        weights: (batch, robots, 2, J).
        feats: (batch, robots, 2, J).

    Returns:
        (batch, robots, 2).
    """
    return np.vecdot(weights, feats)
