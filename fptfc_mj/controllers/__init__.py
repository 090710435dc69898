"""Controllers: stateful objects over the pure mathematics of :mod:`fptfc_mj.method`.

Each follows the same interface (:class:`fptfc_mj.controllers.base.FollowerController`) and
sees only what a follower may see: its own sensed position, its in-neighbours' observer
states over the graph, and the leader's broadcast state. No controller imports MuJoCo.
"""

from __future__ import annotations

from fptfc_mj.controllers.base import FollowerController


def make(sc, followers: int) -> FollowerController:
    """The follower controller that ``controller.kind`` of scenario ``sc`` names."""
    kind = sc.controller.kind
    if kind == "fptfc":
        from fptfc_mj.controllers.fptfc import FptfcController, params_from_scenario

        return FptfcController(params_from_scenario(sc), followers)
    raise ValueError(f"unknown controller kind {kind!r}")
