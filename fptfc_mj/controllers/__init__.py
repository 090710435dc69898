"""Controllers: stateful objects over the pure mathematics of :mod:`fptfc_mj.method`.

Each follows the same interface (:class:`fptfc_mj.controllers.base.FollowerController`) and
sees only what a follower may see: its own sensed position, its in-neighbours' observer
states over the graph, and the leader's broadcast state — except the ``ppc_oracle``
baseline, which says so with ``needs_true_state``. No controller imports MuJoCo.
"""

from __future__ import annotations

import typing

from fptfc_mj.controllers.base import FollowerController
from fptfc_mj.scenario.schema import Controller

KINDS: tuple[str, ...] = typing.get_args(typing.get_type_hints(Controller)["kind"])
"""Every ``controller.kind`` (the schema's Literal), in the order of Table 1."""


def make(sc, followers: int) -> FollowerController:
    """The follower controller that ``controller.kind`` of scenario ``sc`` names."""
    kind = sc.controller.kind
    if kind in ("fptfc", "fptfc_cancel"):
        from fptfc_mj.controllers.fptfc import FptfcController, params_from_scenario

        terms = "cancel" if kind == "fptfc_cancel" else "damping"
        return FptfcController(params_from_scenario(sc, nn_terms=terms), followers)
    from fptfc_mj.controllers import baselines

    if kind == "ftsmc":
        return baselines.FtsmcController(sc, followers)
    if kind == "linear":
        return baselines.LinearController(sc, followers)
    if kind == "ppc_oracle":
        return baselines.PpcController(sc, followers, None)
    if kind == "ppc_hgo":
        return baselines.PpcController(sc, followers, baselines.high_gain_observer(sc))
    if kind == "adrc":
        return baselines.AdrcController(sc, followers)
    raise ValueError(f"unknown controller kind {kind!r}; kinds are: {', '.join(KINDS)}")
