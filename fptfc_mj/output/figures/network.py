"""Figures of the RBF networks: approximation errors (4) and weight norms (10, 13)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from fptfc_mj.output.figures.common import Drawn, Run, colors, legend, no_network, per_follower
from fptfc_mj.output.figures.registry import figure


@figure(4, paper="Fig. 4",
        caption="NN approximation errors zeta_m,1 and zeta_m,2 per axis")
def nn_approximation_error(r: Run) -> Drawn:
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    axs = fig.subplots(2, 2, sharex=True)
    col = colors(len(r.fi))
    z = r.e["zeta"]                                     # (K, N, axis, n)
    units = ("m/s", "m/s^2")
    for n in range(2):
        for v, axis in enumerate("xy"):
            ax = axs[n, v]
            if not r.has_nn:
                no_network(ax, r)
            else:
                for j, name in enumerate(r.fnames):
                    ax.plot(r.t, z[:, j, v, n], color=col[j], lw=0.8, label=name)
                rms_r = float(np.sqrt(np.mean(r.e["r"][:, :, v, n] ** 2)))
                rms_z = float(np.sqrt(np.mean(z[:, :, v, n] ** 2)))
                ax.set_title(f"zeta_m,{n + 1}, {axis} axis: RMS {rms_z:.3g} vs RMS of "
                             f"r_m,{n + 1} itself {rms_r:.3g}", fontsize=9)
            r.mark(ax)
            ax.set_ylabel(f"zeta_m,{n + 1} ({units[n]})")
            ax.grid(alpha=0.3)
    for ax in axs[1]:
        ax.set_xlabel("t (s)")
    if r.has_nn:
        legend(axs[0, 1])
    fig.suptitle(r.title("Fig. 4  NN approximation errors zeta_m,n = r_m,n(s) - r_hat_m,n"),
                 fontsize=10)
    cols = {f"{name}_zeta{n + 1}_{axis}": z[:, j, v, n] for j, name in enumerate(r.fnames)
            for n in range(2) for v, axis in enumerate("xy")}
    return Drawn(fig, r.series(**cols))


def beta_norms(r: Run) -> np.ndarray:
    """(K, N, n): |beta_hat_m,n| over both axes' networks."""
    b = r.a["beta_norm"][:, r.fi]                       # (K, N, axis, n)
    return np.sqrt((b**2).sum(axis=2))


@figure(10, paper="Fig. 10",
        caption="NN weight norms ||beta_hat_m,n|| of every follower")
def nn_weights(r: Run) -> Drawn:
    fig = Figure(figsize=(11, 6), layout="constrained")
    axs = fig.subplots(2, 1, sharex=True)
    col = colors(len(r.fi))
    beta = beta_norms(r) if r.has_nn else None
    for n in range(2):
        ax = axs[n]
        if beta is None:
            no_network(ax, r)
        else:
            for j, name in enumerate(r.fnames):
                ax.plot(r.t, beta[:, j, n], color=col[j], lw=0.8, label=name)
        r.mark(ax)
        ax.set_ylabel(f"||beta_hat_m,{n + 1}|| (-)")
        ax.grid(alpha=0.3)
    axs[1].set_xlabel("t (s)")
    if beta is not None:
        legend(axs[0])
    fig.suptitle(r.title("Fig. 10  NN weight norms ||beta_hat_m,n(t)|| (both axes' networks)"),
                 fontsize=10)
    cols = {} if beta is None else {f"{name}_beta{n + 1}": beta[:, j, n]
                                    for j, name in enumerate(r.fnames) for n in range(2)}
    return Drawn(fig, r.series(**cols))


@figure(13, paper="Fig. 13", differs="a surface there",
        caption="NN weight norm ||beta_hat_m|| per follower: mean and final value (bars) and "
                "its value at chosen instants (dots)")
def nn_weight_per_follower(r: Run) -> Drawn:
    if not r.has_nn:
        fig = Figure(figsize=(8, 4), layout="constrained")
        no_network(fig.subplots(), r)
        fig.suptitle(r.title("Fig. 13  NN weight norm per follower"), fontsize=10)
        return Drawn(fig, {"follower": np.array(r.fnames)})
    beta = np.sqrt((beta_norms(r) ** 2).sum(axis=-1))
    return per_follower(r, beta, "||beta_hat_m|| (-)",
                        "Fig. 13  NN weight norm ||beta_hat_m|| per follower (per-neuron "
                        "weights are not logged)", stats=("mean", "final"))
