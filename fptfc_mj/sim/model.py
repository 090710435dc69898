"""Compose the scene for N robots from one robot model and the arena with dm_control.mjcf.

A composed scene is kept in the user's cache (:func:`cached_scene`): the next build of the
same scene compiles the kept MJCF instead of importing dm_control and composing it again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import secrets
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import mujoco
import numpy as np

import fptfc_mj  # noqa: F401  (sets MUJOCO_GL before mujoco or dm_control load)
from fptfc_mj import mjsetup, paths
from fptfc_mj.trajectory import robot_name

ROLE_MATERIALS = {"leader": "role_leader", "follower": "role_follower",
                  "attacked": "role_attacked"}
"""The arena's materials that hold the role and attack colours (assets/arena/arena.xml)."""


def _arena_rgba() -> dict[str, tuple[float, ...]]:
    root = ElementTree.parse(paths.asset("arena", "arena.xml")).getroot()
    rgba = {m.get("name"): tuple(float(x) for x in m.get("rgba").split())
            for m in root.iter("material") if m.get("rgba")}
    return {role: rgba[name] for role, name in ROLE_MATERIALS.items()}


_RGBA = _arena_rgba()
ROLE_RGBA = {"leader": _RGBA["leader"], "follower": _RGBA["follower"]}
"""Body colour per role, read from the arena's materials."""
ATTACKED_RGBA = _RGBA["attacked"]
MAX_MATERIALS = 1000
"""MuJoCo's renderer holds at most this many materials (mjMAXMATERIAL); each robot brings
two, so larger swarms colour their geoms by rgba instead (same colours, no materials)."""


@dataclass(frozen=True)
class Scene:
    """A compiled scene and the names that index it.

    Attributes:
        xml: the MJCF exactly as compiled (write it as ``model.xml``).
        model: the compiled MjModel.
        names: (R,) robot names, e.g. ``leader_1``, ``follower_3``.
        roles: (R,) 0 leader, 1 follower.
    """

    xml: str
    model: mujoco.MjModel
    names: tuple[str, ...]
    roles: np.ndarray


@dataclass(frozen=True)
class Contact:
    """Parameters of one kind of contact: MuJoCo's solref pair (timeconst s, dampratio when
    positive; -stiffness, -damping per unit effective mass when negative) and the friction
    coefficients (sliding, torsional m)."""

    solref: tuple[float, float]
    sliding: float
    torsional: float = 0.0


#: contype / conaffinity bits: the floor plane is bit 0, robot chassis-chassis bit 1.
FLOOR_BIT, ROBOT_BIT = 1, 2
#: solimp of robot-robot contacts: a hard bumper (impedance 0.99-0.9999 over 1 mm), so
#: that a stiff velocity servo cannot push one robot through another.
ROBOT_SOLIMP = (0.99, 0.9999, 0.001, 0.5, 2.0)
#: half height of the chassis cylinder, m (it rests on the floor at this height).
CHASSIS_HALF_HEIGHT = 0.04


def build(
    initial_position: np.ndarray,
    leaders: set[int],
    *,
    timestep: float = 0.001,
    integrator: str = "implicitfast",
    servo_gain: float = 1.0e4,
    mass: float = 1.0,
    radius: float = 0.1,
    robot_contact: Contact | None = None,
    floor_contact: Contact | None = None,
    gravity: float = 9.81,
    accel_limit: float | None = None,
    speed_limit: float | None = None,
    force_limit: float | None = None,
    friction_compensation: bool = False,
) -> Scene:
    """Compose the arena with one ``omni_base`` per robot.

    Args:
        initial_position: (R, 2) initial (x, y) of each robot, m; stored as each robot's
            ``qpos0`` (the slide joints' reference is the world origin).
        leaders: 1-based numbers of the leader robots.
        timestep, integrator: MuJoCo options.
        servo_gain: kv of the velocity servo realising (4.1).
        mass, radius: of every robot's body (kg, m).
        robot_contact: chassis-chassis contacts (realism.collisions); None: robots pass
            through each other (the ideal plant).
        floor_contact: the chassis rests on the floor under ``gravity`` (m/s^2): each robot
            gets a vertical slide ``z`` and a yaw hinge ``yaw``; None: planar, no floor.
        accel_limit: ctrlrange +-limit of each ``cmd`` actuator, m/s^2 (mu + omega).
        speed_limit: actrange +-limit of each ``cmd`` actuator's activation, m/s (the
            velocity setpoint the acceleration command integrates into).
        force_limit: actuatorfrcrange +-limit of each x / y slide joint, N: the total force
            of the three actuators of an axis (one physical motor).
        friction_compensation: add a direct force actuator ``ff_<axis>`` per axis (ctrl in
            N) through which the drive feeds forward the Coulomb friction it assumes.

    With every realism argument at its default the MJCF is the ideal plant's. The scene
    comes from the user's cache when it was composed before (:func:`cached_scene`).
    """
    parameters = {
        "initial_position": np.asarray(initial_position, float).tolist(),
        "leaders": sorted(int(n) for n in leaders), "timestep": timestep,
        "integrator": integrator, "servo_gain": servo_gain, "mass": mass, "radius": radius,
        "robot_contact": None if robot_contact is None else dataclasses.asdict(robot_contact),
        "floor_contact": None if floor_contact is None else dataclasses.asdict(floor_contact),
        "gravity": gravity, "accel_limit": accel_limit, "speed_limit": speed_limit,
        "force_limit": force_limit, "friction_compensation": friction_compensation}
    return cached_scene("omni_base", parameters, ("arena", "omni_base"), lambda: _compose(
        initial_position, leaders, timestep=timestep, integrator=integrator,
        servo_gain=servo_gain, mass=mass, radius=radius, robot_contact=robot_contact,
        floor_contact=floor_contact, gravity=gravity, accel_limit=accel_limit,
        speed_limit=speed_limit, force_limit=force_limit,
        friction_compensation=friction_compensation))


def _compose(initial_position, leaders, *, timestep, integrator, servo_gain, mass, radius,
             robot_contact, floor_contact, gravity, accel_limit, speed_limit, force_limit,
             friction_compensation) -> Scene:
    """:func:`build` itself: dm_control.mjcf composes the arena and the robots."""
    from dm_control import mjcf

    mjsetup.install()  # importing dm_control routes MuJoCo's warnings to absl: take them back
    arena = mjcf.from_path(str(paths.asset("arena", "arena.xml")))
    arena.option.timestep = timestep
    arena.option.integrator = integrator
    if floor_contact is not None:
        arena.option.gravity = (0.0, 0.0, -gravity)
        floor = arena.find("geom", "floor")
        # priority: a chassis-floor contact takes the floor's parameters, not MuJoCo's
        # mix (max of frictions) with the chassis' robot-robot ones.
        floor.priority = 1
        floor.friction = (floor_contact.sliding, floor_contact.torsional, 0.0)
        floor.solref = floor_contact.solref
        floor.condim = 4
    arena_materials = len(arena.find_all("material"))
    names, roles = [], []
    for i, _ in enumerate(initial_position):
        number = i + 1
        is_leader = number in leaders
        robot = mjcf.from_path(str(paths.asset("omni_base", "omni_base.xml")))
        robot.model = robot_name(number, is_leader)
        role = "leader" if is_leader else "follower"
        robot.find("material", "body").rgba = ROLE_RGBA[role]
        if 2 * len(initial_position) + arena_materials > MAX_MATERIALS:
            for geom in robot.find_all("geom"):
                material = geom.material
                geom.material, geom.rgba = None, material.rgba
            for material in robot.find_all("material"):
                material.remove()
        chassis = robot.find("geom", "chassis")
        chassis.mass = mass
        chassis.size = (radius, 0.04)
        robot.find("geom", "marker").size = (0.5 * radius, 0.002)
        for act in robot.actuator.general:
            act.gainprm = (servo_gain,)
            if act.dclass.dclass == "servo":
                act.biasprm = (0.0, 0.0, -servo_gain)
        _add_realism(robot, chassis, robot_contact=robot_contact, floor_contact=floor_contact,
                     accel_limit=accel_limit, speed_limit=speed_limit,
                     force_limit=force_limit, friction_compensation=friction_compensation)
        mount = arena.worldbody.add("site", name=f"{robot.model}_mount", pos=(0, 0, 0),
                                    size=(0.001,))
        mount.attach(robot)
        names.append(robot.model)
        roles.append(0 if is_leader else 1)
    # The initial positions go in a keyframe (the slide joints' reference is the origin), so
    # that model.xml reloads to the same initial state. When each robot has only its x and y
    # slide joints, robot i owns qpos 2i, 2i + 1 and the scene is serialised once (checked
    # after compiling); otherwise the keyframe is read off a first compile.
    joints = [j.name for j in arena.find_all("joint")]
    simple = joints == ["x", "y"] * len(names)
    if simple:
        qpos0 = np.asarray(initial_position, float).reshape(-1)
    else:
        model = mujoco.MjModel.from_xml_string(arena.to_xml_string(precision=17),
                                               arena.get_assets())
        qpos0 = model.qpos0.copy()
        for name, (x, y) in zip(names, np.asarray(initial_position, float)):
            qpos0[model.joint(f"{name}/x").qposadr[0]] = x
            qpos0[model.joint(f"{name}/y").qposadr[0]] = y
    arena.keyframe.add("key", name="initial", qpos=qpos0)
    xml = arena.to_xml_string(precision=17)
    model = mujoco.MjModel.from_xml_string(xml, arena.get_assets())
    for name, (x, y) in zip(names, np.asarray(initial_position, float)):
        adr = (model.joint(f"{name}/x").qposadr[0], model.joint(f"{name}/y").qposadr[0])
        if tuple(model.key_qpos[0, list(adr)]) != (x, y):
            raise RuntimeError(f"initial keyframe misses {name}: qpos {adr}")
    return Scene(xml=xml, model=model, names=tuple(names), roles=np.array(roles, dtype=np.int8))


def _add_realism(robot, chassis, *, robot_contact, floor_contact, accel_limit, speed_limit,
                 force_limit, friction_compensation) -> None:
    """The MJCF side of the realism effects on one robot (see :func:`build`)."""
    base = robot.find("body", "base")
    if floor_contact is not None:
        chassis.contype = FLOOR_BIT
        chassis.conaffinity = FLOOR_BIT
        chassis.condim = 4
    if robot_contact is not None:
        # Robot-robot contacts go through a massless sphere of the chassis radius: in the
        # plane it touches another robot exactly when the two discs do, and its contact
        # normal is always horizontal (two flat cylinders pushed deeper than their height
        # get a vertical normal from the convex collider and pass through each other).
        base.add("geom", name="bumper", type="sphere", size=(chassis.size[0],), mass=0.0,
                 contype=ROBOT_BIT, conaffinity=ROBOT_BIT, condim=3, group=3,
                 rgba=(0, 0, 0, 0), solref=robot_contact.solref,
                 solimp=ROBOT_SOLIMP,
                 friction=(robot_contact.sliding, robot_contact.torsional, 0.0))
    if floor_contact is not None:
        base.pos = (0.0, 0.0, CHASSIS_HALF_HEIGHT)
        base.add("joint", name="z", type="slide", axis=(0, 0, 1))
        base.add("joint", name="yaw", type="hinge", axis=(0, 0, 1))
    for axis in "xy":
        if force_limit is not None:
            joint = robot.find("joint", axis)
            joint.actuatorfrclimited = "true"
            joint.actuatorfrcrange = (-force_limit, force_limit)
        if accel_limit is not None:
            cmd = robot.find("actuator", f"cmd_{axis}")
            cmd.ctrllimited = "true"
            cmd.ctrlrange = (-accel_limit, accel_limit)
        if speed_limit is not None:
            cmd = robot.find("actuator", f"cmd_{axis}")
            cmd.actlimited = "true"
            cmd.actrange = (-speed_limit, speed_limit)
        if friction_compensation:
            robot.actuator.add("general", name=f"ff_{axis}", joint=axis, dyntype="none",
                               gaintype="fixed", gainprm=(1.0,), biastype="none",
                               ctrllimited="false")


SCENE_CACHE_ENV = "FPTFC_MJ_SCENE_CACHE"
"""Environment variable: "0" composes every scene anew (no cache read or written)."""


def scene_cache_dir() -> Path:
    """Where composed scenes are kept: ``<user cache>/fptfc-mj/scenes`` (``$XDG_CACHE_HOME``
    or ``~/.cache``), never in the repository or a run folder."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fptfc-mj" / "scenes"


def cached_scene(robot: str, parameters: dict, assets: Sequence[str],
                 compose: Callable[[], Scene]) -> Scene:
    """The scene ``compose()`` builds, kept in :func:`scene_cache_dir` as its MJCF, names and
    roles, and compiled from there the next time.

    The key covers everything the composition depends on: ``robot`` and ``parameters``
    (JSON: the scenario's robot, physics and realism values the composer reads), the bytes
    of the MJCF files in the asset folders ``assets``, the sources of the composing modules
    (this one and ``sim/wheeled/``) and the versions of fptfc-mj, mujoco and dm_control. A
    kept scene that cannot be read or compiled is composed again and replaced; a cache that
    cannot be written is skipped. Same key, same MJCF string: the outputs stay bit-identical.
    """
    if os.environ.get(SCENE_CACHE_ENV, "1") == "0":
        return compose()
    path = scene_cache_dir() / f"{robot}-{_scene_key(robot, parameters, assets)}.json"
    try:
        kept = json.loads(path.read_text(encoding="utf-8"))
        return Scene(xml=kept["xml"], model=mujoco.MjModel.from_xml_string(kept["xml"]),
                     names=tuple(kept["names"]), roles=np.array(kept["roles"], np.int8))
    except (OSError, ValueError, KeyError, TypeError):
        pass    # not kept yet, or damaged: compose it (again)
    scene = compose()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(3)}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps({"xml": scene.xml, "names": list(scene.names),
                                   "roles": [int(r) for r in scene.roles]}), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:     # an unwritable cache: the scene is composed each time
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
    return scene


def _scene_key(robot: str, parameters: dict, assets: Sequence[str]) -> str:
    from importlib import metadata

    h = hashlib.sha256(json.dumps([robot, parameters], sort_keys=True).encode())
    for name in ("fptfc-mj", "mujoco", "dm-control"):
        try:
            h.update(f"{name}={metadata.version(name)};".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{name}=none;".encode())
    here = Path(__file__).resolve().parent
    sources = [Path(__file__).resolve(), *sorted((here / "wheeled").glob("*.py"))]
    for folder in assets:
        sources += sorted(paths.ASSETS.joinpath(folder).glob("*.xml"))
    for source in sources:
        h.update(source.name.encode())
        h.update(source.read_bytes())
    return h.hexdigest()[:24]


def build_scene(sc) -> Scene:
    """The slide robots' scene of scenario ``sc`` (with its realism section's MJCF-side
    effects, :func:`fptfc_mj.sim.realism.scene_options`)."""
    from fptfc_mj.sim import realism

    return build(np.array(sc.robots.initial_position, float), set(sc.robots.leaders),
                 timestep=sc.physics.timestep, integrator=sc.physics.integrator,
                 radius=sc.robots.radius, **realism.scene_options(sc))
