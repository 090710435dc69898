"""The project's own plants, registered by name: ``slide`` (the MuJoCo robots on two slide
joints, :mod:`fptfc_mj.sim.plant`), ``ode`` (the paper's ideal model in numpy,
:mod:`fptfc_mj.sim.ode_plant`), ``omni3`` and ``diffdrive`` (the wheeled robots,
:mod:`fptfc_mj.sim.wheeled`)."""

from __future__ import annotations

from fptfc_mj import registry
from fptfc_mj.sim import ode_plant, plant, realism

registry.register_plant("slide", plant.make)
registry.register_plant("ode", ode_plant.make)

import fptfc_mj.sim.wheeled  # noqa: E402,F401  (registers omni3 and diffdrive)

#: the names ``--plant`` takes besides a registered plant's: "mujoco" is the MuJoCo plant
#: of the scenario's ``robots.model``.
MUJOCO = "mujoco"

#: the wheeled robot models, each a plant that builds the scenario's ``robots.model`` (so
#: ``--plant`` names one only where it is that model)
WHEELED = ("omni3", "diffdrive")

#: the plants that build the slide robots' scene whatever ``robots.model`` says
SLIDE_SCENES = ("slide", "ode")


def camera_conflict(sc, plant: str) -> tuple[str, str] | None:
    """(key, message) where a video or frame of ``sc`` on ``plant`` cannot take the
    scenario's camera, else None: the slide and ODE plants draw the slide robots, which carry
    no chase camera (``video.camera: chase`` of a wheeled scenario)."""
    model = getattr(sc.robots, "model", "slide")
    if resolve(sc, plant) in SLIDE_SCENES and model in WHEELED and sc.video.camera == "chase":
        return "--plant", (f"{plant!r} draws the slide robots, which carry no chase camera "
                           "(video.camera: chase is the wheeled robots'); add --set "
                           "video.camera=follow, or give --plant mujoco for the scenario's "
                           "own robots")
    return None


def resolve(sc, plant: str) -> str:
    """The registered plant a run of ``sc`` on ``plant`` uses: ``mujoco`` names the
    scenario's robot model (``robots.model``, "slide" by default)."""
    if plant == MUJOCO:
        return getattr(sc.robots, "model", "slide")
    return plant


def make(sc, plant: str, variants, scene=None, *, threads: int = 1):
    """The plant a run of ``sc`` on ``plant`` steps, made by its registered factory and
    checked (:meth:`fptfc_mj.registry.Registry.make`)."""
    factory(sc, plant)                  # an unknown name: the error at its key
    key = "robots.model" if plant == MUJOCO else "--plant"
    return registry.plants.make(resolve(sc, plant), variants, scene, threads=threads, key=key)


def factory(sc, plant: str):
    """The registered factory of the plant a run of ``sc`` on ``plant`` uses;
    ScenarioError at ``--plant`` (or ``robots.model``) listing the plants if unknown, or at
    the realism key the ODE plant cannot realise."""
    from fptfc_mj.errors import ScenarioError

    name = resolve(sc, plant)
    model = getattr(sc.robots, "model", "slide")
    if plant in WHEELED and model != plant:   # the wheeled plant builds robots.model's robot
        raise ScenarioError("--plant", f"{plant!r} is a robot model and the scenario's is "
                            f"{model!r} (robots.model); set robots.model={plant}, or give "
                            f"--plant mujoco for the scenario's own robots")
    if name == "ode":                   # the realism keys only MuJoCo realises, before work
        realism.check_plant(sc, name)
    if name in registry.plants:
        return registry.plants.get(name)
    if plant == MUJOCO:
        raise ScenarioError("robots.model", f"unknown robot model {name!r}; registered plants "
                            f"are: {', '.join(registry.plants.names())}")
    raise ScenarioError("--plant", f"unknown plant {plant!r}; plants are: mujoco (the MuJoCo "
                        f"robots of robots.model), {', '.join(registry.plants.names())}")
