"""The runs a run folder takes besides the run itself: the attack-free reference of
REPORT.md's attack effect, the run with the other observer model (its FDI verdict), and
Fig. 8's variants differing only in T_phi."""

from __future__ import annotations

import dataclasses

import numpy as np

from fptfc_mj.scenario import Scenario
from fptfc_mj.scenario.derived import derived
from fptfc_mj.sim.core import Simulation

T_PHI_FACTORS = (0.5, 1.0, 1.5, 2.0)
"""Fig. 8's prescribed times, as multiples of the scenario's T_phi."""


def attack_free(sc: Scenario) -> Scenario:
    """The same scenario without its attacks (the reference of metrics.attack_effect)."""
    return dataclasses.replace(sc, attacks=())


def observer_flipped(sc: Scenario) -> Scenario:
    """The same scenario with ``observer.sees_attack`` the other way: REPORT.md's FDI
    verdict says how far the attack moves the followers under each observer model."""
    return dataclasses.replace(sc, observer=dataclasses.replace(
        sc.observer, sees_attack=not sc.observer.sees_attack))


def t_phi_scenarios(sc: Scenario, *, factors=T_PHI_FACTORS) -> list[tuple[float, Scenario]]:
    """Fig. 8's variants of ``sc``: (T_phi, the scenario with it), T_phi = T_phi(sc) x
    ``factors``, over the same horizon as ``sc`` (so that they can step in one batch with
    it)."""
    T0 = sc.performance.T_phi
    return [(T0 * f, sc if f == 1.0 else dataclasses.replace(
        sc, performance=dataclasses.replace(sc.performance, T_phi=T0 * f))) for f in factors]


def t_phi_window(sc: Scenario, *, factors=T_PHI_FACTORS) -> int:
    """Control steps Fig. 8 shows: min(horizon, largest T_phi + 3 s)."""
    dt = derived(sc).dt
    horizon = min(sc.horizon, max(sc.performance.T_phi * f for f in factors) + 3.0)
    return max(1, int(round(horizon / dt)))


def cut(arrays: dict, n: int) -> dict:
    """The first ``n`` samples of a run's arrays."""
    K = arrays["t"].size
    out = {k: (v[:n] if getattr(v, "ndim", 0) and v.shape[0] == K else v)
           for k, v in arrays.items()}
    out["steps"] = np.array(min(n, int(arrays["steps"])))
    return out


def t_phi_variants(sc: Scenario, arrays: dict | None = None, *, factors=T_PHI_FACTORS,
                   plant: str = "mujoco", runs: dict | None = None
                   ) -> list[tuple[float, dict, Scenario]]:
    """Fig. 8's runs of ``sc`` differing only in T_phi: (T_phi, arrays cut to
    :func:`t_phi_window`, scenario). ``arrays`` (a run of ``sc`` itself) stands in for the
    factor 1 run; ``runs`` maps T_phi to arrays already simulated (the runner's batch);
    the others are simulated here, together in one batch."""
    n = t_phi_window(sc, factors=factors)
    dt = derived(sc).dt
    have = dict(runs or {})
    if arrays is not None:
        have[sc.performance.T_phi] = arrays
    todo = [(T, v) for T, v in t_phi_scenarios(sc, factors=factors) if T not in have]
    if todo:
        short = [dataclasses.replace(v, horizon=n * dt) for _, v in todo]
        results = Simulation(short, plant=plant).run()
        results = results if isinstance(results, list) else [results]
        for (T, _), r in zip(todo, results):
            have[T] = r.arrays
    return [(T, cut(have[T], n), dataclasses.replace(v, horizon=n * dt))
            for T, v in t_phi_scenarios(sc, factors=factors)]


def companions(sc: Scenario, *, report: bool, figures: bool) -> list[tuple[str, Scenario]]:
    """The runs a run folder takes besides ``sc`` itself (:func:`fptfc_mj.studies.runner.
    simulate` steps them with it or after it): the attack-free reference of REPORT.md's
    attack effect and the run with the other observer model (:func:`observer_flipped`), and
    Fig. 8's T_phi variants."""
    out = []
    if report and sc.attacks:
        out.append(("attack_free", attack_free(sc)))
        out.append(("observer_flipped", observer_flipped(sc)))
    if figures:
        out += [(f"T_phi={T!r}", v) for T, v in t_phi_scenarios(sc) if v is not sc]
    return out
