"""The fused step: :class:`fptfc_mj.sim.core.Simulation`'s stages in compiled code, for the
paper's controller on the MuJoCo robots.

A step of the core is eight stage methods, each a few small numpy operations or one kernel;
at nine robots their Python calls cost ten times the physics. Where every stage of a run is
one the kernels know, the core hands whole runs of steps to this module instead:

- :func:`_pre` is one control step up to the physics, for every variant: ``sense`` (the
  position sensors, the true state), ``control`` (the controller's kernel
  :func:`fptfc_mj.controllers.fptfc._step_kernel`, the leaders'
  :func:`fptfc_mj.controllers.leader._tracking_kernel`), ``attack`` (a row of the actuator
  attacks' table, :meth:`fptfc_mj.attacks.ActuatorStage.table`, and the limit), the
  divergence check, ``log`` (row k) and ``actuate`` (the plant's
  :func:`fptfc_mj.sim.plant._write_inputs`);
- :func:`_post` is what follows the physics: the observers' and networks' integration
  (:func:`fptfc_mj.controllers.fptfc._advance_kernel`) and the leaders';
- :func:`_run` steps a single run (B = 1) through many control steps in one call, calling
  MuJoCo's ``mj_step1``/``mj_step2`` itself (through ``libmujoco``'s C entry points) and
  reading its warning counters between steps; a batch (B > 1) calls :func:`_pre` and
  :func:`_post` around ``mujoco.batch.Batch``'s step from Python.

Every equation stays in its one home: these kernels only call the kernels and compiled
twins the stage methods call, in the stages' order, on the same values, so a fused run is
bit-identical to a staged one (``tests/test_fused.py``).

Which runs are fused (:func:`plan`): the compiled path enabled, the MuJoCo slide robots
(``sim.plant.MujocoPlant``), one ``fptfc`` controller for every variant (F^{-1} a graph
product, or a sparse graph's compiled LU solve), no sensor or channel stage (no sensor
noise, bias, delay or packet loss; no sensor or broadcast attack) and actuator attacks of
the waveform kinds only (sinusoid, bias, ramp). Anything else steps through the stage
methods. The two-phase step (:meth:`~fptfc_mj.sim.core.Simulation.prepare` / ``commit``)
of the environments is always staged.

Divergence: a step whose true state, sensed position, estimate, weight or input is not
finite (or overflows) returns before anything of it is logged or actuated, and the core
steps it through the stage methods, which name what diverged and stop that variant; a
MuJoCo warning ends :func:`_run` after the step that raised it, and the core names it.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
import numpy as np

from fptfc_mj import mjsetup
from fptfc_mj.controllers.fptfc import (
    FptfcController,
    _advance_kernel,
    _finish_kernel,
    _step_kernel,
)
from fptfc_mj.controllers.leader import _tracking_kernel
from fptfc_mj.errors import DivergenceError
from fptfc_mj.method import _compile
from fptfc_mj.method.graph import lu_solve
from fptfc_mj.sim.plant import MujocoPlant, _write_inputs

#: control steps per call of :func:`_run` (and per attack table)
CHUNK = 500


@_compile.kernel
def _sum_squares(arrays):
    """sum of x^2 over every entry of every (1-D) array: the divergence check's fast test
    (no BLAS call per array)."""
    total = 0.0
    for x in arrays:
        for i in range(x.size):
            total += x[i] * x[i]
    return total


# --------------------------------------------------------------------------- C entry points

def _libmujoco():
    """(mj_step1, mj_step2) of the libmujoco the bindings loaded, as ctypes functions, or
    None where the library is not found by name next to the bindings."""
    folder = Path(mujoco.__file__).parent
    names = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not names:
        return None
    try:
        lib = ctypes.CDLL(str(names[0]))
        step1, step2 = lib.mj_step1, lib.mj_step2
    except (OSError, AttributeError):
        return None
    for f in (step1, step2):
        f.argtypes = (ctypes.c_void_p, ctypes.c_void_p)
        f.restype = None
    return step1, step2


#: MuJoCo's C entry points for :func:`_run` (None: a single run steps as a batch does)
_C = _libmujoco()


# --------------------------------------------------------------------------- kernels

@_compile.kernel
def _pre(k, plant, tables, graph, state, v_cmd, log, alive, omega_tab, active_tab, k0,
         misc):
    """Control step k of every variant up to the physics: sense, control, attack, the
    divergence check, log row k, actuate. Returns (status, the followers' sensed positions,
    features, innovation, u_cmd, the input actuated); status 1: an alive variant diverged at
    t_k, and nothing of step k was written (the stage methods step it)."""
    (qpos, act, ctrl, sens, sidx, cmd, bias1, bias2, qadr, acmd, abias2, ff, c1, c2, fmask,
     friction_force, friction_velocity, qvel, dofs) = plant
    tgrid, lead, offsets, off_of, rho, rho_dot = tables
    Fp, Fi, Fd, diag, pin, Gp, Gi, Gd, centers, P, cancel, r_hat, beta_norm, lu = graph
    s0h, s1h, beta1, beta2 = state
    li, fi, kp, kd, limit, has_limit, sees, dt = misc
    (t_log, pos_log, vel_log, s1_log, ucmd_log, attack_log, uapp_log, active_log, berr_log,
     poshat_log, velhat_log, sigma_log, sbar_log, clipped_log, rhat_log, bnorm_log, rho_log,
     rhod_log, offset_log, leader_log, steps) = log
    B, R, N, L = alive.size, sidx.shape[0], fi.size, li.size
    if k < 0:  # compiling only (:meth:`Fused.warm_up`)
        e = np.empty((0, 0, 0))
        return 0, e, np.empty((0, 0, 0, 0)), e, e, e
    # sense: positions from the sensors, the true state from qpos and the activations
    w = np.empty((B, R, 2))
    s0 = np.empty((B, R, 2))
    s1 = np.empty((B, R, 2))
    v = np.empty((B, R, 2))
    for b in range(B):
        for r in range(R):
            for a in range(2):
                w[b, r, a] = sens[b, sidx[r, a]]
                s0[b, r, a] = qpos[b, qadr[r, a]]
                s1[b, r, a] = act[b, acmd[r, a]] + act[b, abias2[r, a]]
                v[b, r, a] = qvel[b, dofs[r, a]]
    wf = np.empty((B, N, 2))
    off_f = np.empty((B, N, 3, 2))
    lead_k = np.empty((B, 3, 2))
    ref = np.empty((B, L, 3, 2))
    p_lead = np.empty((B, L, 2))
    for b in range(B):
        off = offsets[off_of[b], k]
        for a in range(2):
            for i in range(3):
                lead_k[b, i, a] = lead[k, b, i, a]
            for m in range(N):
                wf[b, m, a] = w[b, fi[m], a]
                for i in range(3):
                    off_f[b, m, i, a] = off[fi[m], i, a]
            for m in range(L):
                p_lead[b, m, a] = w[b, li[m], a]
                for i in range(3):
                    ref[b, m, i, a] = lead_k[b, i, a] + off[li[m], i, a]
    # control
    (mu, sigma, sigma_bar, clipped, innovation, feats, feedback) = _step_kernel(
        s0h, s1h, beta1, beta2, wf, lead_k, off_f, rho[k], rho_dot[k], s0h, s1h, False,
        Fp, Fi, Fd, diag, pin, Gp, Gi, Gd, centers, P, cancel, r_hat, beta_norm)
    if Gp.size == 0:  # a sparse graph's global F^{-1}: its LU solve, then the law's rest
        finv = lu_solve(feedback, lu[0], lu[1], lu[2], lu[3], lu[4], lu[5], lu[6], lu[7],
                        lu[8])
        mu = _finish_kernel(mu, finv, innovation, lead_k, P)
    u_lead = _tracking_kernel(ref, p_lead, v_cmd, kp, kd)
    u_cmd = np.empty((B, R, 2))
    for b in range(B):
        for a in range(2):
            for m in range(N):
                u_cmd[b, fi[m], a] = mu[b, m, a]
            for m in range(L):
                u_cmd[b, li[m], a] = u_lead[b, m, a]
    # attack and limit
    omega = omega_tab[k - k0]
    u = np.empty((B, R, 2))
    for b in range(B):
        for r in range(R):
            for a in range(2):
                x = u_cmd[b, r, a] + omega[b, r, a]
                if has_limit:
                    x = np.minimum(np.maximum(x, -limit[b]), limit[b])
                u[b, r, a] = x
    # divergence: before anything is logged or actuated
    for b in range(B):
        if alive[b]:
            total = _sum_squares((s0[b].ravel(), s1[b].ravel(), w[b].ravel(), u[b].ravel(),
                                  s0h[b].ravel(), s1h[b].ravel(), beta1[b].ravel(),
                                  beta2[b].ravel()))
            if not np.isfinite(total):
                return 1, wf, feats, innovation, u_cmd, u
    # log row k
    t_log[k] = tgrid[k]
    pos_log[k] = s0
    vel_log[k] = v
    s1_log[k] = s1
    ucmd_log[k] = u_cmd
    attack_log[k] = omega
    uapp_log[k] = u
    for b in range(B):
        for r in range(R):
            active_log[k, b, r] = np.uint8(1) if active_tab[k - k0, b, r] else np.uint8(0)
        off = offsets[off_of[b], k]
        for r in range(R):
            for a in range(2):
                offset_log[k, b, r, a] = off[r, 0, a]
        for i in range(3):
            for a in range(2):
                leader_log[k, b, i, a] = lead[k, b, i, a]
        rho_log[k, b] = rho[k, b]
        rhod_log[k, b] = rho_dot[k, b]
        for m in range(N):
            r = fi[m]
            for a in range(2):
                berr_log[k, b, r, a, 0] = 0.0
                berr_log[k, b, r, a, 1] = 0.0
                poshat_log[k, b, r, a] = s0h[b, m, a]
                velhat_log[k, b, r, a] = s1h[b, m, a]
                sigma_log[k, b, r, a] = sigma[b, m, a]
                sbar_log[k, b, r, a] = sigma_bar[b, m, a]
                clipped_log[k, b, r, a] = clipped[b, m, a]
                for n in range(2):
                    rhat_log[k, b, r, a, n] = r_hat[b, m, a, n]
                    bnorm_log[k, b, r, a, n] = beta_norm[b, m, a, n]
        if alive[b]:
            steps[b] = k + 1
        else:  # a stopped variant of a batch steps on with no input
            for r in range(R):
                for a in range(2):
                    u[b, r, a] = 0.0
    # actuate
    _write_inputs(ctrl, qpos, act, u, True, cmd, bias1, bias2, qadr, acmd, abias2, ff, c1,
                  c2, fmask, friction_force, friction_velocity)
    return 0, wf, feats, innovation, u_cmd, u


@_compile.kernel
def _post(u_cmd, u, wf, feats, innovation, state, v_cmd, graph, misc):
    """After the physics of a control step: the observers and networks integrated with
    what each observer sees (mu + omega, or mu), the leaders' velocity commands with
    theirs. Returns the new (s0_hat, s1_hat, beta1, beta2) and v_cmd."""
    s0h, s1h, beta1, beta2 = state
    r_hat, P = graph[11], graph[9]
    li, fi, sees, dt = misc[0], misc[1], misc[6], misc[7]
    B, N, L = u.shape[0], fi.size, li.size
    u_obs = np.empty((B, N, 2))
    v_new = np.empty((B, L, 2))
    for b in range(B):
        for a in range(2):
            for m in range(N):
                u_obs[b, m, a] = u[b, fi[m], a] if sees[b] else u_cmd[b, fi[m], a]
            for m in range(L):
                v_new[b, m, a] = v_cmd[b, m, a] + dt * u[b, li[m], a]
    n0, n1, nb1, nb2 = _advance_kernel(s0h, s1h, beta1, beta2, wf, u_obs, r_hat, feats,
                                       innovation, P, dt)
    return (n0, n1, nb1, nb2), v_new


@_compile.kernel
def _run(k0, k1, step1, step2, model, data, warnings, seen, divisor, plant, tables, graph,
         state, v_cmd, log, alive, omega_tab, active_tab, misc):
    """Control steps k0 .. k1-1 of a single run, the physics included (``step1``,
    ``step2``: MuJoCo's C entry points; ``model``, ``data``: their addresses). Returns
    (status, k, state, v_cmd): status 0 all done (k = k1), 1 step k diverged before it was
    logged, 2 a MuJoCo warning counter grew in step k - 1 (which was completed)."""
    (qpos, act, ctrl, sens, sidx, cmd, bias1, bias2, qadr, acmd, abias2, ff, c1, c2, fmask,
     friction_force, friction_velocity, qvel, dofs) = plant
    no_u = np.zeros((alive.size, sidx.shape[0], 2))
    for k in range(k0, k1):
        step1(model, data)  # sense: the positions belong to the state controlled
        status, wf, feats, innovation, u_cmd, u = _pre(k, plant, tables, graph, state, v_cmd,
                                                       log, alive, omega_tab, active_tab, k0,
                                                       misc)
        if status != 0:
            return status, k, state, v_cmd
        step2(model, data)
        for _ in range(divisor - 1):
            step1(model, data)
            _write_inputs(ctrl, qpos, act, no_u, False, cmd, bias1, bias2, qadr, acmd, abias2,
                          ff, c1, c2, fmask, friction_force, friction_velocity)
            step2(model, data)
        state, v_cmd = _post(u_cmd, u, wf, feats, innovation, state, v_cmd, graph, misc)
        for i in range(seen.size):
            if warnings[i] > seen[i]:
                return 2, k + 1, state, v_cmd
    return 0, k1, state, v_cmd


# --------------------------------------------------------------------------- driver

#: the methods the fused step stands in for, per object of the core: one replaced on an
#: instance (a probe, a wrapper, a test's poison) keeps the run on the stage methods
_METHODS = {"plant": ("sense", "state", "actuate", "step"),
            "controller": ("observe", "command", "telemetry", "advance", "broadcast"),
            "leaders": ("command", "advance"), "actuator_attacks": ("omega",)}
_CORE_METHODS = ("sense", "observe", "communicate", "control", "attack", "actuate", "advance",
                 "write_log", "nonfinite", "prepare", "commit")


def _patched(sim) -> str | None:
    objects = {"plant": sim.plant, "controller": sim.groups[0].controller,
               "leaders": sim.leaders, "actuator_attacks": sim.actuator_attacks}
    for what, names in _METHODS.items():
        mine = vars(objects[what])
        for name in names:
            if name in mine:
                return f"{what}.{name} is replaced on the instance"
    for name in _CORE_METHODS:
        if name in vars(sim) or getattr(type(sim), name) is not getattr(_core_class(), name):
            return f"the core's {name} is replaced"
    return None


def _core_class():
    from fptfc_mj.sim.core import Simulation

    return Simulation


def why_not(sim) -> str | None:
    """Why ``sim`` steps through its stage methods (None: it is fused)."""
    if not sim.compiled:
        return sim._numpy_why
    if type(sim.plant) is not MujocoPlant or not sim.plant.compiled:
        return "the plant is not the MuJoCo slide robots"
    if any(v.realism.collisions is not None for v in sim.variants):
        # contacts make MuJoCo's memory use grow step by step; a step that outgrows the
        # arena raises mju_error, which cannot unwind through compiled code (it would end
        # the process): through the bindings it is an exception, and what ran is kept
        return "robots can touch (realism.collisions)"
    if len(sim.groups) != 1:
        return "the variants' controllers differ"
    c = sim.groups[0].controller
    if type(c) is not FptfcController or not c.compiled:
        return "the controller is not the paper's (fptfc)"
    if c._graph[5].size == 0 and getattr(c, "_lu", None) is None:
        return "F^-1 has neither a product nor a compiled solve"
    if sim.sensor_chain or sim.channel_chain:
        return "a sensor or channel stage (realism or attack) is on"
    if sim._plant_telemetry is not None:
        return "the plant logs telemetry"
    if not sim.actuator_attacks.tabled():
        return "an actuator attack is not a waveform"
    return _patched(sim)


_I, _F = np.zeros(0, np.int64), np.zeros(0)
_NO_LU = (_I, _I, _I, _I, _F, _I, _I, _F, _F)
"""The LU factors' place (:func:`fptfc_mj.method.graph.lu_arrays`) where F^{-1} is a
product."""


class Fused:
    """The fused steps of one :class:`~fptfc_mj.sim.core.Simulation` (made at each reset)."""

    def __init__(self, sim):
        self.sim = sim
        plant, c = sim.plant, sim.groups[0].controller
        self._objects = (plant, c, sim.leaders, sim.actuator_attacks, sim.log)
        B = sim.B
        self.plant_args = (plant._qpos, plant._act, plant._ctrl, plant._sensordata,
                           np.ascontiguousarray(plant.ix.sensor, np.int64),
                           *plant._kernel_args, plant._qvel,
                           np.ascontiguousarray(plant.ix.dofs, np.int64))
        self.tables = (sim.t, sim.leader_ref, sim._offset_tables,
                       np.ascontiguousarray(sim._offset_of, np.int64), sim.rho, sim.rho_dot)
        self.graph = (*c._graph, c._centers, c._params, c._cancel, c._r_hat, c._beta_norm,
                      getattr(c, "_lu", _NO_LU))
        limit = np.full(B, np.inf) if sim.limit is None else sim.limit.reshape(B).copy()
        self.misc = (np.asarray(sim.li, np.int64), np.asarray(sim.fi, np.int64),
                     *sim.leaders._gains, limit, sim.limit is not None,
                     np.ascontiguousarray(sim.sees_attack.reshape(B)), float(sim.dt))
        a = sim.log.arrays
        self.log = tuple(a[key] for key in (
            "t", "pos", "vel", "s1", "u_cmd", "attack", "u_applied", "attack_active",
            "broadcast_error", "pos_hat", "vel_hat", "sigma_hat", "sigma_bar", "clipped",
            "r_hat", "beta_norm", "rho", "rho_dot", "offset", "leader")) + (sim.log.steps,)
        self.single = B == 1 and _C is not None
        if self.single:
            d = plant.data
            self.c_args = (*_C, plant.model._address, d._address, d.warning.number,
                           plant._seen[0])

    def why_not(self) -> str | None:
        """Why the simulation cannot step fused now (a stage added or replaced since the
        reset: :func:`why_not`); None where it can."""
        sim = self.sim
        now = (sim.plant, sim.groups[0].controller, sim.leaders, sim.actuator_attacks,
               sim.log)
        if any(a is not b for a, b in zip(now, self._objects)):
            return "a stage was replaced since the reset"
        return why_not(sim)

    def _state(self):
        c = self.sim.groups[0].controller
        return (c.s0_hat, c.s1_hat, c.beta1, c.beta2), self.sim.leaders.v_cmd

    def _store(self, state, v_cmd) -> None:
        """The state the kernels reached, back into the controller and the leaders."""
        c = self.sim.groups[0].controller
        c.s0_hat, c.s1_hat, c.beta1, c.beta2 = state
        self.sim.leaders.v_cmd = v_cmd
        self.sim.plant._state = None

    def warm_up(self) -> None:
        """Compile (or load) the kernels for these arrays now: zero steps of each."""
        _compile.announce("step")
        state, v_cmd = self._state()
        omega, active = self.sim.actuator_attacks.table(0, 0, self.sim.R)
        if self.single:
            _run(0, 0, *self.c_args, self.sim.div, self.plant_args, self.tables, self.graph,
                 state, v_cmd, self.log, self.sim.alive, omega, active, self.misc)
            return
        _pre(-1, self.plant_args, self.tables, self.graph, state, v_cmd, self.log,
            self.sim.alive, omega, active, 0, self.misc)
        c = self.sim.groups[0].controller  # _post changes nothing: it makes new arrays
        z, zf = np.zeros((self.sim.B, self.sim.R, 2)), np.zeros(c.s0_hat.shape)
        _post(z, z, zf, np.zeros(c.beta1.shape), zf, state, v_cmd, self.graph, self.misc)

    def advance(self, k_end: int) -> None:
        """Control steps from the core's k to ``k_end`` (fewer where every variant stops)."""
        sim = self.sim
        if sim.k == 0 and k_end > 0 and sim.groups[0].start_at_sensed.any():
            sim.commit()   # the estimates start at the sensed positions: observe(first=True)
        while sim.k < k_end and sim.alive.any():
            k0 = sim.k
            k1 = min(k_end, k0 + CHUNK)
            omega, active = sim.actuator_attacks.table(k0, k1, sim.R)
            if self.single:
                self._single(k0, k1, omega, active)
            else:
                self._batch(k0, k1, omega, active)

    def _single(self, k0, k1, omega, active) -> None:
        sim = self.sim
        state, v_cmd = self._state()
        status, k, state, v_cmd = _run(k0, k1, *self.c_args, sim.div, self.plant_args,
                                       self.tables, self.graph, state, v_cmd, self.log,
                                       sim.alive, omega, active, self.misc)
        self._store(state, v_cmd)
        sim.k = k
        if status == 1:        # the stage methods name what diverged
            sim.commit()
        elif status == 2:
            mjsetup.pop()
            found = sim.plant._new_warnings()[0]
            sim._stop(0, DivergenceError(sim.t[k - 1], "MuJoCo warning: " + "; ".join(found)))
        elif mjsetup.pending():
            mjsetup.pop()

    def _batch(self, k0, k1, omega, active) -> None:
        sim = self.sim
        state, v_cmd = self._state()
        plant = sim.plant
        for k in range(k0, k1):
            if plant.data is not None:   # a single run's sense: mj_step1
                mujoco.mj_step1(plant.model, plant.data)
            status, wf, feats, innovation, u_cmd, u = _pre(
                k, self.plant_args, self.tables, self.graph, state, v_cmd, self.log,
                sim.alive, omega, active, k0, self.misc)
            if status != 0:    # the stage methods step it, naming what diverged
                self._store(state, v_cmd)
                sim.k = k
                sim.commit()
                return
            found = sim.plant.step(sim.div)
            state, v_cmd = _post(u_cmd, u, wf, feats, innovation, state, v_cmd, self.graph,
                                 self.misc)
            for b, lines in enumerate(found):
                if lines and sim.alive[b]:
                    sim._stop(b, DivergenceError(sim.t[k], "MuJoCo warning: " + "; ".join(lines)))
            sim.k = k + 1
            if not sim.alive.any():
                break
        self._store(state, v_cmd)


def plan(sim) -> Fused | None:
    """The fused steps of ``sim``, or None where a stage needs its method (:func:`why_not`)."""
    if why_not(sim) is not None:
        return None
    return Fused(sim)
