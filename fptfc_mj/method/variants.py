"""Departures from the paper for a physical robot: equations the paper does not have.

Each function here changes one piece of the method of Sec. 4 for a robot whose input
saturates, whose network delays the neighbours' states, or whose motion can be measured; each
says what it replaces and why. The controllers that use them are
:mod:`fptfc_mj.controllers.variants` (registered ``controller.kind`` names beside the
paper's ``fptfc``); docs/method.md, "Departures from the paper", gives the measured reasons.
"""

from __future__ import annotations

from fptfc_mj.method._compile import scalar


@scalar
def predicted_broadcast(s0_recv, s1_recv, acc, delay: float):
    """A neighbour's broadcast state carried forward over the channel's known latency.

    Departure from the paper: the consensus error (4.17) takes the neighbours' states at
    time t; over a channel of latency d the received (s_hat_{n,0}, s_hat_{n,1}) are those of
    t - d, so a neighbour that moves at v looks v d behind its true place and (4.17) gets a
    bias that F^{-1} amplifies along the graph. A second-order Taylor step with the
    neighbour's desired acceleration a_n = s_{0,2} + l_{n,2} (the leader's broadcast and the
    formation, known to every follower) removes the first-order lag:

        s0_pred = s0_recv + d s1_recv + d^2 a_n / 2,   s1_pred = s1_recv + d a_n.

    Args:
        s0_recv, s1_recv: (batch, N, 2) received position and velocity estimates, m, m/s.
        acc: (batch, N, 2) each neighbour's desired acceleration, m/s^2.
        delay: the channel's latency d, s (0: the received states unchanged).
    """
    return (s0_recv + delay * s1_recv + 0.5 * delay * delay * acc,
            s1_recv + delay * acc)


@scalar
def measured_motion_velocity(s1_hat, v_now, v_prev, u_prev, dt: float):
    """The velocity estimate of (4.7) driven by the measured motion over the last control
    period instead of the input.

    Departure from the paper: (4.7) integrates the input u (mu, or mu + omega) into s_hat_1,
    assuming the acceleration channel delivers it. A robot at its traction or torque limit,
    or one a neighbour bumps, does not do what it was told; the estimate then runs away from
    the robot (the innovation catches up only at the observer's own rate) and the law's
    innovation term (gamma y1 + y2) E_0 turns the gap into more saturated input. With the
    robot's measured velocity v (wheel odometry, or an IMU's integrated acceleration), the
    measured acceleration over [t_k, t_k + dt) is (v_now - v_prev) / dt; replacing the
    input's contribution dt u_prev of the last Euler step of (4.7) by it gives

        s1_hat <- s1_hat - dt u_prev + (v_now - v_prev),

    the estimate of an observer whose second line reads ds1_hat/dt = r2_hat + a_meas +
    y2 (w - w_hat). The position line and the innovation terms are (4.7) unchanged, so the
    estimate still follows the sensed position; the measurement's noise enters s1_hat once
    (the differences telescope), it does not accumulate.

    Args:
        s1_hat: (batch, N, 2) the velocity estimate after the last step of (4.7), m/s.
        v_now, v_prev: (batch, N, 2) measured velocity now and one control period ago, m/s.
        u_prev: (batch, N, 2) the input that step integrated, m/s^2.
        dt: the control period, s.
    """
    return s1_hat - dt * u_prev + (v_now - v_prev)


@scalar
def saturation_auxiliary_rate(lam, excess, kappa: float):
    """The auxiliary system of a saturation-aware law: d lambda/dt = -kappa lambda + excess.

    Departure from the paper: (4.29) assumes the channel delivers mu; at an actuator bound
    u_max it delivers sat(mu), and the part it does not, Delta = sat(mu) - mu, enters the
    sliding variable's dynamics (4.18)-(4.19) as (F Delta)_m. The barrier of (4.22)-(4.23)
    then sees sigma_hat approach rho and asks still more input the robot cannot give. As in
    prescribed-performance designs with input saturation (an auxiliary system driven by
    sat(mu) - mu), lambda follows what the saturation did to sigma_hat, and the law's
    transform and reaching term act on sigma_hat - lambda: the law stops fighting what the
    actuator cannot do; lambda decays at kappa once the input is inside the bound.

    Args:
        lam: (batch, N, 2) the auxiliary state, in sigma_hat's units (m/s).
        excess: (batch, N, 2) (F Delta)_m, Delta = sat(mu) - mu, m/s^2.
        kappa: the decay rate, 1/s.
    """
    return -kappa * lam + excess
