"""fptfc-mj: a MuJoCo testbed for finite-time prescribed-performance formation control.

Importing the package selects EGL for offscreen rendering before anything can import
mujoco or dm_control (MuJoCo reads ``MUJOCO_GL`` once, at import). A user who has set
``MUJOCO_GL`` to a backend keeps their choice (an empty value chooses none: EGL).

The public API (docs/api.md), loaded on first use so that ``import fptfc_mj`` stays cheap:

- :func:`load_scenario` — a scenario file or dict, with ``--set``-style overrides;
- :class:`Simulation` — the stepping core over B variants (``reset``, ``step``,
  ``prepare``/``commit``, ``state``, ``observation``, ``arrays``, ``run``);
- :func:`run_scenario` — a run folder exactly as ``fptfc-mj run`` writes it;
- :func:`register_controller`, :func:`register_attack`, :func:`register_plant` — plug-ins
  (also found through the entry-point groups ``fptfc_mj.controllers``, ``fptfc_mj.attacks``
  and ``fptfc_mj.plants``);
- the contracts :class:`Plant`, :class:`FollowerController`, and :class:`Reference`;
- :func:`kernel` and :class:`Kernel` — a plug-in's compiled stage kernel
  (:mod:`fptfc_mj.stage`: the step as a pipeline of stages).
"""

import os

if not os.environ.get("MUJOCO_GL", "").strip():   # unset or empty: no backend chosen
    os.environ["MUJOCO_GL"] = "egl"
# as MuJoCo reads MUJOCO_GL (case and spaces aside): its EGL backend refuses any other
# PYOPENGL_PLATFORM than "egl"
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"].lower().strip())

__version__ = "0.2.0"

_LAZY = {
    "Simulation": ("fptfc_mj.sim.core", "Simulation"),
    "RunResult": ("fptfc_mj.sim.core", "RunResult"),
    "Scenario": ("fptfc_mj.scenario.schema", "Scenario"),
    "Plant": ("fptfc_mj.sim.protocols", "Plant"),
    "FollowerController": ("fptfc_mj.sim.protocols", "FollowerController"),
    "Reference": ("fptfc_mj.controllers.base", "Reference"),
    "register_controller": ("fptfc_mj.registry", "register_controller"),
    "register_attack": ("fptfc_mj.registry", "register_attack"),
    "register_plant": ("fptfc_mj.registry", "register_plant"),
    "ScenarioError": ("fptfc_mj.errors", "ScenarioError"),
    "kernel": ("fptfc_mj.method._compile", "kernel"),
    "Kernel": ("fptfc_mj.stage", "Kernel"),
}

__all__ = ["FollowerController", "Kernel", "Plant", "Reference", "RunResult", "Scenario",
           "ScenarioError", "Simulation", "__version__", "kernel", "load_scenario",
           "register_attack", "register_controller", "register_plant", "run_scenario"]


def load_scenario(source, overrides=()):
    """A validated :class:`Scenario` from a YAML file's path or a dict of the same keys;
    ``overrides`` are ``--set`` items such as ``"horizon=1"``. Bad input raises
    :class:`ScenarioError` naming the key path."""
    from pathlib import Path

    from fptfc_mj.scenario import from_dict, load

    if isinstance(source, dict):
        return from_dict(source, overrides)
    if isinstance(source, (str, Path)):
        return load(source, overrides)
    raise TypeError(f"load_scenario takes a path or a dict, got {type(source).__name__}")


def run_scenario(scenario, out, *, video: bool = True, figures: bool = True,
                 report: bool = True, plant: str = "mujoco", progress: bool = False,
                 source: str | None = None, overrides=()):
    """Simulate ``scenario`` (a :class:`Scenario`, a path or a dict, with ``overrides``
    applied to any of them) and write the run folder ``out`` (a path) exactly as ``fptfc-mj
    run`` does (trajectory.npz, model.xml, metrics.json, manifest.json, the MP4, figures/,
    REPORT.md). Returns the runner's outcome (``folder``, ``complete``, ``error``,
    ``metrics``, ``video``). A wrong argument is a TypeError naming it, before anything
    runs."""
    from pathlib import Path

    from fptfc_mj.scenario import from_dict, to_dict
    from fptfc_mj.scenario.load import override_list
    from fptfc_mj.sim import arguments
    from fptfc_mj.studies import runner

    overrides = override_list(overrides)
    if not isinstance(out, (str, os.PathLike)):
        raise TypeError(f"out must be a path (a str or os.PathLike), got "
                        f"{type(out).__name__} {out!r}")
    for name, value in (("video", video), ("figures", figures), ("report", report),
                        ("progress", progress)):
        arguments.flag(value, name)
    if not hasattr(scenario, "horizon"):
        source = source or (str(scenario) if not isinstance(scenario, dict) else None)
        scenario = load_scenario(scenario, overrides)
    elif overrides:                     # recorded in the manifest: so applied here too
        scenario = from_dict(to_dict(scenario), overrides)
    return runner.run(scenario, Path(out), video=video, figures=figures, report=report,
                      progress=progress, source=source, overrides=list(overrides), plant=plant)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fptfc_mj' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
