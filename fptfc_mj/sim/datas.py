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


class DataView(NamedTuple):
    """One ``MjData``: its address and its own arrays (views of its memory)."""

    address: int
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    sensordata: np.ndarray
    number: np.ndarray
    """mjData.warning's counters"""
    lastinfo: np.ndarray
    words: np.ndarray
    """the first words of mjData's struct (:func:`fptfc_mj.sim.plant._memory_use`)"""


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
        memory: (words, places) of :func:`fptfc_mj.sim.plant._memory_use` for each data,
            a function of one ``MjData``.
        memory_limit: the arena use (bytes, stack and arena) past which a step runs
            through the bindings, where an arena outgrown raises rather than aborts.
    """

    def __init__(self, model: mujoco.MjModel, batch: int, entries, memory, memory_limit: int):
        self.model, self.nsim = model, batch
        self.step1, self.step2 = entries
        self.datas = [mujoco.MjData(model) for _ in range(batch)]
        found = [memory(d) for d in self.datas]
        #: where maxuse_stack and maxuse_arena are among a struct's words (one layout)
        self.used = found[0][1]
        self.memory_limit = int(memory_limit)
        self.views = _compile.numba.typed.List([
            DataView(d._address, d.qpos, d.qvel, d.act, d.ctrl, d.sensordata,
                     d.warning.number, d.warning.lastinfo, words)
            for d, (words, _) in zip(self.datas, found)])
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
        _pull_all(self.views, self.rows, True)

    def forward(self) -> None:
        """``mj_forward`` of every variant at its rows' state."""
        _push_all(self.views, self.rows)
        for d in self.datas:
            mujoco.mj_forward(self.model, d)
        _pull_all(self.views, self.rows, False)

    def step(self, ids=None, stage=mujoco.mjtStage.mjSTAGE_VEL) -> None:
        """One physics step of every variant, ending at ``mjSTAGE_VEL`` (``ids`` and
        ``stage`` as ``Batch.step``'s, here None and ``mjSTAGE_VEL`` only)."""
        if ids is not None or stage != mujoco.mjtStage.mjSTAGE_VEL:
            raise ValueError("Datas.step steps every variant to mjSTAGE_VEL")
        if not over(self.views, self.used, self.memory_limit):
            step_all(self.step1, self.step2, self.model._address, self.views, self.rows)
            return
        _push_all(self.views, self.rows)   # through the bindings: an arena outgrown raises
        for d in self.datas:
            mujoco.mj_step2(self.model, d)
            mujoco.mj_step1(self.model, d)
        _pull_all(self.views, self.rows, False)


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
    for i in range(v.number.size):
        rows.warning[b, i, 0] = v.lastinfo[i]
        rows.warning[b, i, 1] = v.number[i]


@_compile.helper
def step_one(step1, step2, model, v, rows, b):
    """One physics step of variant b: its rows in, ``mj_step2``, ``mj_step1``, its rows
    out."""
    push(v, rows, b)
    step2(model, v.address)
    step1(model, v.address)
    pull(v, rows, b, False)


@_compile.helper
def over(views, used, limit):
    """Whether a variant's MjData has used more than ``limit`` of its arena."""
    for b in range(len(views)):
        w = views[b].words
        if w[used[0]] + w[used[1]] > limit:
            return True
    return False


@_compile.kernel
def step_all(step1, step2, model, views, rows):
    """:func:`step_one` of every variant."""
    for b in range(len(views)):
        step_one(step1, step2, model, views[b], rows, b)


@_compile.kernel
def _push_all(views, rows):
    for b in range(len(views)):
        push(views[b], rows, b)


@_compile.kernel
def _pull_all(views, rows, with_ctrl):
    for b in range(len(views)):
        pull(views[b], rows, b, with_ctrl)
