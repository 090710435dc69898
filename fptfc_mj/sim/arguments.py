"""Checks of the public API's arguments (:class:`fptfc_mj.sim.core.Simulation`): each
takes the value and the argument's name and returns the value as the core uses it, or
raises TypeError / ValueError naming the argument and what it takes. Exact types and
shapes only: nothing is coerced, reshaped or broadcast."""

from __future__ import annotations

import numbers
import os
import weakref

import numpy as np

from fptfc_mj.scenario import Scenario
from fptfc_mj.scenario.schema import SEED_MAX

#: the most variants one Simulation steps (its log holds K x batch x R rows)
BATCH_MAX = 2**16
#: the most MuJoCo threads one Simulation asks for
THREADS_MAX = 1024


def integer(value, name: str, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int (an integral number, not a bool), within [low, high]."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    value = int(value)
    if low is not None and value < low or high is not None and value > high:
        bounds = (f"between {low} and {high}" if low is not None and high is not None
                  else f">= {low}" if low is not None else f"<= {high}")
        raise ValueError(f"{name} must be {bounds}, got {value}")
    return value


def flag(value, name: str) -> bool:
    """``value`` as a bool (True or False only)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__} {value!r}")
    return bool(value)


def plant(value) -> str:
    """A ``plant=``: a plant's name (which names exist: :func:`fptfc_mj.sim.plants.factory`)."""
    if not isinstance(value, str):
        raise TypeError(f"plant must be a plant's name, got {type(value).__name__}")
    return value


def callback(value, name: str):
    """``value`` if it is None or callable (a ``progress`` or ``stop_flag``)."""
    if value is not None and not callable(value):
        raise TypeError(f"{name} must be a function or None, got {type(value).__name__} "
                        f"{value!r}")
    return value


def seed(value) -> int | None:
    """A ``reset(seed=...)``: None, or an integer the scenario's ``seed`` key takes."""
    return None if value is None else integer(value, "seed", low=0, high=SEED_MAX)


def scenarios(value, batch) -> list[Scenario]:
    """The variants a Simulation steps: a Scenario (``batch`` copies of it) or a non-empty
    sequence of Scenarios (``batch`` 1 or their number)."""
    if isinstance(value, (str, bytes, os.PathLike, dict)):
        what = "a dict" if isinstance(value, dict) else f"the path {os.fsdecode(value)!r}"
        raise TypeError(f"scenarios: a Simulation takes a Scenario, got {what}; load it "
                        "first: fptfc_mj.load_scenario(...)")
    batch = integer(batch, "batch", low=1, high=BATCH_MAX)
    if isinstance(value, Scenario):
        return [value] * batch
    try:
        variants = list(value)
    except TypeError:
        raise TypeError("scenarios must be a Scenario or a sequence of Scenarios, got "
                        f"{type(value).__name__}") from None
    for i, v in enumerate(variants):
        if not isinstance(v, Scenario):
            raise TypeError(f"scenarios[{i}] must be a Scenario, got {type(v).__name__}; "
                            "load it first: fptfc_mj.load_scenario(...)")
    if batch != 1 and batch != len(variants):
        raise ValueError("batch is the number of copies of one scenario; pass either one "
                         "scenario and batch, or a list of variants")
    return variants


def array(value, name: str, shape: tuple[int, ...], axes: str) -> np.ndarray:
    """``value`` as a float array of exactly ``shape`` (``axes`` names them): real numbers
    only (booleans, complex numbers, strings and None are refused, not converted)."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a float array of shape {shape} ({axes}): {exc}") \
            from None
    if raw.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be a float array of shape {shape} ({axes}), got an "
                        f"array of {raw.dtype} ({type(value).__name__})")
    out = raw.astype(float, copy=False)
    if out.shape != shape:
        raise ValueError(f"{name} must have shape {shape} ({axes}), got {out.shape}")
    return out


def command(mu, shape: tuple[int, ...], variants, members):
    """A follower controller's ``command`` for the ``variants[members]``: an array of
    exactly ``shape`` (batch, followers, 2); a ValueError naming the controller otherwise."""
    got = getattr(mu, "shape", None)
    if got != shape or not isinstance(mu, np.ndarray):
        kind = variants[members[0]].controller.kind
        raise ValueError(f"controller.kind: the controller {kind!r} returned a command of "
                         f"{'shape ' + str(got) if got is not None else type(mu).__name__}"
                         f", expected an array of shape {shape} (batch, followers, 2)")
    if mu.dtype.kind not in "iuf":      # bool, complex, object, text: not a real force
        kind = variants[members[0]].controller.kind
        raise ValueError(f"controller.kind: the controller {kind!r} returned a command of "
                         f"dtype {mu.dtype}, expected real numbers")
    return mu


def telemetry(log: dict, key: str, variants, members) -> np.ndarray:
    """The log's array of a follower controller's ``telemetry`` key; a ValueError naming the
    controller and the key where the log has none."""
    found = log.get(key)
    if found is None:
        kind = variants[members[0]].controller.kind
        raise ValueError(f"controller.kind: the controller {kind!r} reported telemetry "
                         f"{key!r}, which the trajectory log has no array for (the keys a "
                         f"controller logs: FollowerController.telemetry)")
    return found


#: the key (:func:`built_for`) of the scenarios each scene a Simulation built was built for
_built: dict[int, tuple[weakref.ref, str]] = {}


def built_for(sc: Scenario) -> str:
    """What a scene depends on: the robots, the physics and the MJCF-side realism (not the
    horizon: a shorter run of the same robots reuses the scene)."""
    import json

    from fptfc_mj.scenario import to_dict
    from fptfc_mj.sim import realism

    return json.dumps([to_dict(sc.robots), to_dict(sc.physics),
                       repr(realism.scene_options(sc))], sort_keys=True)


def remember_scene(scene, key: str) -> None:
    """Note that ``scene`` was built for scenarios of ``key``."""
    at = id(scene)
    try:
        ref = weakref.ref(scene, lambda _: _built.pop(at, None))
    except TypeError:   # a plant's own scene type without weak references
        return
    _built[id(scene)] = (ref, key)


def scene(value, key: str, roles: np.ndarray) -> None:
    """A ``scene=`` passed in must be for these robots: built for the same robots,
    physics and MJCF-side realism (``key``, :func:`built_for`) where a Simulation built it,
    and with the robots' roles (R,) in any case."""
    if value is None:
        return
    if not all(hasattr(value, a) for a in ("model", "names", "roles", "xml")):
        raise TypeError(f"scene must be a scene (another Simulation's .scene), got "
                        f"{type(value).__name__}")
    kept = _built.get(id(value))
    if kept is not None and kept[0]() is value and kept[1] != key:
        raise ValueError("scene was built for another scenario (its robots, physics or "
                         "MJCF-side realism differ); pass scene= only from a Simulation of "
                         "the same robots")
    got = getattr(value, "roles", None)
    if got is None or not np.array_equal(got, roles):
        raise ValueError(f"scene holds other robots than the scenario's {roles.size} (its roles "
                         f"{None if got is None else np.asarray(got).tolist()}, the scenario's "
                         f"{roles.tolist()}); pass scene= only from a Simulation of the same "
                         "robots")
