"""The interface the step loop drives every follower controller through."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Reference:
    """What is broadcast at one control time.

    Attributes:
        leader: (batch, 3, 2) leader position, velocity, acceleration s_{0,0..2}.
        offset: (batch, N, 3, 2) formation offsets l_{m,0..2} of the followers.
        rho, rho_dot: performance function and its derivative at this time (batch, 1, 1).
    """

    leader: np.ndarray
    offset: np.ndarray
    rho: np.ndarray
    rho_dot: np.ndarray


class FollowerController:
    """Base class. The loop calls, each control step: :meth:`observe`, :meth:`command`,
    :meth:`advance` (after the attack and the plant step).

    Every controller exposes its state estimates as attributes ``s0_hat`` and ``s1_hat``
    ((batch, N, 2), m and m/s), which the loop logs as ``pos_hat`` / ``vel_hat``.

    Attributes:
        needs_true_state: False for every controller that sees positions only. A controller
            that sets it (the full-state "oracle" baseline) has :meth:`observe` called as
            ``observe(w, true_state=(s0, s1))`` with the true (batch, N, 2) state; the loop's
            default path does not hand the true state to anyone else.
    """

    needs_true_state: bool = False

    def reset(self, batch: int) -> None:
        raise NotImplementedError

    def observe(self, w: np.ndarray) -> None:
        """Take the followers' sensed positions ``w`` (batch, N, 2) at time t_k."""
        raise NotImplementedError

    def broadcast(self) -> tuple[np.ndarray, np.ndarray]:
        """The states this controller sends its out-neighbours, each (batch, N, 2)."""
        raise NotImplementedError

    def command(self, ref: Reference, received=None) -> np.ndarray:
        """The control input mu (batch, N, 2) at t_k.

        ``received`` is None when the network delivers the neighbours' broadcasts unchanged,
        else the pair of (batch, N, 2) arrays the network delivered (see ``broadcast``).
        """
        raise NotImplementedError

    def telemetry(self) -> dict[str, np.ndarray]:
        """Values of this step to log, keyed by trajectory array name (see output.log):
        any of ``sigma_hat``, ``sigma_bar``, ``clipped`` (batch, N, 2) and ``r_hat``,
        ``beta_norm`` (batch, N, 2, 2). Arrays a controller does not have stay NaN."""
        return {}

    def advance(self, u_observer: np.ndarray, dt: float) -> None:
        """Integrate internal states over [t_k, t_k + dt) driven by ``u_observer``."""
        raise NotImplementedError
