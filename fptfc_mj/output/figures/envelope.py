"""Figures of the prescribed envelope: convergence under several T_phi (8) and the
normalised sliding error inside it (14)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from fptfc_mj.output.figures.common import Drawn, Run, colors, in_order, legend
from fptfc_mj.output.figures.registry import figure


@figure(8, paper="Fig. 8",
        caption="Estimated sliding variable inside rho(t) and the formation error for several "
                "T_phi")
def convergence_vs_T_phi(r: Run) -> Drawn:
    fig = Figure(figsize=(11, 7), layout="constrained")
    axs = fig.subplots(2, 1, sharex=True)
    runs = r.variants if r.variants else [(r.T_phi, r.a, r.sc)]
    col = in_order(len(runs))
    data: dict[str, list] = {k: [] for k in ("T_phi_s", "t_s", "max_abs_sigma_hat", "rho",
                                             "rms_pos_error_true", "rms_pos_error_estimated")}
    for c, (T, arrays, sc) in enumerate(runs):
        v = Run(arrays, sc)
        sig = np.abs(v.e["sigma_hat"]).max(axis=(1, 2))
        rows = v.rows
        for key, val in (("T_phi_s", np.full(rows.size, T)), ("t_s", v.t[rows]),
                         ("max_abs_sigma_hat", sig[rows]), ("rho", arrays["rho"][rows]),
                         ("rms_pos_error_true",
                          np.sqrt(np.mean(v.e["pos_err"] ** 2, axis=1))[rows]),
                         ("rms_pos_error_estimated",
                          np.sqrt(np.mean(v.e["pos_err_hat"] ** 2, axis=1))[rows])):
            data[key].append(val)
        axs[0].semilogy(v.t, sig, color=col[c], lw=1.0, label=f"T_phi = {T:g} s: max |sigma_hat|")
        axs[0].semilogy(v.t, arrays["rho"], color=col[c], lw=1.0, ls="--")
        axs[0].axvline(T, color=col[c], ls=":", lw=1.0)
        axs[1].plot(v.t, np.sqrt(np.mean(v.e["pos_err"] ** 2, axis=1)), color=col[c], lw=1.0,
                    label=f"T_phi = {T:g} s: true")
        axs[1].plot(v.t, np.sqrt(np.mean(v.e["pos_err_hat"] ** 2, axis=1)), color=col[c],
                    lw=1.0, ls="--")
        axs[1].axvline(T, color=col[c], ls=":", lw=1.0)
    axs[0].set_ylabel("max over followers |sigma_hat| (m/s)")
    axs[0].set_title("estimated sliding variable (solid) inside its envelope rho(t) (dashed)",
                     fontsize=9)
    axs[1].set_ylabel("RMS over followers ||b_m,0|| (m)")
    axs[1].set_title("position formation error: true (solid), estimated (dashed)", fontsize=9)
    axs[1].set_xlabel("t (s)")
    for ax in axs:
        ax.grid(alpha=0.3, which="both")
        legend(ax)
    note = ("" if r.variants else "  -- ONLY this run's T_phi: no variant runs were given")
    fig.suptitle(r.title(f"Fig. 8  Convergence under several prescribed times T_phi{note}"),
                 fontsize=10)
    return Drawn(fig, {k: np.concatenate(v) for k, v in data.items()})


@figure(14, paper="Fig. 14",
        caption="Estimated sliding variable, its normalised value sigma_bar in (-1, 1) and "
                "the true one (on the robots' physical motion)")
def normalized_sliding_error(r: Run) -> Drawn:
    fig = Figure(figsize=(11, 9), layout="constrained")
    axs = fig.subplots(3, 1, sharex=True)
    col = colors(len(r.fi))
    rho = r.a["rho"]
    sig_hat, sig = r.e["sigma_hat"], r.e["sigma"]
    for j, name in enumerate(r.fnames):
        for v, ls in ((0, "-"), (1, "--")):
            lab = name if v == 0 else None
            axs[0].plot(r.t, sig_hat[:, j, v], color=col[j], lw=0.7, ls=ls, label=lab)
            axs[1].plot(r.t, sig_hat[:, j, v] / rho, color=col[j], lw=0.7, ls=ls, label=lab)
            axs[2].plot(r.t, sig[:, j, v] / rho, color=col[j], lw=0.7, ls=ls, label=lab)
    axs[0].plot(r.t, rho, "k", lw=1.5, label="+-rho(t)")
    axs[0].plot(r.t, -rho, "k", lw=1.5)
    for ax in axs[1:]:
        ax.axhline(1.0, color="k", lw=1.5)
        ax.axhline(-1.0, color="k", lw=1.5)
    axs[2].set_yscale("symlog", linthresh=1.0)
    axs[0].set_ylabel("sigma_hat (m/s)")
    axs[1].set_ylabel("sigma_bar = sigma_hat / rho (-)")
    axs[2].set_ylabel("sigma / rho, physical motion (-)")
    axs[0].set_title("estimated sliding variable and the envelope +-rho(t) (x solid, y dashed)",
                     fontsize=9)
    axs[1].set_title(f"normalised, estimated: must stay in (-1, 1); clipped samples: "
                     f"{int(r.e['clipped'].sum())}", fontsize=9)
    exits = int((np.abs(sig) >= rho[:, None, None]).any(axis=-1).sum())
    axs[2].set_title(f"normalised, from the robots' physical motion (symlog axis); samples "
                     f"outside: {exits}",
                     fontsize=9)
    for ax in axs:
        r.mark(ax)
        ax.grid(alpha=0.3)
    axs[2].set_xlabel("t (s)")
    legend(axs[0])
    fig.suptitle(r.title("Fig. 14  Normalised sliding error sigma_bar(t) and its bounds"),
                 fontsize=10)
    cols = {"rho": rho}
    for j, name in enumerate(r.fnames):
        for v, axis in enumerate("xy"):
            cols[f"{name}_sigma_hat_{axis}"] = sig_hat[:, j, v]
            cols[f"{name}_sigma_bar_{axis}"] = sig_hat[:, j, v] / rho
            cols[f"{name}_sigma_true_over_rho_{axis}"] = sig[:, j, v] / rho
    return Drawn(fig, r.series(**cols))
