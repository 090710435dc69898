"""Figures of the FDI attacks: the injected signals (11), the error before, during and
after them (12) and the attack kinds' waveforms (16)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from fptfc_mj.output.figures.common import Drawn, Run, colors, legend
from fptfc_mj.output.figures.registry import figure
from fptfc_mj.output.figures.saving import CSV_ROWS
from fptfc_mj.scenario import waveforms as attack_lib


@figure(11, paper="Fig. 11",
        caption="Injected FDI signals omega_m on the attacked followers")
def attack_signals(r: Run) -> Drawn:
    fig = Figure(figsize=(11, 6), layout="constrained")
    axs = fig.subplots(2, 1, sharex=True)
    omega = r.a["attack"]
    hit = [i for i in r.fi if np.abs(omega[:, i]).max() > 0]
    col = colors(len(r.names))
    for v, axis in enumerate("xy"):
        ax = axs[v]
        for n, i in enumerate(hit):                       # identical signals stay visible
            ax.plot(r.t, omega[:, i, v], color=col[i], lw=2.4 - 0.6 * (n % 3),
                    ls=("-", "--", ":")[n % 3], label=r.names[i])
        if not hit:
            ax.text(0.5, 0.5, "no attack in this scenario", ha="center", va="center",
                    transform=ax.transAxes)
        r.mark(ax, t_phi=False)
        ax.set_ylabel(f"omega_m, {axis} axis (m/s^2)")
        ax.grid(alpha=0.3)
        if hit:
            legend(ax)
    axs[1].set_xlabel("t (s)")
    fig.suptitle(r.title("Fig. 11  Injected FDI signals omega_m^a(t) on the attacked followers"),
                 fontsize=10)
    return Drawn(fig, r.series(**{f"{r.names[i]}_omega_{axis}": omega[:, i, v]
                                  for i in hit for v, axis in enumerate("xy")}))


@figure(12, paper="Fig. 12",
        caption="RMS formation error per follower before, during and after the attack")
def rms_before_after_attack(r: Run) -> Drawn:
    fig = Figure(figsize=(11, 5.5), layout="constrained")
    axs = fig.subplots(1, 2, sharey=False)
    after = r.t >= r.T_phi
    if r.window is not None:
        on, off = r.window
        phases = {"after T_phi, before attack": after & (r.t < on),
                  "during attack": (r.t >= on) & (r.t < off), "after attack": r.t >= off}
    else:
        phases = {"after T_phi": after}
    x = np.arange(len(r.fi))
    width = 0.8 / len(phases)
    hit = set(np.where(np.abs(r.a["attack"][:, r.fi]).max(axis=(0, 2)) > 0)[0])
    data = {"follower": np.array(r.fnames),
            "attacked": np.array([j in hit for j in range(len(r.fi))])}
    for ax, key, label in ((axs[0], "pos_err", "true"), (axs[1], "pos_err_hat", "estimated")):
        for p, (name, mask) in enumerate(phases.items()):
            vals = np.sqrt(np.mean(r.e[key][mask] ** 2, axis=0)) if mask.any() else \
                np.full(len(r.fi), np.nan)
            data[f"rms_{label}_{name.replace(' ', '_').replace(',', '')}_m"] = vals
            ax.bar(x + (p - (len(phases) - 1) / 2) * width, vals, width, label=name)
        ax.set_xticks(x, [n + (" *" if j in hit else "") for j, n in enumerate(r.fnames)],
                      rotation=45, fontsize=8)
        ax.set_ylabel("RMS ||b_m,0|| (m)")
        ax.set_title(f"{label} position error (* attacked)", fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    legend(axs[1])
    fig.suptitle(r.title("Fig. 12  RMS formation error per follower before, during and after "
                         "the attack"), fontsize=10)
    return Drawn(fig, data)


@figure(16, paper="Fig. 16",
        caption="Waveform of each deterministic attack kind and the signal this run injected")
def attack_kinds(r: Run) -> Drawn:
    """The attack kinds the testbed has, each drawn over the scenario's window and amplitude
    (the run itself used the kinds listed in the title)."""
    sc = r.sc
    t = r.t
    base = sc.attacks[0] if sc.attacks else None
    start, stop = (base.start, base.stop) if base else (0.25 * t[-1], 0.5 * t[-1])
    amp = base.amplitude if base else 0.5
    freq = base.frequency if base and base.kind == "sinusoid" else 2.0
    common = dict(robots=(1,), axes=("x",), start=start, stop=stop)
    kinds = {
        "sinusoid (stealthy)": attack_lib.Sinusoid(**common, amplitude=amp, frequency=freq,
                                                   phase=0.0),
        "bias (step-type, persistent)": attack_lib.Bias(**common, amplitude=amp),
        "ramp (slow drift)": attack_lib.Ramp(**common, amplitude=amp / max(1e-9, stop - start)),
    }
    data = {"t_s": t}
    fig = Figure(figsize=(11, 2.6 * (len(kinds) + 1)), layout="constrained")
    axs = fig.subplots(len(kinds) + 1, 1, sharex=True)
    for ax, (name, attack) in zip(axs, kinds.items()):
        wave = attack.signal(t, 1)[:, 0, 0]
        data[name.split(" ")[0]] = wave
        ax.plot(t, wave, lw=1.2)
        ax.set_ylabel("omega (m/s^2)")
        ax.set_title(f"{name}: a = {amp:g} m/s^2 on [{start:g}, {stop:g}) s", fontsize=9)
        ax.grid(alpha=0.3)
    total = r.a["attack"][:, r.fi]
    ax = axs[-1]
    ax.plot(t, np.abs(total).max(axis=(1, 2)), color="tab:red", lw=1.2)
    ax.set_ylabel("max |omega_m| (m/s^2)")
    ax.set_title("the signal this run injected (max over followers and axes)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.set_xlabel("t (s)")
    used = ", ".join(sorted({a.kind for a in sc.attacks})) or "none"
    data["this_run_max_abs_omega"] = np.abs(total).max(axis=(1, 2))
    fig.suptitle(r.title(f"Fig. 16  Deterministic attack waveforms (the random kinds noise, "
                         f"bernoulli, replay are not drawn); this run used: {used}"),
                 fontsize=10)
    step = max(1, int(np.ceil(t.size / CSV_ROWS)))
    return Drawn(fig, {k: v[::step] for k, v in data.items()})
