"""fptfc-mj validate: open-loop order, the ladder's rows, the written report."""

import json

import numpy as np
import pytest

from fptfc_mj.cli import main as cli_main
from fptfc_mj.scenario import schema, to_dict
from fptfc_mj.sim.model import build_scene
from fptfc_mj.studies import validation
from tests.conftest import PAPER, paper_with, signal_inside


def test_open_loop_order_of_convergence_is_one():
    """Both plants against solve_ivp with a random piecewise-constant input, 0.3 s."""
    sc = validation.ideal(paper_with("horizon=0.3"))
    rng = np.random.default_rng(0)
    R = len(sc.robots.initial_position)
    u = np.repeat(rng.uniform(-5, 5, size=(30, R, 2)), 10, axis=0)   # held 10 ms each
    ol = validation.open_loop(sc, u, horizon=0.3)
    for name, case in ol["cases"].items():
        for kind in ("mujoco", "ode"):
            orders = case[kind]["order_pos"] + case[kind]["order_vel"]
            assert all(0.8 < o < 1.2 for o in orders), (name, kind, case[kind])
            assert case[kind]["pos"][0] < 5e-3


def test_reference_solution_matches_a_closed_form():
    """A leader (double integrator) under constant input: s0 = x0 + u t^2 / 2."""
    sc = paper_with("horizon=0.2")
    R = len(sc.robots.initial_position)
    u = np.full((200, R, 2), 3.0)
    s0, s1 = validation.reference_solution(sc, u, 1e-3)
    x0 = np.array(sc.robots.initial_position)
    assert s0[0] == pytest.approx(x0[0] + 0.5 * 3.0 * 0.2**2, abs=1e-12)
    assert s1[0] == pytest.approx(np.full(2, 3.0 * 0.2), abs=1e-12)


def _differences(a, b, path=""):
    """Key paths where plain data ``a`` and ``b`` differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in a:
            out += _differences(a[k], b.get(k), f"{path}.{k}" if path else k)
        return out
    return [] if a == b else [path]


def test_each_ladder_row_switches_on_what_it_names():
    rows = validation.rungs(paper_with())
    ideal = to_dict(rows[0].scenario)
    assert rows[0].effect == "none"
    assert to_dict(rows[0].scenario.realism) == to_dict(schema.Realism())
    alone = [r for r in rows[1:] if r.alone]
    assert len(alone) >= 8
    for r in alone:
        diff = _differences(to_dict(r.scenario), ideal)
        assert diff, r.label
        key = r.effect
        # every changed key lies under the row's effect (actuator_limits rows turn the
        # section on, with the other limits null)
        section = ".".join(key.split(".")[:2])
        allowed = (section, "robots.radius") if key == "realism.collisions" else (section,)
        assert all(d.startswith(allowed) for d in diff), (r.label, diff)
    last = rows[-1].scenario
    assert all(getattr(last.realism, k) is not None for k in validation.EFFECTS)
    assert last.physics.control_divisor > 1


@pytest.mark.parametrize("option, value, said", [
    ("--open-loop-horizon", "0.0004", "0.0004 s is not a whole number (at least one) of "
                                      "physics steps of 0.001 s"),     # an IndexError
    ("--open-loop-horizon", "0.0015", "0.0015 s is not a whole number (at least one) of "
                                      "physics steps of 0.001 s"),     # was rounded
    ("--ladder-horizon", "0.0005", "0.0005 s is not a whole number (at least one) of "
                                   "control steps of 0.001 s"),        # named `horizon`
    ("--ladder-horizon", "0.2", "expected 0 < value <= horizon (0.1 s), got 0.2"),
])
def test_validate_names_an_option_that_is_no_whole_number_of_steps(tmp_path, capsys, option,
                                                                   value, said):
    rc = cli_main(["validate", str(PAPER), "--horizon", "0.1", option, value, "--quiet",
                   "--out", str(tmp_path / "v")])
    assert rc == 2
    assert capsys.readouterr().err == f"fptfc-mj: error: {option}: {said}\n"
    assert not (tmp_path / "v").exists()


def test_validate_command_writes_report(tmp_path):
    out = tmp_path / "v"
    rc = cli_main(["validate", str(PAPER), "--horizon", "0.1", "--open-loop-horizon", "0.02",
                   "--set", "performance.T_phi=0.05", "--quiet", "--out", str(out)])
    assert rc == 0
    report = json.loads((out / "validation.json").read_text())
    md = (out / "validation.md").read_text()
    assert len(report["ladder"]["rows"]) >= 10
    for part in ("## Open-loop fidelity", "## Closed-loop pairing", "## Realism ladder"):
        assert part in md
    for png in ("open_loop.png", "closed_loop_divergence.png", "ladder.png",
                "ladder_errors.png"):
        assert (out / png).stat().st_size > 1000
    m = report["closed_loop"]["overall"]["peak_control"]
    assert m["delta"] == pytest.approx(m["mujoco"] - m["ode"])
    # the paper's scenario has attacks: their companion metrics need runs validate does not
    # make, and the side-by-side table said "every overall metric (metrics.json)"
    assert "attack_gain" not in report["closed_loop"]["overall"]
    assert "Every overall metric (metrics.json)" not in md
    assert "not the attack companions' `attack_gain*` and `max_attack_deviation*`" in md
    # the ladder: limits bound u_applied, and every row changes some measured value
    lad = report["ladder"]
    rows = {r["effect"]: r for r in lad["rows"]}
    ideal = rows["none"]["values"]
    assert set(validation.LADDER_METRICS) | set(validation.EXTRAS) <= set(ideal)
    lim = schema.ActuatorLimits()
    assert rows["realism.actuator_limits.acceleration"]["values"]["max_u_applied"] \
        <= lim.acceleration < ideal["max_u_applied"]
    changed = [r["label"] for r in lad["rows"][1:]
               if any(v not in (0, None) for v in r["change"].values())]
    assert len(changed) == len(lad["rows"]) - 1, changed
    # the worst effect is judged on the rows with a number only (the largest RMS after T_phi)
    judged = [r for r in lad["rows"][1:] if r["alone"] and r["complete"]
              and r["values"]["rms_pos_error_after_T_phi"] is not None]
    assert judged and lad["worst"] == max(
        judged, key=lambda r: r["values"]["rms_pos_error_after_T_phi"])["label"]
    assert lad["unjudged"] == [r["label"] for r in lad["rows"][1:]
                               if r["alone"] and r not in judged]


def test_validate_rejects_a_bad_horizon(tmp_path, capsys):
    rc = cli_main(["validate", str(PAPER), "--ladder-horizon", "50", "--out",
                   str(tmp_path / "v")])
    assert rc == 2
    assert "--ladder-horizon" in capsys.readouterr().err
    assert not (tmp_path / "v").exists()


def test_paper_realistic_scenario_loads_and_builds():
    from fptfc_mj import paths
    from fptfc_mj.scenario import load

    sc = load(paths.SCENARIOS / "paper_realistic.yaml")
    assert all(getattr(sc.realism, k) is not None for k in validation.EFFECTS)
    assert 0.3 <= sc.robots.mass <= 1.0
    build_scene(sc)


@pytest.mark.parametrize("args, option", [
    (["--horizon", "0.01", "--ladder-horizon", "0.005"], "--ladder-horizon"),
    (["--horizon", "0.005"], "horizon"),
])
def test_a_ladder_horizon_off_the_control_rate_row_names_its_option(tmp_path, capsys, args,
                                                                    option):
    """The ladder's control-rate row computes the control every 10 physics steps: a ladder
    of 5 steps was refused at physics.control_divisor, a key the user never set (and only
    after both closed-loop runs)."""
    rc = cli_main(["validate", str(PAPER), *args, "--open-loop-horizon", "0.005", "--quiet",
                   "--out", str(tmp_path / "v")])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith(f"fptfc-mj: error: {option}: 0.005 s is not a whole number of the "
                          "realism ladder's control steps") and err.count("\n") == 1, err
    assert "a multiple of 0.01 s" in err
    assert not (tmp_path / "v").exists()


def test_a_ladder_shorter_than_the_horizon_needs_whole_control_rate_steps_of_its_own_only(
        tmp_path):
    """A 15-step horizon with a 10-step ladder: the rows are checked at the ladder's
    horizon, not the scenario's (they were refused at physics.control_divisor)."""
    rc = cli_main(["validate", str(PAPER), "--horizon", "0.015", "--ladder-horizon", "0.01",
                   "--open-loop-horizon", "0.005", "--quiet", "--out", str(tmp_path / "v")])
    assert rc == 0
    report = json.loads((tmp_path / "v" / "validation.json").read_text())
    assert report["ladder"]["horizon"] == 0.01


def test_a_value_only_the_ladder_cannot_run_names_the_ladder_row(tmp_path, capsys):
    """A 5 ms delay attack is whole control steps of the scenario (1 ms) and not of the
    ladder's 100 Hz row: the refusal said 'control periods of 0.01 s' of a scenario that
    controls every 1 ms, with no word of the ladder."""
    rc = cli_main(["validate", str(PAPER), "--horizon", "0.02", "--quiet", "--set",
                   "attacks=[{kind: delay, target: broadcast, robots: [3], delay: 0.005, "
                   "start: 0, stop: 1}]", "--out", str(tmp_path / "v")])
    assert rc == 2
    err = capsys.readouterr().err
    assert err == ("fptfc-mj: error: attacks[0].delay: 0.005 s is not a whole number of "
                   "control periods of 0.01 s, in the realism ladder's row 'control at 100 Hz "
                   "(ZOH)' (fptfc-mj validate)\n")
    assert not (tmp_path / "v").exists()


def test_an_open_loop_replay_that_diverges_is_reported_not_raised():
    """Zero input on r2 = 3000 s0 (open-loop unstable): MuJoCo's replay warned (BADQACC) and
    the command ended in a RuntimeError traceback; an input that overflows the reference
    made solve_ivp stop at t = 0 and its first point was taken as the state at the horizon."""
    sc = validation.ideal(paper_with("horizon=0.4", "nonlinearity.r1={}",
                                     "nonlinearity.r2={pos: 3000}"))
    R = len(sc.robots.initial_position)
    ol = validation.open_loop(sc, np.full((400, R, 2), 1e300), horizon=0.4)
    json.dumps(ol, allow_nan=False)
    zero = ol["cases"]["zero input"]
    assert zero["mujoco"]["pos"] == [None] * 3 and zero["mujoco"]["order_pos"] == [None] * 2
    assert all(isinstance(v, float) for v in zero["ode"]["pos"])
    assert len(zero["notes"]) == 3 and all(n.startswith("mujoco at dt = ") and "diverged at t"
                                           in n for n in zero["notes"])
    rec = ol["cases"]["recorded input"]
    assert rec["mujoco"]["pos"] == rec["ode"]["pos"] == [None] * 3
    assert rec["notes"] and rec["notes"][0].startswith("not compared: the reference solve_ivp "
                                                       "stopped at t = 0.0000 s")
    with pytest.raises(validation.Diverged, match="not finite"):
        validation.replay(sc, "ode", np.full((3, R, 2), np.inf), 1)


def test_a_diverged_ideal_run_is_marked_and_its_input_not_replayed(tmp_path, capsys):
    """observer.y2 = 1e5: the ideal MuJoCo run diverges at 0.133 s. Its input was replayed
    over the open-loop horizon (a MuJoCo warning, a traceback), and the closed-loop section
    gave the divergences of the 0.133 s both ran as the run's, with no word of it; and the
    command exited 0, where a run that diverged exits 1."""
    out = tmp_path / "v"
    rc = cli_main(["validate", str(PAPER), "--horizon", "0.2", "--ladder-horizon", "0.01",
                   "--set", "observer.y2=1e5", "--quiet", "--out", str(out)])
    assert rc == 1     # as `run`'s exit for a run that diverged; the report is whole
    assert capsys.readouterr().err == (
        "fptfc-mj: validate: 1 of its runs diverged: the ideal mujoco run diverged at t = "
        "0.1330 s: MuJoCo warning: mjWARN_BADQACC: NaN, Inf or huge value in QACC at DOF 4 "
        "(joint follower_3/x); validation.md marks what they cover\n")
    report = json.loads((out / "validation.json").read_text())
    rec = report["open_loop"]["cases"]["recorded input"]
    assert rec["mujoco"]["pos"] == rec["ode"]["pos"] == [None] * 3
    assert rec["notes"] == ["not run: the recorded input covers 0.1330 s of the 0.2 s horizon "
                            "(the ideal closed-loop MuJoCo run diverged at t = 0.1330 s: MuJoCo "
                            "warning: mjWARN_BADQACC: NaN, Inf or huge value in QACC at DOF 4 "
                            "(joint follower_3/x))"]
    assert all(isinstance(v, float) for v in report["open_loop"]["cases"]["zero input"]
               ["mujoco"]["pos"])
    cl = report["closed_loop"]
    assert cl["complete"] == {"mujoco": False, "ode": True}
    assert cl["compared_seconds"] == pytest.approx(0.133)
    md = (out / "validation.md").read_text()
    assert "- **Incomplete**: the mujoco run diverged at t = 0.1330 s" in md
    assert "The divergences cover t = 0 to 0.133 s, the samples both runs logged, not the " \
           "0.2 s horizon" in md
    assert "- n/a: not run: the recorded input covers 0.1330 s" in md


def test_the_report_names_the_plots_in_the_formats_written(tmp_path):
    """--figure-format svg,pdf wrote open_loop.svg/.pdf ... and validation.md listed
    `open_loop.png`, ..., files that were not there."""
    out = tmp_path / "v"
    rc = cli_main(["validate", str(PAPER), "--horizon", "0.01", "--figure-format", "svg,pdf",
                   "--quiet", "--out", str(out)])
    assert rc == 0
    plots = [line for line in (out / "validation.md").read_text().splitlines()
             if line.startswith("Plots: ")]
    assert len(plots) == 1
    named = [n.strip("`") for n in plots[0].removeprefix("Plots: ").split(", ")]
    assert len(named) == 8 and all((out / n).is_file() for n in named), named
    assert not list(out.glob("*.png"))


@pytest.mark.parametrize("signame, dropped", [("SIGTERM", False), ("SIGINT", True)])
def test_a_signal_while_plotting_publishes_nothing_and_leaves_no_staging(tmp_path, signame,
                                                                        dropped):
    """A SIGTERM while `validate` drew its plots killed the process (no line) and left its
    staging folder beside the destination; a Ctrl-C whose KeyboardInterrupt fell where
    Python drops it (a weakref callback) let the folder publish, exit 0. Both: exit 128 +
    the signal, one line, nothing in the parent folder."""
    parent = tmp_path / "parent"
    parent.mkdir()
    argv = ["validate", PAPER, "--horizon", "0.01", "--quiet", "--out", parent / "v"]
    plots = "fptfc_mj.output.validation_report.plots"
    done = signal_inside(plots, signame, dropped, argv, tmp_path)
    signum = 15 if signame == "SIGTERM" else 2
    assert (done.returncode, done.stderr) == (128 + signum,
                                              "fptfc-mj: interrupted; nothing written\n")
    assert list(parent.iterdir()) == []
    if signame == "SIGINT":     # a background job's ignored SIGINT stays ignored
        done = signal_inside(plots, signame, dropped, argv, tmp_path, prelude="import signal; "
                             "signal.signal(signal.SIGINT, signal.SIG_IGN)")
        assert (done.returncode, done.stderr) == (0, "")
        assert (parent / "v" / "validation.json").is_file()


def test_a_wheeled_scenarios_report_claims_no_servo_gain(tmp_path):
    """On omni3 the header said 'ideal servo gain kv = 1e+05 N s/m', a servo the wheeled
    robot does not have (physics.servo_gain is the slide robot's)."""
    out = tmp_path / "v"
    rc = cli_main(["validate", "paper_omni3", "--horizon", "0.01", "--quiet", "--out", str(out)])
    assert rc == 0
    md = (out / "validation.md").read_text()
    assert "servo gain kv =" not in md
    assert "robot omni3 (assets/omni3: its own drive, no servo gain kv)" in md
    report = json.loads((out / "validation.json").read_text())
    assert (report["servo_gain"], report["robot_model"]) == (None, "omni3")


def test_the_diverged_runs_of_a_report_are_the_pair_and_the_ladder_rows_each_once():
    """The runs `validate` exits 1 for: the ideal pair's incomplete ones, then the ladder's
    incomplete rows; the ladder's ideal row is the pair's MuJoCo run where the horizons
    agree (named once), its own run where they differ."""
    def report(ladder_horizon):
        return {"horizon": 2.0,
                "closed_loop": {"complete": {"mujoco": False, "ode": True},
                                "error": {"mujoco": "diverged at t = 1 s", "ode": None}},
                "ladder": {"horizon": ladder_horizon, "rows": [
                    {"label": "ideal", "complete": False, "error": "diverged at t = 1 s"},
                    {"label": "delay 20 ms", "complete": True, "error": None},
                    {"label": "all on", "complete": False, "error": "diverged at t = 0.5 s"}]}}
    assert validation.diverged_runs(report(2.0)) == [
        "the ideal mujoco run diverged at t = 1 s", "ladder row 'all on' diverged at t = 0.5 s"]
    assert validation.diverged_runs(report(1.0)) == [
        "the ideal mujoco run diverged at t = 1 s", "ladder row 'ideal' diverged at t = 1 s",
        "ladder row 'all on' diverged at t = 0.5 s"]
    done = report(2.0)
    done["closed_loop"]["complete"]["mujoco"] = True
    for row in done["ladder"]["rows"]:
        row["complete"] = True
    assert validation.diverged_runs(done) == []
