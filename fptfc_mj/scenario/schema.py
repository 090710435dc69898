"""The scenario schema: frozen, typed dataclasses, parsed and validated once at the edge.

Every field's type, default, unit and constraint lives here and nowhere else (the
declarations only). The parser (:func:`fptfc_mj.scenario.parse.parse_section`) walks these
dataclasses, so a key that is not a field is an error
naming its path and the keys that do exist; a wrong type or an out-of-range value is an
error naming its path and what was expected.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal


def spec(default: Any = dataclasses.MISSING, *, doc: str = "", unit: str = "", gt=None, ge=None,
         le=None, lt=None, length: int | None = None, min_length: int | None = None,
         pattern: str | None = None, variables: tuple[str, ...] | None = None):
    """A dataclass field with its documentation and constraints.

    Args:
        default: the value when the key is absent; no default makes the key required.
        doc, unit: what the key means and its unit (the scenario reference is built from them).
        gt, ge, le, lt: bounds of a number (of every entry, for a list of numbers).
        length, min_length: number of entries of a list.
        pattern: a regular expression a string must match whole.
        variables: the strings are safe expressions (:mod:`.expr`) of these variables.
    """
    meta = {"doc": doc, "unit": unit, "gt": gt, "ge": ge, "le": le, "lt": lt,
            "length": length, "min_length": min_length, "pattern": pattern,
            "variables": variables}
    if isinstance(default, (list, dict)):
        raise TypeError("use tuples for sequence defaults")
    return field(default=default, metadata=meta)


AXES = ("x", "y")
MAX_DELAY = 3600.0
"""Longest broadcast delay, s: the states in flight are buffered per control step."""
MAX_SWARM_FOLLOWERS = 3000
"""Followers of a generated swarm: the scene's composition (a MuJoCo body per robot, named
through dm_control) grows with them in time and memory; 3000 build in under 3 minutes."""
MAX_COORDINATE = 1e10
"""Largest |value| a start or a reference (position, velocity, acceleration) may reach:
MuJoCo's mjMAXVAL, past which it takes a qpos, qvel or ctrl as diverged (mjWARN_BADQPOS,
BADQVEL, BADCTRL) at the first step that meets it."""
BEYOND_MAXVAL = (f"MuJoCo takes a position, velocity or control of {MAX_COORDINATE:g} "
                 "(mjMAXVAL) or more as diverged")
"""What a refusal at :data:`MAX_COORDINATE` says."""
MAX_SWARM_EDGES = 50_000
"""Edges of a generated knn graph: about those a hand-written ``graph.edges`` holds within
the YAML node limit (four nodes an edge: :data:`fptfc_mj.scenario.yamlio.MAX_NODES` / 4)."""
EXPECT_PATTERN = (r"\s*(complete|overall\.[A-Za-z0-9_]+|followers\.[A-Za-z0-9._-]+\.[A-Za-z0-9_]+)"
                  r"\s*(<=|>=|==|!=|<|>)\s*(\S+)\s*")
"""``KEY OP VALUE`` of an expectation (fptfc_mj/studies/expect.py)."""
NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}"
SEED_MAX = 2**63 - 1


@dataclass(frozen=True, kw_only=True)
class Physics:
    """MuJoCo options of the plant."""

    timestep: float = spec(0.001, doc="physics step", unit="s", gt=0.0, le=0.1)
    integrator: Literal["implicitfast", "implicit", "Euler"] = spec(
        "implicitfast", doc="MuJoCo integrator (RK4 cannot split the step for sensing)")
    servo_gain: float = spec(1.0e5, doc="velocity-servo gain kv of every robot", unit="N s/m",
                             gt=0.0)
    control_divisor: int = spec(1, doc="physics steps per control step", ge=1)


@dataclass(frozen=True, kw_only=True)
class Motor:
    """A brushed DC gearmotor at its output shaft, electrical time constant neglected:
    torque = stall_torque (duty - wheel speed / free_speed), duty in [-1, 1], clamped to
    +-torque_limit. Defaults: Pololu 25D HP 6 V 4.4:1 (item #4801) at 6 V, 2200 rpm no-load,
    1.2 kg cm stall, 0.5 A no-load of 6.0 A stall (docs/robots.md)."""

    stall_torque: float = spec(0.118, doc="torque at stall, full duty", unit="N m", gt=0.0)
    free_speed: float = spec(230.4, doc="no-load speed at full duty", unit="rad/s", gt=0.0)
    torque_limit: float | None = spec(0.118, doc="driver current limit as a torque (null: "
                                      "none; braking at speed can then reach 2 x stall)",
                                      unit="N m", gt=0.0)
    armature: float = spec(5.0e-6, doc="rotor and gear inertia reflected to the wheel shaft",
                           unit="kg m^2", ge=0.0)
    friction: float = spec(0.0098, doc="gearbox Coulomb friction at the wheel shaft "
                           "(no-load current x torque constant)", unit="N m", ge=0.0)
    deadband: float = spec(0.0, doc="duty below which the motor does not move (driver "
                           "dead-band): |duty| < deadband gives 0, above it is rescaled",
                           ge=0.0, lt=1.0)


@dataclass(frozen=True, kw_only=True)
class SpeedLoop:
    """The robot's own low-level loop: the acceleration command integrates into a velocity
    setpoint; inverse kinematics gives wheel-speed setpoints; a PI loop per wheel, with the
    inverse-dynamics torque fed forward and back-EMF compensated, gives each motor's duty."""

    bandwidth: float = spec(40.0, doc="chassis-level bandwidth of the wheel-speed loops",
                            unit="rad/s", gt=0.0)
    integral: float = spec(10.0, doc="integral gain of the wheel-speed loops relative to "
                           "the proportional one (0: P only)", unit="1/s", ge=0.0)
    drifts: Literal["forces", "none"] = spec(
        "forces", doc="the paper's r1, r2 on the followers: 'forces' applies m r2 + b r1 on "
        "the chassis (b = m x bandwidth, the loop's damping), 'none' drops them")


@dataclass(frozen=True, kw_only=True)
class Omni3:
    """The three-omni-wheel base (assets/omni3): wheels 120 degrees apart, rollers as
    anisotropic contact friction."""

    mass: float = spec(0.8, doc="total mass (plate = mass - wheels - motors - battery)",
                       unit="kg", gt=0.0)
    wheel_radius: float = spec(0.019, doc="omni wheel radius (38 mm wheels)", unit="m",
                               gt=0.0)
    wheel_distance: float = spec(0.055, doc="centre to wheel contact", unit="m", gt=0.0)
    wheel_mass: float = spec(0.03, doc="mass of each wheel with its rollers", unit="kg",
                             gt=0.0)
    traction: float = spec(0.8, doc="rubber-floor friction along the rolling direction",
                           ge=0.0)
    roller_friction: float = spec(0.001, doc="contact friction along the axle, standing for "
                                  "free rollers (docs/robots.md: larger values take traction "
                                  "from the same friction cone)", ge=1.0e-4)
    heading_gain: float = spec(10.0, doc="proportional gain holding the heading at 0",
                               unit="1/s", ge=0.0)
    motor: Motor = spec(Motor(), doc="each wheel's motor")
    loop: SpeedLoop = spec(SpeedLoop(), doc="the low-level wheel-speed loop")


@dataclass(frozen=True, kw_only=True)
class DiffDrive:
    """The two-wheel differential-drive base with a ball caster (assets/diffdrive); the
    double-integrator command reaches it through the point-offset transform at ``offset``."""

    mass: float = spec(0.8, doc="total mass (plate = mass - wheels - motors - battery - "
                       "caster)", unit="kg", gt=0.0)
    wheel_radius: float = spec(0.03, doc="drive wheel radius (60 mm wheels)", unit="m",
                               gt=0.0)
    track: float = spec(0.1, doc="distance between the two wheels' contacts", unit="m",
                        gt=0.0)
    offset: float = spec(0.05, doc="point-offset distance d ahead of the axle: the robot's "
                         "controlled and sensed position", unit="m", gt=0.0)
    wheel_mass: float = spec(0.03, doc="mass of each wheel", unit="kg", gt=0.0)
    traction: float = spec(0.8, doc="rubber-floor friction coefficient", ge=0.0)
    motor: Motor = spec(Motor(), doc="each wheel's motor")
    loop: SpeedLoop = spec(SpeedLoop(), doc="the low-level wheel-speed loop")


#: the time constant of the wheeled robots' floor contact (their wheels' and caster's pairs'
#: solref), s: 4 steps at 1 ms. MuJoCo clamps a time constant below 2 physics steps, so a
#: wheeled scenario's physics.timestep is at most half of it.
WHEEL_FLOOR_TIMECONST = 0.004

#: realism keys that do not apply to a wheeled robot (robots.model omni3 / diffdrive): the
#: slide robot's drive and floor model; the wheeled robots bring their own.
NOT_WHEELED = {
    "realism.floor": "the wheeled robots always stand on the floor (their friction is "
                     "robots.<model>.traction)",
    "realism.servo": "the wheeled robots' loop is robots.<model>.loop",
    "realism.mismatch.friction": "the wheeled robots' floor friction is "
                                 "robots.<model>.traction (set it to null)",
    "realism.actuator_limits.speed": "its motors' limits are robots.<model>.motor (set it "
                                     "to null)",
    "realism.actuator_limits.force": "its motors' limits are robots.<model>.motor (set it "
                                     "to null)",
}


def wheeled_conflict(sc) -> tuple[str, str] | None:
    """(key path, message) of the first realism key ``sc`` sets that its wheeled robot
    cannot take (:data:`NOT_WHEELED`); None for the slide robot or none set."""
    model = sc.robots.model
    if model == "slide":
        return None
    for path, why in NOT_WHEELED.items():
        value = sc
        for part in path.split("."):
            value = getattr(value, part) if value is not None else None
        if value is not None:
            return path, (f"does not apply to robots.model {model}: "
                          + why.replace("<model>", model))
    return None


@dataclass(frozen=True, kw_only=True)
class Robots:
    """The robots, numbered from 1 in the order of ``initial_position``."""

    initial_position: tuple[tuple[float, float], ...] = spec(
        doc="initial (x, y) of each robot", unit="m", min_length=2)
    leaders: tuple[int, ...] = spec((1,), doc="robot numbers that are leaders (1-based)",
                                    min_length=1)
    mass: float = spec(1.0, doc="mass of each robot", unit="kg", gt=0.0)
    radius: float = spec(0.1, doc="radius of each robot's body", unit="m", gt=0.0)
    model: Literal["slide", "omni3", "diffdrive"] = spec(
        "slide", doc="the MuJoCo robot: 'slide' the paper's plant (4.1) on two slide joints "
        "(mass and radius above), 'omni3' the three-omni-wheel base, 'diffdrive' the "
        "differential-drive base (their own sections; radius is their bumper); see "
        "docs/robots.md")
    omni3: Omni3 = spec(Omni3(), doc="parameters of robots.model omni3")
    diffdrive: DiffDrive = spec(DiffDrive(), doc="parameters of robots.model diffdrive")


@dataclass(frozen=True, kw_only=True)
class Leader:
    """The leader reference s_0(t) of (4.2), broadcast to every follower."""

    position: tuple[str, str] = spec(doc="s_{0,0}(t) per axis, expressions of t", unit="m",
                                     length=2, variables=("t",))
    velocity: tuple[str, str] = spec(doc="s_{0,1}(t) = d/dt position", unit="m/s", length=2,
                                     variables=("t",))
    acceleration: tuple[str, str] = spec(doc="s_{0,2}(t) = r_{0,0}", unit="m/s^2", length=2,
                                         variables=("t",))
    tracking_gains: tuple[float, float] = spec(
        (400.0, 40.0), doc="(kp, kd) of each leader robot's own tracking loop around the "
        "reference acceleration (both > 0: a stable PD loop)", length=2, gt=0.0)


@dataclass(frozen=True, kw_only=True)
class Formation:
    """The time-varying formation offsets l_m(t) (Remark 4.1: dl_0/dt = l_1)."""

    offset: tuple[str, str] = spec(doc="l_{m,0}(t), expressions of t and m", unit="m", length=2,
                                   variables=("t", "m"))
    velocity: tuple[str, str] = spec(doc="l_{m,1}(t)", unit="m/s", length=2,
                                     variables=("t", "m"))
    acceleration: tuple[str, str] = spec(doc="l_{m,2}(t)", unit="m/s^2", length=2,
                                         variables=("t", "m"))
    zero_offset: tuple[int, ...] = spec((), doc="robot numbers whose offset is 0")


@dataclass(frozen=True, kw_only=True)
class Graph:
    """The followers' communication graph (Sec. 2.1)."""

    adjacency: tuple[tuple[float, ...], ...] = spec(
        (), doc="follower x follower weights; row m lists whom follower m hears (dense; "
        "give this or edges)")
    edges: tuple[tuple[int, int, float], ...] = spec(
        (), doc="sparse form: (m, n, w), follower m hears follower n with weight w > 0 "
        "(1-based follower numbers); the graph operations are then sparse")
    normalize: bool = spec(True, doc="row-normalise as Sec. 2.1 defines; false uses the "
                           "weights as given with L = diag(row sums) - A")


@dataclass(frozen=True, kw_only=True)
class Swarm:
    """A generated swarm: one leader robot (number 1, carrying the reference) and
    ``followers`` followers; generates ``robots.initial_position``, ``robots.leaders``,
    ``graph.edges`` and the ``formation`` expressions (see fptfc_mj/scenario/swarm.py)."""

    followers: int = spec(doc=f"number of followers (at most {MAX_SWARM_FOLLOWERS}: composing "
                          "the MuJoCo scene of a run took 109 s and 2.3 GB for 2000 followers, 147 "
                          "s and 3.3 GB for 3000, 313 s and 4.3 GB for 4000 on 2 cores; checked "
                          "before anything is built)", ge=1, le=MAX_SWARM_FOLLOWERS)
    topology: Literal["ring", "line", "tree", "knn"] = spec(
        "ring", doc="ring: follower m hears m - 1 and m + 1, follower 1 pinned to the leader "
        "(it hears no follower); line: m hears m - 1; tree: m hears a parent drawn uniformly "
        "from 1..m-1 (seeded); knn: m hears its k nearest formation slots, made rooted at "
        "follower 1 by linking nearest unreached followers")
    k: int = spec(3, doc="neighbours of the knn topology (at most 64, and followers x k at "
                  f"most {MAX_SWARM_EDGES} edges: a generated graph.edges is held to the size a "
                  "hand-written one can have; checked before anything is built)", ge=1, le=64)
    shape: Literal["circle", "grid", "v", "rotating_ring"] = spec(
        "grid", doc="circle: a fixed ring around the leader; grid: rows behind the leader; v: "
        "two arms behind the leader; rotating_ring: the paper's ring turning at `rate`")
    spacing: float = spec(0.4, doc="distance between neighbouring slots", unit="m", gt=0.0)
    radius: float | None = spec(None, doc="ring radius (circle, rotating_ring); null: "
                                "spacing x followers / (2 pi)", unit="m", gt=0.0)
    rate: float = spec(1.2, doc="angular rate of the rotating ring", unit="rad/s")
    angle: float = spec(30.0, doc="half-angle of the v", unit="deg", gt=0.0, lt=90.0)
    spread: float = spec(0.2, doc="initial positions: each follower starts within this "
                         "distance of its slot (seeded)", unit="m", ge=0.0)
    seed: int = spec(0, doc="seed of the tree and of the initial scatter", ge=0)


@dataclass(frozen=True, kw_only=True)
class Drift:
    """One nonlinearity r(s) = sum of coefficient x term, per axis, of s0 and s1."""

    pos: float = spec(0.0, doc="coefficient of s0")
    vel: float = spec(0.0, doc="coefficient of s1")
    sin_pos: float = spec(0.0, doc="coefficient of sin(s0)")
    cos_pos: float = spec(0.0, doc="coefficient of cos(s0)")
    sin_vel: float = spec(0.0, doc="coefficient of sin(s1)")
    cos_vel: float = spec(0.0, doc="coefficient of cos(s1)")


@dataclass(frozen=True, kw_only=True)
class Nonlinearity:
    """The followers' unknown nonlinearities r_{m,1}, r_{m,2} of (4.1)."""

    r1: Drift = spec(Drift(), doc="position-channel drift r_{m,1}", unit="m/s")
    r2: Drift = spec(Drift(), doc="acceleration-channel term r_{m,2}", unit="m/s^2")


@dataclass(frozen=True, kw_only=True)
class Observer:
    """The NN observer (4.7)."""

    y1: float = spec(doc="observer gain y_{m,1}", gt=0.0)
    y2: float = spec(doc="observer gain y_{m,2}", gt=0.0)
    sees_attack: bool = spec(True, doc="true: the observer is driven by mu + omega (the paper's "
                             "matched assumption); false: by mu only")
    initial_position: float = spec(0.0, doc="initial position estimate", unit="m")
    initial_velocity: float = spec(0.0, doc="initial velocity estimate", unit="m/s")
    start_at_sensed: bool = spec(False, doc="true: each position estimate starts at its "
                                 "robot's first sensed position (initial_position unused); "
                                 "the paper starts every estimate at 0")


@dataclass(frozen=True, kw_only=True)
class Network:
    """The Gaussian RBF networks (4.8) and their weight law (4.10)."""

    centers: tuple[float, ...] = spec(doc="centre values N_j; centre j is (N_j, N_j) in the "
                                      "(s0, s1) plane of each axis", min_length=1)
    width: float = spec(doc="Gaussian width c", gt=0.0)
    xi: float = spec(1.0, doc="adaptation gain Xi (a multiple of the identity)", gt=0.0)
    alpha: tuple[float, float] = spec(doc="leakage alpha_{m,1}, alpha_{m,2}", length=2, gt=0.0)
    initial_weight: float = spec(0.0, doc="initial value of every weight")


@dataclass(frozen=True, kw_only=True)
class Performance:
    """The finite-time performance function rho(t) of the sliding variable."""

    form: Literal["exponential", "power"] = spec(
        "exponential", doc="exponential: the Sec. 5 form; power: Definition 2.1's (2.1)")
    theta0: float = spec(doc="theta_0 (exponential) or rho_0 - rho_inf (power)", gt=0.0)
    theta_T: float = spec(doc="steady-state bound theta_T = rho_inf", gt=0.0)
    T_phi: float = spec(doc="prescribed convergence time", unit="s", gt=0.0)
    base: float = spec(math.e, doc="base b of the exponential form", gt=1.0)
    power: float = spec(2.0, doc="exponent k of the power form", ge=1.0)
    clip: float = spec(1.0e-6, doc="|sigma_bar| is clipped to 1 - clip before the ln "
                       "transform (4.22); every clip is counted", gt=0.0, lt=0.5)


@dataclass(frozen=True, kw_only=True)
class Controller:
    """The follower controller; by default the paper's law (4.29)."""

    kind: str = spec(
        "fptfc", doc="any registered controller (fptfc_mj.register_controller or the "
        "fptfc_mj.controllers entry-point group; `fptfc-mj check` lists them). The project's: "
        "fptfc: the paper's NN observer and PPC law (4.29), damping form of the "
        "NN terms; fptfc_cancel: the same with the NN estimate cancelled; ftsmc: the benchmark "
        "finite-time sliding mode on a Luenberger observer (no PPC, no NN); linear: Ren & "
        "Beard consensus tracking on the Luenberger observer; ppc_oracle: the PPC law on the "
        "true state (no observer); adrc: ESO + linear consensus with disturbance cancellation; "
        "ppc_hgo: the PPC law on a high-gain observer (see docs/baselines.md)",
        pattern=r"[A-Za-z_][A-Za-z0-9_]*")
    gamma: float = spec(doc="sliding-surface gain gamma_m", gt=0.0)
    chi: tuple[float, float] = spec(doc="chi_1, chi_2 of the NN damping terms", length=2, gt=0.0)
    varrho: float = spec(doc="gain varrho on the transformed error", gt=0.0)
    f_inverse: Literal["global", "diagonal"] = spec(
        "global", doc="global: F^{-1} as written (needs every follower's terms); diagonal: the "
        "distributed reading, each follower divides by its own d_m + c_m")
    limit: float | None = spec(None, doc="saturation of the applied acceleration-channel "
                               "input |mu + omega| per axis; null for none", unit="m/s^2",
                               gt=0.0)
    smc_gains: tuple[float, float] = spec(
        (1.0, 3.0), doc="ftsmc: (k1, k2) of the reaching law d sigma/dt = -k1 sig(sigma)^a - "
        "k2 sigma", unit="(m/s)^(1-a)/s, 1/s", length=2, gt=0.0)
    smc_power: float = spec(0.5, doc="ftsmc: power a of sig(sigma)^a", gt=0.0, lt=1.0)
    linear_gains: tuple[float, float] = spec(
        (15.0, 8.0), doc="linear and adrc: (k1, k2) of mu = s0'' + l'' - (k1 e0 + k2 e1) / "
        "(d + c); the default places a lone pinned follower's poles at -3 and -5, the proposed "
        "law's nominal rates 2 varrho / theta_T and gamma", unit="1/s^2, 1/s", length=2,
        gt=0.0)
    eso_bandwidth: float = spec(20.0, doc="adrc: ESO bandwidth omega_o (all observer poles at "
                                "-omega_o)", unit="rad/s", gt=0.0)
    hgo_epsilon: float = spec(0.02, doc="ppc_hgo: high-gain parameter epsilon, observer gains "
                              "(a1 / epsilon, a2 / epsilon^2)", unit="s", gt=0.0)
    hgo_coefficients: tuple[float, float] = spec(
        (2.0, 1.0), doc="ppc_hgo: (a1, a2) of s^2 + a1 s + a2 (Hurwitz)", length=2, gt=0.0)


ATTACK_WAVEFORMS = ("sinusoid", "bias", "ramp", "noise", "bernoulli")
ATTACK_KINDS = ATTACK_WAVEFORMS + ("replay", "delay", "drop")


@dataclass(frozen=True, kw_only=True)
class Attack:
    """One attack: a kind of signal applied at one place (``target``) of the step loop to a
    set of followers and axes within the time window [start, stop).

    Units follow the target: m/s^2 on the actuator's acceleration channel, m on the position
    sensor, m (or m/s for ``state: velocity``) on a broadcast observer state.
    """

    kind: str = spec(
        doc="sinusoid: a sin(w t + p); bias: constant a (step); ramp: a (t - start), a stress "
        "test that breaks the bounded-attack assumption; noise: Gaussian, standard deviation "
        "a; bernoulli: a while a coin drawn every `period` s shows on (probability "
        "`probability`); replay: the signal recorded over [record_start, record_stop) is "
        "played back in place of the true one; delay (broadcast only): neighbours receive "
        "the state of `delay` s earlier; drop (broadcast only): each step the broadcast is "
        "lost with probability `probability` and neighbours hold the last one received; or "
        "any attack kind registered with fptfc_mj.register_attack (or the fptfc_mj.attacks "
        "entry-point group), an additive injection on any target",
        pattern=r"[A-Za-z_][A-Za-z0-9_]*")
    target: Literal["actuator", "sensor", "broadcast"] = spec(
        "actuator", doc="actuator: added to the acceleration channel's ctrl (omega of (3.1)); "
        "sensor: added to the position sensor reading (spoofing); broadcast: applied to the "
        "observer state a follower sends its out-neighbours")
    robots: tuple[int, ...] = spec(doc="attacked robot numbers (followers)", min_length=1)
    axes: tuple[Literal["x", "y"], ...] = spec(("x", "y"), doc="attacked axes", min_length=1)
    amplitude: float | None = spec(
        None, doc="a of the waveform kinds (ramp: its rate, per s); required for them",
        unit="target's unit")
    frequency: float = spec(0.0, doc="angular frequency w (sinusoid)", unit="rad/s")
    phase: float = spec(0.0, doc="phase p (sinusoid)", unit="rad")
    probability: float = spec(0.5, doc="probability of on (bernoulli) or of a loss (drop)",
                              ge=0.0, le=1.0)
    period: float = spec(0.0, doc="hold time of each bernoulli draw: a whole number of "
                         "control periods; 0 draws every control step", unit="s", ge=0.0)
    delay: float = spec(0.0, doc="delay of the broadcast (delay): a whole number of control "
                        "periods, at most an hour (the delayed states are buffered per control "
                        "step)", unit="s", ge=0.0,
                        le=MAX_DELAY)
    record_start: float | None = spec(None, doc="replay: start of the recorded window",
                                      unit="s", ge=0.0)
    record_stop: float | None = spec(None, doc="replay: end of the recorded window (at most "
                                     "start)", unit="s", ge=0.0)
    state: Literal["position", "velocity"] = spec(
        "position", doc="broadcast waveform kinds: which broadcast state is corrupted")
    params: tuple[float, ...] = spec((), doc="numbers a registered attack kind reads (its "
                                     "own documentation says which)")
    seed: int | None = spec(None, doc="seed of noise, bernoulli and drop; null derives one "
                            "from the scenario seed and the attack's index", ge=0)
    start: float = spec(doc="window start", unit="s", ge=0.0)
    stop: float = spec(doc="window end (exclusive)", unit="s", ge=0.0)
    bound: float | None = spec(
        None, doc="actuator attacks in environments (fptfc_mj.envs.AttackerEnv): the largest "
        "|omega| an agent may inject on these robots and axes within the window, the paper's "
        "bounded-attack assumption; null: |amplitude| (a ramp's peak: |amplitude| times the "
        "window's length within the horizon)", unit="target's unit", ge=0.0)


@dataclass(frozen=True, kw_only=True)
class Video:
    """The offscreen MP4."""

    width: int = spec(1280, doc="frame width", unit="px", ge=16, le=1920)
    height: int = spec(720, doc="frame height", unit="px", ge=16, le=1080)
    fps: int = spec(30, doc="frames per second", ge=1, le=120)
    camera: Literal["follow", "overhead", "both", "oblique", "chase"] = spec(
        "follow", doc="follow: a straight-down view that fits every robot, frame by frame "
        "(smoothed over 1 s), with a scale bar; overhead: the arena's wide fixed camera, "
        "raised to fit the whole run; both: follow with the wide view as a "
        "picture-in-picture (bottom left, the follow view's footprint in red); oblique: "
        "the arena's fixed oblique camera; chase: the camera that follows robot 1 at 1 m, "
        "close enough to see the wheels turn (wheeled robots only)")
    trail: float = spec(2.0, doc="length of the drawn trails", unit="s", ge=0.0)
    inset: bool = spec(True, doc="a live inset plotting the followers' normalised errors "
                       "sigma_bar inside +-1 and the true formation error, the attack window "
                       "shaded")


# --------------------------------------------------------------------------- realism
# Physical effects beyond the paper's ideal plant. Every effect is off (null) by default, so
# a scenario without a ``realism`` section is the ideal plant; ``{}`` turns an effect on with
# the defaults below, which describe a small (0.3-1 kg) omni base. See docs/realism.md.


@dataclass(frozen=True, kw_only=True)
class Collisions:
    """Robot-robot contacts: a bumper of the chassis radius around each robot, a MuJoCo
    soft contact with time constant ``timeconst`` and damping ratio ``dampratio`` (its
    solref) and a hard impedance (solimp 0.99-0.9999 over 1 mm). Its stiffness is about
    m_eff / timeconst^2 (m_eff = mass / 2 for two robots): the stiffest stable contact has
    timeconst = 2 physics steps (docs/realism.md)."""

    timeconst: float = spec(0.002, doc="contact time constant, at least 2 physics steps",
                            unit="s", gt=0.0)
    dampratio: float = spec(1.0, doc="contact damping ratio", gt=0.0)
    friction: float = spec(0.3, doc="sliding friction coefficient between chassis", ge=0.0)


@dataclass(frozen=True, kw_only=True)
class Floor:
    """Floor contact under gravity: each robot gets a vertical slide and a yaw hinge and
    rests on the floor plane; contact friction acts against its motion."""

    sliding_friction: float = spec(
        0.05, doc="sliding friction coefficient of chassis on floor; for an omni base it "
        "stands for the wheels' rolling resistance (rollers roll in every direction)", ge=0.0)
    torsional_friction: float = spec(0.002, doc="torsional friction (contact-patch radius)",
                                     unit="m", ge=0.0)
    gravity: float = spec(9.81, doc="gravitational acceleration", unit="m/s^2", gt=0.0)


@dataclass(frozen=True, kw_only=True)
class ActuatorLimits:
    """The robot's drive limits (defaults: a 0.8 kg base on four 48 mm omni wheels, see
    docs/realism.md). ``acceleration`` is the ctrlrange of each axis' ``cmd`` actuator (the
    acceleration command mu + omega); ``speed`` its actrange (the velocity setpoint, i.e.
    the wheels' top speed); ``force`` the range of the total force the actuators of one
    slide joint apply (MuJoCo's joint actuatorfrcrange: the three actuators of an axis are
    one physical motor)."""

    acceleration: float | None = spec(7.5, doc="|mu + omega| per axis, null for none",
                                      unit="m/s^2", gt=0.0)
    speed: float | None = spec(4.5, doc="|velocity setpoint| per axis, null for none",
                               unit="m/s", gt=0.0)
    force: float | None = spec(6.0, doc="|motor force| per axis, null for none", unit="N",
                               gt=0.0)


@dataclass(frozen=True, kw_only=True)
class Servo:
    """Finite bandwidth of the robot's velocity loop: kv = robots.mass x bandwidth replaces
    physics.servo_gain (time constant 1 / bandwidth for a robot of the assumed mass)."""

    bandwidth: float = spec(50.0, doc="velocity-loop bandwidth", unit="rad/s", gt=0.0)


@dataclass(frozen=True, kw_only=True)
class SensorNoise:
    """Position-sensor errors, added at each control sample: w = s0 + bias + N(0, std^2)."""

    noise_std: float = spec(0.005, doc="standard deviation of white noise per axis", unit="m",
                            ge=0.0)
    bias: tuple[float, float] = spec((0.01, -0.01), doc="constant bias per axis", unit="m",
                                     length=2)


@dataclass(frozen=True, kw_only=True)
class Delay:
    """Latency of the neighbours' broadcast states (a whole number of control steps)."""

    latency: float = spec(0.02, doc="age of every received state; at most an hour (the "
                          "delayed states are buffered per control step)", unit="s", ge=0.0,
                          le=MAX_DELAY)


@dataclass(frozen=True, kw_only=True)
class PacketLoss:
    """Each follower's broadcast is lost with this probability at each control step; its
    receivers keep the last state they received."""

    probability: float = spec(0.1, doc="loss probability per broadcast", ge=0.0, lt=1.0)


@dataclass(frozen=True, kw_only=True)
class Mismatch:
    """The plant differs from what the drive assumes: robots.mass and
    realism.floor.sliding_friction are the assumed values (the servo gain and the drive's
    friction compensation use them); these are the plant's."""

    mass: float = spec(1.3, doc="true mass of every robot", unit="kg", gt=0.0)
    friction: float | None = spec(0.1, doc="true floor friction coefficient (needs "
                                  "realism.floor); null keeps the assumed one", ge=0.0)


@dataclass(frozen=True, kw_only=True)
class Realism:
    """Physical effects on top of the ideal plant; each null (off) unless given.

    Control at a lower rate than physics is ``physics.control_divisor`` (control period
    = divisor x physics.timestep, input held between control steps).
    """

    collisions: Collisions | None = spec(None, doc="robot-robot contacts")
    floor: Floor | None = spec(None, doc="floor contact, friction and gravity")
    actuator_limits: ActuatorLimits | None = spec(None, doc="ctrlrange and force limits")
    servo: Servo | None = spec(None, doc="finite velocity-servo bandwidth")
    sensor: SensorNoise | None = spec(None, doc="position-sensor noise and bias (seeded)")
    delay: Delay | None = spec(None, doc="communication delay of neighbours' states")
    packet_loss: PacketLoss | None = spec(None, doc="packet loss of neighbours' states "
                                          "(seeded)")
    mismatch: Mismatch | None = spec(None, doc="mass and friction mismatch")


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A whole scenario file."""

    name: str = spec(doc="scenario name; names the default output folder and the MP4 (letters, "
                     "digits, '.', '_', '-'; starts with a letter or digit; at most 64)",
                     pattern=NAME_PATTERN)
    horizon: float = spec(doc="simulated time", unit="s", gt=0.0)
    robots: Robots = spec(doc="the robots")
    leader: Leader = spec(doc="the leader reference")
    formation: Formation = spec(doc="the formation offsets")
    graph: Graph = spec(doc="the followers' graph")
    observer: Observer = spec(doc="the NN observer")
    network: Network = spec(doc="the RBF networks")
    performance: Performance = spec(doc="the performance function")
    controller: Controller = spec(doc="the control law")
    nonlinearity: Nonlinearity = spec(Nonlinearity(), doc="the plant's nonlinearities")
    physics: Physics = spec(Physics(), doc="MuJoCo options")
    attacks: tuple[Attack, ...] = spec((), doc="attacks on actuators, sensors and broadcasts")
    video: Video = spec(Video(), doc="the MP4")
    realism: Realism = spec(Realism(), doc="physical effects beyond the ideal plant")
    seed: int = spec(0, doc="seed of every random source (fits a signed 64-bit integer)", ge=0,
                     le=SEED_MAX)
    swarm: Swarm | None = spec(None, doc="generate robots, graph and formation for a swarm")
    expect: tuple[str, ...] = spec(
        (), doc="bounds on the run's metrics for CI, each 'KEY OP VALUE' (KEY overall.NAME, "
        "followers.NAME.METRIC or complete; OP one of < <= > >= == !=; VALUE a number, true, "
        "false or null); a failed one makes run exit 3 (docs/ci.md)",
        pattern=EXPECT_PATTERN)


# --------------------------------------------------------------------------- parsing


# The parser lives in fptfc_mj.scenario.parse; its entry points are re-exported here for
# the modules that read a section by its class.
from fptfc_mj.scenario.parse import _kind, convert, parse_section, to_dict  # noqa: E402,F401

