"""The MuJoCo plant: B copies of the scene's robots, sensed, actuated and stepped by name.

Per axis of each robot, the velocity-servo realisation of (4.1) (``assets/omni_base``):
``cmd`` carries the acceleration-channel input mu + omega, ``bias2`` the nonlinearity
r_{m,2}(s) (integrated into the velocity state with the command) and ``bias1`` the drift
r_{m,1}(s) of the position channel. The paper's velocity state s_{m,1} is the sum of the
``cmd`` and ``bias2`` activations. Leaders follow (4.2) and carry no nonlinearity.

Every array is (B, R, 2). One physics back end per batch size, behind the same views:

- B = 1: one ``MjData`` stepped as ``mj_step1`` (in :meth:`MujocoPlant.sense`, so the
  position sensor belongs to the state the control is computed for) and ``mj_step2``;
- B > 1: B ``MjData`` (:class:`~fptfc_mj.sim.datas.Datas`) on the compiled path with one
  thread, stepped by the physics kernel, else a persistent ``mujoco.batch.Batch``; either
  way each step ends at ``mjSTAGE_VEL``, so the sensors read before the next step belong to
  that state too (the same split and the same numbers, bit for bit).

MuJoCo warnings reach the core through one path, :meth:`MujocoPlant.step`: the warning
counters of each variant (``mjData.warning``), described with the robot and joint of the
DOF a warning names.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import mujoco.batch
import numpy as np

from fptfc_mj import mjsetup
from fptfc_mj.method import _compile
from fptfc_mj.method._compile import twins
from fptfc_mj.method.dynamics import drifts
from fptfc_mj.scenario.derived import plant_drifts
from fptfc_mj.sim import datas, realism
from fptfc_mj.sim.datas import Datas, Rows
from fptfc_mj.sim.model import Scene
from fptfc_mj.stage import RERUN, STOP, Kernel

#: MuJoCo's warnings, in mjtWarning order, with what each means.
WARNINGS = [mujoco.mjtWarning(i).name for i in range(mujoco.mjtWarning.mjNWARNING.value)]
_MEANING = {
    "mjWARN_INERTIA": "invalid inertia at body {info}",
    "mjWARN_CONTACTFULL": "too many contacts ({info})",
    "mjWARN_CNSTRFULL": "too many constraints ({info})",
    "mjWARN_VGEOMFULL": "too many visual geoms ({info})",
    "mjWARN_BADQPOS": "NaN, Inf or huge value in QPOS at DOF {info}",
    "mjWARN_BADQVEL": "NaN, Inf or huge value in QVEL at DOF {info}",
    "mjWARN_BADQACC": "NaN, Inf or huge value in QACC at DOF {info}",
    "mjWARN_BADCTRL": "NaN, Inf or huge value in CTRL at actuator {info}",
}
_DOF_WARNINGS = {"mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC"}
_ACTUATOR_WARNINGS = {"mjWARN_BADCTRL"}


@dataclass(frozen=True)
class Indices:
    """Where each robot's actuators, activations, joints and sensor live in the model.

    Every array is (R, 2), per robot and axis: actuator ids ``cmd``, ``bias1``, ``bias2``,
    activation addresses ``act_cmd``, ``act_bias2``, qpos addresses ``qpos``, joint ids
    ``joints``, dof addresses ``dofs``, and sensordata addresses ``sensor``.
    """

    cmd: np.ndarray
    bias1: np.ndarray
    bias2: np.ndarray
    act_cmd: np.ndarray
    act_bias2: np.ndarray
    qpos: np.ndarray
    joints: np.ndarray
    dofs: np.ndarray
    sensor: np.ndarray

    @staticmethod
    def of(scene: Scene) -> Indices:
        m = scene.model
        ids = lambda kind, suffix: np.array(  # noqa: E731
            [[getattr(m, kind)(f"{n}/{suffix}_{a}").id for a in "xy"] for n in scene.names])
        cmd, bias2 = ids("actuator", "cmd"), ids("actuator", "bias2")
        joints = np.array([[m.joint(f"{n}/{a}").id for a in "xy"] for n in scene.names])
        adr = np.array([m.sensor(f"{n}/position").adr[0] for n in scene.names])
        return Indices(cmd=cmd, bias1=ids("actuator", "bias1"), bias2=bias2,
                       act_cmd=m.actuator_actadr[cmd], act_bias2=m.actuator_actadr[bias2],
                       qpos=m.jnt_qposadr[joints], joints=joints, dofs=m.jnt_dofadr[joints],
                       sensor=adr[:, None] + np.arange(2))


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """An (R, 2) address array as the slice it equals where its entries are an arithmetic
    progression (the usual layout; a sliced read of 1000 robots costs a quarter of the
    indexed one, measured), else itself."""
    flat = index.ravel()
    step = int(flat[1] - flat[0]) if flat.size > 1 else 1
    if step > 0 and np.array_equal(flat, flat[0] + step * np.arange(flat.size)):
        return slice(int(flat[0]), int(flat[0]) + step * flat.size, step)
    return index


def drift_coefficients(variants: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """r_{m,1}, r_{m,2} coefficients of the variants (:func:`fptfc_mj.scenario.derived.
    plant_drifts`: none for a wheeled robot whose ``loop.drifts`` is ``none``, as on its own
    plant): (6,) plain floats when they all agree (zero terms are then skipped), else
    (6, B, 1, 1)."""
    c1, c2 = (np.array(c) for c in zip(*(plant_drifts(v) for v in variants)))
    if (c1 == c1[0]).all() and (c2 == c2[0]).all():
        return c1[0], c2[0]
    return c1.T[:, :, None, None], c2.T[:, :, None, None]


def describe_warning(model: mujoco.MjModel, name: str, info: int) -> str:
    """A MuJoCo warning as one line, naming the joint (and robot) of the DOF it names, or
    the actuator (and so the robot, and the axis or wheel) of a bad ctrl."""
    text = _MEANING.get(name, name).format(info=info)
    if name in _DOF_WARNINGS and 0 <= info < model.nv:
        text += f" (joint {model.joint(int(model.dof_jntid[info])).name})"
    elif name in _ACTUATOR_WARNINGS and 0 <= info < model.nu:
        text += f" ({model.actuator(info).name})"
    return f"{name}: {text}"


class MujocoPlant:
    """The robots of ``scene`` for B variants (``variants``: their scenarios, sharing the
    scene), with (B, R, 2) inputs and outputs.

    Attributes:
        friction_force: (B, 1, 1) Coulomb friction force the drive assumes and feeds
            forward through the ``ff_<axis>`` actuators (scene built with
            ``friction_compensation``), N: f = friction_force tanh(v_set /
            FRICTION_VELOCITY), v_set = s1 + r1 the servo's velocity setpoint.
    """

    #: velocity scale of the smooth sign in the friction feed-forward, m/s.
    FRICTION_VELOCITY = 0.01

    def __init__(self, variants: Sequence, scene: Scene, *, threads: int = 1):
        self.scene = scene
        self.model = m = scene.model
        self.batch = B = len(variants)
        self.timestep = float(m.opt.timestep)
        self.ix = Indices.of(scene)
        self._c1, self._c2 = drift_coefficients(variants)
        self._follower = (scene.roles == 1)[:, None]                          # (R, 1)
        self._fmask = self._follower.astype(float)
        if B == 1:
            self.data = mujoco.MjData(m)
            d = self.data
            self._qpos, self._qvel, self._act = d.qpos[None], d.qvel[None], d.act[None]
            self._ctrl, self._sensordata = d.ctrl[None], d.sensordata[None]
            self.sim = None
        else:
            self.data = None
            self.sim = _batch_store(m, B, threads)
            bind = self.sim.bind
            self._qpos, self._qvel, self._act = bind("qpos"), bind("qvel"), bind("act")
            self._ctrl, self._sensordata = bind("ctrl"), bind("sensordata")
        self._seen = np.zeros((B, len(WARNINGS)), np.int64)
        #: the warning counters, live (a batch's own array, updated by its every call)
        self._live = self.data.warning.number[None] if B == 1 else self.sim.warning[:, :, 1]
        #: the step result of B variants without warnings (never modified)
        self._none = _NONE if B == 1 else [[] for _ in range(B)]
        self.friction_force = np.array([realism.friction_force(v) for v in variants],
                                       float)[:, None, None]
        self._ff = None
        if self.friction_force.any():
            self._ff = np.array([[m.actuator(f"{n}/ff_{a}").id for a in "xy"]
                                 for n in scene.names])
        self._state: tuple[np.ndarray, np.ndarray] | None = None
        self._state_index = tuple(_as_slice(i) for i in (self.ix.qpos, self.ix.act_cmd,
                                                         self.ix.act_bias2))
        self._dof_index = _as_slice(self.ix.dofs)
        self.compiled = _compile.enabled()
        if self.compiled:  # the inputs written by one kernel (:func:`_write_inputs`)
            ix = self.ix
            c1, c2 = (np.broadcast_to(np.asarray(c).reshape(6, -1).T, (B, 6)).copy()
                      for c in (self._c1, self._c2))
            ff = np.zeros((0, 2), np.int64) if self._ff is None else self._ff
            self._kernel_args = (
                *(np.ascontiguousarray(a, np.int64) for a in (ix.cmd, ix.bias1, ix.bias2,
                                                              ix.qpos, ix.act_cmd,
                                                              ix.act_bias2, ff)),
                c1, c2, np.ascontiguousarray(self._fmask[:, 0]),
                np.ascontiguousarray(self.friction_force.reshape(B)), self.FRICTION_VELOCITY)
            self._no_u = np.zeros((B, len(scene.names), 2))
            _compile.announce("plant")  # and compile (or load) it now, outside the step loop
            self._write_biases()

    # ------------------------------------------------------------------ Plant protocol
    def reset(self) -> None:
        """Every variant at the keyframe ``initial``, zero velocity states."""
        key = self.model.key("initial").id
        mjsetup.install()  # again: importing dm_control routes MuJoCo's warnings to absl
        if self.sim is None:
            mujoco.mj_resetDataKeyframe(self.model, self.data, key)
            mujoco.mj_forward(self.model, self.data)
        else:
            self.sim.reset(keyframe=key)
        mjsetup.pop()
        self._seen[:] = self._counts()
        self._state = None

    def set_velocity_state(self, robots: np.ndarray, v: np.ndarray) -> None:
        """Velocity state s1 (the ``cmd`` activation) and joint velocity of ``robots``
        (indices) to ``v`` (B, len(robots), 2), then the derived quantities."""
        ix = self.ix
        self._act[:, ix.act_cmd[robots]] = v
        self._act[:, ix.act_bias2[robots]] = 0.0
        self._qvel[:, ix.dofs[robots]] = v
        if self.sim is None:
            mujoco.mj_forward(self.model, self.data)
        else:
            self.sim.forward()
        self._state = None

    def sense(self) -> np.ndarray:
        """(B, R, 2) positions from the ``position`` framepos sensors at the current state."""
        if self.sim is None:
            mujoco.mj_step1(self.model, self.data)
            self._state = None
        return self._sensordata[:, self.ix.sensor]

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True (s0, s1): (B, R, 2) joint positions and the paper's velocity state (fresh
        arrays, computed once per state and reused until the state changes)."""
        if self._state is None:
            shape = (self.batch, *self.ix.qpos.shape)
            qpos, cmd, bias2 = self._state_index
            act = self._act
            self._state = (np.array(self._qpos[:, qpos].reshape(shape)),
                           (act[:, cmd] + act[:, bias2]).reshape(shape))
        return self._state

    def velocity(self) -> np.ndarray:
        """(B, R, 2) the bodies' physical velocity, m/s: the slide joints' qvel (the servo
        drives it to s1 + r1 within m / kv; the paper's state s1 is :meth:`state`'s)."""
        shape = (self.batch, *self.ix.dofs.shape)
        return np.array(self._qvel[:, self._dof_index].reshape(shape))

    def actuate(self, u: np.ndarray) -> None:
        """Write the acceleration-channel input (B, R, 2) to ``cmd`` and the plant's own
        nonlinearities r_{m,1}, r_{m,2} (followers only) to ``bias1`` / ``bias2``."""
        if self.compiled:
            _write_inputs(self._ctrl, self._qpos, self._act, np.ascontiguousarray(u), True,
                          *self._kernel_args, 0, self.batch)
            return
        self._ctrl[:, self.ix.cmd] = u
        self._write_biases()

    def step(self, substeps: int = 1) -> list[list[str]]:
        """Advance ``substeps`` physics steps with ``cmd`` held; per variant, the MuJoCo
        warnings raised, one line each."""
        if self.sim is None:
            mujoco.mj_step2(self.model, self.data)
            self._state = None
            for _ in range(substeps - 1):
                mujoco.mj_step1(self.model, self.data)
                self._write_biases()
                mujoco.mj_step2(self.model, self.data)
                self._state = None
            if not mjsetup.pending():
                return _NONE
        else:
            vel = mujoco.mjtStage.mjSTAGE_VEL
            self.sim.step(None, stage=vel)
            self._state = None
            for _ in range(substeps - 1):
                self._write_biases()
                self.sim.step(None, stage=vel)
                self._state = None
        mjsetup.pop()
        return self._new_warnings()

    # ------------------------------------------------------------------ internals
    def _write_biases(self) -> None:
        if self.compiled:
            _write_inputs(self._ctrl, self._qpos, self._act, self._no_u, False,
                          *self._kernel_args, 0, self.batch)
            return
        s0, s1 = self.state()
        ctrl, ix = self._ctrl, self.ix
        r1, r2 = drifts(s0, s1, self._c1, self._c2)
        r1 = np.where(self._follower, r1, 0.0)   # a leader's biases are 0.0 (as in the kernel)
        ctrl[:, ix.bias1] = r1
        ctrl[:, ix.bias2] = np.where(self._follower, r2, 0.0)
        if self._ff is not None:
            ctrl[:, self._ff] = self.friction_force * np.tanh((s1 + r1) / self.FRICTION_VELOCITY)

    def _counts(self) -> np.ndarray:
        """(B, nwarning) warning counters."""
        return self._live.astype(np.int64)

    def _infos(self) -> np.ndarray:
        if self.sim is None:
            return self.data.warning.lastinfo[None]
        return np.asarray(self.sim.warning[:, :, 0])

    def _new_warnings(self) -> list[list[str]]:
        if not (_counters_grew(self._live, self._seen, 0, self.batch) if self.compiled
                else (self._live > self._seen).any()):
            return self._none
        new = self._live > self._seen
        self._seen[:] = self._counts()
        infos = self._infos()
        return [[describe_warning(self.model, WARNINGS[i], int(infos[b, i]))
                 for i in np.where(new[b])[0]] for b in range(self.batch)]


    # ------------------------------------------------------------------ stage kernels
    @property
    def native_physics(self) -> bool:
        """A batch in ``mujoco.batch.Batch`` steps in MuJoCo's own C++ (called from Python
        between the compiled parts of a step); one in :class:`~fptfc_mj.sim.datas.Datas`
        steps in a kernel."""
        return isinstance(self.sim, mujoco.batch.Batch)

    def invalidate(self) -> None:
        """The state changed outside the bindings (compiled steps): read it anew."""
        self._state = None
        if mjsetup.pending():
            mjsetup.pop()

    def new_warnings(self) -> list[list[str]]:
        """Per variant, the MuJoCo warnings raised since the last look, one line each."""
        mjsetup.pop()
        return self._new_warnings()

    def kernel(self, what: str, ctx):
        """The stage kernels (:mod:`fptfc_mj.stage`) of ``"sense"``, ``"actuate"`` and
        ``"physics"`` (a single run's: ``mj_step1``/``mj_step2`` through libmujoco's C
        entry points), or why not."""
        if not self.compiled:
            return "the plant steps on its numpy path"
        single = self.sim is None
        if single and _C is None:
            return "libmujoco's C entry points are not found next to the bindings"
        step1, step2 = _C if _C is not None else (None, None)
        model = self.model._address
        data = self.data._address if single else 0
        ix = self.ix
        if what == "sense":
            return Kernel(_sense_stage, SenseView(
                step1, model, data, single, self._qpos, self._act, self._qvel,
                self._sensordata, *(np.ascontiguousarray(i, np.int64) for i in (
                    ix.sensor, ix.qpos, ix.act_cmd, ix.act_bias2, ix.dofs))), blocks=True)
        inputs = InputsView(self._ctrl, self._qpos, self._act, *self._kernel_args)
        if what == "actuate":
            return Kernel(_actuate_stage, inputs, blocks=True)
        if what == "physics" and isinstance(self.sim, Datas):
            d = self.sim
            return Kernel(_batch_physics_stage, BatchPhysicsView(
                step1, step2, model, d.places, d.rows, d.used, d.memory_limit, ctx.divisor,
                self._live, self._seen, self._no_u, inputs), blocks=True)
        if what == "physics" and single:
            memory = _memory_use(self.data)
            if memory is None:
                return "mjData's maxuse_stack and maxuse_arena are not found in its struct"
            return Kernel(_physics_stage, PhysicsView(
                step1, step2, model, data, ctx.divisor, self.data.warning.number,
                self._seen[0], self._no_u, inputs, *memory,
                int(ARENA_HEADROOM * self.data.narena)))
        return None


_NONE: list[list[str]] = [[]]
"""The step result of one variant without warnings (never modified)."""


# --------------------------------------------------------------------------- C entry points

def _libmujoco():
    """(mj_step1, mj_step2) of the libmujoco the bindings loaded, as ctypes functions, or
    None where the library is not found by name next to the bindings."""
    lib = mjsetup.library()
    if lib is None:
        return None
    try:
        step1, step2 = lib.mj_step1, lib.mj_step2
    except AttributeError:
        return None
    for f in (step1, step2):
        f.argtypes = (ctypes.c_void_p, ctypes.c_void_p)
        f.restype = None
    return step1, step2


#: MuJoCo's C entry points for the compiled physics (None: a single run steps staged)
_C = _libmujoco()

ARENA_HEADROOM = 0.5
"""The share of MuJoCo's arena (``narena``: its stack and arena together) a compiled physics
step may find used (``maxuse_stack + maxuse_arena``): past it (contacts pile up) the step
runs through the bindings, where an arena outgrown is an exception rather than an abort
inside compiled code."""

_USE_FIELDS = ("maxuse_stack", "maxuse_arena")
_use_words: np.ndarray | None = None


def _memory_use(data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray] | None:
    """(a view of ``data``'s struct as words, the words of ``maxuse_stack`` and
    ``maxuse_arena``), or None. Their places are found once per process on a scratch
    ``MjData``: the one word each that takes two values written through the bindings."""
    global _use_words
    if _use_words is None:
        scratch = mujoco.MjData(data.model)
        words = _words(scratch)
        found = []
        for field in _USE_FIELDS:
            places = None
            for mark in (0x5EED_F00D_1234, 0x0BAD_CAFE_4321):
                setattr(scratch, field, mark)
                here = set(np.flatnonzero(words == mark).tolist())
                places = here if places is None else places & here
            setattr(scratch, field, 0)
            found.append(places.pop() if len(places) == 1 else -1)
        _use_words = np.array(found, np.int64)
    if (_use_words < 0).any():
        return None
    return _words(data), _use_words


def _arena_use(data: mujoco.MjData) -> np.ndarray | None:
    """A one-entry view of ``data.maxuse_arena`` in its struct (:func:`_memory_use`), or
    None."""
    found = _memory_use(data)
    if found is None:
        return None
    words, used = found
    return words[used[1]:used[1] + 1]


def _words(data: mujoco.MjData) -> np.ndarray:
    """The first 512 words of ``data``'s struct (a view)."""
    return np.ctypeslib.as_array((ctypes.c_uint64 * 512).from_address(data._address))


class SenseView(NamedTuple):
    step1: object
    model: int
    data: int
    single: bool
    qpos: np.ndarray
    act: np.ndarray
    qvel: np.ndarray
    sensordata: np.ndarray
    sensor: np.ndarray
    qadr: np.ndarray
    acmd: np.ndarray
    abias2: np.ndarray
    dofs: np.ndarray


class InputsView(NamedTuple):
    """:func:`_write_inputs`'s arrays and numbers."""

    ctrl: np.ndarray
    qpos: np.ndarray
    act: np.ndarray
    cmd: np.ndarray
    bias1: np.ndarray
    bias2: np.ndarray
    qadr: np.ndarray
    acmd: np.ndarray
    abias2: np.ndarray
    ff: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    fmask: np.ndarray
    friction_force: np.ndarray
    friction_velocity: float


class PhysicsView(NamedTuple):
    step1: object
    step2: object
    model: int
    data: int
    divisor: int
    warnings: np.ndarray
    seen: np.ndarray
    no_u: np.ndarray
    inputs: InputsView
    memory: np.ndarray
    """the words of mjData's struct"""
    used: np.ndarray
    """the places of maxuse_stack and maxuse_arena among them"""
    memory_limit: int


@_compile.kernel
def _sense_stage(k, bus, view):
    """:meth:`MujocoPlant.sense` (``mj_step1`` of a single run first), ``state`` and
    ``velocity`` into the bus; the step's attack labels start at zero."""
    if view.single:
        view.step1(view.model, view.data)
    R = view.sensor.shape[0]
    for b in range(bus.block[0], bus.block[1]):
        for r in range(R):
            for a in range(2):
                bus.w[b, r, a] = view.sensordata[b, view.sensor[r, a]]
                bus.s0[b, r, a] = view.qpos[b, view.qadr[r, a]]
                bus.s1[b, r, a] = view.act[b, view.acmd[r, a]] + view.act[b, view.abias2[r, a]]
                bus.vel[b, r, a] = view.qvel[b, view.dofs[r, a]]
            bus.active[b, r] = 0
    return 0


@_compile.kernel
def _actuate_stage(k, bus, view):
    """:meth:`MujocoPlant.actuate` of ``bus.u``."""
    _write_inputs(view.ctrl, view.qpos, view.act, bus.u, True, view.cmd, view.bias1,
                  view.bias2, view.qadr, view.acmd, view.abias2, view.ff, view.c1, view.c2,
                  view.fmask, view.friction_force, view.friction_velocity, bus.block[0],
                  bus.block[1])
    return 0


@_compile.kernel
def _physics_stage(k, bus, view):
    """:meth:`MujocoPlant.step` of a single run: ``mj_step2``, then ``divisor - 1`` steps
    with the biases rewritten before each; STOP where a warning counter grew. Past the
    arena's headroom, RERUN: the step goes through the bindings."""
    if view.memory[view.used[0]] + view.memory[view.used[1]] > view.memory_limit:
        return RERUN
    v = view.inputs
    view.step2(view.model, view.data)
    for _ in range(view.divisor - 1):
        view.step1(view.model, view.data)
        _write_inputs(v.ctrl, v.qpos, v.act, view.no_u, False, v.cmd, v.bias1, v.bias2,
                      v.qadr, v.acmd, v.abias2, v.ff, v.c1, v.c2, v.fmask, v.friction_force,
                      v.friction_velocity, 0, v.ctrl.shape[0])
        view.step2(view.model, view.data)
    for i in range(view.seen.size):
        if view.warnings[i] > view.seen[i]:
            return STOP
    return 0


class BatchPhysicsView(NamedTuple):
    step1: object
    step2: object
    model: int
    places: np.ndarray
    """(B, 7) each variant's addresses (:attr:`~fptfc_mj.sim.datas.Datas.places`)"""
    rows: Rows
    used: np.ndarray
    memory_limit: int
    divisor: int
    live: np.ndarray
    """(B, nwarning) the warning counters (the rows')"""
    seen: np.ndarray
    no_u: np.ndarray
    inputs: InputsView


@_compile.kernel
def _batch_physics_stage(k, bus, view):
    """:meth:`MujocoPlant.step` of a batch in its ``MjData``
    (:class:`~fptfc_mj.sim.datas.Datas`): per variant ``divisor`` steps, the biases
    rewritten before each but the first; RERUN before anything moves where a variant has
    used its arena's headroom (the step then goes through the bindings), STOP where a
    warning counter grew."""
    lo, hi = bus.block[0], bus.block[1]
    if datas.over(view.places, view.used, view.memory_limit, lo, hi):
        return RERUN
    v = view.inputs
    for b in range(lo, hi):
        for i in range(view.divisor):
            if i > 0:
                _write_inputs(v.ctrl, v.qpos, v.act, view.no_u, False, v.cmd, v.bias1,
                              v.bias2, v.qadr, v.acmd, v.abias2, v.ff, v.c1, v.c2, v.fmask,
                              v.friction_force, v.friction_velocity, b, b + 1)
            datas.step_one(view.step1, view.step2, view.model,
                           datas.data_view(view.places, view.rows, b), view.rows, b)
    if _counters_grew(view.live, view.seen, lo, hi):
        return STOP
    return 0


def _batch_store(model: mujoco.MjModel, batch: int, threads: int):
    """A batch's MjData: :class:`~fptfc_mj.sim.datas.Datas` on the compiled path with one
    thread (stepped by a kernel), else a persistent ``mujoco.batch.Batch``."""
    if threads == 1 and _compile.enabled() and _C is not None and \
            _memory_use(mujoco.MjData(model)) is not None:
        return Datas(model, batch, _C, _memory_use, int(ARENA_HEADROOM * model.narena))
    return mujoco.batch.Batch(model, batch, nthread=threads, persistent=True)


def make(variants: Sequence, scene: Scene | None = None, *, threads: int = 1) -> MujocoPlant:
    """The slide robots' plant (``robots.model: slide``) of ``variants``."""
    from fptfc_mj.sim.model import build_scene

    return MujocoPlant(variants, scene if scene is not None else build_scene(variants[0]),
                       threads=threads)


@_compile.kernel
def _counters_grew(live, seen, lo, hi):
    """Whether any warning counter of variants lo .. hi - 1 in ``live`` (B, nwarning)
    exceeds ``seen``: what a batch asks after each ``Batch.step``, compiled. Right after a
    step through 256 simulations' data, numpy's compare and ``any`` took ~75 us a step
    (their code and buffers out of the caches); this loop ~2 us."""
    for b in range(lo, hi):
        for i in range(live.shape[1]):
            if live[b, i] > seen[b, i]:
                return True
    return False


@_compile.helper
def _write_inputs(ctrl, qpos, act, u, has_u, cmd, bias1, bias2, qadr, acmd, abias2, ff, c1, c2,
                  fmask, friction_force, friction_velocity, lo, hi):
    """:meth:`MujocoPlant.actuate` (with ``has_u``) or the biases alone, for variants
    lo .. hi - 1, every robot and axis: ``cmd`` <- u, ``bias1``/``bias2`` <- r_1, r_2 of
    (4.1) at the current state (followers only, 0.0 at a leader;
    :func:`fptfc_mj.method.dynamics.terms`, zero terms skipped as
    :func:`fptfc_mj.method.dynamics.combine` skips them), and the friction feed-forward."""
    R = cmd.shape[0]
    for b in range(lo, hi):
        for r in range(R):
            for a in range(2):
                s0 = qpos[b, qadr[r, a]]
                s1 = act[b, acmd[r, a]] + act[b, abias2[r, a]]
                if has_u:
                    ctrl[b, cmd[r, a]] = u[b, r, a]
                r1 = 0.0
                r2 = 0.0
                if fmask[r] != 0.0:   # a leader's drifts are not evaluated
                    v = twins.terms(s0, s1)
                    r1 = _combine(v, c1[b], c1[b])
                    r2 = _combine(v, c2[b], c2[b])
                ctrl[b, bias1[r, a]] = r1
                ctrl[b, bias2[r, a]] = r2
                if ff.shape[0] > 0:
                    ctrl[b, ff[r, a]] = friction_force[b] * np.tanh((s1 + r1)
                                                                    / friction_velocity)


@_compile.helper
def _combine(values, coeffs, used):
    """:func:`fptfc_mj.method.dynamics.combine` for one variant: sum_i coeffs[i] values[i]
    over the terms where ``used[i]`` is non-zero, in order (0.0 where none is). ``used`` is
    the variant's own coefficients where a run skips its zero terms (the slide plant, the
    wheeled firmware), or a mask of the terms any variant of a batch uses (the ODE plant,
    as ``combine`` sums a batch)."""
    out = 0.0
    first = True
    for i in range(6):
        if used[i] != 0:
            if first:
                out = coeffs[i] * values[i]
                first = False
            else:
                out = out + coeffs[i] * values[i]
    return out
