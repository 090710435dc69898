"""Controllers: stateful objects over the pure mathematics of :mod:`fptfc_mj.method`.

Each follows the same interface (:class:`fptfc_mj.controllers.base.FollowerController`) and
sees only what a follower may see: its own sensed position, its in-neighbours' observer
states over the graph, and the leader's broadcast state. No controller imports MuJoCo.
"""
