"""Time signals of a scenario, evaluated once over the whole time grid.

The leader reference and the formation offsets are safe expressions (:mod:`.expr`) of t
(and m, the 1-based robot number); they are evaluated as numpy arrays over every control
time before the loop starts, so the loop only indexes them.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.method import performance
from fptfc_mj.scenario import expr
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.schema import Scenario

CACHE_BYTES = 64 * 2**20
"""Tables up to this size are kept (read-only) for the next caller over the same times: a
run evaluates the formation and the reference over its whole grid in the scenario's
cross-check, the checks, the core and the metrics, and over shorter grids in the checks
between them."""
CACHE_TOTAL_BYTES = 2 * CACHE_BYTES
"""At most this much is kept in all; the least recently used tables go first."""
CACHE_ENTRIES = 16

_cache: dict = {}


def _cached(depends):
    """``fn(sc, t)`` remembered per ``depends(sc)`` (the part of the scenario it reads, so
    that a sweep's variants which differ elsewhere share one table) and times (their bytes)
    while the result is at most :data:`CACHE_BYTES`, returned read-only; the most recently
    used results, up to :data:`CACHE_ENTRIES` of them and :data:`CACHE_TOTAL_BYTES` in
    all."""
    return lambda fn: _cache_of(fn, depends)


def _cache_of(fn, depends):
    def cached(sc: Scenario, t: np.ndarray) -> np.ndarray:
        t = np.ascontiguousarray(t, dtype=float)
        key = (fn.__name__, depends(sc), t.shape, t.tobytes())
        hit = _cache.pop(key, None)
        if hit is not None:
            _cache[key] = hit                       # the most recent one now
            return hit
        out = fn(sc, t)
        if out.nbytes <= CACHE_BYTES:
            out.setflags(write=False)
            _cache[key] = out
            while (len(_cache) > CACHE_ENTRIES
                   or sum(v.nbytes for v in _cache.values()) > CACHE_TOTAL_BYTES):
                _cache.pop(next(iter(_cache)))      # the least recently used
        return out

    cached.__doc__, cached.__name__, cached.__wrapped__ = fn.__doc__, fn.__name__, fn
    return cached


@_cached(lambda sc: sc.leader)
def leader_reference(sc: Scenario, t: np.ndarray) -> np.ndarray:
    """(K, 3, 2): the leader's position, velocity and acceleration s_{0,0..2}(t) per axis."""
    t = np.asarray(t, dtype=float)
    out = np.empty((t.size, 3, 2))
    for d, key in enumerate(("position", "velocity", "acceleration")):
        for axis, source in enumerate(getattr(sc.leader, key)):
            e = expr.parse(source, ("t",), path=f"leader.{key}[{axis}]")
            out[:, d, axis] = np.broadcast_to(e(t=t), t.shape)
    return out


@_cached(lambda sc: (sc.formation, derived(sc).robots))
def formation_offsets(sc: Scenario, t: np.ndarray) -> np.ndarray:
    """(K, R, 3, 2): l_{m,0..2}(t) per robot and axis; zero for ``formation.zero_offset``."""
    t = np.asarray(t, dtype=float)
    count = derived(sc).robots
    m = np.arange(1, count + 1, dtype=float)
    out = np.empty((t.size, count, 3, 2))
    for d, key in enumerate(("offset", "velocity", "acceleration")):
        for axis, source in enumerate(getattr(sc.formation, key)):
            e = expr.parse(source, ("t", "m"), path=f"formation.{key}[{axis}]")
            out[:, :, d, axis] = np.broadcast_to(e(t=t[:, None], m=m[None, :]), (t.size, count))
    for number in sc.formation.zero_offset:
        out[:, number - 1] = 0.0
    return out


def rho_table(sc: Scenario, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """rho(t), rho_dot(t) of the scenario's performance function over ``t`` (numpy quiet:
    a T_phi so short that rho_dot overflows gives an infinite rate, which the run's
    divergence check reports)."""
    p = sc.performance
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        if p.form == "exponential":
            return performance.exponential(t, theta0=p.theta0, theta_T=p.theta_T, T=p.T_phi,
                                           base=p.base)
        return performance.power(t, span=p.theta0, rho_inf=p.theta_T, T=p.T_phi, k=p.power)
