"""validation.md and the validation plots, from the plain data of
:func:`fptfc_mj.studies.validation.validate` (no simulation here)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PLOTS = ("open_loop.png", "closed_loop_divergence.png", "ladder.png", "ladder_errors.png")

_COLUMNS = (("rms_pos_error_after_T_phi", "RMS pos err after T_phi (m)"),
            ("max_pos_error_after_T_phi", "max pos err after T_phi (m)"),
            ("rms_pos_error_hat_after_T_phi", "RMS est. pos err (m)"),
            ("envelope_violations_estimated", "est. envelope clips"),
            ("max_observer_pos_error", "max observer err (m)"),
            ("max_u_applied", "max abs u_applied (m/s^2)"),
            ("min_separation", "min separation (m)"))


def g(x, digits: int = 3) -> str:
    """A number for a table cell ('n/a' for None)."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}g}"


def signed(x) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, int) and not isinstance(x, bool):
        return f"{x:+d}"
    return f"{x:+.3g}"


def markdown(report: dict, *, notes: list[str] = (), formats: tuple[str, ...] = ("png",)
             ) -> str:
    """validation.md: the tables a person reads (the numbers of validation.json); its
    list of plots names them in ``formats``, those :func:`plots` writes."""
    ol, cl, lad = report["open_loop"], report["closed_loop"], report["ladder"]
    out = [f"# Physics-realism validation: `{report['scenario']}`", ""]
    model = report.get("robot_model", "slide")
    robot = (f"ideal servo gain kv = {g(report['servo_gain'])} N s/m" if model == "slide" else
             f"robot {model} (assets/{model}: its own drive, no servo gain kv)")
    out += [f"Physics step dt = {g(report['timestep'])} s, {robot}, horizon "
            f"{g(report['horizon'])} s.", ""]
    out += [f"- {n}" for n in notes]
    out += ["", "## Open-loop fidelity", "",
            f"Both plants against a tight `solve_ivp` (DOP853, rtol = atol = 1e-12) of (4.1) "
            f"for the followers and (4.2) for the leaders, from the scenario's initial state "
            f"(zero velocities), over {g(ol['horizon'])} s. The recorded input is the "
            "closed-loop `u_applied` of the ideal MuJoCo run, held over each original step "
            "(so the finer steps see the same piecewise-constant input). Errors: max over "
            "robots and axes at the horizon; order = log2(error(dt) / error(dt/2)).", ""]
    for name, case in ol["cases"].items():
        out += [f"### {name}", "",
                "| plant | dt (s) | position error (m) | order | velocity error (m/s) | order |",
                "|---|---|---|---|---|---|"]
        for kind in ("mujoco", "ode"):
            c = case[kind]
            for i, dt in enumerate(case["dt"]):
                op = "" if i == 0 else g(c["order_pos"][i - 1])
                ov = "" if i == 0 else g(c["order_vel"][i - 1])
                out.append(f"| {kind} | {g(dt)} | {g(c['pos'][i])} | {op} | {g(c['vel'][i])} "
                           f"| {ov} |")
        out.append("")
        if case.get("notes"):
            out += [f"- n/a: {n}" for n in case["notes"]] + [""]
    out += ["## Closed-loop pairing", "",
            "The ideal scenario on the MuJoCo plant and on the ODE plant (same controller, "
            "same step, same hold). Divergence d_m(t) = |s_m,0 (MuJoCo) - s_m,0 (ODE)|.", "",
            "| robot | RMS pos divergence (m) | max pos divergence (m) | "
            "RMS vel divergence (m/s) | max vel divergence (m/s) |", "|---|---|---|---|---|"]
    for name, d in cl["per_robot"].items():
        out.append(f"| {name} | {g(d['rms_pos_divergence'])} | {g(d['max_pos_divergence'])} "
                   f"| {g(d['rms_vel_divergence'])} | {g(d['max_vel_divergence'])} |")
    stopped = [k for k, done in cl["complete"].items() if not done]
    if stopped:     # a diverged run: its numbers cover only what it ran
        out += [""] + [f"- **Incomplete**: the {k} run {cl['error'][k]}." for k in stopped]
        out.append(f"- The divergences cover t = 0 to {g(cl['compared_seconds'])} s, the "
                   f"samples both runs logged, not the {g(report['horizon'])} s horizon; each "
                   "run's metrics below cover only what it ran.")
    out += ["", "Every overall metric of metrics.json that one run gives, side by side (not "
            "the attack companions' `attack_gain*` and `max_attack_deviation*`, which `run` "
            "takes from extra runs without the attack):", "",
            "| metric | MuJoCo | ODE | delta (MuJoCo - ODE) |", "|---|---|---|---|"]
    for key, v in cl["overall"].items():
        out.append(f"| {key} | {g(v['mujoco'])} | {g(v['ode'])} | {signed(v['delta'])} |")
    out += ["", "Per-follower metrics with deltas are in validation.json "
            "(`closed_loop.followers`).", ""]
    out += ["## Realism ladder", "",
            f"Each effect switched on alone on the ideal scenario (MuJoCo plant), then all "
            f"together; every row runs {g(lad['horizon'])} s. Change = row - ideal. "
            "The mismatch row carries the finite-bandwidth servo and the floor (mass and "
            "friction act on the robot only through them); compare it with the "
            "'drive matched' row as well.", "",
            "| effect | key | " + " | ".join(c for _, c in _COLUMNS) + " | complete |",
            "|---|---|" + "---|" * len(_COLUMNS) + "---|"]
    for row in lad["rows"]:
        cells = []
        for key, _ in _COLUMNS:
            v, d = row["values"][key], row["change"][key]
            cells.append(g(v) if row["effect"] == "none" else f"{g(v)} ({signed(d)})")
        out.append(f"| {row['label']} | `{row['effect']}` | " + " | ".join(cells)
                   + f" | {g(row['complete'])} |")
    out.append("")
    for row in lad["rows"]:
        if "change_vs_matched_drive" in row:
            d = row["change_vs_matched_drive"]["rms_pos_error_after_T_phi"]
            out.append(f"Mismatch against the matched drive: RMS position error after T_phi "
                       f"{signed(d)} m.")
        if row["error"]:
            out.append(f"- {row['label']}: {row['error']}")
    worst = (f"**{lad['worst']}**" if lad.get("worst") is not None
             else f"none judged ({lad.get('worst_reason')})")
    out += ["", f"Worst single effect on the RMS true position error after T_phi: {worst}"
            + (f"; rows without a number, not judged: {', '.join(lad['unjudged'])}"
               if lad.get("unjudged") else "") + ".", ""]
    out += ["Plots: " + ", ".join(f"`{Path(p).stem}.{fmt}`" for p in PLOTS for fmt in formats),
            ""]
    return "\n".join(out)


def plots(report: dict, series: dict, folder: Path, *, formats: tuple[str, ...] = ("png",),
          dpi: int | None = None) -> list[str]:
    """Write the plots of :data:`PLOTS` into ``folder`` in every format of ``formats``, each
    with its data as CSV; returns the files in the first format."""
    import textwrap

    from matplotlib.figure import Figure

    from fptfc_mj.output import figures

    folder = Path(folder)
    out = figures.Output(tuple(formats), dpi or figures.DPI,
                         f"validation of scenario {report['scenario']}")
    names = [Path(p).with_suffix("." + out.formats[0]).name for p in PLOTS]

    def legend(ax, **kw):
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                  frameon=False, fontsize=8, **kw)

    ol = report["open_loop"]
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(ol["cases"])))
    data: dict = {}
    for ax, (name, case) in zip(axes, ol["cases"].items()):
        dt = np.array(case["dt"])
        data[f"{name}_dt_s"] = dt
        for kind, mark in (("mujoco", "o-"), ("ode", "s--")):
            pos = np.array([np.nan if v is None else v for v in case[kind]["pos"]], float)
            vel = np.array([np.nan if v is None else v for v in case[kind]["vel"]], float)
            ax.loglog(dt, pos, mark, label=f"{kind} position (m)")
            ax.loglog(dt, vel, mark, alpha=0.5, label=f"{kind} velocity (m/s)")
            data[f"{name}_{kind}_pos_m"] = pos
            data[f"{name}_{kind}_vel_m_s"] = vel
        ref = case["mujoco"]["pos"][0]
        if ref is not None and ref > 0:
            ax.loglog(dt, ref * dt / dt[0], "k:", label="slope 1")
        if case.get("notes"):       # a diverged replay, or a case that was not run
            ax.text(0.02, 0.02, "n/a where not drawn: see validation.md", fontsize=7,
                    transform=ax.transAxes)
        ax.set(title=f"open loop, {name}", xlabel="dt (s)", ylabel="error at horizon")
        ax.grid(alpha=0.3, which="both")
    legend(axes[-1])
    title = "Open-loop fidelity: error against a tight solve_ivp at the horizon, per step"
    fig.suptitle(title, fontsize=10)
    figures.save(fig, folder / names[0], out, title=title, data=data)

    cl = series["closed_loop"]
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    ax = fig.subplots()
    col = figures.colors(len(cl["names"]))
    data = {"t_s": np.asarray(cl["t"])}
    for i, name in enumerate(cl["names"]):
        ax.semilogy(cl["t"], np.maximum(cl["divergence"][:, i], 1e-16), lw=0.8, color=col[i],
                    label=name)
        data[f"{name}_m"] = cl["divergence"][:, i]
    title = "Closed loop: |position (MuJoCo) - position (ODE)| per robot"
    ax.set(title=title, xlabel="t (s)", ylabel="divergence (m)")
    ax.grid(alpha=0.3, which="both")
    legend(ax)
    step = max(1, int(np.ceil(data["t_s"].size / figures.CSV_ROWS)))
    figures.save(fig, folder / names[1], out, title=title,
                 data={k: v[::step] for k, v in data.items()})

    rows = report["ladder"]["rows"]
    labels = [textwrap.fill(r["label"], 42) for r in rows]
    lines = sum(lab.count("\n") + 1 for lab in labels)
    fig = Figure(figsize=(10, 0.26 * lines + 0.08 * len(rows) + 1.1), layout="constrained")
    ax = fig.subplots()
    vals = np.array([r["values"]["rms_pos_error_after_T_phi"] or np.nan for r in rows], float)
    ax.barh(range(len(rows)), vals, color=["0.5"] + ["C0"] * (len(rows) - 2) + ["C3"])
    ax.set_yticks(range(len(rows)), labels, fontsize=8)
    ax.invert_yaxis()
    if np.nanmax(vals, initial=0.0) > 0:
        ax.set_xscale("log")
    ax.axvline(vals[0], color="k", lw=0.8, ls=":")
    for i, v in enumerate(vals):
        ax.text(v if np.isfinite(v) else 0.0, i, f" {v:.3g}" if np.isfinite(v) else
                " n/a (no samples after T_phi)", va="center", fontsize=7,
                transform=ax.transData if np.isfinite(v) else ax.get_yaxis_transform())
    ax.margins(x=0.15)
    title = ("Realism ladder: RMS true position error after T_phi (grey: ideal; dotted: its "
             "value; red: every effect)")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("m")
    ax.grid(alpha=0.3, axis="x", which="both")
    figures.save(fig, folder / names[2], out, title=title,
                 data={"rung": np.array([r["label"] for r in rows]),
                       "rms_pos_error_after_T_phi_m": vals})

    items = [(label, t, err) for label, (t, err) in series["ladder"].items() if len(t)]
    cols = 4
    nrows = max(1, int(np.ceil(len(items) / cols)))
    fig = Figure(figsize=(12, 2.1 * nrows + 0.8), layout="constrained")
    axs = np.atleast_1d(fig.subplots(nrows, cols, sharex=True, sharey=True,
                                     squeeze=False)).ravel()
    data = {}
    ideal = items[0] if items else None
    for ax, (label, t, err) in zip(axs, items):
        if ideal is not None and label != ideal[0]:
            ax.semilogy(ideal[1], np.maximum(ideal[2], 1e-6), lw=0.8, color="0.6",
                        label=ideal[0])
        ax.semilogy(t, np.maximum(err, 1e-6), lw=0.9, color="C3" if label == items[-1][0]
                    else "C0", label="this rung")
        ax.set_title(textwrap.fill(label, 38), fontsize=8)
        ax.grid(alpha=0.3, which="both")
        ax.tick_params(labelsize=7)
        step = max(1, int(np.ceil(len(t) / figures.CSV_ROWS)))
        data[f"{label} t_s"] = np.asarray(t)[::step]
        data[f"{label} error_m"] = np.asarray(err)[::step]
    for ax in axs[len(items):]:
        ax.set_visible(False)
    if items:
        axs[0].set_ylabel("m")
        axs[len(items) - 1].set_xlabel("t (s)")
    if len(items) > 1:
        h, lab = axs[1].get_legend_handles_labels()
        fig.legend(h, lab, loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    title = ("Realism ladder: worst follower's true position error over time, each rung "
             "over the ideal plant (grey)")
    fig.suptitle(title, fontsize=10)
    figures.save(fig, folder / names[3], out, title=title, data=data)
    return names
