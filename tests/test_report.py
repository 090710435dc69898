"""REPORT.md verdicts follow the stated criteria."""

from __future__ import annotations

import copy

from fptfc_mj.output import metrics, report
from tests.short_run import short_run

BASE = {
    "T_phi": 2.0, "theta_T": 1.0, "attack_window": [5.0, 10.0], "complete": True,
    "overall": {
        "formation_spacing": 0.4,
        "envelope_violations_estimated": 0, "envelope_exits_true": 0,
        "envelope_exits_true_s1": 0,
        "convergence_time_estimated": 1.0, "convergence_time_true": 1.5,
        "convergence_time_true_s1": 1.5,
        "max_pos_error_hat_after_T_phi": 0.05, "max_pos_error_after_T_phi": 0.1,
        "max_attack_deviation": 0.05, "max_attack_deviation_hat": 0.05,
        "attack_gain": 0.1, "attack_gain_hat": 0.1,
        "rms_nn_error_zeta1_after_T_phi": 0.1, "rms_drift_r1_after_T_phi": 1.0,
        "rms_nn_error_zeta2_after_T_phi": 0.1, "rms_drift_r2_after_T_phi": 1.0,
        "max_observer_pos_error_after_T_phi": 0.1, "rms_observer_pos_error_after_T_phi": 0.05,
        "max_observer_vel_error_after_T_phi": 0.5, "rms_observer_vel_error_after_T_phi": 0.1,
        "rms_observer_rate_error_after_T_phi": 0.1, "max_vel_s1_gap": 0.0,
    },
}
CLAIMS = 8
PPC, CONV, SMALL, FDI, NN1, NN2, OBS_POS, OBS_VEL = range(CLAIMS)


def _verdicts(m):
    return [c.verdict for c in report.claims(m)]


def test_all_claims_hold_on_good_numbers():
    assert _verdicts(BASE) == [report.HOLDS] * CLAIMS
    assert all(c.scope for c in report.claims(BASE))        # every verdict names its scope


def test_each_criterion_flips_its_verdict():
    cases = [
        (PPC, {"envelope_exits_true": 3}, report.EST_ONLY),
        (PPC, {"envelope_violations_estimated": 1, "envelope_exits_true": 1}, report.FAILS),
        (CONV, {"convergence_time_true": None}, report.EST_ONLY),
        (CONV, {"convergence_time_true": 2.5, "convergence_time_estimated": 2.1}, report.FAILS),
        (SMALL, {"max_pos_error_after_T_phi": 0.21}, report.EST_ONLY),     # half spacing 0.2
        (FDI, {"max_attack_deviation": 0.3, "max_attack_deviation_hat": 0.3}, report.FAILS),
        (FDI, {"max_attack_deviation": None}, report.UNMEASURED),
        (NN1, {"rms_nn_error_zeta1_after_T_phi": 0.6}, report.FAILS),
        (NN2, {"rms_nn_error_zeta2_after_T_phi": 0.6}, report.FAILS),
        (NN1, {"rms_drift_r1_after_T_phi": 0.0}, report.UNMEASURED),     # no r_m,1 to learn
        (NN2, {"rms_drift_r2_after_T_phi": 0.0}, report.UNMEASURED),
        (OBS_POS, {"max_observer_pos_error_after_T_phi": 0.25}, report.FAILS),
        (OBS_VEL, {"max_observer_vel_error_after_T_phi": 1.01}, report.FAILS),   # theta_T 1
    ]
    for index, change, verdict in cases:
        m = copy.deepcopy(BASE)
        m["overall"].update(change)
        got = _verdicts(m)
        assert got[index] == verdict, (change, got)
        assert got[:index] + got[index + 1:] == [report.HOLDS] * (CLAIMS - 1), change


def test_a_plant_without_drift_leaves_the_networks_not_measured():
    """r == 0 (RMS zeta ~ 1e-9 of an idle network against RMS r = 0): nothing to learn,
    "not measured", not "does not hold"."""
    m = copy.deepcopy(BASE)
    m["overall"].update(rms_drift_r1_after_T_phi=0.0, rms_drift_r2_after_T_phi=0.0,
                        rms_nn_error_zeta1_after_T_phi=1e-9,
                        rms_nn_error_zeta2_after_T_phi=1e-9)
    c = report.claims(m)
    assert [c[NN1].verdict, c[NN2].verdict] == [report.UNMEASURED] * 2
    assert "the plant has no r_m,1" in c[NN1].numbers


def test_the_oracle_has_no_observer_to_judge():
    m = copy.deepcopy(BASE)
    m["controller"] = "ppc_oracle"
    got = _verdicts(m)
    assert got[OBS_POS] == got[OBS_VEL] == report.UNMEASURED
    assert got[:OBS_POS] == [report.HOLDS] * OBS_POS


def test_the_velocity_estimate_is_judged_beside_the_position_estimate():
    """A position estimate inside its bound does not carry the velocity estimate: an
    s_hat_1 that is 1.24 m/s off s_1 (r_1 unlearnt) fails its own row."""
    m = copy.deepcopy(BASE)
    m["overall"].update(max_observer_vel_error_after_T_phi=1.66,
                        rms_observer_vel_error_after_T_phi=1.24,
                        rms_observer_rate_error_after_T_phi=0.028)
    c = report.claims(m)
    assert c[OBS_POS].verdict == report.HOLDS and c[OBS_VEL].verdict == report.FAILS
    assert "RMS 1.24 m/s; against the physical velocity RMS 0.028 m/s" in c[OBS_VEL].numbers


def test_fdi_verdict_says_where_the_robustness_comes_from():
    m = copy.deepcopy(BASE)
    m["overall"].update(max_attack_deviation_matched_observer=0.0365,
                        max_attack_deviation_unmatched_observer=0.000545)
    text = report.claims(m)[FDI].numbers
    assert "driven by mu + omega" in text and ": 0.0365 m" in text and ": 0.000545 m" in text
    assert "the innovation rejects it 67x better" in text                # 0.0365 / 0.000545
    m["overall"].update(max_attack_deviation_unmatched_observer=0.0365)
    assert "changes nothing here" in report.claims(m)[FDI].numbers
    del m["overall"]["max_attack_deviation_unmatched_observer"]
    assert "where it comes from" not in report.claims(m)[FDI].numbers


def test_report_of_a_run_quotes_its_metrics():
    sc, arrays = short_run()
    m = metrics.compute(arrays, sc)
    text = report.render(m, title="t")
    o = m["overall"]
    assert f"estimated {o['envelope_violations_estimated']}, true " \
           f"{o['envelope_exits_true']}; on s1 {o['envelope_exits_true_s1']}" in text
    assert "\\|sigma\\|" in text                               # table cells escaped
    # the slide robot: the readings differ, and the report says why in one sentence
    assert o["max_vel_s1_gap"] > 0.5
    assert "moves the body at s1 + r1" in text and "cannot be measured" in text


def test_true_error_verdicts_name_the_followers_that_break_them():
    m = copy.deepcopy(BASE)
    m["timing"] = {"steps": 100}
    m["followers"] = {
        "follower_3": {"envelope_exits_true": 30, "convergence_time_true": None,
                       "max_pos_error_after_T_phi": 0.15, "envelope_exits_true_s1": 60,
                       "convergence_time_true_s1": None},
        "follower_4": {"envelope_exits_true": 0, "convergence_time_true": 1.5,
                       "max_pos_error_after_T_phi": 0.1, "envelope_exits_true_s1": 0,
                       "convergence_time_true_s1": 1.5}}
    m["overall"].update(envelope_exits_true=30, convergence_time_true=None,
                        max_pos_error_after_T_phi=0.15, envelope_exits_true_s1=60,
                        convergence_time_true_s1=None)
    v = report.true_error_verdicts(m)
    assert [x.holds for x in v] == [False, False, True]
    assert "30 samples outside (15% of follower-samples); by follower: follower_3 30" \
        in v[0].numbers                                   # 30 / (100 steps * 2 followers)
    assert "60 samples outside (30% of follower-samples)" in v[0].s1_numbers
    assert "not by T_phi: follower_3" in v[1].numbers
    assert "0.15 m (criterion 0.2 m); largest at follower_3" in v[2].numbers
    text = report.render(m, title="t")
    assert "1 of 3 hold" in text and "| **does not hold** |" in text
    assert "the two readings coincide" in text            # max_vel_s1_gap 0: a wheeled robot
    good = copy.deepcopy(BASE)
    assert [x.holds for x in report.true_error_verdicts(good)] == [True, True, True]


def test_the_contact_sentence_says_whether_the_contacts_are_physical():
    m = copy.deepcopy(BASE)
    m["contacts"] = {"radius": 0.07, "samples_with_contact": 3, "fraction_of_time": 0.01,
                     "sample_step": 0.01, "max_pairs": 1, "robots_ever_touching": 2,
                     "first_contact_time": 1.09, "collisions": True}
    assert "bumpers pushed each other" in report.render(m, title="t")
    m["contacts"]["collisions"] = False
    assert "pass through each other" in report.render(m, title="t")


def test_a_horizon_that_ends_by_T_phi_leaves_the_after_T_phi_claims_not_measured():
    """A 0.5 s run of the paper (T_phi = 2 s): convergence 'from T_phi on' was 'does not
    hold', the networks 'this controller has no neural network' (fptfc has two), and the
    true-error table quoted a 'max |sigma| after T_phi 0' no sample gave."""
    why = "after T_phi: horizon 0.5 s ends at or before T_phi = 2 s"
    m = copy.deepcopy(BASE)
    after = [k for k in m["overall"] if k.endswith("_after_T_phi")]
    m["overall"].update({k: None for k in after}, convergence_time_true=None,
                        convergence_time_estimated=None, convergence_time_true_s1=None)
    m["null_reasons"] = {f"overall.{k}": why for k in after}
    m["followers"] = {"follower_3": {"convergence_time_true": None,
                                     "max_abs_sigma_after_T_phi": None,
                                     "max_pos_error_after_T_phi": None}}
    c = report.claims(m)
    for i in (CONV, NN1, NN2):
        assert (c[i].verdict, c[i].numbers) == (report.UNMEASURED, why), c[i]
    v = report.true_error_verdicts(m)
    assert v[1].holds is None and v[1].numbers == why
    text = report.render(m, title="t")
    assert "after T_phi 0" not in text
    # `run paper --horizon 1.5` said '0 of 3 hold' of two claims it did not measure
    assert "alone: 1 of 3 hold (2 not measured). Beside them" in text
    # without the reason (a controller with no networks) the networks' line is unchanged
    del m["null_reasons"]
    assert report.claims(m)[NN1].numbers == "this controller has no neural network"


def test_an_attack_after_the_horizon_is_said_to_start_after_the_run():
    """The paper's attack at [5, 10) s and a 0.1 s run: the verdict's reason was 'no attack
    in the scenario, or no attack-free reference run'."""
    why = "during the attack: horizon 0.1 s ends before the attack starts at 5 s"
    m = copy.deepcopy(BASE)
    m["overall"].update(max_attack_deviation=None, max_attack_deviation_hat=None)
    m["null_reasons"] = {"overall.rms_pos_error_during_attack": why}
    assert (report.claims(m)[FDI].verdict, report.claims(m)[FDI].numbers) == (
        report.UNMEASURED, why)
    m["attack_window"] = None
    del m["null_reasons"]
    assert report.claims(m)[FDI].numbers.startswith("no attack in the scenario")


def test_a_run_that_stopped_early_says_so_in_its_reasons_and_sentences():
    """A run that diverged at t = 0 of a 1 s horizon: the reasons said 'horizon 0 s ends at
    or before T_phi', the contact sentence 'checked every 0 s', and the readings' sentence
    spoke of a wheeled robot on the slide robot."""
    import numpy as np

    sc, _ = short_run()
    t = np.zeros(1)
    phases = {"after_T_phi": np.zeros(1, bool), "during_attack": np.zeros(1, bool)}
    for complete, ended in ((True, "horizon 0 s ends"),
                            (False, "the run stopped at t = 0 s,")):
        why = metrics.null_reasons({"rms_pos_error_after_T_phi": None}, {}, t, sc, phases,
                                   0.0, complete, None if complete else "diverged")
        assert why["overall.rms_pos_error_after_T_phi"] == (
            f"after T_phi: {ended} at or before T_phi = {sc.performance.T_phi:g} s")
    m = copy.deepcopy(BASE)
    m["contacts"] = {"radius": 0.1, "samples_with_contact": 1, "fraction_of_time": 1.0,
                     "sample_step": 0.0, "max_pairs": 1, "robots_ever_touching": 2,
                     "first_contact_time": 0.0, "collisions": False}
    m["overall"]["max_vel_s1_gap"] = 0.0
    text = report.render(m, title="t")
    assert "(checked at its one sample)" in text and "every 0 s" not in text
    assert ("Here the robots' measured velocity and the velocity state s1 agree (a wheeled "
            "robot has no separate state), so the two readings coincide.") in text


def test_an_attack_without_an_actuator_signal_is_not_called_no_attack():
    """`run paper --set attacks[0].target=sensor`: metrics.json says why the attack's
    numbers are null (omega is zero throughout), the FDI verdict said 'no attack in the
    scenario, or no attack-free reference run'."""
    m = copy.deepcopy(BASE)
    m["overall"].update(max_attack_deviation=None, max_attack_deviation_hat=None)
    m["null_reasons"] = {"overall.max_attack_deviation": metrics.NO_INJECTION}
    c = report.claims(m)[FDI]
    assert (c.verdict, c.numbers) == (report.UNMEASURED, metrics.NO_INJECTION)


def test_a_run_that_stopped_early_holds_no_claim():
    """`run paper --horizon 3 --set observer.y1=3000` diverges at t = 0.013 s: REPORT.md
    said the PPC claim 'holds for the estimated error only' (0 estimated samples outside
    in the 14 that ran), a pass of a run that diverged."""
    m = copy.deepcopy(BASE)
    m["complete"], m["error"] = False, "diverged at t = 0.0130 s: MuJoCo warning"
    m["overall"]["envelope_exits_true"] = 3                           # the true error failed
    c = report.claims(m)
    assert c[PPC].verdict == report.FAILS                  # was: holds for the estimated only
    assert [x.verdict for x in c[CONV:]] == [report.UNMEASURED] * (CLAIMS - CONV)
    assert all("the run stopped early" in x.numbers for x in c)
    v = report.true_error_verdicts(m)
    assert [x.holds for x in v] == [False, None, None]
    assert "the run stopped early" in v[1].numbers and "stopped" not in v[0].numbers
    m["overall"].update(max_attack_deviation=None, max_attack_deviation_hat=None)
    fdi = report.claims(m)[FDI].numbers             # it said "no attack in the scenario, or"
    assert "no attack-free reference run: none is made for a run that stopped" in fdi
    assert "no attack in the scenario" not in fdi
    m["overall"].update(max_attack_deviation=0.05, max_attack_deviation_hat=0.05)
    text = report.render(m, title="t")
    assert "**holds" not in text and "The run is incomplete: diverged" in text
    m["complete"] = True
    assert _verdicts(m) == [report.EST_ONLY] + [report.HOLDS] * (CLAIMS - 1)


def test_a_run_without_figures_does_not_point_at_their_index(tmp_path):
    """`run --no-figures` wrote "Figures: `figures/INDEX.md` lists each figure ..." into
    REPORT.md, a file that is not there; it says how to draw them instead."""
    from fptfc_mj.cli import main as cli_main

    out = tmp_path / "r"
    assert cli_main(["run", "paper", "--horizon", "0.05", "--no-video", "--no-figures",
                     "--quiet", "--out", str(out)]) == 0
    text = (out / "REPORT.md").read_text()
    assert not (out / "figures").exists()
    assert "`figures/INDEX.md` lists" not in text
    assert "Figures: this run drew none; `fptfc-mj figures` on this folder draws them" in text
