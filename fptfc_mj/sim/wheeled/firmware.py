"""The wheeled robots' firmware (docs/robots.md, "The low-level loop"), each equation once.

The equations are written in scalar form, for one robot or one wheel, with operators and
numpy ufuncs only (:func:`fptfc_mj.method._compile.scalar`): :func:`low_level` calls them
on arrays, one robot per row and one wheel per column (the numpy path), and the kernel
:func:`_firmware` calls their compiled twins in its loops over robots and wheels. Both paths
evaluate the same operations in the same order, so they compute the same bits
(``tests/test_wheel_firmware.py``), on any CPU. Where numpy's own SIMD code for a function
differs from the C library's (the twins'), the equations avoid it: the smooth sign of the
friction feed-forward is tanh written through ``expm1`` (numpy's ``tanh`` differs by one ulp
in about a quarter of arguments), and its numpy path calls the C library's ``expm1``
(:func:`libm_expm1`: on a CPU with AVX-512 numpy's ``expm1`` differs in ~10% of arguments,
measured). ``sin``, ``cos`` and ``hypot`` agree.

Per physics step, after ``mj_step1`` (sensors at the current state):

1. setpoints: omni3 rotates the world velocity setpoint and the command into the body
   frame and holds the heading with a P loop (:func:`omni_setpoint`); diffdrive maps the
   command through the point-offset transform
   (:func:`fptfc_mj.sim.wheeled.kinematics.offset_accel`);
2. inverse kinematics and inverse dynamics per wheel: the wheel-speed setpoint and the
   torque fed forward (:func:`omni_wheel`, :func:`diff_wheel`);
3. the setpoints integrate the command, stopped at the top speed (:func:`omni_advance`,
   :func:`diff_advance`);
4. per wheel, the PI speed loop with conditional integration, the gearbox-friction
   feed-forward, back-EMF compensation, the duty's limit and the driver's dead-band
   (:func:`wheel_duty`);
5. the followers' drift forces of (4.1) (:func:`drift_force`), and the running peaks of
   motor torque and wheel slip (:func:`omni_slip`, :func:`diff_slip`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from fptfc_mj.method._compile import helper, kernel, scalar, twins
from fptfc_mj.method.dynamics import drifts
from fptfc_mj.sim.datas import array_at
from fptfc_mj.sim.plant import _combine
from fptfc_mj.sim.wheeled import kinematics as kin
from fptfc_mj.sim.wheeled.kinematics import offset_accel

#: speed scale of the smooth sign in the gearbox-friction feed-forward, rad/s.
FRICTION_SPEED = 0.5

#: |x| beyond which the smooth sign is +-1 in double precision (tanh 20 = 1 - 8e-18)
_SIGN_FLAT = 20.0


# --------------------------------------------------------------------------- equations

@scalar
def to_body(x, y, psi):
    """World vector (x, y) in the body frame at heading ``psi``."""
    c, s = np.cos(psi), np.sin(psi)
    return c * x + s * y, c * y - s * x


@scalar
def omni_setpoint(ux, uy, psi, ref_x, ref_y, yaw_rate, heading_gain):
    """omni3: (body velocity setpoint x, y, body command x, y, yaw-rate setpoint) from the
    world velocity setpoint ``ref`` and command ``u``; the heading is held by a P loop
    around the yaw-rate setpoint ``yaw_rate``."""
    bvx, bvy = to_body(ref_x, ref_y, psi)
    bax, bay = to_body(ux, uy, psi)
    return bvx, bvy, bax, bay, yaw_rate - heading_gain * psi


@scalar
def omni_wheel(bvx, bvy, omega, bax, bay, tx, ty, fx, fy, distance, radius, mass,
               wheel_inertia):
    """omni3, one wheel: (speed setpoint, feed-forward torque). Inverse kinematics
    R phidot = t . v_body + L omega (rolling direction t = (tx, ty)); the torque gives the
    chassis the commanded acceleration, the wheel's share (fx, fy) of the body force
    (the row of the inverse force map) plus the wheel's own inertia."""
    ref = (tx * bvx + ty * bvy + distance * omega) / radius
    acc = (tx * bax + ty * bay) / radius
    tau = radius * (fx * (mass * bax) + fy * (mass * bay)) + wheel_inertia * acc
    return ref, tau


@scalar
def omni_advance(ref_x, ref_y, ux, uy, dt, top_speed):
    """omni3: the world velocity setpoint integrated over one step, its norm stopped at the
    wheels' top speed (anti-windup)."""
    nx, ny = ref_x + dt * ux, ref_y + dt * uy
    scale = np.minimum(1.0, top_speed / np.maximum(np.hypot(nx, ny), 1e-12))
    return nx * scale, ny * scale


@scalar
def diff_wheel(v, w, vdot, wdot, side, half, radius, mass, inertia_c, wheel_inertia):
    """diffdrive, one wheel (``side`` -1 left, +1 right): (speed setpoint, feed-forward
    torque). R phidot = v + side b w; each wheel gives half the force m vdot and its share
    of the moment I_c wdot about the axle midpoint, plus its own inertia."""
    ref = (v + side * half * w) / radius
    acc = (vdot + side * half * wdot) / radius
    tau = radius * (0.5 * (mass * vdot) + side * (0.5 * (inertia_c * wdot) / half)) \
        + wheel_inertia * acc
    return ref, tau


@scalar
def diff_advance(v, w, vdot, wdot, dt, top_speed, half):
    """diffdrive: forward speed and yaw rate setpoints integrated over one step, each
    stopped where a wheel would reach the top speed."""
    top_w = top_speed / half
    return (np.minimum(np.maximum(v + dt * vdot, -top_speed), top_speed),
            np.minimum(np.maximum(w + dt * wdot, -top_w), top_w))


_EXPM1 = np.frompyfunc(math.expm1, 1, 1)


def libm_expm1(x):
    """expm1 of each entry as the C library computes it (Python's ``math.expm1``), for the
    numpy path: numpy's SIMD ``expm1`` is not the C library's on every CPU (see the module).
    Its compiled twin is ``np.expm1``, which numba takes from the C library."""
    return np.asarray(_EXPM1(x), dtype=float)


def _expm1_twin(x):
    return np.expm1(x)


libm_expm1.jit = helper(_expm1_twin)


@scalar
def smooth_sign(x):
    """tanh x, as expm1(2x) / (expm1(2x) + 2) (exact in both paths; see the module)."""
    e = libm_expm1(2.0 * np.minimum(np.maximum(x, -_SIGN_FLAT), _SIGN_FLAT))
    return e / (e + 2.0)


@scalar
def wheel_duty(wheel_ref, speed, tau_ff, integral, k_wheel, ki, friction, stall, free_speed,
               deadband, dt):
    """One wheel's speed loop: (duty in [-1, 1], the PI integral after the step).

    torque = feed-forward + gearbox friction tau_f tanh(ref / FRICTION_SPEED)
    + k (e + ki int e); duty = (torque + stall phidot / free_speed) / stall (back-EMF
    compensated with the encoder); the integral stops while the duty saturates; the
    driver's dead-band rescales the rest of the range."""
    error = wheel_ref - speed
    tau = tau_ff + friction * smooth_sign(wheel_ref / FRICTION_SPEED)
    tau = tau + k_wheel * (error + ki * integral)
    duty = (tau + stall * speed / free_speed) / stall
    integral = integral + (np.abs(duty) < 1.0) * (dt * error)
    duty = np.minimum(np.maximum(duty, -1.0), 1.0)
    if deadband > 0.0:
        duty = np.sign(duty) * (np.maximum(np.abs(duty) - deadband, 0.0) / (1.0 - deadband))
    return duty, integral


@scalar
def omni_slip(speed, bvx, bvy, yaw_rate, tx, ty, distance, radius):
    """omni3, one wheel: slip speed along its rolling direction, m/s (R phidot minus the
    contact's speed t . v_body + L omega)."""
    return radius * speed - (tx * bvx + ty * bvy + distance * yaw_rate)


@scalar
def diff_slip(speed, forward, yaw_rate, side, half, radius):
    """diffdrive, one wheel: R phidot minus the contact's speed v + side b omega."""
    return radius * speed - (forward + side * half * yaw_rate)


@scalar
def drift_force(follower, mass, r2, damping, r1):
    """The applied force carrying (4.1)'s drifts on a follower: F = m r2 + b r1
    (``follower`` 1, a leader 0)."""
    return follower * (mass * r2 + damping * r1)


# --------------------------------------------------------------------------- constants

class Constants(NamedTuple):
    """The firmware's numbers for one scene (every robot equal); the compiled loop reads
    them by name."""

    omni: bool
    dt: float
    heading_gain: float
    radius: float
    mass: float
    wheel_inertia: float
    distance: float           # omni: centre to wheel; diffdrive: half track
    offset: float             # diffdrive: point offset d
    inertia_c: float          # diffdrive: yaw inertia about the axle midpoint (>= 0)
    k_wheel: float
    ki: float
    friction: float
    stall: float
    free_speed: float
    deadband: float
    top_speed: float
    damping: float
    tx: np.ndarray            # (W,) omni: rolling directions (body frame)
    ty: np.ndarray
    fx: np.ndarray            # (W,) omni: the wheels' shares of the body force
    fy: np.ndarray
    side: np.ndarray          # (W,) diffdrive: -1 left, +1 right


class Layout(NamedTuple):
    """Where the firmware reads and writes in every variant's MjData (one model), and what
    it adds: the drift forces (``drifts_on``) on the followers (``follower`` (R,) 1.0)."""

    s_heading: np.ndarray     # (R,) sensordata: heading
    s_encoder: np.ndarray     # (R, W) sensordata: wheel speeds
    s_pos: np.ndarray         # (R, 2) sensordata: the tracked point's position
    q_xy: np.ndarray          # (R, 2) qpos of the x, y slides
    v_xy: np.ndarray          # (R, 2) their dofs
    v_yaw: np.ndarray         # (R,) the yaw dofs
    act: np.ndarray           # (R, W) the motor actuators
    drifts_on: bool
    follower: np.ndarray


class Variant(NamedTuple):
    """One variant: its MjData (address and arrays) and the firmware's state, views of the
    plant's (B, ...) arrays at row ``b``."""

    data: int
    sensordata: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    qfrc_applied: np.ndarray
    actuator_force: np.ndarray
    warnings: np.ndarray      # (nwarning, 2) int32 mjData.warning's (lastinfo, number)
    seen: np.ndarray          # the counters already reported
    arena: np.ndarray         # one entry: mjData.maxuse_arena (the struct's own)
    u: np.ndarray             # (R, 2) the command held
    ref: np.ndarray           # (R, 2) velocity setpoints
    integral: np.ndarray      # (R, W) the PI integrals
    yaw_rate: np.ndarray      # (R,)
    c1: np.ndarray            # (6,) r_{m,1}, r_{m,2} coefficients
    c2: np.ndarray
    peak_torque: np.ndarray   # (B,) running peaks (all variants')
    peak_slip: np.ndarray
    fresh: np.ndarray         # (B,) bool: mj_step1 ran at the current state
    b: int


class Variants(NamedTuple):
    """Every variant of a batch for the stage kernels: each one's MjData through a (B, 9)
    table of addresses (a numba typed list of :class:`Variant` would cost every process an
    uncached compilation of the list's methods, ~0.9 s measured) and the plant's (B, ...)
    arrays; :func:`variant` makes variant b's :class:`Variant`."""

    places: np.ndarray
    """(B, 9) the MjData's address, the addresses of its sensordata, qpos, qvel, ctrl,
    qfrc_applied, actuator_force and warning arrays, and that of mjData.maxuse_arena in its
    struct"""
    sizes: np.ndarray
    """(7,) the lengths of sensordata, qpos, qvel, ctrl, qfrc_applied, actuator_force and
    the warnings"""
    seen: np.ndarray
    u: np.ndarray
    ref: np.ndarray
    integral: np.ndarray
    yaw_rate: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    peak_torque: np.ndarray
    peak_slip: np.ndarray
    fresh: np.ndarray



@helper
def variant(vs, b):
    """Variant b's :class:`Variant` from ``vs`` (:class:`Variants`), in a kernel."""
    p, n, f = vs.places[b], vs.sizes, np.float64
    return Variant(p[0], array_at(p[1], (n[0],), f), array_at(p[2], (n[1],), f),
                   array_at(p[3], (n[2],), f), array_at(p[4], (n[3],), f),
                   array_at(p[5], (n[4],), f), array_at(p[6], (n[5],), f),
                   array_at(p[7], (n[6], 2), np.int32), vs.seen[b],
                   array_at(p[8], (1,), np.uint64), vs.u[b], vs.ref[b], vs.integral[b],
                   vs.yaw_rate[b], vs.c1[b], vs.c2[b], vs.peak_torque, vs.peak_slip,
                   vs.fresh, b)


def constants(kind: str, geo, p, dt: float, assumed_mass: float | None = None) -> Constants:
    """:class:`Constants` of a scene from its geometry (:func:`model.geometry`) and
    parameters (:func:`model.params`). ``assumed_mass``: the mass the loop is tuned for and
    feeds forward with where it differs from the model's (``realism.mismatch``), the yaw
    inertia it assumes scaled with it."""
    if assumed_mass is not None:
        geo = dataclasses.replace(geo, mass=float(assumed_mass),
                                  yaw_inertia=geo.yaw_inertia * assumed_mass / geo.mass)
    kv, motor = p.loop.bandwidth, p.motor
    omni = kind == "omni3"
    if omni:
        t = kin.omni_directions()
        share = np.linalg.inv(np.vstack([t.T, np.full(len(t), geo.distance)]))  # f = S [F; M]
        tx, ty = t[:, 0].copy(), t[:, 1].copy()
        fx, fy = share[:, 0].copy(), share[:, 1].copy()
        side = np.zeros(len(t))
        k_wheel = geo.mass * kv * geo.wheel_radius**2 / 1.5   # F = 1.5 k / R^2 dv
        heading_gain = p.heading_gain
    else:
        tx = ty = fx = fy = np.zeros(2)
        side = np.array([-1.0, 1.0])
        k_wheel = geo.mass * kv * geo.wheel_radius**2 / 2.0
        heading_gain = 0.0
    c = Constants(
        omni=omni, dt=dt, heading_gain=heading_gain, radius=geo.wheel_radius, mass=geo.mass,
        wheel_inertia=geo.wheel_inertia, distance=geo.distance, offset=geo.offset,
        inertia_c=max(geo.yaw_inertia - geo.mass * geo.offset**2, 0.0), k_wheel=k_wheel,
        ki=p.loop.integral, friction=motor.friction, stall=motor.stall_torque,
        free_speed=motor.free_speed, deadband=motor.deadband,
        top_speed=motor.free_speed * geo.wheel_radius, damping=geo.mass * kv,
        tx=tx, ty=ty, fx=fx, fy=fy, side=side)
    # plain floats and float arrays: one compiled specialisation for every scene
    return c._replace(**{f: float(getattr(c, f)) for f in Constants._fields[1:17]},
                      **{f: np.ascontiguousarray(getattr(c, f), float)
                         for f in Constants._fields[17:]})


# --------------------------------------------------------------------------- numpy path

def low_level(c: Constants, u, psi, speed, ref, integral, yaw_rate):
    """The firmware for every robot of one variant: (duty (R, W), setpoint after the step
    (R, 2), integral after the step (R, W)). ``u``, ``ref`` (R, 2); ``psi``, ``yaw_rate``
    (R,); ``speed``, ``integral`` (R, W)."""
    ux, uy = u[:, 0], u[:, 1]
    col = np.newaxis
    if c.omni:
        bvx, bvy, bax, bay, omega = omni_setpoint(ux, uy, psi, ref[:, 0], ref[:, 1], yaw_rate,
                                                  c.heading_gain)
        wheel_ref, tau_ff = omni_wheel(bvx[:, col], bvy[:, col], omega[:, col], bax[:, col],
                                       bay[:, col], c.tx, c.ty, c.fx, c.fy, c.distance,
                                       c.radius, c.mass, c.wheel_inertia)
        nx, ny = omni_advance(ref[:, 0], ref[:, 1], ux, uy, c.dt, c.top_speed)
    else:
        v, w = ref[:, 0], ref[:, 1]
        vdot, wdot = offset_accel(ux, uy, psi, v, w, c.offset)
        wheel_ref, tau_ff = diff_wheel(v[:, col], w[:, col], vdot[:, col], wdot[:, col],
                                       c.side, c.distance, c.radius, c.mass, c.inertia_c,
                                       c.wheel_inertia)
        nx, ny = diff_advance(v, w, vdot, wdot, c.dt, c.top_speed, c.distance)
    duty, integral = wheel_duty(wheel_ref, speed, tau_ff, integral, c.k_wheel, c.ki,
                                c.friction, c.stall, c.free_speed, c.deadband, c.dt)
    return duty, np.stack([nx, ny], axis=1), integral


def drift_forces(c: Constants, s0, s1, c1, c2, follower):
    """(R, 2) the drift forces of (4.1) at state (s0, s1) (R, 2); ``follower`` (R, 1)."""
    r1, r2 = drifts(s0, s1, c1, c2)
    return drift_force(follower, c.mass, r2, c.damping, r1)


def slip(c: Constants, speed, vel, yaw_rate, psi):
    """(R, W) each wheel's slip speed along its rolling direction, m/s, from the wheel
    speeds (R, W), the chassis velocity (R, 2), yaw rate and heading (R,)."""
    col = np.newaxis
    if c.omni:
        bx, by = to_body(vel[:, 0], vel[:, 1], psi)
        return omni_slip(speed, bx[:, col], by[:, col], yaw_rate[:, col], c.tx, c.ty,
                         c.distance, c.radius)
    forward = np.cos(psi) * vel[:, 0] + np.sin(psi) * vel[:, 1]
    return diff_slip(speed, forward[:, col], yaw_rate[:, col], c.side, c.distance, c.radius)


# --------------------------------------------------------------------------- compiled path

@helper
def _peak(peak, x, i):
    """peak[i] <- max(peak[i], max |x|), left as it is where x holds a NaN (as Python's
    max(peak, np.abs(x).max()) leaves it)."""
    top = 0.0
    bad = False
    for v in x.ravel():
        a = abs(v)
        if a > top:
            top = a
        elif a != a:
            bad = True
    if not bad and top > peak[i]:
        peak[i] = top


@kernel
def _firmware(c, ix, v):
    """:func:`low_level`, :func:`drift_forces` and the peaks of one variant ``v``
    (:class:`Variant`), compiled: reads its sensors and writes ``ctrl`` and
    ``qfrc_applied``, advances its setpoints and integrals in place and the running peaks
    (``c``: :class:`Constants`, ``ix``: :class:`Layout`)."""
    sensordata, qvel, u, ref = v.sensordata, v.qvel, v.u, v.ref
    R, W = ix.s_encoder.shape
    torque = np.empty((R, W))
    slips = np.empty((R, W))
    for r in range(R):
        psi = sensordata[ix.s_heading[r]]
        ux, uy = u[r, 0], u[r, 1]
        vx, vy, yaw = qvel[ix.v_xy[r, 0]], qvel[ix.v_xy[r, 1]], qvel[ix.v_yaw[r]]
        if c.omni:
            bvx, bvy, bax, bay, omega = twins.omni_setpoint(ux, uy, psi, ref[r, 0], ref[r, 1],
                                                            v.yaw_rate[r], c.heading_gain)
            bx, by = twins.to_body(vx, vy, psi)
            fv = fw = vdot = wdot = forward = 0.0
        else:
            fv, fw = ref[r, 0], ref[r, 1]
            vdot, wdot = twins.offset_accel(ux, uy, psi, fv, fw, c.offset)
            forward = np.cos(psi) * vx + np.sin(psi) * vy
            bvx = bvy = bax = bay = omega = bx = by = 0.0
        for i in range(W):
            speed = sensordata[ix.s_encoder[r, i]]
            if c.omni:
                wheel_ref, tau_ff = twins.omni_wheel(bvx, bvy, omega, bax, bay, c.tx[i],
                                                     c.ty[i], c.fx[i], c.fy[i], c.distance,
                                                     c.radius, c.mass, c.wheel_inertia)
                slips[r, i] = twins.omni_slip(speed, bx, by, yaw, c.tx[i], c.ty[i],
                                              c.distance, c.radius)
            else:
                wheel_ref, tau_ff = twins.diff_wheel(fv, fw, vdot, wdot, c.side[i], c.distance,
                                                     c.radius, c.mass, c.inertia_c,
                                                     c.wheel_inertia)
                slips[r, i] = twins.diff_slip(speed, forward, yaw, c.side[i], c.distance,
                                              c.radius)
            duty, v.integral[r, i] = twins.wheel_duty(
                wheel_ref, speed, tau_ff, v.integral[r, i], c.k_wheel, c.ki, c.friction,
                c.stall, c.free_speed, c.deadband, c.dt)
            v.ctrl[ix.act[r, i]] = duty
            torque[r, i] = v.actuator_force[ix.act[r, i]]
        if c.omni:
            ref[r, 0], ref[r, 1] = twins.omni_advance(ref[r, 0], ref[r, 1], ux, uy, c.dt,
                                                      c.top_speed)
        else:
            ref[r, 0], ref[r, 1] = twins.diff_advance(fv, fw, vdot, wdot, c.dt, c.top_speed,
                                                      c.distance)
        if ix.drifts_on:
            for a in range(2):
                terms = twins.terms(v.qpos[ix.q_xy[r, a]], qvel[ix.v_xy[r, a]])
                v.qfrc_applied[ix.v_xy[r, a]] = twins.drift_force(
                    ix.follower[r], c.mass, _combine(terms, v.c2, v.c2), c.damping,
                    _combine(terms, v.c1, v.c1))
    _peak(v.peak_torque, torque, v.b)
    _peak(v.peak_slip, slips, v.b)


@kernel
def _substeps(step1, step2, model, n, c, ix, v):
    """``n`` physics steps of variant ``v`` with the firmware before each (``step1``,
    ``step2``: MuJoCo's C entry points, ``model`` the model's address; mj_step1 is skipped
    for the first where it ran at this state). Stops after the step in which a warning
    counter grew past the ones seen; returns whether one did."""
    warned = False
    for k in range(n):
        if k > 0 or not v.fresh[v.b]:
            step1(model, v.data)
        _firmware(c, ix, v)
        step2(model, v.data)
        v.fresh[v.b] = False
        for i in range(v.seen.size):
            if v.warnings[i, 1] > v.seen[i]:
                warned = True
        if warned:
            break
    return warned
