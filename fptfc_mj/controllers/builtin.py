"""The project's own follower controllers, registered under their ``controller.kind``
names (the order of Table 1)."""

from __future__ import annotations

from fptfc_mj import registry


def _fptfc(terms: str):
    def make(sc, followers: int):
        from fptfc_mj.controllers.fptfc import FptfcController, params_from_scenario

        return FptfcController(params_from_scenario(sc, nn_terms=terms), followers)

    return make


def _baseline(name: str, *extra):
    def make(sc, followers: int):
        from fptfc_mj.controllers import baselines

        args = [e(sc) if callable(e) else e for e in extra]
        return getattr(baselines, name)(sc, followers, *args)

    return make


def _hgo(sc):
    from fptfc_mj.controllers import baselines

    return baselines.high_gain_observer(sc)


def _variant(kind: str):
    def make(sc, followers: int):
        from fptfc_mj.controllers import variants

        return variants.make(kind, sc, followers)

    # what these controllers read beyond the core's grouping key: the scenario's seed (the
    # odometry stream) and the channel's latency; variants differing there get their own
    # controller (fptfc_mj.sim.core.controller_key)
    make.batch_key = lambda sc: [sc.seed, None if sc.realism.delay is None
                                 else sc.realism.delay.latency]
    return make


BUILTIN = {
    "fptfc": _fptfc("damping"),
    "fptfc_cancel": _fptfc("cancel"),
    "ftsmc": _baseline("FtsmcController"),
    "linear": _baseline("LinearController"),
    "ppc_oracle": _baseline("PpcController", None),
    "ppc_hgo": _baseline("PpcController", _hgo),
    "adrc": _baseline("AdrcController"),
    # departures from the paper for physical robots (controllers/variants.py)
    **{k: _variant(k) for k in ("fptfc_predict", "fptfc_odometry", "fptfc_odometry_predict",
                                "fptfc_saturation")},
}
for _name, _factory in BUILTIN.items():
    registry.register_controller(_name, _factory)
