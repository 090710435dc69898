"""The one place the environments and the live viewer touch the stepping core.

:func:`simulation` builds :class:`fptfc_mj.sim.core.Simulation` over B variants of one
scenario (its two-phase step, ``prepare`` then ``commit(mu=, omega=)``, is what the
environments drive); :func:`diverged` says which variants have stopped.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.scenario.schema import Scenario


def simulation(variants: list[Scenario], *, plant: str = "mujoco", threads: int = 1):
    """The stepping core over ``variants`` (scenarios sharing robots, physics and horizon);
    ``threads``: MuJoCo threads stepping a batch."""
    from fptfc_mj.sim.core import Simulation

    return Simulation(list(variants), plant=plant, threads=threads)


def check(sc: Scenario, *, plant: str, threads: int) -> None:
    """What :func:`simulation` passes on for ``sc``, checked now, as the Simulation checks
    it (an environment builds its core at the first reset): ``plant`` a name that runs
    ``sc``, ``threads`` within the Simulation's bounds."""
    from fptfc_mj.sim import arguments, plants

    arguments.integer(threads, "threads", low=1, high=arguments.THREADS_MAX)
    plants.factory(sc, arguments.plant(plant))


def diverged(sim) -> np.ndarray:
    """(B,) bool: the variants that stopped before the horizon (diverged or interrupted)."""
    return ~np.asarray(sim.alive, bool)
