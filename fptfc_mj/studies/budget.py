"""The actuation budget of a scenario, from the scenario alone (no closed loop is run).

What ``fptfc-mj check`` prints under "actuation budget": the accelerations and speeds the
scenario will ask of the robots' drive, against what the robot it names can give. The paper's
plant (4.1) delivers any mu; a robot does not, and a saturated robot leaves the observer
(4.7), which integrates the command, behind (docs/robots.md).

Demands (each a set of samples, per robot and axis):

- **reference and formation**, every robot along the horizon: the desired motion's
  acceleration s_{0,2} + l_{m,2} and speed s_{0,1} + l_{m,1} (Remark 4.1; what (4.29)'s
  feed-forward 1 (x) s_{0,2} - (F^{-1} (x) I) h_2 asks once the errors are zero), plus what the
  followers' drift costs the drive: on the slide robot the acceleration channel carries
  mu = d^2 s0/dt^2 - r_2 - d r_1/dt and the velocity setpoint is s_1 = ds0/dt - r_1 (4.1);
  on a wheeled robot with ``loop.drifts: forces`` the motors push against
  m r_2 + b r_1 (b = m x loop bandwidth);
- **the law (4.29) at t = 0**, every follower: mu(0) from the initial estimates, the
  leader reference and the offsets at t = 0 (the innovation term -(gamma y1 + y2) E_0, the
  reaching and velocity terms -(F^{-1} (x) I)(K sigma + gamma e_1 + varrho eps), the
  feed-forward, the network terms at the initial weights), with the largest term named;
- **the leaders' tracking at t = 0**: a_ref + kp (p_ref - p(0)) of each leader robot
  (it starts at its reference velocity).

Limits, by ``robots.model``:

- ``slide``: ``realism.actuator_limits`` (acceleration on mu + omega per axis, the tighter
  of it and ``controller.limit``; speed on the velocity setpoint per axis; force per axis
  against the true mass times the body's acceleration plus the floor's friction); none
  without it (the paper's plant);
- ``omni3``, ``diffdrive``: traction, each wheel's friction mu N_i (the normal loads N_i
  of the MuJoCo model at rest; diffdrive: the longitudinal and the turning forces share one
  friction circle), the motors' torque at the wheels (the current limit, and the back-EMF
  drop tau_s (1 -+ phidot / omega_0) at the wheel speed), the top speed omega_0 R (the
  firmware's setpoint stops there), and ``controller.limit`` / the acceleration limit on
  the command. Wheel forces come from the robot's inverse dynamics as its firmware computes
  them (omni3: F = sum f_i t_i at zero moment; diffdrive: the point-offset transform
  v' = h.u + d w^2, w' = (h_perp.u - v w) / d; along the reference the heading follows the
  path, w = d psi/dt).

A demand's *use* of a limit is demand / what the limit allows in that demand's direction
and at that speed: above 1 the robot cannot deliver it, a warning with the numbers.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from fptfc_mj.method import control, rbf
from fptfc_mj.method.dynamics import coefficients, drifts
from fptfc_mj.scenario import robot_numbers, signals
from fptfc_mj.scenario.derived import derived, graph_matrices
from fptfc_mj.scenario.schema import Scenario

SAMPLES = 2001
"""The reference is sampled at most this many times over the horizon..."""

ROBOT_SAMPLES = 200_000
"""... and at most this many robot-samples in all (a swarm's reference is sampled less
often; never fewer than :data:`MIN_SAMPLES` times)."""

MIN_SAMPLES = 101

HEADING_STEPS = 200_000
"""At most this many midpoint steps integrate a differential drive's heading; an offset so
short that more are needed (time constant d / speed far below the samples) takes the
heading the dynamics settles on, facing the desired velocity (:func:`path_heading`)."""
GRAVITY = 9.81
"""m/s^2, as the wheeled scenes set it."""


@dataclass(frozen=True)
class Use:
    """The worst sample of one demand against one limit."""

    demand: str          # "reference and formation", "law (4.29) at t = 0", ...
    limit: str           # "traction", "motor torque", "top speed", ...
    use: float           # demand / what the limit allows there (> 1: beyond it)
    value: float         # the demand there, in ``unit``
    allowed: float       # what the limit allows there (inf: nothing binds)
    unit: str
    where: str           # "robot 9, t = 1.57 s, along (0.99, 0.12)"
    sample: int = -1     # which sample of the demand

    @property
    def over(self) -> bool:
        return self.use > 1.0


@dataclass
class Budget:
    """What :func:`analyse` found: the robot's limits, the demands, the worst uses."""

    robot: str
    limits: list[str]
    demands: dict[str, str]              # demand name -> what it asks, in words
    uses: list[Use] = field(default_factory=list)

    @property
    def within(self) -> bool:
        return not any(u.over for u in self.uses)

    def warnings(self) -> list[str]:
        """One line per demand beyond a limit of the robot, each limit with its numbers."""
        out = []
        for name in self.demands:
            over = [u for u in self.uses if u.demand == name and u.over]
            if over:
                out.append(f"actuation budget: the {name} is beyond the robot's "
                           + "; ".join(_beyond(u) for u in over)
                           + "; the robot saturates, and what integrates the command (the "
                           "observer (4.7), a leader's velocity command) runs away from it "
                           "(docs/method.md, 'The actuation budget')")
        return out


def _times(use: float, limit: str = "motor torque") -> str:
    if np.isfinite(use):
        return f"{use:.3g}x"
    return "beyond (no grip)" if limit == "traction" else "beyond (no torque left at that speed)"


def _beyond(u: Use) -> str:
    """'traction: 66.2 m/s^2 at robot 8, t = 3.85 s, ... is 16.2x the 4.09 it allows'."""
    if not np.isfinite(u.use) and u.limit == "traction":
        return (f"{u.limit}: {u.value:.3g} {u.unit} at {u.where}, where the wheels have no "
                "grip (traction 0: the robot gives no acceleration at all)")
    if not np.isfinite(u.use):
        return (f"{u.limit}: {u.value:.3g} {u.unit} at {u.where}, where the wheels turn "
                "past the motors' no-load speed (no torque left)")
    if u.allowed == 0:   # the motors give nothing along it there (bisection from 0)
        return (f"{u.limit}: {u.value:.3g} {u.unit} at {u.where} needs {u.use:.3g}x the "
                "torque the motors have there, where they give no acceleration along it at "
                "all (at that wheel speed the motors' torque, the stall torque less the "
                "back-EMF and at most the current limit, is less than the gearbox friction "
                "takes)")
    return (f"{u.limit}: {u.value:.3g} {u.unit} at {u.where} is {u.use:.3g}x the "
            f"{u.allowed:.3g} {u.unit} it allows there")


# --------------------------------------------------------------------------- demands


@dataclass(frozen=True)
class Demand:
    """Samples of what the drive must deliver, each row one robot at one time."""

    name: str
    accel: np.ndarray        # (S, 2) the drive's acceleration (after any drift it pushes
    #                          against), world frame, m/s^2
    velocity: np.ndarray     # (S, 2) the tracked point's velocity there, m/s
    heading: np.ndarray      # (S,) rad: a differential drive's heading (0 elsewhere)
    labels: object           # where each sample is: labels[i] a string
    motion: np.ndarray | None = None     # (S, 2) the desired motion's own acceleration
    setpoint: np.ndarray | None = None   # (S, 2) slide: the velocity setpoint s1, m/s


class _GridLabels:
    """'robot r, t = ...' of sample i of a (K, R) grid flattened row by row, made on demand
    (a swarm's grid has millions of samples)."""

    def __init__(self, t: np.ndarray, robots: int):
        self.t, self.robots = t, robots

    def __getitem__(self, i: int) -> str:
        k, r = divmod(int(i), self.robots)
        return f"robot {r + 1}, t = {self.t[k]:.3g} s"


def initial_estimates(sc: Scenario):
    """(s0_hat, s1_hat, sensed) at t = 0, each (1, N, 2): the estimates the controller starts
    from (``observer.initial_position`` / ``initial_velocity``, or with
    ``observer.start_at_sensed`` the first sensed positions) and the first sensed positions
    (initial positions plus any ``realism.sensor.bias``; the noise is random and left out)."""
    _, followers = robot_numbers(sc)
    N = followers.size
    sensed = np.array(sc.robots.initial_position, float)[None, followers - 1]
    if sc.realism.sensor is not None:
        sensed = sensed + np.array(sc.realism.sensor.bias, float)
    s0_hat = sensed.copy() if sc.observer.start_at_sensed else np.full((1, N, 2),
                                                                      sc.observer.initial_position)
    return s0_hat, np.full((1, N, 2), sc.observer.initial_velocity), sensed


def initial_law(sc: Scenario) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """mu(0) (N, 2) of (4.29) and its terms, each (N, 2): ``innovation``
    -(gamma y1 + y2) E_0, ``feedback`` -(F^{-1} (x) I)(K sigma + gamma e_1 + varrho eps),
    ``feedforward`` s_{0,2} - (F^{-1} (x) I) h_2 and ``networks`` (the damping terms at the
    initial weights)."""
    from fptfc_mj.controllers.fptfc import f_matrices

    _, followers = robot_numbers(sc)
    g = graph_matrices(sc)
    _, F_inv = f_matrices(sc)
    t0 = np.zeros(1)
    lead = signals.leader_reference(sc, t0)[0]                          # (3, 2)
    offs = signals.formation_offsets(sc, t0)[0, followers - 1]          # (N, 3, 2)
    s0_hat, s1_hat, sensed = initial_estimates(sc)
    e0 = control.consensus_error(g.F, s0_hat, lead[None, None, 0], offs[None, :, 0])
    e1 = control.consensus_error(g.F, s1_hat, lead[None, None, 1], offs[None, :, 1])
    ctl, ob, net = sc.controller, sc.observer, sc.network
    sigma = control.sliding_surface(e0, e1, ctl.gamma)
    rho, rho_dot = (float(x[0]) for x in signals.rho_table(sc, t0))
    _, eps, _ = control.transform(sigma, rho, sc.performance.clip)
    K = float(control.envelope_rate(rho, rho_dot))
    h2 = control.formation_term(g.F, offs[None, :, 2])
    innovation = sensed - s0_hat
    centers = np.array(net.centers, float)
    feats = rbf.features(s0_hat, s1_hat, centers, net.width)
    beta = np.full(feats.shape, net.initial_weight)
    mu = control.control_law(eps=eps, e1=e1, sigma=sigma, h2=h2, innovation=innovation,
                             s0_acc=lead[None, None, 2], beta1=beta, beta2=beta, feats=feats,
                             F_inv=F_inv, gamma=ctl.gamma, chi1=ctl.chi[0], chi2=ctl.chi[1],
                             varrho=ctl.varrho, K=K, y1=ob.y1, y2=ob.y2)[0]
    zero = np.zeros_like(e1)
    feedforward = control.equivalent_control(e1=zero, h2=h2, innovation=zero,
                                             s0_acc=lead[None, None, 2], F_inv=F_inv,
                                             gamma=ctl.gamma, y1=0.0, y2=0.0, reaching=zero)[0]
    terms = {
        "innovation": -(ctl.gamma * ob.y1 + ob.y2) * innovation[0],
        "feedforward": feedforward,
        "networks": control.nn_damping(eps, beta, beta, feats, gamma=ctl.gamma,
                                       chi1=ctl.chi[0], chi2=ctl.chi[1])[0],
    }
    terms["feedback"] = mu - terms["innovation"] - terms["feedforward"] - terms["networks"]
    return mu, terms


def _reference(sc: Scenario, t: np.ndarray):
    """Desired position, velocity, acceleration (K, R, 2) of every robot at ``t`` (K,)."""
    lead = signals.leader_reference(sc, t)                               # (K, 3, 2)
    offs = signals.formation_offsets(sc, t)                              # (K, R, 3, 2)
    desired = lead[:, None] + offs
    return desired[:, :, 0], desired[:, :, 1], desired[:, :, 2]


def sample_times(sc: Scenario) -> np.ndarray:
    """The control grid, at most :data:`SAMPLES` times (fewer for a swarm,
    :data:`ROBOT_SAMPLES`) evenly over the horizon, s."""
    from fptfc_mj.scenario.load import time_grid

    t = time_grid(sc)
    n = max(MIN_SAMPLES, min(SAMPLES, ROBOT_SAMPLES // derived(sc).robots))
    return np.linspace(t[0], t[-1], n) if t.size > n else t


def _setpoint(p: np.ndarray, v: np.ndarray, c1: np.ndarray) -> np.ndarray | None:
    """s1 with s1 + r_1(p, s1) = v (4.1), by fixed-point iteration; None if it does not
    settle (r_1 too steep in s1)."""
    s1 = v.copy()
    for _ in range(100):
        nxt = v - drifts(p, s1, c1, c1)[0]
        if np.abs(nxt - s1).max() <= 1e-10 * max(1.0, np.abs(v).max()):
            return nxt
        s1 = nxt
    return None


def path_heading(sc: Scenario, t_out: np.ndarray, psi0: np.ndarray) -> np.ndarray:
    """(K, R) heading of differential drives whose offset point follows its desired path
    exactly: the point-offset transform's internal dynamics d psi/dt = h_perp(psi) . pdot / d
    (docs/robots.md), from ``psi0`` (R,) at t = 0, sampled at ``t_out`` (K,). Midpoint steps
    of at most d / (20 max speed) (the dynamics' time constant is d / speed); the reference
    is evaluated in chunks, so memory stays O(R x chunk). Where that takes more than
    :data:`HEADING_STEPS` steps, the heading is the stable equilibrium psi = the direction
    of pdot (held where pdot = 0, ``psi0`` until the robot first moves)."""
    d = sc.robots.diffdrive.offset
    _, v_probe, _ = _reference(sc, t_out)
    speed = float(np.hypot(v_probe[..., 0], v_probe[..., 1]).max()) or 1.0
    T = float(t_out[-1]) if t_out.size else 0.0
    n = T / min(1e-3, d / (20.0 * speed))
    if n > HEADING_STEPS:
        return _facing(v_probe, psi0)
    n = max(1, int(np.ceil(n)))
    h = T / n if n else 0.0
    psi = np.array(psi0, float)
    out = np.empty((t_out.size, psi.size))
    k_out = 0
    chunk = 2000

    def rate(psi, v):
        return (-np.sin(psi) * v[:, 0] + np.cos(psi) * v[:, 1]) / d

    for start in range(0, n + 1, chunk):
        steps = np.arange(start, min(n + 1, start + chunk))
        times = np.concatenate([steps * h, (steps + 0.5) * h])
        _, v, _ = _reference(sc, times)
        for i, step in enumerate(steps):
            t_now = step * h
            while k_out < t_out.size and t_out[k_out] <= t_now + 0.5 * h:
                out[k_out] = psi
                k_out += 1
            if step == n:
                break
            mid = psi + 0.5 * h * rate(psi, v[i])
            psi = psi + h * rate(mid, v[steps.size + i])
    out[k_out:] = psi
    return out


def _facing(v: np.ndarray, psi0: np.ndarray) -> np.ndarray:
    """(K, R) the direction of ``v`` (K, R, 2), the last one (``psi0`` at first) where it
    is 0."""
    psi = np.array(psi0, float)
    out = np.empty(v.shape[:2])
    for k in range(v.shape[0]):
        moving = np.hypot(v[k, :, 0], v[k, :, 1]) > 0
        psi = np.where(moving, np.arctan2(v[k, :, 1], v[k, :, 0]), psi)
        out[k] = psi
    return out


def demands(sc: Scenario) -> list[Demand]:
    """The scenario's :class:`Demand` s (see the module docstring)."""
    from fptfc_mj.controllers.leader import tracking

    leaders, followers = robot_numbers(sc)
    R = derived(sc).robots
    fol = np.zeros(R, bool)
    fol[followers - 1] = True
    t = sample_times(sc)
    p, v, a = _reference(sc, t)
    model = sc.robots.model
    c1, c2 = coefficients(sc.nonlinearity.r1), coefficients(sc.nonlinearity.r2)
    labels = _GridLabels(t, R)
    li = leaders - 1
    start = np.array(sc.robots.initial_position, float)
    # a differential drive is turned to face its velocity at t = 0 (leaders); followers
    # start facing +x
    lead_heading = np.arctan2(v[0, li, 1], v[0, li, 0])
    lead_heading = np.where(np.hypot(v[0, li, 0], v[0, li, 1]) > 0, lead_heading, 0.0)
    out = []
    drive, setpoint = a.copy(), None
    if model == "slide":
        s1 = _setpoint(p[:, fol], v[:, fol], c1)
        if s1 is not None:
            r1, r2 = drifts(p[:, fol], s1, c1, c2)
            dr1 = np.gradient(r1, t, axis=0) if t.size > 2 else np.zeros_like(r1)
            drive[:, fol] = a[:, fol] - r2 - dr1
            setpoint = v.copy()
            setpoint[:, fol] = s1
    elif _drift_forces(sc):
        r1, r2 = drifts(p[:, fol], v[:, fol], c1, c2)
        drive[:, fol] = a[:, fol] - r2 - getattr(sc.robots, model).loop.bandwidth * r1
    if model == "diffdrive":   # in formation: facing its desired velocity at t = 0
        moving = np.hypot(v[0, :, 0], v[0, :, 1]) > 0
        psi = path_heading(sc, t, np.where(moving, np.arctan2(v[0, :, 1], v[0, :, 0]), 0.0))
    else:
        psi = np.zeros(p.shape[:2])
    out.append(Demand("reference and formation", drive.reshape(-1, 2), v.reshape(-1, 2),
                      psi.ravel(), labels, a.reshape(-1, 2),
                      None if setpoint is None else setpoint.reshape(-1, 2)))
    # the law at t = 0: the followers at rest, heading 0
    mu, _ = initial_law(sc)
    N = followers.size
    at_rest = np.zeros((N, 2))
    law = mu.copy()
    if _drift_forces(sc):
        r1, r2 = drifts(start[followers - 1], at_rest, c1, c2)
        law = mu - r2 - getattr(sc.robots, model).loop.bandwidth * r1
    out.append(Demand("law (4.29) at t = 0", law, at_rest, np.zeros(N),
                      [f"robot {m}" for m in followers], mu))
    # the leaders' own tracking at t = 0, from their reference velocity
    kp, kd = sc.leader.tracking_gains
    u = tracking(a[0, li], p[0, li], start[li], v[0, li], v[0, li], kp, kd)
    out.append(Demand("leaders' tracking at t = 0", u, v[0, li],
                      lead_heading if model == "diffdrive" else np.zeros(li.size),
                      [f"robot {m}" for m in leaders], u))
    return out


def _drift_forces(sc: Scenario) -> bool:
    model = sc.robots.model
    return model != "slide" and getattr(sc.robots, model).loop.drifts == "forces"


# --------------------------------------------------------------------------- limits


def _direction(x: np.ndarray) -> str:
    n = float(np.hypot(*x))
    return "" if n == 0 else f", along ({x[0] / n:.2f}, {x[1] / n:.2f})"


def _worst(demand: Demand, limit: str, use: np.ndarray, value: np.ndarray, unit: str,
           vectors: np.ndarray | None = None) -> Use | None:
    """The :class:`Use` of the sample where ``use`` (S,) is largest (None without samples;
    of the samples the limit gives nothing for, the largest ``value``); what the limit
    allows there is value / use (a limit linear in the demand)."""
    if use.size == 0:
        return None
    i = int(np.argmax(np.where(np.isnan(use), -np.inf, use)))
    if np.isposinf(use[i]):
        i = int(np.argmax(np.where(np.isposinf(use), value, -np.inf)))
    u, val = float(use[i]), float(value[i])
    cap = val / u if u > 0 else float("inf")
    where = demand.labels[i] + ("" if vectors is None else _direction(vectors[i]))
    return Use(demand.name, limit, u, val, cap, unit, where, i)


def _scale_to_one(fn, lo: float = 0.0, hi: float = 1.0) -> float:
    """The largest s with fn(s) <= 1 for fn increasing in s >= 0 (bisection; inf if fn
    stays below 1, 0 if fn(0) > 1)."""
    if fn(lo) > 1.0:
        return 0.0
    while fn(hi) <= 1.0:
        hi *= 2.0
        if hi > 1e9:
            return float("inf")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fn(mid) <= 1.0 else (lo, mid)
    return lo


def command_limit(sc: Scenario) -> float | None:
    """The bound on the applied |mu + omega| per axis, m/s^2 (controller.limit, the
    drive's acceleration limit): :func:`fptfc_mj.scenario.derived.accel_limit`."""
    from fptfc_mj.scenario.derived import accel_limit

    return accel_limit(sc)


def _slide(sc: Scenario, items: list[Demand], budget: Budget) -> None:
    from fptfc_mj.scenario.derived import plant_friction, plant_mass

    lim = sc.realism.actuator_limits
    accel = command_limit(sc)
    if lim is None and accel is None:
        budget.limits.append("none: the paper's plant (4.1) delivers any mu "
                             "(realism.actuator_limits and controller.limit are null)")
        return
    mass = plant_mass(sc)
    friction = plant_friction(sc) or 0.0
    gravity = sc.realism.floor.gravity if sc.realism.floor is not None else GRAVITY
    parts = []
    if accel is not None:
        parts.append(f"|mu + omega| <= {accel:g} m/s^2 per axis")
    if lim is not None and lim.speed is not None:
        parts.append(f"velocity setpoint <= {lim.speed:g} m/s per axis")
    if lim is not None and lim.force is not None:
        parts.append(f"force <= {lim.force:g} N per axis on a {mass:g} kg body"
                     + (f" with floor friction {friction:g} (mu m g = "
                        f"{friction * mass * gravity:.3g} N)" if friction else ""))
    budget.limits.append("; ".join(parts))
    for d in items:
        a = np.abs(d.accel)
        if accel is not None:
            use = a.max(axis=1) / accel
            budget.uses.append(_worst(d, "acceleration limit", use, a.max(axis=1), "m/s^2"))
        if lim is not None and lim.force is not None:
            body = np.abs(d.accel if d.motion is None else d.motion).max(axis=1)
            need = mass * body + friction * mass * gravity
            budget.uses.append(_worst(d, "force limit", need / lim.force, need, "N"))
        if lim is not None and lim.speed is not None and d.setpoint is not None:
            s = np.abs(d.setpoint).max(axis=1)
            budget.uses.append(_worst(d, "speed limit", s / lim.speed, s, "m/s"))


@dataclass(frozen=True)
class WheeledRobot:
    """What a wheeled robot's drive can give, from its MuJoCo model at rest."""

    kind: str
    mass: float                  # kg
    wheel_radius: float          # m
    wheel_inertia: float         # kg m^2 (wheel + armature)
    distance: float              # omni3: centre to wheel; diffdrive: half track, m
    offset: float                # diffdrive: point offset d, m
    yaw_inertia_axle: float      # diffdrive: about the axle midpoint, kg m^2
    loads: np.ndarray            # (W,) normal load of each wheel, N
    traction: float              # friction coefficient of the wheels
    stall_torque: float          # N m
    free_speed: float            # rad/s
    torque_limit: float          # N m (inf: none)
    friction: float              # gearbox Coulomb friction, N m

    @property
    def top_speed(self) -> float:
        """omega_0 R, m/s: where the firmware stops the velocity setpoint."""
        return self.free_speed * self.wheel_radius

    def wheel_forces(self, accel, velocity, heading):
        """(S, W) longitudinal force at each wheel's contact, N, (S, W) the lateral force it
        must also carry (diffdrive's turning), N, and (S, W) wheel speed and acceleration,
        rad/s and rad/s^2, for the drive acceleration ``accel`` (S, 2) at ``velocity``
        (S, 2) and (diffdrive) ``heading`` (S,), as the robot's firmware computes them."""
        from fptfc_mj.sim.wheeled import kinematics as kin

        R, m = self.wheel_radius, self.mass
        if self.kind == "omni3":    # heading held at 0: the body frame is the world's
            t = kin.omni_directions()                                      # (W, 2)
            Winv = np.linalg.inv(np.vstack([t.T, np.full(len(t), self.distance)]))
            F = np.concatenate([m * accel, np.zeros((len(accel), 1))], axis=1)
            f = F @ Winv.T
            return f, np.zeros_like(f), velocity @ t.T / R, accel @ t.T / R
        d, b = self.offset, self.distance
        c, s = np.cos(heading), np.sin(heading)
        v = c * velocity[:, 0] + s * velocity[:, 1]          # pdot = v h + d w h_perp
        w = (-s * velocity[:, 0] + c * velocity[:, 1]) / d
        v_dot, w_dot = kin.point_offset_accel(accel, heading, v, w, d)
        F, M = m * v_dot, self.yaw_inertia_axle * w_dot
        f = np.stack([0.5 * F - 0.5 * M / b, 0.5 * F + 0.5 * M / b], axis=1)
        lateral = np.repeat((0.5 * m * v * w)[:, None], 2, axis=1)
        speed = np.stack([v - b * w, v + b * w], axis=1) / R
        acc = np.stack([v_dot - b * w_dot, v_dot + b * w_dot], axis=1) / R
        return f, lateral, speed, acc

    def traction_use(self, f, lateral) -> np.ndarray:
        """(S,) largest |wheel force| / (mu N_i); inf where a wheel without grip
        (mu N_i = 0: ``traction`` 0) must carry a force."""
        cap = self.traction * self.loads
        need = np.hypot(f, lateral)
        return np.where(cap > 0, need / np.where(cap > 0, cap, 1.0),
                        np.where(need > 0, np.inf, 0.0)).max(axis=1)

    def motor_use(self, f, speed, acc) -> np.ndarray:
        """(S,) largest |torque needed| / torque available at that wheel speed: the current
        limit, or tau_s (1 - phidot / omega_0) driving (tau_s (1 + ...) braking)."""
        R = self.wheel_radius
        tau = R * f + self.wheel_inertia * acc
        moving = np.where(speed != 0.0, np.sign(speed), np.sign(tau))
        tau = tau + self.friction * moving
        driving = np.sign(tau) * speed >= 0
        emf = self.stall_torque * (1.0 - np.where(driving, 1.0, -1.0) * np.abs(speed)
                                   / self.free_speed)
        avail = np.minimum(self.torque_limit, emf)
        need = np.abs(tau)
        return np.where(avail > 0, need / np.where(avail > 0, avail, 1.0),
                        np.where(need > 0, np.inf, 0.0)).max(axis=1)

    def motor_limit(self, accel: np.ndarray, velocity: np.ndarray, heading: float) -> float:
        """The largest |a|, m/s^2, along ``accel`` (2,) the motors give at ``velocity``
        (2,) and ``heading``: the torque is affine in a (gearbox friction), so by
        bisection."""
        a = np.asarray(accel, float)[None]
        a = a / max(float(np.hypot(*a[0])), 1e-300)
        v, h = np.asarray(velocity, float)[None], np.array([heading], float)

        def use(x: float) -> float:
            f, _, speed, acc = self.wheel_forces(x * a, v, h)
            return float(self.motor_use(f, speed, acc)[0])

        return _scale_to_one(use)

    def accel_range(self) -> tuple[float, float, float]:
        """(worst, best) traction-limited acceleration from rest over the directions,
        m/s^2, and the motors' worst (current limit at rest), every 1 and 5 degrees."""
        theta = np.linspace(0.0, 2 * np.pi, 361)[:-1]
        u = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        z = np.zeros(theta.size)
        f, lat, _, _ = self.wheel_forces(u, np.zeros_like(u), z)
        trac = 1.0 / self.traction_use(f, lat)
        motor = min(self.motor_limit(u[i], np.zeros(2), 0.0) for i in range(0, theta.size, 5))
        return float(trac.min()), float(trac.max()), float(motor)


def wheeled_robot(sc: Scenario) -> WheeledRobot:
    """The :class:`WheeledRobot` of ``sc`` (robots.model omni3 or diffdrive): masses and
    inertias of its MuJoCo model, the wheels' normal loads at rest (one robot built alone,
    contact forces after mj_forward: :func:`fptfc_mj.sim.wheeled.model.wheel_loads`)."""
    from fptfc_mj.sim.wheeled import model as wmodel

    one = dataclasses.replace(
        sc, robots=dataclasses.replace(sc.robots, initial_position=((0.0, 0.0),),
                                       leaders=(1,)),
        realism=dataclasses.replace(sc.realism, collisions=None))
    scene = wmodel.build(one)       # refuses a robot that does not stand on its wheels
    g = wmodel.geometry(one, scene)
    loads = wmodel.wheel_loads(scene, sc.robots.model)
    p = wmodel.params(sc)
    motor = p.motor
    inertia_axle = g.yaw_inertia - g.mass * g.offset * g.offset
    return WheeledRobot(
        kind=sc.robots.model, mass=g.mass, wheel_radius=g.wheel_radius,
        wheel_inertia=g.wheel_inertia, distance=g.distance, offset=g.offset,
        yaw_inertia_axle=max(inertia_axle, 0.0), loads=loads, traction=p.traction,
        stall_torque=motor.stall_torque, free_speed=motor.free_speed,
        torque_limit=float("inf") if motor.torque_limit is None else motor.torque_limit,
        friction=motor.friction)


def _wheeled(sc: Scenario, items: list[Demand], budget: Budget) -> None:
    bot = wheeled_robot(sc)
    worst, best, motor = bot.accel_range()
    share = bot.loads.sum() / (bot.mass * GRAVITY)
    budget.limits.append(
        f"traction {worst:.3g} to {best:.3g} m/s^2 from rest over the directions (mu "
        f"{bot.traction:g}, wheel loads {', '.join(f'{x:.3g}' for x in bot.loads)} N: "
        f"{100 * share:.3g}% of the weight on the wheels); motor torque {motor:.3g} m/s^2 "
        f"at rest, worst direction ({min(bot.torque_limit, bot.stall_torque):.3g} N m at "
        f"{bot.wheel_radius:g} m wheels, less gearbox friction, and the back-EMF at speed); "
        f"top speed {bot.top_speed:.3g} m/s (omega_0 R)")
    accel = command_limit(sc)
    if accel is not None:
        budget.limits.append(f"the command is limited to |mu + omega| <= {accel:g} m/s^2 "
                             "per axis")
    if _drift_forces(sc):
        budget.limits.append("the followers carry the paper's drifts as forces m r_2 + b r_1 "
                             "(loop.drifts: forces): the motors push against them")
    for d in items:
        f, lat, speed, acc = bot.wheel_forces(d.accel, d.velocity, d.heading)
        norm = np.hypot(d.accel[:, 0], d.accel[:, 1])
        budget.uses.append(_worst(d, "traction", bot.traction_use(f, lat), norm, "m/s^2",
                                  d.accel))
        motor = _worst(d, "motor torque", bot.motor_use(f, speed, acc), norm, "m/s^2",
                       d.accel)
        if motor is not None and np.isfinite(motor.use):
            i = motor.sample
            motor = dataclasses.replace(motor, allowed=bot.motor_limit(
                d.accel[i], d.velocity[i], float(d.heading[i])))
        budget.uses.append(motor)
        if accel is not None:
            a = np.abs(d.accel).max(axis=1)
            budget.uses.append(_worst(d, "command limit", a / accel, a, "m/s^2"))
        if d.name == "reference and formation":
            s = np.hypot(d.velocity[:, 0], d.velocity[:, 1])
            budget.uses.append(_worst(d, "top speed", s / bot.top_speed, s, "m/s",
                                      d.velocity))


def analyse(sc: Scenario) -> Budget:
    """The actuation budget of a (valid) scenario."""
    items = demands(sc)
    budget = Budget(sc.robots.model, [], {})
    _, terms = initial_law(sc)
    T_phi = sc.performance.T_phi
    for d in items:
        motion = d.accel if d.motion is None else d.motion
        size = np.hypot(motion[:, 0], motion[:, 1])
        i = int(size.argmax())
        line = f"acceleration up to {size[i]:.3g} m/s^2 ({d.labels[i]})"
        if d.name == "reference and formation":
            t = np.repeat(sample_times(sc), derived(sc).robots)
            late = t >= T_phi
            if late.any() and not late.all():
                j = int(np.where(late, size, -1.0).argmax())
                line += f", after T_phi up to {size[j]:.3g} m/s^2 ({d.labels[j]})"
            speed = np.hypot(d.velocity[:, 0], d.velocity[:, 1])
            j = int(speed.argmax())
            line += f"; speed up to {speed[j]:.3g} m/s ({d.labels[j]})"
        if d.name == "law (4.29) at t = 0":
            norms = {k: np.hypot(*v[i]) for k, v in terms.items()}
            line += "; its terms there: " + ", ".join(f"{k} {x:.3g}" for k, x in sorted(
                norms.items(), key=lambda kv: -kv[1]))
        if not np.array_equal(d.accel, motion):
            drive = np.abs(d.accel).max(axis=1) if sc.robots.model == "slide" else \
                np.hypot(d.accel[:, 0], d.accel[:, 1])
            j = int(drive.argmax())
            what = ("the acceleration channel carries mu = a - r_2 - d r_1/dt"
                    if sc.robots.model == "slide" else "the motors push against the drifts")
            line += (f"; with the followers' drifts {what}: up to {drive[j]:.3g} m/s^2"
                     f"{' per axis' if sc.robots.model == 'slide' else ''} ({d.labels[j]})")
        budget.demands[d.name] = line
    if sc.robots.model == "slide":
        _slide(sc, items, budget)
    else:
        _wheeled(sc, items, budget)
    budget.uses = [u for u in budget.uses if u is not None]
    return budget


def lines(b: Budget) -> list[str]:
    """The budget as the lines ``check`` prints (the warnings apart)."""
    out = [f"{b.robot} limits: {line}" for line in b.limits]
    for name, text in b.demands.items():
        uses = [u for u in b.uses if u.demand == name]
        out.append(f"{name}: {text}" + ("; uses " + ", ".join(
            f"{u.limit} {_times(u.use, u.limit)}" for u in uses) if uses else ""))
    return out
