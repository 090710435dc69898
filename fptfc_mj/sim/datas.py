"""B persistent ``MjData`` of one model stepped through MuJoCo's C entry points: the compiled
path's batch of the slide robots (:class:`fptfc_mj.sim.plant.MujocoPlant`).

It offers the part of ``mujoco.batch.Batch``'s surface the plant reads (``bind``,
``warning``, ``reset``, ``forward``, ``step``), with Batch's model of the state: per
variant a row of ``qpos``, ``qvel``, ``act`` and ``ctrl`` (B, n) that is the state, and
``sensordata`` and the warning counters (lastinfo, number) copied out after every call. A
step of variant b copies its row into its ``MjData``, runs ``mj_step2`` then ``mj_step1``
(a persistent ``Batch`` step ending at ``mjSTAGE_VEL``: the sensors read before the next
step belong to the new state) and copies the row and the outputs back. The numbers are
Batch's, bit for bit (tests/test_plant_batch.py).

A kernel reaches the datas through a (B, 7) table of their addresses (:attr:`Datas.places`),
making a variant's :class:`DataView` as it steps it (:func:`data_view`): a numba typed list
of views would cost every process a compilation of the list's methods, which numba does not
cache (0.9 s measured).

Why not ``Batch``: a compiled pipeline with a native ``Batch`` step returns to Python
twice a control step, and ``Batch`` copies each simulation's whole state in and out of
its ``MjData`` every step; here the physics is one more stage kernel
(:func:`fptfc_mj.sim.plant._batch_physics_stage`), so a chunk of a batch's steps runs in
one compiled call, as a single run's does. ``Batch`` stays the plant's store on the numpy
path and where MuJoCo's threads step a batch (``threads`` > 1).
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from fptfc_mj.method import _compile

#: the columns of :attr:`Datas.places`: each variant's MjData address, then the addresses of
#: its qpos, qvel, act, ctrl, sensordata and warning arrays
ADDRESS, QPOS, QVEL, ACT, CTRL, SENSORDATA, WARNING = range(7)

#: the words of mjData's struct a view holds (:func:`fptfc_mj.sim.plant._memory_use`)
WORDS = 512


class DataView(NamedTuple):
    """One ``MjData``: its address and its own arrays (views of its memory), made in a
    kernel from a row of :attr:`Datas.places` (:func:`data_view`)."""

    address: int
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    sensordata: np.ndarray
    warning: np.ndarray
    """(nwarning, 2) int32: mjData.warning's (lastinfo, number), the struct's own"""
    words: np.ndarray
    """the first :data:`WORDS` words of mjData's struct"""


class Rows(NamedTuple):
    """The (B, n) rows: the state (``qpos``, ``qvel``, ``act``, ``ctrl``) and the outputs
    (``sensordata``; ``warning`` (B, nwarning, 2): lastinfo, number, as Batch's)."""

    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    sensordata: np.ndarray
    warning: np.ndarray


class Datas:
    """B ``MjData`` of ``model`` behind Batch's surface (module docstring).

    Args:
        model: the scene's model.
        batch: B.
        entries: (mj_step1, mj_step2), libmujoco's C functions (ctypes).
        memory: :func:`fptfc_mj.sim.plant._memory_use`, (words, places) of one
            ``MjData`` (every data of a model has its struct's layout).
        memory_limit: the arena use (bytes, stack and arena) past which a step runs
            through the bindings, where an arena outgrown raises rather than aborts.
    """

    def __init__(self, model: mujoco.MjModel, batch: int, entries, memory, memory_limit: int):
        self.model, self.nsim = model, batch
        self.step1, self.step2 = entries
        self.datas = [mujoco.MjData(model) for _ in range(batch)]
        #: where maxuse_stack and maxuse_arena are among a struct's words (one layout)
        self.used = memory(self.datas[0])[1]
        self.memory_limit = int(memory_limit)
        #: (B, 7) each variant's addresses (:data:`ADDRESS` ...): a kernel makes its
        #: :class:`DataView` from them (:func:`data_view`); the datas above keep them valid
        self.places = np.array([[d._address, d.qpos.ctypes.data, d.qvel.ctypes.data,
                                 d.act.ctypes.data, d.ctrl.ctypes.data,
                                 d.sensordata.ctypes.data, d.warning.lastinfo.ctypes.data]
                                for d in self.datas], np.int64).reshape(batch, 7)
        nw = len(self.datas[0].warning)
        self.rows = Rows(*(np.zeros((batch, getattr(model, n))) for n in
                           ("nq", "nv", "na", "nu", "nsensordata")),
                         np.zeros((batch, nw, 2), np.int32))
        self.warning = self.rows.warning

    def bind(self, name: str) -> np.ndarray:
        """The live (B, n) rows of field ``name``."""
        return getattr(self.rows, name)

    def reset(self, keyframe: int) -> None:
        """Every variant at ``keyframe``, then ``mj_forward`` (as ``Batch.reset``)."""
        for d in self.datas:
            mujoco.mj_resetDataKeyframe(self.model, d, keyframe)
            mujoco.mj_forward(self.model, d)
        _pull_all(self.places, self.rows, True)

    def forward(self) -> None:
        """``mj_forward`` of every variant at its rows' state."""
        _push_all(self.places, self.rows)
        for d in self.datas:
            mujoco.mj_forward(self.model, d)
        _pull_all(self.places, self.rows, False)

    def step(self, ids=None, stage=mujoco.mjtStage.mjSTAGE_VEL) -> None:
        """One physics step of every variant, ending at ``mjSTAGE_VEL`` (``ids`` and
        ``stage`` as ``Batch.step``'s, here None and ``mjSTAGE_VEL`` only)."""
        if ids is not None or stage != mujoco.mjtStage.mjSTAGE_VEL:
            raise ValueError("Datas.step steps every variant to mjSTAGE_VEL")
        if not over(self.places, self.used, self.memory_limit, 0, self.places.shape[0]):
            step_all(self.step1, self.step2, self.model._address, self.places, self.rows)
            return
        _push_all(self.places, self.rows)   # through the bindings: an arena outgrown raises
        for d in self.datas:
            mujoco.mj_step2(self.model, d)
            mujoco.mj_step1(self.model, d)
        _pull_all(self.places, self.rows, False)


@_compile.intrinsic
def array_at(typingctx, address, shape, dtype):
    """The C-contiguous array of ``dtype`` and ``shape`` (a tuple) at ``address`` (an
    int64), unowned: its owner keeps the memory alive while a kernel runs."""
    from numba.core import types
    from numba.core.imputils import impl_ret_borrowed
    from numba.np.arrayobj import make_array, populate_array

    dt = dtype.dtype
    ndim = len(shape)
    aryty = types.Array(dt, ndim, "C")

    def codegen(context, builder, signature, args):
        ary = make_array(aryty)(context, builder)
        item = context.get_data_type(dt)
        size = context.get_constant(types.intp, context.get_abi_sizeof(item))
        dims = [builder.extract_value(args[1], i) for i in range(ndim)]
        strides = [size] * ndim
        for i in range(ndim - 2, -1, -1):
            strides[i] = builder.mul(strides[i + 1], dims[i + 1])
        populate_array(ary, data=builder.inttoptr(args[0], item.as_pointer()), shape=dims,
                       strides=strides, itemsize=size, meminfo=None)
        return impl_ret_borrowed(context, builder, aryty, ary._getvalue())

    return aryty(address, shape, dtype), codegen


@_compile.helper
def data_view(places, rows, b):
    """Variant b's :class:`DataView` from its row of :attr:`Datas.places`, each array
    sized as its rows'."""
    p = places[b]
    f = np.float64
    return DataView(p[ADDRESS], array_at(p[QPOS], (rows.qpos.shape[1],), f),
                    array_at(p[QVEL], (rows.qvel.shape[1],), f),
                    array_at(p[ACT], (rows.act.shape[1],), f),
                    array_at(p[CTRL], (rows.ctrl.shape[1],), f),
                    array_at(p[SENSORDATA], (rows.sensordata.shape[1],), f),
                    array_at(p[WARNING], (rows.warning.shape[1], 2), np.int32),
                    array_at(p[ADDRESS], (WORDS,), np.uint64))


@_compile.helper
def push(v, rows, b):
    """Variant b's state rows into its MjData."""
    for i in range(v.qpos.size):
        v.qpos[i] = rows.qpos[b, i]
    for i in range(v.qvel.size):
        v.qvel[i] = rows.qvel[b, i]
    for i in range(v.act.size):
        v.act[i] = rows.act[b, i]
    for i in range(v.ctrl.size):
        v.ctrl[i] = rows.ctrl[b, i]


@_compile.helper
def pull(v, rows, b, with_ctrl):
    """Variant b's MjData into its rows: the state (``ctrl`` where ``with_ctrl``), the
    sensors and the warning counters."""
    for i in range(v.qpos.size):
        rows.qpos[b, i] = v.qpos[i]
    for i in range(v.qvel.size):
        rows.qvel[b, i] = v.qvel[i]
    for i in range(v.act.size):
        rows.act[b, i] = v.act[i]
    if with_ctrl:
        for i in range(v.ctrl.size):
            rows.ctrl[b, i] = v.ctrl[i]
    for i in range(v.sensordata.size):
        rows.sensordata[b, i] = v.sensordata[i]
    for i in range(v.warning.shape[0]):
        rows.warning[b, i, 0] = v.warning[i, 0]
        rows.warning[b, i, 1] = v.warning[i, 1]


@_compile.helper
def step_one(step1, step2, model, v, rows, b):
    """One physics step of variant b: its rows in, ``mj_step2``, ``mj_step1``, its rows
    out."""
    push(v, rows, b)
    step2(model, v.address)
    step1(model, v.address)
    pull(v, rows, b, False)


@_compile.helper
def over(places, used, limit, lo, hi):
    """Whether one of variants lo .. hi - 1's MjData has used more than ``limit`` of its
    arena."""
    for b in range(lo, hi):
        w = array_at(places[b, ADDRESS], (WORDS,), np.uint64)
        if w[used[0]] + w[used[1]] > limit:
            return True
    return False


@_compile.kernel
def step_all(step1, step2, model, places, rows):
    """:func:`step_one` of every variant."""
    for b in range(places.shape[0]):
        step_one(step1, step2, model, data_view(places, rows, b), rows, b)


@_compile.kernel
def _push_all(places, rows):
    for b in range(places.shape[0]):
        push(data_view(places, rows, b), rows, b)


@_compile.kernel
def _pull_all(places, rows, with_ctrl):
    for b in range(places.shape[0]):
        pull(data_view(places, rows, b), rows, b, with_ctrl)
