"""A user-written follower controller, registered by name and compared against the paper's.

Run: ``python examples/custom_controller.py [--horizon S]``. It registers ``pd_luenberger``
(a Luenberger observer on the sensed positions and a PD law on the slot), runs it and the
paper's ``fptfc`` on scenarios/paper.yaml through the public API, and prints both runs'
headline metrics. The controller is the whole plug-in: the step loop, attacks, plant, logs,
metrics and run folders come with it.

The controller is fast too: besides its numpy methods it offers compiled stage kernels
(:meth:`PDLuenberger.kernel`, the protocol of :mod:`fptfc_mj.stage`), so its runs step
compiled (``Simulation.stepping == "compiled"``), bit-identical to its numpy methods.
``pd_luenberger_numpy`` is the same controller without them: it steps staged.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import NamedTuple

import numpy as np

import fptfc_mj
from fptfc_mj.controllers.base import FollowerController

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper.yaml"


@fptfc_mj.register_controller("pd_luenberger")
class PDLuenberger(FollowerController):
    """mu = slot acceleration + kp (slot - x_hat) + kd (slot velocity - v_hat), with
    (x_hat, v_hat) from a Luenberger observer of the sensed position (poles -10, -10)."""

    kp, kd, l1, l2 = 9.0, 6.0, 20.0, 100.0

    def __init__(self, scenario, n_followers: int):
        self.n = n_followers

    def reset(self, batch: int) -> None:
        self.s0_hat = np.zeros((batch, self.n, 2))
        self.s1_hat = np.zeros((batch, self.n, 2))

    def observe(self, w: np.ndarray) -> None:
        self.innovation = w - self.s0_hat

    def broadcast(self):
        return self.s0_hat, self.s1_hat

    def command(self, ref, received=None) -> np.ndarray:
        slot = ref.leader[:, None] + ref.offset                      # (B, N, 3, 2)
        return (slot[..., 2, :] + self.kp * (slot[..., 0, :] - self.s0_hat)
                + self.kd * (slot[..., 1, :] - self.s1_hat))

    def advance(self, u: np.ndarray, dt: float) -> None:
        e = self.innovation
        self.s0_hat = self.s0_hat + dt * (self.s1_hat + self.l1 * e)
        self.s1_hat = self.s1_hat + dt * (u + self.l2 * e)

    def kernel(self, what: str, ctx):
        """The compiled stage kernels: ``what`` is "command" (observe and command),
        "advance" (the observer's Euler step, in place) or "broadcast" (its estimates
        sent); ``ctx`` (:class:`fptfc_mj.stage.Context`) holds the bus and the tables."""
        fn = {"command": pd_command, "advance": pd_advance, "broadcast": pd_broadcast}[what]
        B = self.s0_hat.shape[0]
        self.s0_hat = np.ascontiguousarray(self.s0_hat)   # the kernels write these in place
        self.s1_hat = np.ascontiguousarray(self.s1_hat)
        if getattr(self, "_innovation", None) is None or self._innovation.shape[0] != B:
            self._innovation = np.zeros_like(self.s0_hat)
        return fptfc_mj.Kernel(fn, PDView(self.s0_hat, self.s1_hat, self._innovation,
                                          self.kp, self.kd, self.l1, self.l2, ctx.tables,
                                          ctx.dt))


class PDView(NamedTuple):
    """What the kernels read and write, by name."""

    s0_hat: np.ndarray
    s1_hat: np.ndarray
    innovation: np.ndarray
    kp: float
    kd: float
    l1: float
    l2: float
    tables: tuple
    dt: float


@fptfc_mj.kernel
def pd_command(k, bus, view):
    """observe + command of step k: the same operations, in the same order, as
    :meth:`PDLuenberger.observe` and :meth:`PDLuenberger.command`."""
    T = view.tables
    fi = T.followers
    for b in range(view.s0_hat.shape[0]):
        off = T.offsets[T.offset_of[b], k]
        for m in range(fi.size):
            for a in range(2):
                view.innovation[b, m, a] = bus.w[b, fi[m], a] - view.s0_hat[b, m, a]
                p = T.leader[k, b, 0, a] + off[fi[m], 0, a]
                v = T.leader[k, b, 1, a] + off[fi[m], 1, a]
                acc = T.leader[k, b, 2, a] + off[fi[m], 2, a]
                bus.u_cmd[b, fi[m], a] = (acc + view.kp * (p - view.s0_hat[b, m, a])
                                          + view.kd * (v - view.s1_hat[b, m, a]))
    return 0


@fptfc_mj.kernel
def pd_advance(k, bus, view):
    """:meth:`PDLuenberger.advance` with what the observer integrates (``bus.u_obs``)."""
    for b in range(view.s0_hat.shape[0]):
        for m in range(view.s0_hat.shape[1]):
            for a in range(2):
                e = view.innovation[b, m, a]
                s0 = view.s0_hat[b, m, a] + view.dt * (view.s1_hat[b, m, a] + view.l1 * e)
                s1 = view.s1_hat[b, m, a] + view.dt * (bus.u_obs[b, m, a] + view.l2 * e)
                view.s0_hat[b, m, a] = s0
                view.s1_hat[b, m, a] = s1
    return 0


@fptfc_mj.kernel
def pd_broadcast(k, bus, view):
    """The estimates sent to the out-neighbours (:meth:`PDLuenberger.broadcast`)."""
    bus.recv0[...] = view.s0_hat
    bus.recv1[...] = view.s1_hat
    return 0


@fptfc_mj.register_controller("pd_luenberger_numpy")
class PDLuenbergerNumpy(PDLuenberger):
    """:class:`PDLuenberger` without its kernels: a plain Python plug-in, stepped staged."""

    kernel = None


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--horizon", type=float, default=6.0)
    args = p.parse_args(argv)
    from fptfc_mj.output import metrics

    rows = {}
    for kind in ("fptfc", "pd_luenberger"):
        sc = fptfc_mj.load_scenario(SCENARIO, [f"horizon={args.horizon}",
                                               f"controller.kind={kind}"])
        result = fptfc_mj.Simulation(sc).run()
        o = metrics.compute(result.arrays, sc, loop_seconds=result.loop_seconds,
                            complete=result.complete, error=result.error)["overall"]
        rows[kind] = o
        print(f"{kind:>14}: max true error after T_phi {o['max_pos_error_after_T_phi']:.3f} m, "
              f"RMS {o['rms_pos_error_after_T_phi']:.3f} m, peak |u| {o['peak_control']:.1f}")
    return rows


if __name__ == "__main__":
    main()
