"""REPORT.md: one line per claim of the paper, with a verdict computed from metrics.json.

Verdicts: "holds" (true and estimated errors both satisfy the claim), "holds for the estimated
error only" (the observer-state error satisfies it, the robots' true error does not), "does
not hold", or "not measured" (the quantity is absent: no attack in the scenario, no network
in the controller, no drift r_m,n in the plant for a network to learn, no observer). A run
that stopped early (metrics.json ``complete`` false) holds no claim: one its samples pass is
"not measured" (the estimated-only pass: "does not hold", the true error failed).

Every claim names its scope (what it is judged on). *True* errors are the robots' physical
motion: their positions ``pos`` and the rate of those positions ``vel`` (the reading a
robot's user has, Remark 4.1); the reading on the plant's velocity state s1 is shown beside
(``_s1`` metrics, see fptfc_mj/output/metrics.py for why the two differ).

The criteria, stated in the report itself:
- PPC satisfied: no sample outside +-rho(t) (estimated: clipped samples of sigma_bar; true:
  samples with |sigma| >= rho).
- Convergence within T_phi: the sliding variable is inside +-theta_T from some time <= T_phi
  to the end.
- Small max formation error: max position formation error after T_phi below half the
  smallest distance between two desired positions (``formation_spacing`` / 2), the error at
  which a robot can be nearer another robot's slot than its own.
- FDI robustness: the attack moved no follower by more than that same half spacing
  (``max_attack_deviation``, from a run without the attack); the numbers say how far it
  moves them with the observer driven by mu + omega (the matched model) and by mu alone.
- NN approximation, per network n: RMS of zeta_m,n after T_phi below half the RMS of r_m,n
  itself (the network removes at least half of what it is meant to learn); not measured
  where the plant has no r_m,n.
- Observer convergence, position estimate: max |s_0 - s_hat_0| after T_phi below half the
  spacing; velocity estimate: max |s_1 - s_hat_1| after T_phi (E_m,1 of (4.9)) at most
  theta_T, the final bound of sigma = gamma e_0 + e_1, which a velocity error moves one for
  one (not measured for a controller without observer).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fptfc_mj.output import files

HOLDS, EST_ONLY, FAILS, UNMEASURED = ("holds", "holds for the estimated error only",
                                      "does not hold", "not measured")
NN_FRACTION = 0.5
NO_OBSERVER = ("ppc_oracle",)
"""Controllers handed the true state: their observer error is zero by construction."""
NO_DRIFT = 1e-12
"""An RMS drift r_m,n at most this (m/s, m/s^2) is none: nothing for a network to learn."""
SAME = 1e-12
"""Attack deviations this close (m) are the same: the observer model changes nothing."""

PPC_SCOPE = "sliding variable: estimated sigma_hat (4.19); true sigma on the physical motion"
TRUE_SCOPE = "on the physical motion (pos and its rate vel)"


@dataclass(frozen=True)
class Claim:
    claim: str
    verdict: str
    numbers: str
    scope: str = ""


def _g(x, unit: str = "") -> str:
    return "n/a" if x is None else f"{x:.3g}{unit}"


def _pair(true_ok: bool | None, est_ok: bool | None) -> str:
    if true_ok is None and est_ok is None:
        return UNMEASURED
    if true_ok and est_ok:
        return HOLDS
    if est_ok:
        return EST_ONLY
    return FAILS


def _when(x) -> str:
    """A convergence time, or 'never' (some follower does not stay inside to the end)."""
    return "never (a follower does not stay inside)" if x is None else f"{x:.3g} s"


def _below(x, bound) -> bool | None:
    return None if x is None else bool(x <= bound)


def _s1(o: dict, key: str, fmt=str) -> str:
    """'; on s1 VALUE' where metrics.json has the s1 reading of ``key``."""
    return f"; on s1 {fmt(o[key])}" if key in o else ""


def after_T_phi_missing(m: dict) -> str | None:
    """Why no sample comes after T_phi, as metrics.json's ``null_reasons`` says (the horizon
    ends at or before it), or None where there are such samples: the claims about "T_phi
    and after" are then not measured, not failed."""
    why = (m.get("null_reasons") or {}).get("overall.max_pos_error_after_T_phi", "")
    return why if why.startswith("after T_phi") else None


def fdi_source(o: dict) -> str:
    """Where the robustness to the actuator attack comes from, measured: how far the attack
    moves the followers with the observer driven by mu + omega and by mu alone ('' where the
    run with the other observer model is missing)."""
    matched = o.get("max_attack_deviation_matched_observer")
    unmatched = o.get("max_attack_deviation_unmatched_observer")
    if matched is None or unmatched is None:
        return ""
    if abs(matched - unmatched) <= SAME:
        return ("; observer.sees_attack changes nothing here (the same deviation either "
                "way: no observer driven by the input)")
    if unmatched > 0 and matched / unmatched >= 1:
        how = f"the innovation rejects it {matched / unmatched:.3g}x better"
    else:
        how = f"the matched model rejects it {unmatched / max(matched, 1e-300):.3g}x better"
    return (f"; where it comes from: with the observer driven by mu + omega (the matched "
            f"model of (4.7), observer.sees_attack: true) omega cancels in the estimation "
            f"error (4.9) and only the sliding-mode loop acts on it: {matched:.3g} m; driven "
            f"by mu alone (sees_attack: false) omega shows in the innovation E_0, which "
            f"-(gamma y1 + y2) E_0 of (4.29) feeds back: {unmatched:.3g} m; {how}")


STOPPED = ("; the run stopped early: a bound its samples met is not judged (it need not "
           "hold to the end), only one they broke")
"""Said of a verdict an incomplete run's samples would have passed."""
UNVERIFIED = {HOLDS: UNMEASURED, EST_ONLY: FAILS}
"""The verdict of an incomplete run where its samples pass a claim: a bound met until the
run stopped is not met over the horizon (not measured), one broken before it is broken
(the true error's part of "holds for the estimated error only": does not hold)."""


def claims(m: dict) -> list[Claim]:
    """The paper's claims judged on one run's metrics (metrics.json content). A run that
    stopped early (``complete`` false) passes none: see :data:`UNVERIFIED`."""
    out = _claims(m)
    if m.get("complete", True) is not False:
        return out
    return [Claim(c.claim, UNVERIFIED[c.verdict], c.numbers + STOPPED, c.scope)
            if c.verdict in UNVERIFIED else c for c in out]


def _claims(m: dict) -> list[Claim]:
    o = m["overall"]
    T_phi, theta_T = m["T_phi"], m["theta_T"]
    half = 0.5 * o["formation_spacing"]
    out = []
    v_est, v_true = o["envelope_violations_estimated"], o["envelope_exits_true"]
    out.append(Claim("PPC satisfied (sigma inside +-rho(t) at all times)",
                     _pair(v_true == 0, v_est == 0),
                     f"samples outside: estimated {v_est}, true {v_true}"
                     + _s1(o, "envelope_exits_true_s1"), PPC_SCOPE))
    c_est, c_true = o["convergence_time_estimated"], o["convergence_time_true"]
    short = after_T_phi_missing(m)
    out.append(Claim(f"Convergence within T_phi = {T_phi:g} s (|sigma| <= theta_T = "
                     f"{theta_T:g} from then on)",
                     UNMEASURED if short else
                     _pair(_below(c_true, T_phi) or False, _below(c_est, T_phi) or False),
                     short or f"time into the bound: estimated {_when(c_est)}, true "
                     f"{_when(c_true)}" + _s1(o, "convergence_time_true_s1", _when),
                     PPC_SCOPE))
    p_est, p_true = o["max_pos_error_hat_after_T_phi"], o["max_pos_error_after_T_phi"]
    out.append(Claim("Small max formation error after T_phi",
                     _pair(_below(p_true, half), _below(p_est, half)),
                     f"max ||b_m,0||: estimated {_g(p_est, ' m')}, true {_g(p_true, ' m')}; "
                     f"criterion <= half the slot spacing = {half:.3g} m",
                     "position b_m,0: estimated (s_hat_0) and true"))
    d_true, d_est = o.get("max_attack_deviation"), o.get("max_attack_deviation_hat")
    fdi_scope = "position b_m,0, against a run without the attack"
    if m.get("attack_window") is None or d_true is None:
        why = m.get("null_reasons") or {}
        late = why.get("overall.rms_pos_error_during_attack", "")
        stopped = m.get("complete") is False and m.get("attack_window") is not None
        out.append(Claim("FDI robustness", UNMEASURED,
                         late if late.startswith("during the attack") else
                         why.get("overall.max_attack_deviation")   # no omega: a sensor's
                         or ("no attack-free reference run: none is made for a run that "
                             "stopped" if stopped else
                             "no attack in the scenario, or no attack-free reference run"),
                         fdi_scope))
    else:
        out.append(Claim("FDI robustness (the attack moves no follower far from where it "
                         "would have been)", _pair(_below(d_true, half), _below(d_est, half)),
                         f"max deviation caused by the attack: estimated {_g(d_est, ' m')}, "
                         f"true {_g(d_true, ' m')}; attack-to-error gain: estimated "
                         f"{_g(o.get('attack_gain_hat'), ' s^2')}, true "
                         f"{_g(o.get('attack_gain'), ' s^2')}; criterion <= {half:.3g} m"
                         + fdi_source(o), fdi_scope))
    units = {1: "m/s", 2: "m/s^2"}
    for n in (1, 2):
        z, r = o.get(f"rms_nn_error_zeta{n}_after_T_phi"), o.get(f"rms_drift_r{n}_after_T_phi")
        name = f"NN approximation of r_m,{n}"
        scope = f"network {n}: r_hat_m,{n} against r_m,{n} on the paper's state (s_0, s_1)"
        if z is None:
            why = (m.get("null_reasons") or {}).get(f"overall.rms_nn_error_zeta{n}_after_T_phi")
            out.append(Claim(name, UNMEASURED, why or "this controller has no neural network",
                             scope))
        elif r is None or r <= NO_DRIFT:
            out.append(Claim(name, UNMEASURED, f"the plant has no r_m,{n} (RMS r_{n} "
                             f"{_g(r)} {units[n]}): nothing to approximate", scope))
        else:
            out.append(Claim(name, HOLDS if z <= NN_FRACTION * r else FAILS,
                             f"RMS zeta_{n} {_g(z)} {units[n]} vs RMS r_{n} {_g(r)} {units[n]}; "
                             f"criterion RMS zeta <= {NN_FRACTION:g} RMS r", scope))
    observed = m.get("controller") not in NO_OBSERVER
    e_max = o.get("max_observer_pos_error_after_T_phi")
    e_rms = o.get("rms_observer_pos_error_after_T_phi")
    ok = _below(e_max, half) if observed else None
    out.append(Claim("Observer convergence: position estimate (s_hat_0 -> s_0)",
                     UNMEASURED if ok is None else (HOLDS if ok else FAILS),
                     f"max after T_phi {_g(e_max, ' m')}, RMS {_g(e_rms, ' m')}; criterion "
                     f"max <= {half:.3g} m" if observed else "no observer: the controller "
                     "is handed the true state", "position estimate"))
    v_max = o.get("max_observer_vel_error_after_T_phi")
    v_rms = o.get("rms_observer_vel_error_after_T_phi")
    rate = o.get("rms_observer_rate_error_after_T_phi")
    ok = _below(v_max, theta_T) if observed else None
    out.append(Claim("Observer convergence: velocity estimate (s_hat_1 -> s_1)",
                     UNMEASURED if ok is None else (HOLDS if ok else FAILS),
                     f"max after T_phi {_g(v_max, ' m/s')}, RMS {_g(v_rms, ' m/s')}; "
                     f"against the physical velocity RMS {_g(rate, ' m/s')}; criterion max "
                     f"<= theta_T = {theta_T:g} m/s" if observed else "no observer: the "
                     "controller is handed the true state",
                     "velocity estimate: E_m,1 = s_1 - s_hat_1 of (4.9)"))
    return out


@dataclass(frozen=True)
class TrueVerdict:
    """One claim judged on the robots' physical motion alone, the s1 reading beside."""

    claim: str
    holds: bool | None
    numbers: str
    s1_numbers: str = ""


def true_error_verdicts(m: dict) -> list[TrueVerdict]:
    """The three claims a robot's user cares about, judged on the physical motion only
    (positions and their rate), with the followers that break them and the reading on the
    velocity state s1 beside (metrics.json content):

    - true sigma inside +-rho(t) at every sample (``envelope_exits_true`` == 0);
    - true sigma in its final bound +-theta_T by T_phi and from then on;
    - max true position formation error after T_phi <= half the slot spacing.

    A run that stopped early holds none of them (not measured where its samples would).
    """
    o, f = m["overall"], m.get("followers", {})
    T_phi, theta_T = m["T_phi"], m["theta_T"]
    half = 0.5 * o["formation_spacing"]
    steps = (m.get("timing") or {}).get("steps")

    def exits(key: str) -> str:
        n = o.get(key)
        if n is None:
            return ""
        worst = sorted(((v.get(key, 0), k) for k, v in f.items() if v.get(key)),
                       reverse=True)
        share = (f" ({100 * n / (steps * max(1, len(f))):.3g}% of follower-samples)"
                 if steps and f else "")
        by = ("; by follower: " + ", ".join(f"{k} {c}" for c, k in worst[:4])
              + (", ..." if len(worst) > 4 else "")) if worst else ""
        return f"{n} samples outside{share}{by}"

    short = after_T_phi_missing(m)

    def into(key: str) -> str:
        if key not in o:
            return ""
        if short:
            return short
        late = [k for k, v in f.items() if v.get(key) is None or v[key] > T_phi]
        return (f"time into the bound {_when(o[key])}"
                + (f"; not by T_phi: {', '.join(late)}" if late else ""))

    def sigma_after(key: str) -> str:
        worst = max(((v[key], k) for k, v in f.items() if v.get(key) is not None),
                    default=None)
        return f"; max |sigma| after T_phi {worst[0]:.3g} ({worst[1]})" if worst else ""

    n_exits = o["envelope_exits_true"]
    out = [TrueVerdict("true sigma inside +-rho(t) at every sample", n_exits == 0,
                       exits("envelope_exits_true"), exits("envelope_exits_true_s1"))]
    conv = o["convergence_time_true"]
    out.append(TrueVerdict(
        f"true sigma inside +-theta_T = {theta_T:g} by T_phi = {T_phi:g} s and after",
        None if short or (not f and conv is None) else bool(conv is not None
                                                             and conv <= T_phi),
        into("convergence_time_true") + sigma_after("max_abs_sigma_after_T_phi"),
        into("convergence_time_true_s1") + sigma_after("max_abs_sigma_s1_after_T_phi")))
    p = o["max_pos_error_after_T_phi"]
    worst_p = max(((v.get("max_pos_error_after_T_phi") or 0.0, k) for k, v in f.items()),
                  default=None)
    out.append(TrueVerdict(
        "max true formation error after T_phi <= half the slot spacing", _below(p, half),
        f"{_g(p, ' m')} (criterion {half:.3g} m)"
        + (f"; largest at {worst_p[1]}" if worst_p and p is not None else ""),
        "the same (positions)"))
    if m.get("complete", True) is False:      # what ran passed it: not judged, see claims()
        out = [TrueVerdict(v.claim, None, v.numbers + STOPPED, v.s1_numbers) if v.holds
               else v for v in out]
    return out


def readings_differ(o: dict) -> str:
    """The one sentence on why the physical and the s1 readings differ ('' where
    metrics.json does not say)."""
    gap = o.get("max_vel_s1_gap")
    if gap is None:
        return ""
    if gap <= SAME:
        return ("Here the robots' measured velocity and the velocity state s1 agree (a "
                "wheeled robot has no separate state), so the two readings coincide.")
    return (f"The readings differ because the paper's plant (4.1) moves the body at s1 + r1, "
            f"not at s1 (here |vel - s1| reaches {gap:.3g} m/s): a perfect formation has "
            "b_m,1 = -r_m,1 on s1, so sigma = 0 on s1 would hold a robot about F r1 / gamma "
            "off its slot, and s1 cannot be measured on a real robot; the verdicts use the "
            "physical motion.")


def cell(text: str) -> str:
    """Markdown table cell: norm bars escaped."""
    return text.replace("|", "\\|")


def render(m: dict, *, title: str, figures: bool = True) -> str:
    """REPORT.md text for one run; ``figures``: its folder holds the run's figures."""
    lines = [f"# {title}", "",
             "Each claim of the paper judged on this run's trajectory (metrics.json). "
             "*Estimated* errors use the observer states; *true* errors the robots' physical "
             "motion: their positions and the rate of those positions (`pos`, `vel`).",
             "", "| claim | scope | verdict | numbers |", "|---|---|---|---|"]
    lines += [f"| {cell(c.claim)} | {cell(c.scope)} | **{c.verdict}** | {cell(c.numbers)} |"
              for c in claims(m)]
    truth = true_error_verdicts(m)
    held = sum(v.holds is True for v in truth)
    unmeasured = sum(v.holds is None for v in truth)
    lines += ["", "## On the robots' physical motion", "",
              f"The claims a robot's user relies on, judged {TRUE_SCOPE} alone: "
              f"{held} of {len(truth)} hold"
              + (f" ({unmeasured} not measured)" if unmeasured else "")
              + ". Beside them, the same claims on the plant's "
              "velocity state s1 (the paper's s_m,1 of (4.1)).", "",
              "| claim | physical motion | numbers | on s1 |", "|---|---|---|---|"]
    lines += [f"| {cell(v.claim)} | **{_word(v.holds)}** | {cell(v.numbers)} | "
              f"{cell(v.s1_numbers) or 'n/a'} |" for v in truth]
    why = readings_differ(m["overall"])
    if why:
        lines += ["", why]
    if not m.get("complete", True):
        lines += ["", f"The run is incomplete: {m.get('error')}."]
    c = m.get("contacts")
    if c and c.get("samples_with_contact"):
        every = (f"checked every {c['sample_step']:.3g} s" if c["sample_step"] > 0
                 else "checked at its one sample")
        lines += ["", f"Robots touch or overlap (centres at most 2 x {c['radius']:g} m apart) "
                  f"during {100 * c['fraction_of_time']:.1f} % of the run ({every}), at most "
                  f"{c['max_pairs']} pairs at once, "
                  f"{c['robots_ever_touching']} robots in all, first at "
                  f"t = {c['first_contact_time']:.2f} s "
                  + ("(realism.collisions is on: the robots' bumpers pushed each other)."
                     if c.get("collisions") else
                     "(with realism.collisions off robots pass through each other; the MP4 "
                     "outlines them).")]
    lines += ["", "Figures: `figures/INDEX.md` lists each figure with its caption and the "
              "paper figure it corresponds to." if figures else "Figures: this run drew "
              "none; `fptfc-mj figures` on this folder draws them into `figures/`, with "
              "`figures/INDEX.md` giving each one's caption and the paper figure it "
              "corresponds to."]
    lines += ["", "Criteria: see `fptfc_mj/output/report.py`; 'holds' needs both the true and "
              "the estimated error to satisfy the claim.", ""]
    return "\n".join(lines)


def _word(holds: bool | None) -> str:
    return UNMEASURED if holds is None else (HOLDS if holds else FAILS)


def write(path: Path, m: dict, *, title: str, figures: bool = True) -> None:
    """REPORT.md of metrics ``m``; ``figures``: the folder holds the run's figures."""
    files.write_text(Path(path), render(m, title=title, figures=figures))
