"""Controllers: stateful objects over the pure mathematics of :mod:`fptfc_mj.method`.

Each follows the FollowerController protocol (:mod:`fptfc_mj.sim.protocols`; the base class
:class:`fptfc_mj.controllers.base.FollowerController`) and sees only what a follower may
see: its own sensed position, its in-neighbours' observer states over the graph, and the
leader's broadcast state — except the ``ppc_oracle`` baseline, which says so with
``needs_true_state``. No controller imports MuJoCo. Controllers are found by name in
:data:`fptfc_mj.registry.controllers` (the project's own in
:mod:`fptfc_mj.controllers.builtin`, users' by ``register_controller`` or entry points).
"""

from __future__ import annotations

from fptfc_mj import registry
from fptfc_mj.controllers.base import FollowerController

KINDS: tuple[str, ...] = ("fptfc", "fptfc_cancel", "ftsmc", "linear", "ppc_oracle",
                          "ppc_hgo", "adrc")
"""The project's own ``controller.kind`` names, in the order of Table 1."""


def make(sc, followers: int) -> FollowerController:
    """The follower controller that ``controller.kind`` of scenario ``sc`` names (any
    registered kind); ScenarioError at ``controller.kind`` listing them if unknown."""
    return registry.controllers.make(sc.controller.kind, sc, followers)
