"""The wheeled robots as a plant behind :class:`fptfc_mj.sim.protocols.Plant`.

The formation controller's acceleration command u = mu + omega (what the actuator command
channel carries after any attack, per robot and axis, world frame) reaches the motors through
each robot's own low-level layer, run every physics step like a motor driver's firmware:

1. the command integrates into a velocity setpoint (omni3: the world velocity of the
   chassis centre, heading held at 0 by a P loop; diffdrive: forward speed and yaw rate of
   the axle through the point-offset transform, so that the offset point p is a double
   integrator with pddot = u);
2. inverse kinematics gives each wheel's speed setpoint;
3. per wheel, a PI speed loop on the encoder plus the inverse-dynamics torque fed forward
   (mass, yaw inertia, wheel inertia, gearbox friction), back-EMF compensated with the
   measured wheel speed, gives a duty cycle in [-1, 1]; the driver's dead-band follows.

The motor actuators turn the duty into torque with the back-EMF drop and current limit
(assets/omni3). The paper's nonlinearities (4.1) act on the followers as applied forces at
the tracked point, F = m r2(s) + b r1(s), b = m x loop bandwidth (the loop's damping, so
that b r1 shifts the steady velocity by r1 as the slide robot's servo bias does), or are off
(``robots.<model>.loop.drifts``). State (s0, s1) is the tracked point's position and true
velocity; the sensor is its ``position`` framepos.

Variants are MjData instances stepped one after another (B = 1 is the single run). The
firmware's equations live in :mod:`fptfc_mj.sim.wheeled.firmware`; on the compiled path
(numba, ``FPTFC_MJ_JIT`` not 0) each variant's substeps of a control step are one kernel
call that runs MuJoCo's ``mj_step1``/``mj_step2`` through libmujoco's C entry points (as
the slide plant's single run does), the firmware between them and the warning counters
after each; otherwise a Python loop calls the bindings and the firmware's numpy path. Both
give the same bits (``tests/test_wheel_firmware.py``).

The plant's stage kernels (:mod:`fptfc_mj.stage`, :meth:`WheeledPlant.kernel`) are that
loop for every variant (``physics``), the sensors and state into the bus, with the joint
positions logged (``sense``; :attr:`WheeledPlant.logs_telemetry`), and the command held
(``actuate``): with them a wheeled run steps on the compiled driver, the same C calls in
the same order as the staged one.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np

from fptfc_mj import mjsetup
from fptfc_mj.method import _compile
from fptfc_mj.method.dynamics import coefficients
from fptfc_mj.scenario.schema import Scenario
from fptfc_mj.sim.model import Scene
from fptfc_mj.sim.plant import _C, WARNINGS, _arena_use, describe_warning
from fptfc_mj.sim.wheeled import firmware as fw
from fptfc_mj.sim.wheeled import kinematics as kin
from fptfc_mj.sim.wheeled import model as wmodel
from fptfc_mj.stage import GO, RERUN, STOP, Kernel

ARENA_HEADROOM = 0.5
"""The compiled substep loop runs while a variant has used less than this share of MuJoCo's
arena (``mjData.maxuse_arena`` against ``mjModel.narena``); past it the variant steps
through the bindings, the same C functions, where a fatal error for an outgrown arena (a
pile-up's contacts) is an exception and the run keeps what ran, marked incomplete, instead
of ending the process from compiled code."""


class WheeledPlant:
    """B variants of one wheeled scene, (B, R, 2) in and out.

    Args:
        variants: the B scenarios (sharing robots and physics; per-variant nonlinearities).
        scene: the compiled scene (None: built from the first variant).
    """

    #: the ``sense`` kernel logs :meth:`telemetry` (the core's log stage has a kernel then)
    logs_telemetry = True

    def __init__(self, variants: Sequence[Scenario], scene: Scene | None = None, *,
                 threads: int = 1):
        variants = list(variants)
        sc = variants[0]
        self.sc = sc
        self.kind = sc.robots.model
        self.scene = scene if scene is not None else wmodel.build(sc)
        self.model = m = self.scene.model
        self.batch = len(variants)
        self.timestep = float(m.opt.timestep)
        self.data = [mujoco.MjData(m) for _ in range(self.batch)]
        self.geo = wmodel.geometry(sc, self.scene)
        p = wmodel.params(sc)
        self.p = p
        names = self.scene.names
        wheels = wmodel.WHEELS[self.kind]
        self.R, self.W = len(names), len(wheels)
        jq = lambda j: np.array([m.joint(f"{n}/{j}").qposadr[0] for n in names])  # noqa: E731
        jv = lambda j: np.array([m.joint(f"{n}/{j}").dofadr[0] for n in names])  # noqa: E731
        self.q_xy = np.stack([jq("x"), jq("y")], axis=1)                   # (R, 2)
        self.v_xy = np.stack([jv("x"), jv("y")], axis=1)
        self.q_yaw, self.v_yaw = jq("yaw"), jv("yaw")
        self.v_wheel = np.stack([jv(w) for w in wheels], axis=1)            # (R, W)
        self.act = np.array([[m.actuator(f"{n}/{w.replace('wheel', 'motor')}").id
                              for w in wheels] for n in names])
        self.s_pos = np.array([[m.sensor(f"{n}/position").adr[0] + a for a in range(2)]
                               for n in names])
        self.s_heading = np.array([m.sensor(f"{n}/heading").adr[0] for n in names])
        self.s_encoder = np.array([[m.sensor(f"{n}/{w.replace('wheel', 'encoder')}").adr[0]
                                    for w in wheels] for n in names])
        self.followers = (self.scene.roles == 1)[:, None]
        self.drifts_on = p.loop.drifts == "forces"
        self.c1 = np.array([coefficients(v.nonlinearity.r1) for v in variants])
        self.c2 = np.array([coefficients(v.nonlinearity.r2) for v in variants])
        g = self.geo
        if self.kind == "omni3":
            self.J = kin.omni_jacobian(g.wheel_radius, g.distance)          # (W, 3)
        #: the firmware's numbers (:mod:`fptfc_mj.sim.wheeled.firmware`)
        self.fw = fw.constants(self.kind, g, p, self.timestep,
                               None if wmodel.true_mass(sc) is None else p.mass)
        #: the wheels' rim speed at the motors' no-load speed, m/s: the setpoints stop there
        self.top_speed = self.fw.top_speed
        #: the motors' stall torque, N m (the peak torque's scale)
        self.tau_s = self.fw.stall
        #: the firmware runs as its kernel (numba present, ``FPTFC_MJ_JIT`` not 0)
        self.compiled = _compile.enabled()
        ints = lambda a: np.ascontiguousarray(a, np.int64)  # noqa: E731
        self._layout = fw.Layout(ints(self.s_heading), ints(self.s_encoder), ints(self.s_pos),
                                 ints(self.q_xy), ints(self.v_xy), ints(self.v_yaw),
                                 ints(self.act), bool(self.drifts_on),
                                 self.followers[:, 0].astype(float))
        self._mj = [(d.sensordata, d.qpos, d.qvel, d.ctrl, d.qfrc_applied, d.actuator_force)
                    for d in self.data]
        #: MuJoCo's C entry points and the model's address: with them, the compiled path
        #: runs the whole substep loop as one kernel call (:func:`firmware._substeps`)
        self._c = None if _C is None else (*_C, m._address)
        shape = (self.batch, self.R)
        self.u = np.zeros(shape + (2,))
        self.v_ref = np.zeros(shape + (2,))     # omni: world velocity; diffdrive: (v, w)
        self.integral = np.zeros(shape + (self.W,))
        #: omni3: a yaw-rate setpoint added to the heading hold, rad/s (0 in formations)
        self.yaw_rate = np.zeros(shape)
        self.peak_torque = np.zeros(self.batch)
        self.peak_slip = np.zeros(self.batch)
        self._fresh = np.zeros(self.batch, bool)
        self._seen = np.zeros((self.batch, len(WARNINGS)), np.int64)
        #: each variant's arrays for the compiled loop (views: the state is written in place)
        arenas = [_arena_use(d) if self.compiled else None for d in self.data]
        self._has_arena = all(a is not None for a in arenas)
        nw = len(WARNINGS)
        warnings = [np.ctypeslib.as_array((ctypes.c_int32 * (2 * nw)).from_address(
            d.warning.lastinfo.ctypes.data)).reshape(nw, 2) for d in self.data]
        arenas = [a if self._has_arena else np.zeros(1, np.uint64) for a in arenas]
        self._variants = [fw.Variant(
            d._address, *self._mj[b], warnings[b], self._seen[b], arenas[b], self.u[b],
            self.v_ref[b], self.integral[b], self.yaw_rate[b], self.c1[b], self.c2[b],
            self.peak_torque, self.peak_slip, self._fresh, b)
            for b, d in enumerate(self.data)]
        #: the same for the stage kernels (:class:`firmware.Variants`)
        self._batch = fw.Variants(
            np.array([[d._address, *(a.ctypes.data for a in self._mj[b]),
                       warnings[b].ctypes.data, arenas[b].ctypes.data]
                      for b, d in enumerate(self.data)], np.int64).reshape(self.batch, 9),
            np.array([a.size for a in self._mj[0]] + [nw], np.int64), self._seen, self.u,
            self.v_ref, self.integral, self.yaw_rate, self.c1, self.c2, self.peak_torque,
            self.peak_slip, self._fresh)
        if self.compiled and self._c is not None:
            _compile.announce("wheeled")
            self._substeps(0, 0)  # compile (or load) it now, outside the step loop

    # ------------------------------------------------------------------ protocol
    def reset(self) -> None:
        key = self.model.key("initial").id
        for b, d in enumerate(self.data):
            mujoco.mj_resetDataKeyframe(self.model, d, key)
            mujoco.mj_forward(self.model, d)
            self._seen[b] = d.warning.number
        self.u[:] = 0.0
        self.v_ref[:] = 0.0
        self.integral[:] = 0.0
        self.peak_torque[:] = 0.0
        self.peak_slip[:] = 0.0
        self._fresh[:] = True
        mjsetup.install()  # again: importing dm_control routes MuJoCo's warnings to absl
        mjsetup.pop()

    def set_velocity_state(self, robots: np.ndarray, v: np.ndarray) -> None:
        """Velocity of the tracked point of ``robots`` to ``v`` (B, len(robots), 2), wheels
        rolling without slip; a differential drive is turned to face its velocity."""
        robots = np.asarray(robots)
        v = np.asarray(v, float).reshape(self.batch, len(robots), 2)
        for b, d in enumerate(self.data):
            for j, r in enumerate(robots):
                vx, vy = v[b, j]
                if self.kind == "omni3":
                    psi = d.qpos[self.q_yaw[r]]
                    self.v_ref[b, r] = (vx, vy)
                    body = kin.rotate(np.array([vx, vy]), psi, inverse=True)
                    wheel = self.J @ np.array([body[0], body[1], 0.0])
                else:
                    speed = float(np.hypot(vx, vy))
                    if speed > 0.0:
                        d.qpos[self.q_yaw[r]] = np.arctan2(vy, vx)
                    self.v_ref[b, r] = (speed, 0.0)
                    wheel = np.full(2, speed / self.geo.wheel_radius)
                d.qvel[self.v_xy[r]] = (vx, vy)
                d.qvel[self.v_yaw[r]] = 0.0
                d.qvel[self.v_wheel[r]] = wheel
            mujoco.mj_forward(self.model, d)
            self._fresh[b] = True

    def sense(self) -> np.ndarray:
        """(B, R, 2) readings of the ``position`` sensors at the current state, m."""
        out = np.empty((self.batch, self.R, 2))
        for b, d in enumerate(self.data):
            self._step1(b, d)
            out[b] = self._mj[b][0][self.s_pos]
        return out

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True (s0, s1), each (B, R, 2): tracked-point position and velocity."""
        return self._gather(1, self.q_xy), self.velocity()

    def velocity(self) -> np.ndarray:
        """(B, R, 2) the tracked point's physical velocity, m/s (the same as :meth:`state`'s
        s1: a wheeled robot has no separate velocity state)."""
        return self._gather(2, self.v_xy)

    def _gather(self, field: int, index: np.ndarray) -> np.ndarray:
        """(B, R, 2) entries ``index`` of each variant's MjData array ``self._mj[b][field]``
        (1 qpos, 2 qvel)."""
        if self.batch == 1:
            return self._mj[0][field][index][None]
        out = np.empty((self.batch, self.R, 2))
        for b, views in enumerate(self._mj):
            out[b] = views[field][index]
        return out

    def actuate(self, u: np.ndarray) -> None:
        """Hold the acceleration command ``u`` (B, R, 2), m/s^2, world frame."""
        self.u[:] = np.asarray(u, float).reshape(self.u.shape)

    def step(self, substeps: int = 1) -> list[list[str]]:
        """``substeps`` physics steps, the low-level loop run before each; per variant the
        MuJoCo warnings raised (from its warning counters, as the slide plant reports them),
        each naming its robot and joint or actuator. A variant stops at its first warning."""
        out: list[list[str]] = []
        for b, d in enumerate(self.data):
            if (self.compiled and self._c is not None and substeps > 0
                    and d.maxuse_arena < ARENA_HEADROOM * self.model.narena):
                warned = self._substeps(b, substeps)
                self._fresh[b] = False
                out.append(self._warned(b, d) if warned else [])
                continue
            warned: list[str] = []
            for _ in range(substeps):
                self._step1(b, d)
                self._low_level(b, d)
                mujoco.mj_step2(self.model, d)
                self._fresh[b] = False
                if (d.warning.number > self._seen[b]).any():
                    warned = self._warned(b, d)
                    break
            out.append(warned)
        mjsetup.pop()
        return out

    def _substeps(self, b: int, substeps: int) -> bool:
        """``substeps`` physics steps of variant ``b`` in one kernel call; whether a
        warning counter grew (the variant stopped after that step)."""
        return fw._substeps(*self._c, substeps, self.fw, self._layout, self._variants[b])

    def _warned(self, b: int, d) -> list[str]:
        """The warnings whose counters grew since the last look, one line each; the
        counters seen move on."""
        counts = d.warning.number
        new = np.where(counts > self._seen[b])[0]
        self._seen[b] = counts
        infos = d.warning.lastinfo
        return [self.describe_warning(WARNINGS[i], int(infos[i])) for i in new]

    # ------------------------------------------------------------------ low level
    def _step1(self, b: int, d) -> None:
        if not self._fresh[b]:
            mujoco.mj_step1(self.model, d)
            self._fresh[b] = True

    def _low_level(self, b: int, d) -> None:
        """Duty cycles (ctrl) and drift forces (qfrc_applied) for variant ``b`` from its
        sensors (after mj_step1), advancing the velocity setpoints by one physics step
        (:mod:`fptfc_mj.sim.wheeled.firmware`: its kernel, or its numpy path)."""
        if self.compiled:
            fw._firmware(self.fw, self._layout, self._variants[b])
            return
        psi = d.sensordata[self.s_heading]                     # (R,)
        speed = d.sensordata[self.s_encoder]                   # (R, W) wheel speeds
        duty, self.v_ref[b], self.integral[b] = fw.low_level(
            self.fw, self.u[b], psi, speed, self.v_ref[b], self.integral[b], self.yaw_rate[b])
        d.ctrl[self.act] = duty
        if self.drifts_on:
            d.qfrc_applied[self.v_xy] = fw.drift_forces(
                self.fw, d.qpos[self.q_xy], d.qvel[self.v_xy], self.c1[b], self.c2[b],
                self.followers)
        self._measure(b, d, speed, psi)

    def _measure(self, b: int, d, speed: np.ndarray, psi: np.ndarray) -> None:
        """Running peaks of |motor torque| (last step's) and of wheel slip speed, m/s."""
        self.peak_torque[b] = max(self.peak_torque[b], float(np.abs(d.actuator_force[
            self.act]).max()))
        self.peak_slip[b] = max(self.peak_slip[b], float(np.abs(self.slip(d, speed, psi)).max()))

    def slip(self, d, speed: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """(R, W) slip speed of each wheel along its rolling direction, m/s: R phidot minus
        the contact's speed along it (0 when rolling without slip)."""
        return fw.slip(self.fw, speed, d.qvel[self.v_xy], d.qvel[self.v_yaw], psi)

    # ------------------------------------------------------------------ reporting
    def describe_warning(self, name: str, info: int) -> str:
        """One line for warning ``name`` with its ``info``: the joint of the DOF it names,
        or the actuator (and so the robot and wheel) of a bad ctrl."""
        return describe_warning(self.model, name, info)

    def telemetry(self) -> dict[str, np.ndarray]:
        """Arrays the core logs every control step: ``joint_pos`` (B, nq) float32, every
        joint position (chassis, heading, wheels), so that a video shows the wheels turn."""
        out = np.empty((self.batch, self.model.nq), np.float32)
        for b, views in enumerate(self._mj):
            out[b] = views[1]
        return {"joint_pos": out}


    # ------------------------------------------------------------------ stage kernels
    def invalidate(self) -> None:
        """After compiled steps: MuJoCo's messages of them are dropped (its warnings are
        read from the counters, :meth:`new_warnings`)."""
        if mjsetup.pending():
            mjsetup.pop()

    def new_warnings(self) -> list[list[str]]:
        """Per variant, the MuJoCo warnings raised since the last look, one line each."""
        mjsetup.pop()
        return [self._warned(b, d) if (d.warning.number > self._seen[b]).any() else []
                for b, d in enumerate(self.data)]

    def kernel(self, what: str, ctx):
        """The stage kernels (:mod:`fptfc_mj.stage`) of ``"sense"`` (mj_step1 where it has
        not run at this state, the sensors and state into the bus, row k of ``joint_pos``
        logged), ``"actuate"`` (the command held) and ``"physics"`` (every variant's
        :func:`firmware._substeps`: RERUN where a variant has used its arena's headroom,
        STOP where a running variant's warning counter grew), sharing one view; or why
        not."""
        if not self.compiled:
            return "the plant steps on its numpy path"
        if self._c is None:
            return "libmujoco's C entry points are not found next to the bindings"
        if what == "physics" and not self._has_arena:
            return "mjData.maxuse_arena is not found in the struct"
        fn = _STAGES.get(what)
        if fn is None:
            return None
        step1, step2, model = self._c
        return Kernel(fn, WheeledView(step1, step2, model, self.fw, self._layout, self._batch,
                                      ctx.divisor, ARENA_HEADROOM * self.model.narena,
                                      ctx.log["joint_pos"]))


class WheeledView(NamedTuple):
    """The wheeled plant's stage kernels' view (:meth:`WheeledPlant.kernel`)."""

    step1: object
    step2: object
    model: int
    firmware: fw.Constants
    layout: fw.Layout
    variants: fw.Variants
    divisor: int
    arena_limit: float
    """the arena use (bytes) from which a step goes through the bindings"""
    joint_pos: np.ndarray
    """(K, B, nq) float32: the log's joint positions"""


@_compile.kernel
def _sense_stage(k, bus, view):
    """:meth:`WheeledPlant.sense`, ``state`` and ``velocity`` into the bus (the step's
    attack labels start at zero) and :meth:`WheeledPlant.telemetry` into row k."""
    ix = view.layout
    for b in range(view.variants.places.shape[0]):
        v = fw.variant(view.variants, b)
        if not v.fresh[v.b]:
            view.step1(view.model, v.data)
            v.fresh[v.b] = True
        for r in range(ix.s_pos.shape[0]):
            for a in range(2):
                bus.w[b, r, a] = v.sensordata[ix.s_pos[r, a]]
                bus.s0[b, r, a] = v.qpos[ix.q_xy[r, a]]
                x = v.qvel[ix.v_xy[r, a]]
                bus.s1[b, r, a] = x
                bus.vel[b, r, a] = x
            bus.active[b, r] = 0
        for i in range(v.qpos.size):
            view.joint_pos[k, b, i] = v.qpos[i]
    return GO


@_compile.kernel
def _actuate_stage(k, bus, view):
    """:meth:`WheeledPlant.actuate` of ``bus.u``."""
    for b in range(view.variants.places.shape[0]):
        u = view.variants.u[b]
        for r in range(u.shape[0]):
            for a in range(2):
                u[r, a] = bus.u[b, r, a]
    return GO


@_compile.kernel
def _physics_stage(k, bus, view):
    """:meth:`WheeledPlant.step` of every variant: RERUN before anything moves where one
    has used its arena's headroom (the step then goes through the bindings); STOP after
    the step where a running variant's warning counter grew (a stopped variant's warnings
    are seen and dropped, as the core drops them)."""
    B = view.variants.places.shape[0]
    for b in range(B):
        if not fw.variant(view.variants, b).arena[0] < view.arena_limit:
            return RERUN
    status = GO
    for b in range(B):
        v = fw.variant(view.variants, b)
        if fw._substeps(view.step1, view.step2, view.model, view.divisor, view.firmware,
                        view.layout, v):
            if bus.alive[b]:
                status = STOP
            else:
                for i in range(v.seen.size):
                    v.seen[i] = v.warnings[i, 1]
    return status


_STAGES = {"sense": _sense_stage, "actuate": _actuate_stage, "physics": _physics_stage}


def make(variants: Sequence[Scenario], scene: Scene | None = None, *,
         threads: int = 1) -> WheeledPlant:
    """The plant factory registered for ``omni3`` and ``diffdrive``."""
    return WheeledPlant(variants, scene, threads=threads)
