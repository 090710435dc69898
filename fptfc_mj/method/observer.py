"""The NN observer (4.7), its weight law (4.10) and the error system (4.4)-(4.5)."""

from __future__ import annotations

import numpy as np
import scipy.linalg


def error_matrix(y1: float, y2: float) -> np.ndarray:
    """A_m of (4.4): [[-y1, 1], [-y2, 0]], the observer error system matrix."""
    return np.array([[-y1, 1.0], [-y2, 0.0]])


def lyapunov_R(A: np.ndarray, S: np.ndarray | None = None) -> np.ndarray:
    """R_m solving A^T R + R A = -S, Eq. (4.5) (S = I by default)."""
    S = np.eye(A.shape[0]) if S is None else S
    return scipy.linalg.solve_continuous_lyapunov(A.T, -S)


def weight_gain(y1: float, y2: float) -> float:
    """The scalar N_m^T Y_m^{-1} N_m of (4.10) with N_m = [1, 0]^T and Y_m = diag(y1, y2).

    Interpretation: (4.10) writes (E_{m,0} N_m^T Y_m^{-1}) eps(s_hat); with Y_m diagonal
    (as Theorem 4.3 states) its only entry acting on the position error is 1 / y1.
    """
    N = np.array([1.0, 0.0])
    return float(N @ np.linalg.inv(np.diag([y1, y2])) @ N)


def observer_rhs(s0_hat, s1_hat, w, u, r1_hat, r2_hat, *, y1: float, y2: float):
    """Observer (4.7): estimated-state derivatives.

    ds0_hat/dt = s1_hat + r1_hat + y1 (w - w_hat)
    ds1_hat/dt = r2_hat + u + y2 (w - w_hat),  w_hat = s0_hat.

    Interpretation: (4.7)'s third line "dw_hat/dt = s0_hat" is read as w_hat = s0_hat, the
    observer's output (N_m^T s_hat in the compact form after (4.8)).

    Args:
        s0_hat, s1_hat: (batch, robots, 2) estimates.
        w: (batch, robots, 2) measured positions.
        u: (batch, robots, 2) the input the observer is driven by (mu, or mu + omega under the
            paper's matched assumption).
        r1_hat, r2_hat: (batch, robots, 2) network outputs (4.8).
    """
    innovation = w - s0_hat
    return s1_hat + r1_hat + y1 * innovation, r2_hat + u + y2 * innovation


def weight_rhs(beta, feats, innovation, *, xi: float, alpha: float, gain: float):
    """Weight law (4.10): d beta/dt = Xi (E_{m,0} N^T Y^{-1}) eps(s_hat) - alpha beta.

    Args:
        beta: (batch, robots, 2, J) weights of one network n.
        feats: (batch, robots, 2, J) features eps_{m,n}(s_hat).
        innovation: (batch, robots, 2) E_{m,0} = w - w_hat.
        xi: Xi as a multiple of the identity.
        alpha: alpha_{m,n}.
        gain: N^T Y^{-1} N from :func:`weight_gain`.
    """
    return xi * gain * innovation[..., None] * feats - alpha * beta


def high_gain(a1: float, a2: float, epsilon: float) -> tuple[float, float]:
    """Gains (y1, y2) = (a1 / epsilon, a2 / epsilon^2) of a high-gain observer of the form
    (4.7) without networks: the error system's poles are those of s^2 + a1 s + a2 scaled by
    1 / epsilon (a1 = 2, a2 = 1: a double pole at -1 / epsilon)."""
    return a1 / epsilon, a2 / epsilon**2
