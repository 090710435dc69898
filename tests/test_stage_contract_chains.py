"""The stage contract for the sensor chain, the channel chain and the actuator attacks: each
element's kernel against its numpy ``apply`` on random inputs, bit for bit (a step run
twice — a compiled attempt, then ``apply`` — included), the numbers drawn block by block
against the per-step draws they replace, and every shipped scenario and attack kind that
uses them stepped compiled against staged, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from fptfc_mj import attacks
from fptfc_mj.method import _compile
from fptfc_mj.scenario import load
from fptfc_mj.sim import realism
from fptfc_mj.stage import CHUNK, Context, Tables, make_bus
from tests.conftest import REALISTIC, paper_with
from tests.conftest import compiled_simulation as Simulation

pytestmark = pytest.mark.skipif(not _compile.installed(), reason="numba is not installed")

K = CHUNK + 60
"""Steps of an element's contract run: across a block's edge."""
RERUN = (3, CHUNK - 1, CHUNK + 7)
"""Steps whose kernel is followed by the element's apply of the same step (as the driver
does after a RERUN), the next chunk planned from the step after."""


def _variants(*overrides_each):
    return [paper_with("horizon=0.7", *o) for o in overrides_each]


def _context(bus, followers, k0, k1):
    tables = Tables(np.zeros(0), np.zeros((0, 0, 3, 2)), np.zeros((0, 0, 0, 3, 2)),
                    np.zeros(0, np.int64), np.zeros((0, 0)), np.zeros((0, 0)),
                    np.asarray(followers, np.int64), np.zeros(0, np.int64))
    return Context(bus, tables, {}, np.zeros(bus.alive.size, np.int64), 0.001, 1, True,
                   k0, k1)


def _ready(element, k0, k1):
    """The chains' call: an element without ``ready`` has nothing to draw."""
    getattr(element, "ready", lambda *_: None)(k0, k1)


def _chunks(reruns=RERUN):
    """(k0, k1, rerun) per planned chunk, as the driver plans them."""
    k0 = 0
    while k0 < K:
        k1 = min(K, (k0 // CHUNK + 1) * CHUNK)
        stop = next((k for k in reruns if k0 <= k < k1), None)
        yield k0, (k1 if stop is None else stop + 1), stop
        k0 = k1 if stop is None else stop + 1


def _drive(element, what, bus, fill, read, apply, followers):
    """Step ``element`` through its kernel (and its apply at the rerun steps): per step,
    ``fill(k, bus)`` writes the inputs, ``read(bus)`` the outputs; ``apply(k)`` gives them
    from the element's apply (the rerun)."""
    out = []
    for k0, k1, rerun in _chunks():
        _ready(element, k0, k1)
        kernel = element.kernel(what, _context(bus, followers, k0, k1))
        assert not isinstance(kernel, str), kernel
        for k in range(k0, k1):
            fill(k, bus)
            assert kernel.fn(k, bus, kernel.view) == 0
            if k == rerun:
                _ready(element, k, k + 1)
                out.append(apply(k))
            else:
                out.append(read(bus))
    return out


def _equal(got, want):
    assert len(got) == len(want)
    for k, (g, w) in enumerate(zip(got, want)):
        for x, y in zip(g, w):
            np.testing.assert_array_equal(x, y, err_msg=f"step {k}")


# --------------------------------------------------------------------------- sensor chain

def _sensor_contract(make, inputs):
    """A sensor element's kernel against its apply, K steps of random readings."""
    B, R = inputs.shape[1:3]
    followers = np.arange(2, R)
    staged = make()

    def by_apply(k):
        _ready(staged, k, k + 1)
        w = staged.apply(k, inputs[k].copy())
        delta = getattr(staged, "delta", np.zeros_like(w))
        active = np.asarray(getattr(staged, "active", np.zeros(w.shape[:2], bool)))
        return w, delta, active * np.uint8(attacks.ACTIVE_BITS["sensor"])

    want = [by_apply(k) for k in range(K)]
    element = make()

    def fill(k, bus):
        bus.w[...] = inputs[k]
        bus.sensor_error[...] = 0.0
        bus.active[...] = 0

    def read(bus):
        return bus.w.copy(), bus.sensor_error.copy(), bus.active.copy()

    def rerun(k):
        w = element.apply(k, inputs[k].copy())
        realism_only = getattr(element, "realism", False)
        delta = np.zeros_like(w) if realism_only else element.delta
        active = np.zeros(w.shape[:2], bool) if realism_only else element.active
        return w, delta, np.asarray(active) * np.uint8(attacks.ACTIVE_BITS["sensor"])

    got = _drive(element, "sensor", make_bus(B, R, followers.size), fill, read, rerun,
                 followers)
    if getattr(element, "realism", False):   # no truth kept: only w compared
        got, want = [g[:1] for g in got], [w[:1] for w in want]
    _equal(got, want)
    return want


def test_sensor_error_kernel_equals_its_apply():
    variants = _variants(["realism.sensor={noise_std: 0.01, bias: [0.01, -0.02]}"],
                         [],                                       # no sensor: w unchanged
                         ["realism.sensor={noise_std: 0.003, bias: [0, 0.004]}", "seed=5"])
    inputs = np.random.default_rng(0).normal(size=(K, 3, 9, 2))
    want = _sensor_contract(lambda: realism.sensor_chain(variants)[0], inputs)
    w = np.stack([x[0] for x in want])
    np.testing.assert_array_equal(w[:, 1], inputs[:, 1])
    assert np.abs(w[:, 0] - inputs[:, 0] - [0.01, -0.02]).max() > 1e-3     # noise drawn


def test_sensor_noise_is_the_per_sample_draw():
    """The block of CHUNK draws equals one draw per sample of the variant's stream."""
    sc = paper_with("realism.sensor={noise_std: 0.01, bias: [0.5, -0.5]}", "seed=3")
    element = realism.sensor_chain([sc])[0]
    rng = realism.stream(sc, realism.STREAM_SENSOR)
    w = np.zeros((1, 9, 2))
    for k in range(K):
        got = element.apply(k, w)
        np.testing.assert_array_equal(got, w + [0.5, -0.5] + 0.01 * rng.standard_normal((9, 2)))


SENSOR_ATTACKS = [
    {"kind": "bias", "target": "sensor", "robots": [4], "amplitude": 0.2, "start": 0.01,
     "stop": 0.3},
    {"kind": "noise", "target": "sensor", "robots": [5, 6], "amplitude": 0.01, "start": 0.2,
     "stop": 0.55, "seed": 4},
    {"kind": "replay", "target": "sensor", "robots": [5], "record_start": 0.005,
     "record_stop": 0.1, "start": 0.3, "stop": 0.58},
    {"kind": "bernoulli", "target": "sensor", "robots": [3, 9], "axes": ["y"],
     "amplitude": 0.05, "period": 0.007, "probability": 0.5, "start": 0.1, "stop": 0.6},
    {"kind": "sinusoid", "target": "sensor", "robots": [8], "amplitude": 0.1,
     "frequency": 5.0, "phase": 0.3, "start": 0.0, "stop": 0.6},
]


def _with_attacks(entries, *more):
    from fptfc_mj.scenario import from_dict, to_dict

    data = to_dict(paper_with("horizon=0.7", *more))
    data["attacks"] = list(entries)
    return from_dict(data)


def test_sensor_attacks_kernel_equals_its_apply():
    variants = [_with_attacks(SENSOR_ATTACKS), _with_attacks(SENSOR_ATTACKS[1:3], "seed=2")]
    inputs = np.random.default_rng(1).normal(size=(K, 2, 9, 2))
    want = _sensor_contract(lambda: attacks.stages(variants, 0.001)[1][0], inputs)
    delta = np.stack([x[1] for x in want])
    for b in range(2):
        assert np.count_nonzero(delta[:, b]) > 100          # every variant attacked


# --------------------------------------------------------------------------- channel chain

def _channel_contract(make, inputs):
    """A channel element's kernel against its apply, K steps of random broadcasts."""
    s0, s1 = inputs
    B, N = s0.shape[1:3]
    followers = np.arange(2, 2 + N)
    bit = np.uint8(attacks.ACTIVE_BITS["broadcast"])

    def by(element):
        def apply(k):
            o0, o1 = element.apply(k, s0[k].copy(), s1[k].copy())
            if getattr(element, "realism", False):
                return np.array(o0), np.array(o1)
            active = np.zeros((B, 2 + N), np.uint8)
            active[:, followers] = element.active * bit
            return np.array(o0), np.array(o1), element.error.copy(), active
        return apply

    staged = make()
    want = []
    for k in range(K):
        _ready(staged, k, k + 1)
        want.append(by(staged)(k))
    element = make()

    def fill(k, bus):
        bus.recv0[...], bus.recv1[...] = s0[k], s1[k]
        bus.broadcast_error[...] = 0.0
        bus.active[...] = 0

    def read(bus):
        out = bus.recv0.copy(), bus.recv1.copy()
        if getattr(element, "realism", False):
            return out
        return (*out, bus.broadcast_error.copy(), bus.active.copy())

    got = _drive(element, "channel", make_bus(B, 2 + N, N), fill, read, by(element),
                 followers)
    _equal(got, want)
    return want


def _broadcasts(seed, B):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(K, B, 7, 2)), rng.normal(size=(K, B, 7, 2))


def test_channel_delay_kernel_equals_its_apply():
    variants = _variants(["realism.delay={latency: 0.003}"], [],
                         ["realism.delay={latency: 0.001}"])
    inputs = _broadcasts(2, 3)
    want = _channel_contract(lambda: realism.channel_chain(variants)[0], inputs)
    got0 = np.stack([w[0] for w in want])
    np.testing.assert_array_equal(got0[3:, 0], inputs[0][:-3, 0])      # 3 steps late
    np.testing.assert_array_equal(got0[:4, 0], np.repeat(inputs[0][:1, 0], 4, axis=0))
    np.testing.assert_array_equal(got0[:, 1], inputs[0][:, 1])         # no delay
    np.testing.assert_array_equal(got0[1:, 2], inputs[0][:-1, 2])


def test_packet_loss_kernel_equals_its_apply():
    variants = _variants(["realism.packet_loss={probability: 0.3}"], [],
                         ["realism.packet_loss={probability: 0.6}", "seed=9"])
    inputs = _broadcasts(3, 3)
    _channel_contract(lambda: realism.channel_chain(variants)[0], inputs)


def test_packet_loss_draws_what_a_per_step_draw_gives():
    """Nothing at k = 0 (the first broadcast arrives), one number per sender every later
    step, from the variant's stream; the receivers hold what they last got."""
    sc = paper_with("realism.packet_loss={probability: 0.3}", "seed=4")
    element = realism.channel_chain([sc])[0]
    rng = realism.stream(sc, realism.STREAM_LOSS)
    s0, s1 = _broadcasts(5, 1)
    held = s0[0].copy()
    lost = 0
    for k in range(K):
        got = element.apply(k, s0[k], s1[k])
        if k:
            drop = rng.random(7) < 0.3
            lost += int(drop.sum())
            held = np.where(drop[None, :, None], held, s0[k])
        np.testing.assert_array_equal(got[0], held)
    assert element.lost == lost


BROADCAST_ATTACKS = [
    {"kind": "delay", "target": "broadcast", "robots": [4], "delay": 0.004, "start": 0.01,
     "stop": 0.52},
    {"kind": "drop", "target": "broadcast", "robots": [5, 6], "probability": 0.3,
     "start": 0.0, "stop": 0.58, "seed": 1},
    {"kind": "sinusoid", "target": "broadcast", "robots": [7], "amplitude": 0.2,
     "frequency": 3.0, "state": "velocity", "start": 0.2, "stop": 0.5},
    {"kind": "noise", "target": "broadcast", "robots": [4, 8], "amplitude": 0.05,
     "axes": ["x"], "start": 0.3, "stop": 0.6},
    {"kind": "bernoulli", "target": "broadcast", "robots": [9], "amplitude": 0.1,
     "probability": 0.5, "start": 0.1, "stop": 0.6},
]


def test_channel_attacks_kernel_equals_its_apply():
    variants = [_with_attacks(BROADCAST_ATTACKS), _with_attacks(BROADCAST_ATTACKS[:2], "seed=3")]
    inputs = _broadcasts(4, 2)
    want = _channel_contract(lambda: attacks.stages(variants, 0.001)[2][0], inputs)
    error = np.stack([w[2] for w in want])
    assert np.count_nonzero(error[:, 0]) > 100 and np.count_nonzero(error[:, 1]) > 100


# --------------------------------------------------------------------------- actuator

ACTUATOR_ATTACKS = [
    {"kind": "noise", "robots": [4, 6], "amplitude": 0.3, "start": 0.1, "stop": 0.55},
    {"kind": "bernoulli", "robots": [4], "amplitude": 1.5, "period": 0.013,
     "probability": 0.4, "start": 0.05, "stop": 0.58},
    {"kind": "replay", "robots": [4, 7], "record_start": 0.05, "record_stop": 0.12,
     "start": 0.2, "stop": 0.58},
    {"kind": "sinusoid", "robots": [7], "amplitude": 0.5, "frequency": 2.0, "start": 0.0,
     "stop": 0.6},
    {"kind": "ramp", "robots": [8], "axes": ["y"], "amplitude": 0.5, "start": 0.3,
     "stop": 0.6},
]


def test_actuator_attacks_kernel_equals_their_omega():
    variants = [_with_attacks(ACTUATOR_ATTACKS), _with_attacks(ACTUATOR_ATTACKS[1:3], "seed=7"),
                _with_attacks([])]
    u = np.random.default_rng(6).normal(size=(K, 3, 9, 2))
    bit = np.uint8(attacks.ACTIVE_BITS["actuator"])

    def by(stage):
        def omega(k):
            o, active = stage.omega(k, u[k].copy())
            return o, np.asarray(active) * bit
        return omega

    staged = attacks.stages(variants, 0.001)[0]
    want = [by(staged)(k) for k in range(K)]
    stage = attacks.stages(variants, 0.001)[0]

    def fill(k, bus):
        bus.u_cmd[...] = u[k]
        bus.omega[...] = np.nan          # the kernel writes every entry
        bus.active[...] = 0

    got = _drive(stage, "actuator", make_bus(3, 9, 7), fill,
                 lambda bus: (bus.omega.copy(), bus.active.copy()), by(stage), np.arange(2, 9))
    _equal(got, want)
    omega = np.stack([w[0] for w in want])
    assert np.count_nonzero(omega[:, 0]) > 100 and np.count_nonzero(omega[:, 1]) > 100
    assert not omega[:, 2].any()


@pytest.mark.parametrize("entry", [ACTUATOR_ATTACKS[0], ACTUATOR_ATTACKS[1],
                                   BROADCAST_ATTACKS[1]], ids=["noise", "bernoulli", "drop"])
def test_attack_draws_are_the_per_step_draws(entry):
    """An attack's table holds the numbers its per-step draw gives, in order: one normal
    per robot and axis per step inside the window (noise), one uniform every period from
    the window's first step (bernoulli), one per step inside the window (drop)."""
    sc = _with_attacks([dict(entry, seed=21)])
    target = entry.get("target", "actuator")
    inj = attacks.schedule([sc], target, 0.001)[0][0]
    rng = np.random.default_rng(21)
    on = False
    first = None
    for k in range(K):
        t = k * 0.001
        inside = entry["start"] <= t < entry["stop"]
        row_on, value, lost, _, _ = inj.table.row(k)
        assert row_on == inside
        if not inside:
            continue
        first = k if first is None else first
        if entry["kind"] == "noise":
            np.testing.assert_array_equal(value, rng.normal(0.0, entry["amplitude"], (2, 2)))
        elif entry["kind"] == "bernoulli":
            if (k - first) % inj.period == 0:
                on = rng.random() < entry["probability"]
            np.testing.assert_array_equal(value, entry["amplitude"] if on else 0.0)
        else:
            assert lost == (rng.random() < entry["probability"])


# --------------------------------------------------------------------------- scenarios

def _compiled_equals_staged(sc):
    a = Simulation(sc)
    assert a.stepping == "compiled"
    b = Simulation(sc, fused=False)
    assert b.stepping == "staged: fused=False"
    ra, rb = a.run(), b.run()
    assert ra.complete and rb.complete, (ra.error, rb.error)
    for key in rb.arrays:
        x, y = np.asarray(ra.arrays[key]), np.asarray(rb.arrays[key])
        assert x.dtype == y.dtype and x.shape == y.shape, key
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), key
    return ra.arrays


def test_paper_realistic_compiled_equals_staged():
    """Sensor noise and bias, delay and packet loss with contacts, across a block's edge
    (5.1 s: 510 control steps): the same C calls in both drivers, so bit for bit."""
    a = _compiled_equals_staged(load(REALISTIC, ["horizon=5.1"]))
    assert a["t"].size == 510


@pytest.mark.parametrize("entries", [
    ACTUATOR_ATTACKS, SENSOR_ATTACKS, BROADCAST_ATTACKS],
    ids=["actuator", "sensor", "broadcast"])
def test_attack_kinds_compiled_equal_staged(entries):
    """Every built-in kind on its target, 0.6 s (600 steps, across a block's edge)."""
    a = _compiled_equals_staged(_with_attacks(entries, "horizon=0.6"))
    truth = {"actuator": "attack", "sensor": "sensor_attack", "broadcast": "broadcast_error"}
    key = truth[entries[0].get("target", "actuator")]
    assert np.count_nonzero(np.nan_to_num(a[key])) > 100


def test_a_batch_of_attacked_noisy_variants_compiled_equals_staged():
    """Variants with their own seeds, effects and attacks stepping together."""
    one = _with_attacks(SENSOR_ATTACKS[:2] + BROADCAST_ATTACKS[:2] + ACTUATOR_ATTACKS[:2],
                        "horizon=0.3", "realism.sensor={noise_std: 0.002}",
                        "realism.packet_loss={probability: 0.1}")
    two = _with_attacks(ACTUATOR_ATTACKS[2:3] + BROADCAST_ATTACKS[2:3], "horizon=0.3",
                        "realism.delay={latency: 0.002}", "seed=4")
    a, b = Simulation([one, two]), Simulation([one, two], fused=False)
    assert a.stepping == "compiled"
    ra, rb = a.run(), b.run()
    for x, y in zip(ra, rb):
        assert x.complete and y.complete
        for key in y.arrays:
            assert np.array_equal(np.asarray(x.arrays[key]), np.asarray(y.arrays[key]),
                                  equal_nan=np.asarray(y.arrays[key]).dtype.kind == "f"), key


class _Constant:
    def __init__(self, spec, rows, dt, rng):
        self.shape = (len(rows), len(spec.axes))

    def delta(self, k, t, clean):
        return np.full(self.shape, 0.1)


def test_a_registered_attack_kind_keeps_the_run_staged_and_says_why():
    import fptfc_mj

    fptfc_mj.register_attack("contract_constant", _Constant)
    sc = _with_attacks([{"kind": "contract_constant", "robots": [4], "start": 0.0,
                         "stop": 0.05}], "horizon=0.05")
    sim = Simulation(sc)
    assert sim.stepping == ("staged: attacks: ActuatorStage: attack kind contract_constant is "
                            "a registered kind: it offers no kernel")
    a = sim.run().arrays
    assert np.all(a["attack"][:, 3] == 0.1)


def test_a_step_rerun_after_a_divergence_keeps_the_chains_equal():
    """A variant diverging at t = 0.2 s: its compiled step returns RERUN and the stages'
    apply steps it again (naming it); the other variant steps on compiled through chains
    whose step was run twice, as the staged run steps it."""
    noisy = ("realism.sensor={noise_std: 0.002}", "realism.packet_loss={probability: 0.2}",
             "realism.delay={latency: 0.002}")
    blowup = {"kind": "ramp", "robots": [5], "amplitude": 1e300, "start": 0.2, "stop": 0.3}
    one = _with_attacks([SENSOR_ATTACKS[1], BROADCAST_ATTACKS[1], blowup], "horizon=0.3",
                        *noisy)
    two = _with_attacks([SENSOR_ATTACKS[1], BROADCAST_ATTACKS[1]], "horizon=0.3", "seed=2",
                        *noisy)
    a, b = Simulation([one, two]), Simulation([one, two], fused=False)
    assert a.stepping == "compiled"
    ra, rb = a.run(), b.run()
    assert not ra[0].complete and ra[1].complete
    assert ra[0].error == rb[0].error and "control input" in ra[0].error
    for x, y in zip(ra, rb):
        for key in y.arrays:
            assert np.array_equal(np.asarray(x.arrays[key]), np.asarray(y.arrays[key]),
                                  equal_nan=np.asarray(y.arrays[key]).dtype.kind == "f"), key
