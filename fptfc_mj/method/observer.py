"""The NN observer (4.7), its weight law (4.10) and the error system (4.4)-(4.5)."""

from __future__ import annotations

import numpy as np

from fptfc_mj.method._compile import scalar


def error_matrix(y1: float, y2: float) -> np.ndarray:
    """A_m of (4.4): [[-y1, 1], [-y2, 0]], the observer error system matrix."""
    return np.array([[-y1, 1.0], [-y2, 0.0]])


def lyapunov_R(A: np.ndarray, S: np.ndarray | None = None) -> np.ndarray:
    """R_m solving A^T R + R A = -S, Eq. (4.5) (S = I by default).

    Solved as the linear system it is on vec(R) (column-major):
    (I (x) A^T + A^T (x) I) vec(R) = -vec(S), 4 unknowns for the 2x2 A_m; numpy alone (the
    Bartels-Stewart solve of scipy.linalg gives the same R to rounding and costs ~0.1 s of
    imports).
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    S = np.eye(n) if S is None else np.asarray(S, dtype=float)
    eye = np.eye(n)
    M = np.kron(eye, A.T) + np.kron(A.T, eye)
    return np.linalg.solve(M, -S.flatten(order="F")).reshape(n, n, order="F")


def weight_gain(y1: float, y2: float) -> float:
    """The scalar N_m^T Y_m^{-1} N_m of (4.10) with N_m = [1, 0]^T and Y_m = diag(y1, y2).

    Interpretation: (4.10) writes (E_{m,0} N_m^T Y_m^{-1}) eps(s_hat); with Y_m diagonal
    (as Theorem 4.3 states) its only entry acting on the position error is 1 / y1.
    """
    N = np.array([1.0, 0.0])
    return float(N @ np.linalg.inv(np.diag([y1, y2])) @ N)


@scalar
def observer_rhs(s0_hat, s1_hat, w, u, r1_hat, r2_hat, y1: float, y2: float):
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


@scalar
def weight_rate(beta, feat, innovation, xi: float, alpha: float, gain: float):
    """Weight law (4.10) for one weight: d beta_j/dt = Xi gain E_{m,0} eps_j(s_hat) - alpha
    beta_j (scalar form; :func:`weight_rhs` applies it to whole networks)."""
    return xi * gain * innovation * feat - alpha * beta


def weight_rhs(beta, feats, innovation, *, xi: float, alpha: float, gain: float):
    """Weight law (4.10): d beta/dt = Xi (E_{m,0} N^T Y^{-1}) eps(s_hat) - alpha beta, for
    every weight of the networks (:func:`weight_rate`).

    Args:
        beta: (batch, robots, 2, J) weights of one network n.
        feats: (batch, robots, 2, J) features eps_{m,n}(s_hat).
        innovation: (batch, robots, 2) E_{m,0} = w - w_hat.
        xi: Xi as a multiple of the identity.
        alpha: alpha_{m,n}.
        gain: N^T Y^{-1} N from :func:`weight_gain`.
    """
    return weight_rate(beta, feats, innovation[..., None], xi, alpha, gain)


def high_gain(a1: float, a2: float, epsilon: float) -> tuple[float, float]:
    """Gains (y1, y2) = (a1 / epsilon, a2 / epsilon^2) of a high-gain observer of the form
    (4.7) without networks: the error system's poles are those of s^2 + a1 s + a2 scaled by
    1 / epsilon (a1 = 2, a2 = 1: a double pole at -1 / epsilon)."""
    return a1 / epsilon, a2 / epsilon**2


def gain_norm_sq(y1: float, y2: float) -> float:
    """||N_m^T Y_m^{-1}||^2 of Theorem 4.3, N_m = [1, 0]^T, Y_m = diag(y1, y2): 1 / y1^2."""
    return float(np.sum((np.array([1.0, 0.0]) @ np.linalg.inv(np.diag([y1, y2]))) ** 2))


def rate_K1(A: np.ndarray, S: np.ndarray, alpha: np.ndarray, xi: float, y1: float,
            y2: float) -> tuple[float, float, np.ndarray]:
    """K_1 of (4.15), the decay rate of the observer's Lyapunov function (4.11).

    K_1 = min{ lambda_min((S - 5 I) / 2) / lambda_max(R),
               (2 alpha_n - ||N^T Y^{-1}||^2) / (2 lambda_max(Xi^{-1})), n = 1, 2 }
    with R from (4.5) for this S. Interpretation: the paper names singular values; the
    proof needs (S - 5 I)/2 positive definite (Remark 4.4), which its smallest eigenvalue
    shows (a singular value is positive for any S). Every follower has the same gains here,
    so the minimum over m is the value of one follower.

    Args:
        A: (2, 2) A_m of (4.4).
        S: (2, 2) the designer's S_m of (4.5), symmetric positive definite.
        alpha: (2,) alpha_{m,1}, alpha_{m,2}.
        xi: Xi_{m,n} as a multiple of the identity.
        y1, y2: observer gains.

    Returns:
        (K_1, the observer term, the (2,) weight terms).
    """
    R = lyapunov_R(A, S)
    observer_term = float(np.linalg.eigvalsh(0.5 * (S - 5.0 * np.eye(2))).min()
                          / np.linalg.eigvalsh(R).max())
    weight_terms = (2.0 * np.asarray(alpha, float) - gain_norm_sq(y1, y2)) / (2.0 / xi)
    return min(observer_term, float(weight_terms.min())), observer_term, weight_terms
