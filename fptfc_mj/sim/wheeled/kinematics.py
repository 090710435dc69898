"""Wheel kinematics of the two wheeled bases, closed form, numpy on any leading shape.

Omni base (assets/omni3): wheel i at angle theta_i from the body x axis, distance L from the
centre, rolling direction t_i = (-sin theta_i, cos theta_i) in the body frame. Without slip

    R phidot_i = t_i . v_body + L omega        (phidot = J xi, xi = (vx, vy, omega) body)

Differential drive (assets/diffdrive): forward speed v of the axle midpoint c, yaw rate w,
half track b: R phidot_left = v - b w, R phidot_right = v + b w. The controlled point
p = c + d h(psi), h = (cos psi, sin psi), moves as pdot = v h + d w h_perp; the
point-offset transform makes p a double integrator, pddot = u, by

    vdot = h . u + d w^2,    wdot = (h_perp . u - v w) / d.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.method._compile import scalar

#: angles of the omni base's wheels from the body x axis, rad (assets/omni3/omni3.xml).
OMNI_ANGLES = np.deg2rad([90.0, 210.0, 330.0])


def omni_directions(angles: np.ndarray = OMNI_ANGLES) -> np.ndarray:
    """(W, 2) rolling directions t_i in the body frame."""
    return np.stack([-np.sin(angles), np.cos(angles)], axis=-1)


def omni_jacobian(radius: float, distance: float, angles: np.ndarray = OMNI_ANGLES):
    """(W, 3) J with phidot = J (vx, vy, omega), body-frame twist."""
    t = omni_directions(angles)
    return np.concatenate([t, np.full((len(angles), 1), distance)], axis=1) / radius


def rotate(v: np.ndarray, psi: np.ndarray, *, inverse: bool = False) -> np.ndarray:
    """(..., 2) vectors rotated by heading ``psi`` (...): body to world (world to body with
    ``inverse``)."""
    c, s = np.cos(psi), np.sin(psi)
    if inverse:
        s = -s
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


@scalar
def offset_accel(ux, uy, psi, v, w, d):
    """The point-offset transform in scalar form (one robot, or arrays of one shape):
    (vdot, wdot) giving the offset point the world acceleration (ux, uy)."""
    c, s = np.cos(psi), np.sin(psi)
    along = c * ux + s * uy
    across = -s * ux + c * uy
    return along + d * w * w, (across - v * w) / d


def point_offset_accel(u: np.ndarray, psi: np.ndarray, v: np.ndarray, w: np.ndarray,
                       d: float) -> tuple[np.ndarray, np.ndarray]:
    """(vdot, wdot) that give the offset point the acceleration ``u`` (..., 2), world frame,
    at heading ``psi``, forward speed ``v`` and yaw rate ``w`` (each (...))."""
    return offset_accel(u[..., 0], u[..., 1], psi, v, w, d)


def point_offset_velocity(v: np.ndarray, w: np.ndarray, psi: np.ndarray, d: float):
    """(..., 2) world velocity of the offset point: v h + d w h_perp."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([v * c - d * w * s, v * s + d * w * c], axis=-1)
