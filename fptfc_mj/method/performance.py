"""Finite-time performance functions rho(t) and their analytic derivatives.

Two forms:
- :func:`power`: Definition 2.1, Eq. (2.1), rho = (rho0 - rho_inf)(1 - t/T)^k + rho_inf.
- :func:`exponential`: the Sec. 5 form,
  theta(t) = (theta0 - t/T) b^(1 - T/(T - t)) + theta_T for t < T, theta_T after.
"""

from __future__ import annotations

import numpy as np


def power(t, *, span: float, rho_inf: float, T: float, k: float):
    """Eq. (2.1). Returns (rho, rho_dot) with the shape of ``t``.

    Args:
        t: times, s.
        span: rho_0 - rho_inf > 0.
        rho_inf: steady-state value.
        T: convergence time T_phi, s.
        k: exponent >= 1.
    """
    t = np.asarray(t, dtype=float)
    before = t < T
    x = np.where(before, 1.0 - t / T, 0.0)
    rho = np.where(before, span * x**k + rho_inf, rho_inf)
    rho_dot = np.where(before, -span * k / T * x ** (k - 1.0), 0.0)
    return rho, rho_dot


def exponential(t, *, theta0: float, theta_T: float, T: float, base: float):
    """The Sec. 5 performance function. Returns (rho, rho_dot) with the shape of ``t``.

    rho(0) = theta0 + theta_T and rho -> theta_T as t -> T (the factor b^(1 - T/(T - t))
    falls to zero faster than any power of T - t), so rho is C^1 at T with rho_dot(T) = 0.

    Args:
        t: times, s.
        theta0: theta_{sigma,0}.
        theta_T: theta_{sigma,T_phi}, the steady-state bound.
        T: T_phi, s.
        base: b > 1.
    """
    t = np.asarray(t, dtype=float)
    before = t < T
    gap = np.where(before, T - t, 1.0)
    exponent = np.where(before, 1.0 - T / gap, -np.inf)
    with np.errstate(over="ignore", under="ignore"):
        h = np.where(before, np.power(base, exponent), 0.0)
        h_dot = np.where(before, -h * np.log(base) * T / gap**2, 0.0)
    g = theta0 - t / T
    rho = np.where(before, g * h + theta_T, theta_T)
    rho_dot = np.where(before, -h / T + g * h_dot, 0.0)
    return rho, rho_dot
