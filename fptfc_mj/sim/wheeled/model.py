"""Compose the arena with one wheeled robot per scenario robot (dm_control.mjcf), like
:func:`fptfc_mj.sim.model.build` does for the slide robot.

Every number of the robot comes from the scenario's ``robots.omni3`` / ``robots.diffdrive``
section; the MJCF in ``assets/`` gives the structure (bodies, joints, names, looks). The
floor touches each wheel through an explicit contact pair (the wheels' geoms collide with
nothing else); with ``realism.collisions`` each robot gets a bumper sphere of
``robots.radius`` around its chassis centre, as the slide robot does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

import fptfc_mj  # noqa: F401  (sets MUJOCO_GL before mujoco or dm_control load)
from fptfc_mj import mjsetup, paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import to_dict
from fptfc_mj.scenario.schema import WHEEL_FLOOR_TIMECONST, Scenario, wheeled_conflict
from fptfc_mj.sim.model import (
    ROBOT_BIT,
    ROBOT_SOLIMP,
    ROLE_RGBA,
    Scene,
    cached_scene,
    robot_name,
)
from fptfc_mj.sim.wheeled.kinematics import OMNI_ANGLES

#: the wheeled models and their wheels, in actuator order.
WHEELS = {"omni3": ("wheel_0", "wheel_1", "wheel_2"), "diffdrive": ("wheel_left", "wheel_right")}
#: solref of the wheel-floor pairs: time constant, s (4 steps at 1 ms) and damping ratio.
FLOOR_SOLREF = (WHEEL_FLOOR_TIMECONST, 1.0)
#: fixed masses of the parts the assets name, kg (estimates, docs/robots.md): a 25D
#: gearmotor with encoder, a 2S 1000 mAh LiPo pack, a 10 mm steel ball caster.
MOTOR_MASS, BATTERY_MASS, CASTER_MASS = 0.1, 0.1, 0.01
#: half width of the omni wheel's visible cylinder, m.
OMNI_HALF_WIDTH = 0.009
#: half length of the wheels' contact capsules, m: a capsule on a plane touches it at both
#: ends, and ends far apart scrub when the robot turns (a wide wheel); 0.5 mm keeps the
#: two contacts within the rubber's width of a thin omni wheel's roller.
CONTACT_HALF_LENGTH = 0.0005
@dataclass(frozen=True)
class Geometry:
    """What the plant's low-level loop needs to know of one robot (all robots are equal)."""

    kind: str
    mass: float             # total, kg
    yaw_inertia: float      # about the yaw hinge (the body origin), kg m^2
    wheel_radius: float     # m
    wheel_inertia: float    # wheel + armature about its axle, kg m^2
    distance: float         # omni: centre to wheel; diffdrive: half track, m
    offset: float           # diffdrive: point offset d, m (omni: 0)


def params(sc: Scenario):
    """The scenario's section for its wheeled model."""
    return getattr(sc.robots, sc.robots.model)


def check(sc: Scenario) -> None:
    """ScenarioError for realism keys a wheeled robot cannot take (cross_check refuses them
    at load; this guards scenarios built in code)."""
    conflict = wheeled_conflict(sc)
    if conflict is not None:
        raise ScenarioError(*conflict)


def applies(sc: Scenario) -> bool:
    """Whether every realism key of ``sc`` applies to its wheeled robot (:func:`check`)."""
    try:
        check(sc)
    except ScenarioError:
        return False
    return True


def build(sc: Scenario) -> Scene:
    """The scene of ``sc`` on its wheeled model (``robots.model`` omni3 or diffdrive), from
    the user's cache when it was composed before (:func:`fptfc_mj.sim.model.cached_scene`,
    keyed by the robots, physics and collisions sections it reads)."""
    kind = sc.robots.model
    if kind not in WHEELS:
        raise ValueError(f"robots.model {kind!r} is not wheeled; wheeled models: "
                         f"{', '.join(WHEELS)}")
    check(sc)
    parameters = {"robots": to_dict(sc.robots), "physics": to_dict(sc.physics),
                  "collisions": to_dict(sc.realism.collisions)
                  if sc.realism.collisions is not None else None,
                  "true_mass": true_mass(sc)}
    return cached_scene(kind, parameters, ("arena", kind), lambda: _compose(sc))


def _compose(sc: Scenario) -> Scene:
    """:func:`build` itself: dm_control.mjcf composes the arena and the robots."""
    from dm_control import mjcf

    mjsetup.install()  # importing dm_control routes MuJoCo's warnings to absl: take them back
    kind = sc.robots.model
    p = params(sc)
    arena = mjcf.from_path(str(paths.asset("arena", "arena.xml")))
    arena.option.timestep = sc.physics.timestep
    arena.option.integrator = sc.physics.integrator
    arena.option.gravity = (0.0, 0.0, -9.81)
    # elliptic friction cones: a wheel's axle friction then takes little of its traction
    # (docs/robots.md, "Rollers")
    arena.option.cone = "elliptic"
    floor = arena.find("geom", "floor")
    col = sc.realism.collisions
    initial = np.asarray(sc.robots.initial_position, float)
    leaders = set(sc.robots.leaders)
    names, roles = [], []
    for i in range(len(initial)):
        number = i + 1
        is_leader = number in leaders
        robot = mjcf.from_path(str(paths.asset(kind, f"{kind}.xml")))
        robot.model = robot_name(number, is_leader)
        robot.find("material", "body").rgba = ROLE_RGBA["leader" if is_leader else "follower"]
        centre = _shape(robot, kind, p, sc.robots.radius, true_mass(sc))
        _motors(robot, kind, p.motor)
        if col is not None:
            robot.find("body", "base").add(
                "geom", name="bumper", type="sphere", size=(sc.robots.radius,), mass=0.0,
                pos=centre, contype=ROBOT_BIT, conaffinity=ROBOT_BIT, condim=3, group=3,
                rgba=(0, 0, 0, 0), solref=(col.timeconst, col.dampratio), solimp=ROBOT_SOLIMP,
                friction=(col.friction, 0.0, 0.0))
        mount = arena.worldbody.add("site", name=f"{robot.model}_mount", pos=(0, 0, 0),
                                    size=(0.001,))
        mount.attach(robot)
        for wheel in WHEELS[kind]:
            if kind == "omni3":
                friction = (p.roller_friction, max(p.traction, 1e-5), 1e-3, 0, 0)
            else:
                friction = (max(p.traction, 1e-5), max(p.traction, 1e-5), 1e-3, 0, 0)
            arena.contact.add("pair", name=f"{robot.model}_{wheel}", geom1=floor,
                              geom2=robot.find("geom", wheel), condim=3, friction=friction,
                              solref=FLOOR_SOLREF)
        if kind == "diffdrive":
            arena.contact.add("pair", name=f"{robot.model}_caster", geom1=floor,
                              geom2=robot.find("geom", "caster"), condim=1, solref=FLOOR_SOLREF)
        names.append(robot.model)
        roles.append(0 if is_leader else 1)
    first = _compiled(arena.to_xml_string(precision=17), arena.get_assets(), kind, p)
    qpos0 = first.qpos0.copy()
    for name, (x, y) in zip(names, initial):
        qpos0[first.joint(f"{name}/x").qposadr[0]] = x
        qpos0[first.joint(f"{name}/y").qposadr[0]] = y
    qpos0 = _settled(first, names, qpos0)
    if not np.isfinite(qpos0).all():
        raise ScenarioError(f"robots.{kind}", "the robots do not come to rest on the floor "
                            "(MuJoCo's state turns non-finite while they settle): check the "
                            f"sizes and masses of robots.{kind}")
    arena.keyframe.add("key", name="initial", qpos=qpos0)
    xml = arena.to_xml_string(precision=17)
    model = _compiled(xml, arena.get_assets(), kind, p)
    scene = Scene(xml=xml, model=model, names=tuple(names), roles=np.array(roles, np.int8))
    share = wheel_loads(scene, kind).sum() / (geometry(sc, scene).mass * -model.opt.gravity[2])
    if not share >= MIN_WHEEL_SHARE:
        raise ScenarioError(f"robots.{kind}", f"the wheels carry {100 * share:.3g}% of the "
                            "robot's weight at rest (MuJoCo's contact forces once settled; "
                            "100% on omni3, 73% on diffdrive): the robot does not stand on its "
                            f"wheels; check the sizes and masses of robots.{kind}")
    return scene


MIN_WHEEL_SHARE = 0.5
"""Least share of a wheeled robot's weight its wheels must carry at rest: the rest is the
diffdrive's caster (27%); less is a robot that does not stand on its wheels (sizes so large
MuJoCo's contacts miss them, an inertia that swamps the contact solver)."""


def wheel_loads(scene: Scene, kind: str) -> np.ndarray:
    """The normal loads of the first robot's wheels at the keyframe, N (MuJoCo's contact
    forces after mj_forward), in :data:`WHEELS` order."""
    m = scene.model
    data = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, data, m.key("initial").id)
    mujoco.mj_forward(m, data)
    ids = [m.geom(f"{scene.names[0]}/{w}").id for w in WHEELS[kind]]
    loads = np.zeros(len(ids))
    f6 = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        for j, gid in enumerate(ids):
            if gid in (c.geom1, c.geom2):
                mujoco.mj_contactForce(m, data, i, f6)
                loads[j] += f6[0]
    return loads


#: the keys of ``robots.<model>`` that size, place and weigh each part of the robot's MJCF,
#: by the part's name (the element MuJoCo names in a compile error); the base body's inertia
#: sums its geoms', placed by the wheel radius (height), wheel distance / track (motors) and
#: offset (chassis, battery, caster)
BASE_KEYS = ("mass", "wheel_radius", "wheel_distance", "track", "offset")
PART_KEYS = {"wheel": ("wheel_radius", "wheel_mass"), "roller": ("wheel_radius", "wheel_mass"),
             "caster": ("wheel_radius",), "motor": ("wheel_distance", "track", "offset"),
             "base": BASE_KEYS, "chassis": BASE_KEYS, "battery": BASE_KEYS}


def _compiled(xml: str, assets: dict, kind: str, p) -> mujoco.MjModel:
    """The MjModel of ``xml``; a model MuJoCo cannot compile (values that make a part
    massless, inverted or degenerate) is a ScenarioError at the ``robots.<kind>`` key that
    sets the part MuJoCo names."""
    try:
        return mujoco.MjModel.from_xml_string(xml, assets)
    except ValueError as exc:
        raise model_error(exc, kind, p) from None


def model_error(exc: Exception, kind: str, p) -> ScenarioError:
    """MuJoCo's compile error ``exc`` (several lines: the problem, then the element) as one
    line at the scenario key that sets the element it names (of those, the one whose value
    ``p`` (the ``robots.<kind>`` section) moved furthest from its default)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    problem = lines[0].removeprefix("Error:").strip() if lines else "an error"
    element = next((line.split("'")[1] for line in lines if line.startswith("Element name '")
                    and line.count("'") >= 2), "")
    part = element.rpartition("/")[2]
    keys = next((keys for name, keys in PART_KEYS.items() if part.startswith(name)), ())
    default = _section(kind)()
    keys = sorted((k for k in keys if hasattr(default, k)),
                  key=lambda k: -_moved(getattr(p, k), getattr(default, k)))
    path = f"robots.{kind}.{keys[0]}" if keys else f"robots.{kind}"
    where = f" (part {element!r}" + (f", set by {', '.join(f'robots.{kind}.{k}' for k in keys)})"
                                     if keys else ")") if element else ""
    return ScenarioError(path, f"MuJoCo cannot compile the robot: {problem}{where}")


def _section(kind: str):
    from fptfc_mj.scenario import schema

    return {"omni3": schema.Omni3, "diffdrive": schema.DiffDrive}[kind]


def _moved(value: float, default: float) -> float:
    """How far ``value`` is from ``default``, as the size of their log ratio."""
    if value > 0 and default > 0:
        return abs(math.log(value / default))
    return math.inf if value != default else 0.0


def geometry(sc: Scenario, scene: Scene) -> Geometry:
    """The robots' :class:`Geometry`, masses and inertias read from the compiled model."""
    kind, p = sc.robots.model, params(sc)
    m = scene.model
    name = scene.names[0]
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, data, full)
    yaw = m.joint(f"{name}/yaw").dofadr[0]
    x = m.joint(f"{name}/x").dofadr[0]
    wheel = m.joint(f"{name}/{WHEELS[kind][0]}").dofadr[0]
    distance = p.wheel_distance if kind == "omni3" else 0.5 * p.track
    return Geometry(kind=kind, mass=float(full[x, x]), yaw_inertia=float(full[yaw, yaw]),
                    wheel_radius=p.wheel_radius, wheel_inertia=float(full[wheel, wheel]),
                    distance=distance, offset=0.0 if kind == "omni3" else p.offset)


def true_mass(sc: Scenario) -> float | None:
    """The robots' true total mass where ``realism.mismatch.mass`` makes it differ from the
    ``robots.<model>.mass`` the loop assumes (a payload on the plate), else None."""
    mm = sc.realism.mismatch
    return None if mm is None else float(mm.mass)


def _shape(robot, kind: str, p, radius: float,
           true_total: float | None = None) -> tuple[float, float, float]:
    """Set sizes, positions and masses of one robot from its section (``true_total``: the
    robot's true mass, the difference carried by the plate); returns the chassis centre in
    the body frame (where the bumper goes)."""
    R = p.wheel_radius
    base = robot.find("body", "base")
    base.pos = (0.0, 0.0, R)
    chassis = robot.find("geom", "chassis")
    chassis.size = (radius, 0.004)
    others = MOTOR_MASS * len(WHEELS[kind]) + BATTERY_MASS + p.wheel_mass * len(WHEELS[kind])
    if kind == "diffdrive":
        others += CASTER_MASS
    plate = p.mass - others
    if plate <= 0.0:
        raise ScenarioError(f"robots.{kind}.mass", f"{p.mass} kg does not cover the wheels, "
                            f"motors and battery ({others:.3g} kg); use more than that")
    if true_total is not None:
        plate += true_total - p.mass
        if plate <= 0.0:
            raise ScenarioError("realism.mismatch.mass", f"{true_total} kg does not cover "
                                f"the wheels, motors and battery ({others:.3g} kg)")
    chassis.mass = plate
    if kind == "omni3":
        L = p.wheel_distance
        chassis.pos = (0.0, 0.0, R + 0.007)
        robot.find("geom", "battery").pos = (0.0, 0.0, R + 0.02)
        robot.find("geom", "marker").pos = (0.03, 0.0, R + 0.0125)
        for i, theta in enumerate(OMNI_ANGLES):
            c, s = math.cos(theta), math.sin(theta)
            body = robot.find("body", f"wheel_{i}")
            body.pos = (L * c, L * s, 0.0)
            body.zaxis = (-c, -s, 0.0)
            _wheel(robot, f"wheel_{i}", R, OMNI_HALF_WIDTH, p.wheel_mass)
            motor = robot.find("geom", f"motor_{i}")
            r_motor = max(L - OMNI_HALF_WIDTH - 0.022, 0.0)
            motor.pos = (r_motor * c, r_motor * s, 0.0)
            motor.mass = MOTOR_MASS
        return (0.0, 0.0, 0.0)
    d, b = p.offset, 0.5 * p.track
    chassis.pos = (-d, 0.0, R + 0.007)
    robot.find("geom", "battery").pos = (-d - 0.02, 0.0, R + 0.02)
    robot.find("geom", "marker").pos = (-d + 0.03, 0.0, R + 0.0125)
    caster = robot.find("geom", "caster")
    caster.pos = (-d - 0.045, 0.0, -R + caster.size[0])
    caster.mass = CASTER_MASS
    for side, sign in (("left", 1.0), ("right", -1.0)):
        robot.find("body", f"wheel_{side}").pos = (-d, sign * b, 0.0)
        _wheel(robot, f"wheel_{side}", R, 0.004, p.wheel_mass)
        motor = robot.find("geom", f"motor_{side}")
        motor.pos = (-d, sign * max(b - 0.025, 0.0), 0.0)
        motor.mass = MOTOR_MASS
    return (-d, 0.0, 0.0)


def _wheel(robot, name: str, R: float, half_width: float, mass: float) -> None:
    contact = robot.find("geom", name)
    contact.size = (R, CONTACT_HALF_LENGTH)
    contact.mass = mass
    robot.find("geom", f"{name}_visual").size = (R, half_width)
    for stripe in ("a", "b"):
        robot.find("geom", f"{name}_stripe_{stripe}").size = (0.95 * R, 0.18 * R,
                                                              half_width + 0.0005)


def _motors(robot, kind: str, motor) -> None:
    for wheel in WHEELS[kind]:
        joint = robot.find("joint", wheel)
        joint.armature = motor.armature
        joint.frictionloss = motor.friction
        act = robot.find("actuator", wheel.replace("wheel", "motor"))
        act.gainprm = (motor.stall_torque,)
        act.biasprm = (0.0, 0.0, -motor.stall_torque / motor.free_speed)
        if motor.torque_limit is None:
            act.forcelimited = "false"
        else:
            act.forcerange = (-motor.torque_limit, motor.torque_limit)


def _settled(model: mujoco.MjModel, names, qpos0: np.ndarray) -> np.ndarray:
    """``qpos0`` with each chassis' vertical slide at rest under gravity: the penetration
    that carries the robot's weight, found by letting only the vertical slides move (so no
    robot drops at t = 0)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    z = [model.joint(f"{n}/z").dofadr[0] for n in names]
    others = np.setdiff1d(np.arange(model.nv), z)
    for _ in range(400):
        mujoco.mj_step(model, data)
        data.qvel[others] = 0.0
        data.qpos[:] = np.where(_is_z(model, names), data.qpos, qpos0)
    return data.qpos.copy()


def _is_z(model: mujoco.MjModel, names) -> np.ndarray:
    mask = np.zeros(model.nq, bool)
    for n in names:
        mask[model.joint(f"{n}/z").qposadr[0]] = True
    return mask
