"""Attacks: false data injected at one named place of the step loop.

The paper's attack (Sec. 3.1, Eq. (3.1)) is omega_m(t) added to the acceleration channel of
follower m. This module generalises it. Each scenario ``attacks[i]`` entry is scheduled per
robot, per axis and per time window [start, stop), and acts at one ``target``:

- ``actuator``: omega added to the ``cmd`` ctrl in the loop's ``attack`` stage
  (:class:`ActuatorStage`); ground truth: the trajectory's ``attack`` array.
- ``sensor``: added to the position-sensor reading w in the ``sensor_chain``
  (:class:`SensorStage`, spoofing); ground truth: ``sensor_attack``.
- ``broadcast``: applied to the observer state (s0_hat, s1_hat) a follower sends its
  out-neighbours, in the ``channel_chain`` (:class:`ChannelStage`: corrupted, delayed or
  dropped); ground truth: ``broadcast_error`` (delivered minus sent).

Kinds: the waveforms sinusoid, bias (a step), ramp (a stress test: unbounded, it breaks the
paper's bounded-attack assumption), Gaussian noise and Bernoulli on/off deception; replay
(record a window of the true signal, play it back later in its place); and, on broadcasts
only, delay and drop. Every random kind draws from its own seeded generator.

All stages work on batched arrays: (batch, robots, 2) for actuator and sensor, (batch,
followers, 2) for broadcasts; ``batch`` indexes the variants of a sweep that step together.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from fptfc_mj import registry
from fptfc_mj.draws import Blocks
from fptfc_mj.method import _compile
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.schema import ATTACK_KINDS, AXES, Attack
from fptfc_mj.stage import GO, Kernel

#: bits of the trajectory's ``attack_active`` labels
ACTIVE_BITS = {"actuator": 1, "sensor": 2, "broadcast": 4}


from fptfc_mj.scenario.waveforms import (  # noqa: E402,F401  (their home: waveforms)
    ActuatorAttack,
    Bias,
    Ramp,
    Sinusoid,
    from_scenario,
    total_signal,
)

# --------------------------------------------------------------------------- scheduling


ADD, REPLAY, DELAY, DROP = 0, 1, 2, 3
"""What an injection does to the signal (:attr:`Injection.code`): adds its table's value
(the waveform kinds, noise, Bernoulli), plays back its recording (replay), delivers an
earlier broadcast (delay), holds the last delivered one (drop)."""


class Injection:
    """One scheduled attack of one variant: what it adds to the clean signal at step k.

    Its numbers per control step (whether it is on, the waveform's or a random draw's
    value, a drop's loss, a replay's slots) are drawn into tables of
    :data:`~fptfc_mj.stage.CHUNK` steps (:class:`~fptfc_mj.draws.Blocks`, in step order:
    the draws a per-step ``rng`` call gives), which the stages' ``apply`` and their kernels
    both read. A replay records into :attr:`tape` (slot by step: a step run twice writes
    the same slot).

    Args:
        spec: the scenario's attack entry.
        rows: indices into the signal's robot axis (robots for actuator and sensor,
            followers for broadcasts), one per attacked robot.
        dt: control step, s (t_k = k dt).
        seed: seed of the random kinds (a SeedSequence entropy).
        steps: the run's control steps: a bernoulli period, a delay or a replay's recording
            longer than the run is counted as the run's length (the same draws, states and
            slots within it; nothing is buffered for steps that never come).
    """

    def __init__(self, spec: Attack, rows: np.ndarray, dt: float, seed, *, steps: int):
        self.spec = spec
        self.rows = np.asarray(rows, int)
        self.cols = np.array([AXES.index(a) for a in spec.axes], int)
        self.dt = dt
        self.rng = np.random.default_rng(seed)
        self.wave = from_scenario(spec) if spec.kind in ("sinusoid", "bias", "ramp") else None
        self.plugin = None
        if spec.kind not in ATTACK_KINDS:  # a registered kind: its factory makes the model
            self.plugin = registry.attacks.make(spec.kind, spec, self.rows, dt, self.rng)
        self.period = max(1, int(round(min(spec.period / dt, steps))))
        self.delay_steps = int(round(min(spec.delay / dt, steps)))
        self.code = {"replay": REPLAY, "delay": DELAY, "drop": DROP}.get(spec.kind, ADD)
        shape = (self.rows.size, self.cols.size)
        self.tape = np.zeros((_taped_steps(spec, dt, steps) if self.code == REPLAY else 0,)
                             + shape)
        self.on = False
        self.k_start = None
        self._taped = 0
        self.idx = (self.rows[:, None], self.cols[None, :])
        self.table = None if self.plugin is not None else Blocks(
            [(), shape, (), (), ()], [bool, float, bool, np.int64, np.int64], self._fill)

    def active(self, t: float) -> bool:
        return self.spec.start <= t < self.spec.stop

    def ready(self, k0: int, k1: int) -> None:
        if self.table is not None:
            self.table.ready(k0, k1)

    def on_at(self, k: int) -> bool:
        """Whether the attack acts at step k (inside its window)."""
        if self.table is None:
            return self.active(k * self.dt)
        return bool(self.table.row(k)[0])

    def _fill(self, k0: int, k1: int):
        """The table of steps k0 .. k1-1: (on, value, lost, replay's slot played or -1,
        replay's slot recorded or -1)."""
        s, n = self.spec, k1 - k0
        t = np.arange(k0, k1) * self.dt
        on = (s.start <= t) & (t < s.stop)
        value = np.zeros((n, self.rows.size, self.cols.size))
        lost = np.zeros(n, bool)
        play, rec = np.full(n, -1, np.int64), np.full(n, -1, np.int64)
        hit = np.flatnonzero(on)
        if self.k_start is None and hit.size:
            self.k_start = k0 + int(hit[0])
        if self.wave is not None:
            value[hit] = self.wave_values(t[hit])[:, None, None]
        elif s.kind == "noise":
            value[hit] = self.rng.normal(0.0, s.amplitude, size=(hit.size,) + value.shape[1:])
        elif s.kind == "bernoulli":
            for i in hit:
                if (k0 + i - self.k_start) % self.period == 0:
                    self.on = bool(self.rng.random() < s.probability)
                value[i] = s.amplitude if self.on else 0.0
        elif s.kind == "drop":
            lost[hit] = self.rng.random(hit.size) < s.probability
        elif self.code == REPLAY:
            taping = (s.record_start <= t) & (t < s.record_stop)
            count = self._taped + np.cumsum(taping)
            rec[taping] = count[taping] - 1
            self._taped = int(count[-1])
            for i in hit:
                if count[i]:
                    play[i] = (k0 + i - self.k_start) % count[i]
        return on, value, lost, play, rec

    def record(self, k: int, clean: np.ndarray) -> None:
        """Replay: keep the clean signal (rows, axes) inside the recording window."""
        if self.code == REPLAY:
            slot = self.table.row(k)[4]
            if slot >= 0:
                self.tape[slot] = clean[self.idx]

    def wave_values(self, t):
        """A waveform kind's value at t (a time or an array of times)."""
        return self.wave.waveform(np.asarray(t, float))

    def delta(self, k: int, t: float, clean: np.ndarray) -> np.ndarray:
        """(rows, axes) value to add to ``clean[rows, axes]`` at step k (inside the window).

        ``clean``: (robots or followers, 2) the signal of this variant before this attack.
        """
        s, shape = self.spec, (self.rows.size, self.cols.size)
        if self.plugin is not None:
            view = clean.view()              # the plug-in reads the signal, never writes it
            view.flags.writeable = False
            try:
                out = self.plugin.delta(k, t, view)
            except Exception as exc:
                from fptfc_mj.errors import raised_in

                raised_in(exc, f"attacks.kind: the attack plug-in {s.kind!r} raised in "
                               "delta()")
                raise
            out = np.asarray(out, float)
            if out.shape != shape:
                raise ValueError(f"attack kind {s.kind!r} returned shape {out.shape}; expected "
                                 f"{shape} (attacked rows x axes)")
            return out
        if self.code in (DELAY, DROP):
            raise ValueError(f"attack kind {s.kind!r} is not an additive injection")
        _, value, _, play, _ = self.table.row(k)
        if self.code == REPLAY:
            return np.zeros(shape) if play < 0 else self.tape[play] - clean[self.idx]
        return value


def _taped_steps(spec: Attack, dt: float, steps: int) -> int:
    """The control steps of a replay's recording window (of the run's ``steps``)."""
    if spec.record_start is None or spec.record_stop is None:
        return 0
    t = np.arange(int(min(np.ceil(spec.record_stop / dt) + 2, steps))) * dt
    return int(((spec.record_start <= t) & (t < spec.record_stop)).sum())


def _seed(sc, index: int, attack: Attack):
    return attack.seed if attack.seed is not None else [sc.seed, index]


def schedule(scenarios: Sequence, target: str, dt: float) -> list[list[Injection]]:
    """Per variant, the :class:`Injection` objects of its attacks on ``target``."""
    out = []
    for sc in scenarios:
        followers = list(derived(sc).followers + 1)
        inj = []
        for i, attack in enumerate(sc.attacks):
            if attack.target != target:
                continue
            if target == "broadcast":
                rows = [followers.index(n) for n in attack.robots]
            else:
                rows = [n - 1 for n in attack.robots]
            inj.append(Injection(attack, np.array(rows), dt, _seed(sc, i, attack),
                                 steps=derived(sc).K))
        out.append(inj)
    return out


def _flag(active: np.ndarray, b: int, rows: np.ndarray) -> None:
    active[b, rows] = True


# --------------------------------------------------------------------------- kernels


class InjectionView(NamedTuple):
    """A stage's injections for its kernel, flattened in the order its ``apply`` walks
    them (variant by variant, then the scenario's order): op i of variant ``variant[i]``."""

    k0: int
    """the first step of the tables' rows"""
    variant: np.ndarray
    code: np.ndarray
    """(ops,) :data:`ADD`, :data:`REPLAY`, :data:`DELAY` or :data:`DROP`"""
    rows: np.ndarray
    """(ops, most rows) int64, the first ``nrows[i]`` used"""
    nrows: np.ndarray
    cols: np.ndarray
    """(ops, 2) int64 axes, the first ``ncols[i]`` used"""
    ncols: np.ndarray
    which: np.ndarray
    """(ops,) the broadcast state an additive op corrupts (0 position, 1 velocity)"""
    back: np.ndarray
    """(ops,) a delay's steps"""
    on: np.ndarray
    """(k1 - k0, ops) bool"""
    value: np.ndarray
    """(k1 - k0, ops, most rows, 2)"""
    lost: np.ndarray
    """(k1 - k0, ops) bool"""
    play: np.ndarray
    """(k1 - k0, ops) int64"""
    rec: np.ndarray
    """(k1 - k0, ops) int64"""
    tape: np.ndarray
    """(ops, longest recording, most rows, 2): the replays' recordings (shared with apply)"""
    delta: np.ndarray
    """(B, R, 2) scratch: what the sensor attacks add"""
    active: np.ndarray
    """(B, R or N) bool scratch"""
    bit: np.uint8
    followers: np.ndarray
    """(N,) int64 robot of each follower"""
    history: np.ndarray
    """(slots, B, N, 2, 2) the broadcasts sent (slot k % slots; shared with apply)"""
    held: np.ndarray
    """(2, B, N, 2, 2) what was delivered at the last two steps (slot k % 2)"""
    out: np.ndarray
    """(B, N, 2, 2) scratch: the broadcasts delivered"""


class _Packed:
    """A stage's injections as the arrays of :class:`InjectionView`; each injection's
    tape becomes a view of the packed one (apply and kernel record into the same)."""

    def __init__(self, per_variant):
        self.ops = [(b, inj) for b, v in enumerate(per_variant) for inj in v]
        n = len(self.ops)
        most = max([inj.rows.size for _, inj in self.ops], default=0)
        longest = max([inj.tape.shape[0] for _, inj in self.ops], default=0)
        self.most = most
        i64 = np.int64
        self.variant = np.array([b for b, _ in self.ops], i64)
        self.code = np.array([inj.code for _, inj in self.ops], i64)
        self.rows, self.cols = np.zeros((n, most), i64), np.zeros((n, 2), i64)
        self.nrows = np.array([inj.rows.size for _, inj in self.ops], i64)
        self.ncols = np.array([inj.cols.size for _, inj in self.ops], i64)
        self.which = np.array([int(inj.spec.state == "velocity") for _, inj in self.ops], i64)
        self.back = np.array([inj.delay_steps for _, inj in self.ops], i64)
        self.tape = np.zeros((n, longest, most, 2))
        for i, (_, inj) in enumerate(self.ops):
            nr, nc = inj.rows.size, inj.cols.size
            self.rows[i, :nr], self.cols[i, :nc] = inj.rows, inj.cols
            taped = self.tape[i, :inj.tape.shape[0], :nr, :nc]
            taped[...] = inj.tape
            inj.tape = taped

    def plugins(self) -> str | None:
        kinds = sorted({inj.spec.kind for _, inj in self.ops if inj.plugin is not None})
        return f"attack kind {', '.join(kinds)} is a registered kind: it offers no kernel" \
            if kinds else None

    def view(self, k0: int, k1: int, bit: int, followers, delta, active, history, held, out):
        n, ops = max(0, k1 - k0), len(self.ops)
        on, lost = np.zeros((n, ops), bool), np.zeros((n, ops), bool)
        value = np.zeros((n, ops, self.most, 2))
        play, rec = np.full((n, ops), -1, np.int64), np.full((n, ops), -1, np.int64)
        for i, (_, inj) in enumerate(self.ops):
            o, v, lo, p, r = inj.table.rows(k0, k1)
            on[:, i], lost[:, i], play[:, i], rec[:, i] = o, lo, p, r
            value[:, i, :v.shape[1], :v.shape[2]] = v
        return InjectionView(int(k0), self.variant, self.code, self.rows, self.nrows, self.cols,
                             self.ncols, self.which, self.back, on, value, lost, play, rec,
                             self.tape, delta, active, np.uint8(bit),
                             np.asarray(followers, np.int64), history, held, out)


_NONE3, _NONE4, _NONE5 = np.zeros((0, 0, 2)), np.zeros((0, 0, 2, 2)), np.zeros((0, 0, 0, 2, 2))


@_compile.helper
def _record(view, row, clean, lo, hi):
    """The replays' recordings of step ``row`` of the tables from ``clean`` (B, R, 2), of
    the ops of variants lo .. hi - 1."""
    for op in range(view.code.size):
        slot = view.rec[row, op]
        b = view.variant[op]
        if slot >= 0 and lo <= b < hi:
            for i in range(view.nrows[op]):
                for j in range(view.ncols[op]):
                    view.tape[op, slot, i, j] = clean[b, view.rows[op, i], view.cols[op, j]]


@_compile.helper
def _injected(view, row, op, i, j, clean):
    """What op adds at its (row i, axis j): its table's value, or a replay's recording less
    ``clean`` (zero before anything is recorded)."""
    if view.code[op] == REPLAY:
        slot = view.play[row, op]
        if slot < 0:
            return 0.0
        return view.tape[op, slot, i, j] - clean
    return view.value[row, op, i, j]


@_compile.helper
def _inject(view, row, base, into, stacked, labels, mark, lo, hi):
    """What every op of variants lo .. hi - 1 live at step ``row`` injects, added to
    ``into`` (B, R, 2) at its rows and axes (:func:`_injected` of ``base`` there, plus what
    ``into`` already holds where ``stacked``: sensor attacks see the reading as the ops
    before them left it); each robot it touches marked in ``labels`` (``|= mark``)."""
    for op in range(view.code.size):
        b = view.variant[op]
        if not view.on[row, op] or b < lo or b >= hi:
            continue
        for i in range(view.nrows[op]):
            r = view.rows[op, i]
            for j in range(view.ncols[op]):
                c = view.cols[op, j]
                clean = base[b, r, c] + into[b, r, c] if stacked else base[b, r, c]
                into[b, r, c] += _injected(view, row, op, i, j, clean)
            labels[b, r] |= mark


@_compile.kernel
def _actuator_attacks(k, bus, view):
    """:meth:`ActuatorStage.omega` into ``bus.omega`` and the actuator labels."""
    row = k - view.k0
    lo, hi = bus.block[0], bus.block[1]
    bus.omega[lo:hi] = 0.0
    _record(view, row, bus.u_cmd, lo, hi)
    _inject(view, row, bus.u_cmd, bus.omega, False, bus.active, view.bit, lo, hi)
    return GO


@_compile.kernel
def _sensor_attacks(k, bus, view):
    """:meth:`SensorStage.apply` on ``bus.w``, its truth into ``bus.sensor_error`` and the
    sensor labels."""
    row = k - view.k0
    w, d, act = bus.w, view.delta, view.active
    d[...] = 0.0
    act[...] = False
    _record(view, row, w, 0, w.shape[0])
    _inject(view, row, w, d, True, act, True, 0, w.shape[0])
    for b in range(w.shape[0]):
        for r in range(w.shape[1]):
            for a in range(2):
                w[b, r, a] = w[b, r, a] + d[b, r, a]
                bus.sensor_error[b, r, a] += d[b, r, a]
            if act[b, r]:
                bus.active[b, r] |= view.bit
    return GO


@_compile.kernel
def _channel_attacks(k, bus, view):
    """:meth:`ChannelStage.apply` on ``bus.recv0``/``recv1``, its truth into
    ``bus.broadcast_error`` and the broadcast labels."""
    row = k - view.k0
    r0, r1, out, hist, held, act = bus.recv0, bus.recv1, view.out, view.history, view.held, \
        view.active
    B, N = r0.shape[0], r0.shape[1]
    slots = hist.shape[0]
    for b in range(B):
        for m in range(N):
            act[b, m] = False
            for a in range(2):
                out[b, m, a, 0] = r0[b, m, a]
                out[b, m, a, 1] = r1[b, m, a]
                if slots > 0:
                    hist[k % slots, b, m, a, 0] = r0[b, m, a]
                    hist[k % slots, b, m, a, 1] = r1[b, m, a]
    for op in range(view.code.size):
        if not view.on[row, op]:
            continue
        b, code = view.variant[op], view.code[op]
        for i in range(view.nrows[op]):
            r = view.rows[op, i]
            act[b, r] = True
            for j in range(view.ncols[op]):
                c = view.cols[op, j]
                if code == DELAY:
                    src = (k - min(view.back[op], k)) % slots
                    for n in range(2):
                        out[b, r, c, n] = hist[src, b, r, c, n]
                elif code == DROP:
                    if view.lost[row, op] and k > 0:
                        for n in range(2):
                            out[b, r, c, n] = held[(k - 1) % 2, b, r, c, n]
                else:
                    out[b, r, c, view.which[op]] += view.value[row, op, i, j]
    for b in range(B):
        for m in range(N):
            for a in range(2):
                for n in range(2):
                    held[k % 2, b, m, a, n] = out[b, m, a, n]
                bus.broadcast_error[b, m, a, 0] += out[b, m, a, 0] - r0[b, m, a]
                bus.broadcast_error[b, m, a, 1] += out[b, m, a, 1] - r1[b, m, a]
                r0[b, m, a] = out[b, m, a, 0]
                r1[b, m, a] = out[b, m, a, 1]
            if act[b, m]:
                bus.active[b, view.followers[m]] |= view.bit
    return GO


# --------------------------------------------------------------------------- stages


class _Injecting:
    """What the three stages share: their injections per variant, packed for a kernel."""

    kernel_name = ""
    """the module's kernel of the stage (looked up when called: the compiled one)"""
    blocks = False
    """whether the kernel steps a block of variants (:class:`fptfc_mj.stage.Kernel`)"""
    target = ""

    def __init__(self, scenarios: Sequence, dt: float):
        self.per_variant = schedule(scenarios, self.target, dt)
        self.dt = dt
        self.packed = _Packed(self.per_variant)

    def ready(self, k0: int, k1: int) -> None:
        """Each injection's tables of steps k0 .. k1-1 (drawn once per block)."""
        for v in self.per_variant:
            for inj in v:
                inj.ready(k0, k1)

    def kernel(self, what: str, ctx):
        """The stage's kernel (:mod:`fptfc_mj.stage`): its ``apply`` over the tables of steps
        ``ctx.k0`` .. ``ctx.k1 - 1``; a reason where an injection is a registered kind."""
        why = self.packed.plugins()
        if why is not None:
            return why
        return Kernel(globals()[self.kernel_name], self._view(ctx), blocks=self.blocks)


class ActuatorStage(_Injecting):
    """The loop's ``attack`` stage: omega (batch, R, 2) for the commands mu of step k."""

    kernel_name = "_actuator_attacks"
    blocks = True
    kernel = _Injecting.kernel   # the kernel of this class's own apply
    target = "actuator"

    def __init__(self, scenarios: Sequence, dt: float):
        super().__init__(scenarios, dt)
        self.any = any(self.per_variant)

    def omega(self, k: int, u_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(omega (batch, R, 2), active (batch, R) bool) at step k."""
        t = k * self.dt
        omega = np.zeros_like(u_cmd)
        active = np.zeros(u_cmd.shape[:2], bool)
        if not self.any:
            return omega, active
        self.ready(k, k + 1)
        for b, injections in enumerate(self.per_variant):
            for inj in injections:
                inj.record(k, u_cmd[b])
                if inj.on_at(k):
                    omega[b][inj.idx] += inj.delta(k, t, u_cmd[b])
                    _flag(active, b, inj.rows)
        return omega, active

    def _view(self, ctx):
        return self.packed.view(ctx.k0, ctx.k1, ACTIVE_BITS["actuator"], ctx.tables.followers,
                                _NONE3, np.zeros((0, 0), bool), _NONE5, _NONE5, _NONE4)


class SensorStage(_Injecting):
    """A ``sensor_chain`` stage: spoofed position readings. After :meth:`apply`, ``delta``
    (batch, R, 2) holds what was added and ``active`` (batch, R) where an attack was on."""

    kernel_name = "_sensor_attacks"
    kernel = _Injecting.kernel   # the kernel of this class's own apply
    target = "sensor"

    def apply(self, k: int, w: np.ndarray) -> np.ndarray:
        t = k * self.dt
        self.ready(k, k + 1)
        self.delta = np.zeros_like(w)
        self.active = np.zeros(w.shape[:2], bool)
        for b, injections in enumerate(self.per_variant):
            for inj in injections:
                inj.record(k, w[b])
                if inj.on_at(k):
                    self.delta[b][inj.idx] += inj.delta(k, t, w[b] + self.delta[b])
                    _flag(self.active, b, inj.rows)
        return w + self.delta

    def _view(self, ctx):
        B, R = ctx.bus.w.shape[:2]
        return self.packed.view(ctx.k0, ctx.k1, ACTIVE_BITS["sensor"], ctx.tables.followers,
                                np.zeros((B, R, 2)), np.zeros((B, R), bool), _NONE5, _NONE5,
                                _NONE4)


class ChannelStage(_Injecting):
    """A ``channel_chain`` stage: what the network delivers of each follower's broadcast.

    Waveform kinds corrupt the chosen state (``state``: position or velocity); ``delay``
    delivers the state of ``delay`` s earlier (the first broadcast before that exists);
    ``drop`` loses the broadcast with probability ``probability`` each step, and the
    neighbours hold the last state they received. After :meth:`apply`, ``error``
    (batch, N, 2, 2) is delivered minus sent ([..., 0] position, [..., 1] velocity state)
    and ``active`` (batch, N) marks the attacked senders. The broadcasts sent and delivered
    are kept by step (slot k of a ring), so a step run twice gives the same.
    """

    kernel_name = "_channel_attacks"
    kernel = _Injecting.kernel   # the kernel of this class's own apply
    target = "broadcast"

    def __init__(self, scenarios: Sequence, dt: float):
        super().__init__(scenarios, dt)
        B, N = len(scenarios), derived(scenarios[0]).followers.size
        delays = [inj.delay_steps for v in self.per_variant for inj in v
                  if inj.spec.kind == "delay"]
        self.history = np.zeros((max(delays) + 1 if delays else 0, B, N, 2, 2))
        self.held = np.zeros((2, B, N, 2, 2))

    def apply(self, k: int, s0: np.ndarray, s1: np.ndarray):
        t = k * self.dt
        self.ready(k, k + 1)
        sent = np.stack([s0, s1], axis=-1)                       # (batch, N, 2, 2)
        slots = self.history.shape[0]
        if slots:
            self.history[k % slots] = sent
        out = sent.copy()
        self.active = np.zeros(s0.shape[:2], bool)
        for b, injections in enumerate(self.per_variant):
            for inj in injections:
                if not inj.on_at(k):
                    continue
                _flag(self.active, b, inj.rows)
                rows, cols = inj.rows[:, None], inj.cols[None, :]
                if inj.code == DELAY:
                    src = (k - min(inj.delay_steps, k)) % slots
                    out[b, rows, cols] = self.history[src][b, rows, cols]
                elif inj.code == DROP:
                    if k > 0 and inj.table.row(k)[2]:
                        out[b, rows, cols] = self.held[(k - 1) % 2][b, rows, cols]
                else:
                    which = 0 if inj.spec.state == "position" else 1
                    clean = out[b, :, :, which]
                    out[b, rows, cols, which] += inj.delta(k, t, clean)
        self.held[k % 2] = out
        self.error = out - sent
        return out[..., 0], out[..., 1]

    def _view(self, ctx):
        B, N = ctx.bus.recv0.shape[:2]
        return self.packed.view(ctx.k0, ctx.k1, ACTIVE_BITS["broadcast"],
                                ctx.tables.followers, _NONE3, np.zeros((B, N), bool),
                                self.history, self.held, np.zeros((B, N, 2, 2)))


def stages(scenarios: Sequence, dt: float):
    """(actuator stage, sensor stages, channel stages) for the variants ``scenarios``;
    the chains are empty where no variant attacks that target."""
    targets = {a.target for sc in scenarios for a in sc.attacks}
    sensor = [SensorStage(scenarios, dt)] if "sensor" in targets else []
    channel = [ChannelStage(scenarios, dt)] if "broadcast" in targets else []
    return ActuatorStage(scenarios, dt), sensor, channel


registry.attacks.reserve(ATTACK_KINDS)   # the built-in kinds: no plug-in takes their names
