"""Compose the scene for N robots from one robot model and the arena with dm_control.mjcf."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mjcf

import fptfc_mj  # noqa: F401  (sets MUJOCO_GL before mujoco or dm_control load)
from fptfc_mj import paths

ROLE_RGBA = {
    "leader": (0.95, 0.68, 0.10, 1.0),
    "follower": (0.20, 0.45, 0.85, 1.0),
}
ATTACKED_RGBA = (0.90, 0.15, 0.15, 1.0)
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


def robot_name(number: int, is_leader: bool) -> str:
    """The name of robot ``number`` (1-based) in the scene."""
    return f"{'leader' if is_leader else 'follower'}_{number}"


def build(
    initial_position: np.ndarray,
    leaders: set[int],
    *,
    timestep: float = 0.001,
    integrator: str = "implicitfast",
    servo_gain: float = 1.0e4,
    mass: float = 1.0,
    radius: float = 0.1,
) -> Scene:
    """Compose the arena with one ``omni_base`` per robot.

    Args:
        initial_position: (R, 2) initial (x, y) of each robot, m; stored as each robot's
            ``qpos0`` (the slide joints' reference is the world origin).
        leaders: 1-based numbers of the leader robots.
        timestep, integrator: MuJoCo options.
        servo_gain: kv of the velocity servo realising (4.1).
        mass, radius: of every robot's body.
    """
    arena = mjcf.from_path(str(paths.asset("arena", "arena.xml")))
    arena.option.timestep = timestep
    arena.option.integrator = integrator
    names, roles = [], []
    for i, _ in enumerate(initial_position):
        number = i + 1
        is_leader = number in leaders
        robot = mjcf.from_path(str(paths.asset("omni_base", "omni_base.xml")))
        robot.model = robot_name(number, is_leader)
        role = "leader" if is_leader else "follower"
        robot.find("material", "body").rgba = ROLE_RGBA[role]
        if 2 * len(initial_position) + 1 > MAX_MATERIALS:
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
        mount = arena.worldbody.add("site", name=f"{robot.model}_mount", pos=(0, 0, 0),
                                    size=(0.001,))
        mount.attach(robot)
        names.append(robot.model)
        roles.append(0 if is_leader else 1)
    # The initial positions go in a keyframe (the slide joints' reference is the origin), so
    # that model.xml reloads to the same initial state. Each robot adds its x and y slide
    # joints in attachment order: robot i owns qpos 2i, 2i + 1 (checked after compiling).
    arena.keyframe.add("key", name="initial",
                       qpos=np.asarray(initial_position, float).reshape(-1))
    xml = arena.to_xml_string(precision=17)
    model = mujoco.MjModel.from_xml_string(xml, arena.get_assets())
    for i, name in enumerate(names):
        adr = (model.joint(f"{name}/x").qposadr[0], model.joint(f"{name}/y").qposadr[0])
        if adr != (2 * i, 2 * i + 1) or model.nq != 2 * len(names):
            raise RuntimeError(f"unexpected joint layout for {name}: qpos {adr}")
    return Scene(xml=xml, model=model, names=tuple(names), roles=np.array(roles, dtype=np.int8))
