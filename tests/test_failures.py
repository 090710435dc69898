"""Divergence, interrupts, atomic outputs and determinism of real runs (short horizons)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fptfc_mj import cli, trajectory
from fptfc_mj.controllers.base import FollowerController
from fptfc_mj.errors import OutputError
from fptfc_mj.output import files
from fptfc_mj.output.manifest import sha256
from fptfc_mj.paths import ROOT
from fptfc_mj.sim.core import Simulation
from fptfc_mj.studies import companions, render, runner
from tests.conftest import PAPER, error_lines, paper_with
from tests.terminal import Tty

UNSTABLE = "observer.y1=3000"      # y1 dt = 3: the Euler observer's error grows 2x per step
SLOW_DIVERGENCE = "observer.y1=2010"    # |1 - y1 dt| = 1.01: diverges at t = 0.825 s
LONG = 120
"""Horizon (s) of the runs a signal interrupts: at least ~8 s of loop even on a quiet
machine (with STAGED: ~80 µs a step; a compiled run of the paper scenario takes ~17 µs a step,
and asks its stop flag every 500 steps: ``test_stop_flag_ends_a_compiled_run_after_that_chunk``).
The signal is sent once the run's "simulate" bar shows (:func:`_cli_tty`), so however
long the start-up takes on a loaded machine, it lands in the loop."""
STAGED_SET = "realism.sensor={noise_std: 1.0e-9}"
"""A sensor stage (a nanometre of noise) keeps a run on the stage methods, which ask the
stop flag after every step (the tests that count polls)."""
STAGED = ("--set", STAGED_SET)

SMALL_VIDEO = ("--set", "video.width=160", "--set", "video.height=120", "--set",
               "video.fps=20")


def _mp4_frames(path) -> int:
    """Frames ffmpeg decodes from ``path`` (it decodes the whole file: a playable MP4)."""
    import imageio_ffmpeg

    return imageio_ffmpeg.count_frames_and_secs(str(path))[0]


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "fptfc_mj.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _after_frames(n: int):
    """A stop flag that turns true once ``n`` frames are rendered: only its calls from the
    render's per-frame callback count (the loop's and the phases' are answered False)."""
    frames = [0]

    def stop() -> bool:
        if sys._getframe(1).f_code.co_name == "on_frame":
            frames[0] += 1
        return frames[0] >= n

    return stop


def _quick(sc, out, **kw):
    """runner.run without MP4, figures, report or progress bars (unless ``kw`` says so)."""
    return runner.run(sc, out, **{"video": False, "figures": False, "report": False,
                                  "progress": False, **kw})


def _json(path):
    return json.loads(path.read_text())


def test_divergent_run_exits_1_names_time_and_robot_and_keeps_outputs(tmp_path):
    out = tmp_path / "div"
    p = _cli("run", str(PAPER), "--out", str(out), "--no-video", "--no-figures", "--no-report",
             "--quiet", "--horizon", "0.5", "--set", UNSTABLE, cwd=tmp_path)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert "diverged at t = " in line and "joint follower_" in line and "complete: false" in line
    m, man = _json(out / "metrics.json"), _json(out / "manifest.json")
    assert m["complete"] is False and man["complete"] is False and "diverged" in m["error"]
    a = trajectory.load(out / "trajectory.npz")
    assert 0 < int(a["steps"]) < 500 and a["t"].size == int(a["steps"])
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def _has_video() -> bool:
    import importlib.util

    return importlib.util.find_spec("fptfc_mj.output.video") is not None


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_to_a_real_run_ends_it_cleanly(tmp_path, sig, code):
    """SIGINT also renders the MP4 of what ran (when output.video exists): it must decode."""
    out = tmp_path / "run"
    video = sig == signal.SIGINT and _has_video()
    run = Tty("run", str(PAPER), "--out", str(out), "--no-figures", "--no-report",
               "--horizon", str(LONG), *STAGED, *(SMALL_VIDEO if video else ("--no-video",)),
               cwd=tmp_path)
    run.wait_for_steps()                        # the loop's bar counts: it is stepping
    run.p.send_signal(sig)
    rc, err = run.finish()
    assert rc == code, err
    assert "interrupted at t = " in err and "Traceback" not in err
    assert _json(out / "metrics.json")["complete"] is False
    assert _json(out / "manifest.json")["complete"] is False
    a = trajectory.load(out / "trajectory.npz")
    assert 0 < int(a["steps"]) < LONG * 1000
    if video:
        frames = _mp4_frames(out / "paper.mp4")
        assert 1 <= frames <= int(np.ceil(float(a["t"][-1]) * 20)) + 1


def test_stop_flag_in_process_ends_the_loop_at_that_step():
    calls = []
    result = Simulation(paper_with("horizon=0.05"), fused=False).run(
        stop_flag=lambda: calls.append(1) or len(calls) >= 7)
    assert not result.complete and result.arrays["t"].size == 7
    assert result.error == "interrupted at t = 0.0060 s"


def test_stop_flag_ends_a_compiled_run_after_that_chunk():
    """Asked after step 1 (a flag already set stops a run there, as through the stages),
    then at the end of each chunk (2000 steps for the paper: fptfc_mj.stage.chunk_for)."""
    calls = []
    sim = Simulation(paper_with("horizon=4.5"))
    result = sim.run(stop_flag=lambda: calls.append(1) or len(calls) >= 3)
    if sim.stepping != "compiled":
        pytest.skip(sim.stepping)
    steps = 2 * sim.chunk               # asked at steps 1, chunk and 2 chunk
    assert not result.complete and result.arrays["t"].size == steps
    assert result.error == f"interrupted at t = {(steps - 1) * 0.001:.4f} s"


@pytest.mark.parametrize("attr,what", [("s0_hat", "position estimate"),
                                       ("s1_hat", "velocity estimate"),
                                       ("beta2", "NN weights beta_2")])
def test_nonfinite_estimates_stop_the_loop(monkeypatch, attr, what):
    loop = Simulation(paper_with("horizon=0.02"))
    advance = loop.controller.advance
    count = []

    def poisoned(u, dt):
        advance(u, dt)
        count.append(1)
        if len(count) == 4:                     # after step 3: the estimates for t_4
            getattr(loop.controller, attr)[0, 2] = np.nan

    monkeypatch.setattr(loop.controller, "advance", poisoned)
    result = loop.run()
    assert result.error == f"diverged at t = 0.0040 s: non-finite {what} of follower_5"
    assert result.arrays["t"].size == 5 and not result.complete


def test_nonfinite_true_state_stops_the_loop(monkeypatch):
    loop = Simulation(paper_with("horizon=0.02"))
    state = loop.plant.state

    def poisoned():                             # from the second step (t = 1 ms) on
        s0, s1 = state()
        if loop.k >= 1:
            s1 = s1.copy()
            s1[0, 0, 1] = np.inf
        return s0, s1

    monkeypatch.setattr(loop.plant, "state", poisoned)
    result = loop.run()
    assert result.error == "diverged at t = 0.0010 s: non-finite true velocity state of leader_1"
    assert result.arrays["t"].size == 2


# ------------------------------------------------------------ atomic outputs


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_failed_rerun_never_destroys_a_good_run(tmp_path, monkeypatch):
    out = tmp_path / "r"
    good = _quick(paper_with("horizon=0.03"), out)
    assert good.complete and good.folder == out
    before = _files(out)
    bad = _quick(paper_with("horizon=0.5", UNSTABLE), out)
    assert not bad.complete and bad.folder == tmp_path / "r.incomplete"
    assert _files(out) == before
    assert _json(bad.folder / "metrics.json")["complete"] is False
    stopped = _quick(paper_with("horizon=0.03"), out, stop_flag=lambda: True)
    assert stopped.folder == tmp_path / "r.incomplete" and _files(out) == before

    from fptfc_mj.output import metrics

    def broken(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(metrics, "compute", broken)
    with pytest.raises(RuntimeError):
        _quick(paper_with("horizon=0.03"), out)
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r", "r.incomplete"]   # no staging
    monkeypatch.undo()
    again = _quick(paper_with("horizon=0.04"), out)
    assert again.complete and _files(out) != before
    assert int(trajectory.load(out / "trajectory.npz")["steps"]) == 40


def test_incomplete_run_replaces_an_incomplete_one(tmp_path):
    out = tmp_path / "r"
    first = _quick(paper_with("horizon=0.03"), out, stop_flag=lambda: True)
    assert first.folder == out
    second = _quick(paper_with("horizon=0.5", UNSTABLE), out)
    assert second.folder == out and "diverged" in _json(out / "metrics.json")["error"]


def test_output_folder_that_is_not_a_run_is_refused_before_running(tmp_path, capsys,
                                                                    restore_signals):
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("precious")
    with pytest.raises(OutputError, match="which fptfc-mj did not write"):
        _quick(paper_with("horizon=0.01"), home)
    rc = cli.main(["run", str(PAPER), "--out", str(home), "--quiet", "--no-video",
                   "--no-figures", "--no-report"])
    assert rc == 2 and "fptfc-mj did not write" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"]
    assert (home / "thesis.tex").read_text() == "precious"
    afile = tmp_path / "afile"
    afile.write_text("x")
    rc = cli.main(["run", str(PAPER), "--out", str(afile), "--quiet", "--no-video",
                   "--no-figures"])
    assert rc == 2 and "is not a folder" in capsys.readouterr().err


@pytest.mark.parametrize("edit", ["metrics.json", "figures/INDEX.md", "trajectory.npz"])
def test_a_rerun_never_replaces_a_file_changed_since_the_project_wrote_it(
        tmp_path, capsys, restore_signals, edit):
    """A run folder's marker records each file's size and time as written: a rerun into it
    replaces it while nothing changed, and is refused (exit 2, one line, the folder as it
    was) once one of its files was edited, in the folder or in its figures/."""
    out = tmp_path / "r"
    figs = ["--dpi", "20"] if edit.startswith("figures/") else ["--no-figures"]
    args = ["run", str(PAPER), "--horizon", "0.05", "--out", str(out), "--quiet",
            "--no-video", "--no-report", *figs]
    assert cli.main(args) == 0
    if figs == ["--no-figures"]:
        assert cli.main(args) == 0                      # unchanged: replaced
    capsys.readouterr()
    target = out / edit
    target.write_bytes(target.read_bytes() + b" ")      # a user's edit
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"fptfc-mj: error: output folder '{out}' holds '{edit}', changed since "
                   "fptfc-mj wrote it; a command replaces its output folder's contents, so "
                   "choose another --out (or move it)"]
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == \
        before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_bad_scenario_writes_nothing(tmp_path, capsys, restore_signals):
    out = tmp_path / "o"
    rc = cli.main(["run", str(PAPER), "--out", str(out), "--quiet", "--no-video", "--set",
                   "physics.control_divisor=7"])
    assert rc == 2 and not out.exists() and list(tmp_path.iterdir()) == []
    assert "Traceback" not in capsys.readouterr().err


def test_same_scenario_twice_gives_identical_outputs(tmp_path):
    sc = paper_with("horizon=0.2", "attacks[0].start=0.05", "attacks[0].stop=0.15")
    a = _quick(sc, tmp_path / "a")
    b = _quick(sc, tmp_path / "b")
    ta, tb = trajectory.load(a.folder / "trajectory.npz"), trajectory.load(b.folder /
                                                                           "trajectory.npz")
    assert ta.keys() == tb.keys()
    for k in ta:
        np.testing.assert_array_equal(ta[k], tb[k], strict=True)
    assert (a.folder / "trajectory.npz").read_bytes() == (b.folder / "trajectory.npz").read_bytes()
    ma, mb = _json(a.folder / "metrics.json"), _json(b.folder / "metrics.json")
    ma.pop("timing"), mb.pop("timing")
    assert ma == mb
    assert _json(a.folder / "manifest.json")["files_sha256"] == \
        _json(b.folder / "manifest.json")["files_sha256"]


# ------------------------------------------------------------ the render stage


class _FakeVideo:
    """Stands in for output.video.write_video: a real MP4 through imageio's writer used as a
    context manager (which skips closing when an exception leaves it), progress per frame."""

    def __init__(self):
        self.arrays = None

    def write_video(self, path, xml, arrays, *, fps, horizon, progress, **_):
        import imageio.v2 as imageio

        self.arrays = arrays
        frames = int(arrays["t"].size * (arrays["t"][1] - arrays["t"][0]) * fps)
        with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=16) as w:
            for i in range(frames):
                w.append_data(np.full((64, 96, 3), 4 * i, np.uint8))
                progress(i + 1)
        return {"frames": frames}


def test_stop_during_render_keeps_the_frames_and_marks_incomplete(tmp_path, monkeypatch):
    import types

    fake = _FakeVideo()
    monkeypatch.setitem(sys.modules, "fptfc_mj.output.video",
                        types.SimpleNamespace(write_video=fake.write_video))
    sc = paper_with("horizon=0.5", "video.fps=60", STAGED_SET)
    outcome = _quick(sc, tmp_path / "v", video=True, stop_flag=_after_frames(11))
    assert not outcome.complete and outcome.error == "interrupted while rendering, after 11 frames"
    m = _json(outcome.folder / "metrics.json")
    assert m["complete"] is False and m["timing"]["video"]["frames"] == 11
    assert m["timing"]["video"]["file"] == "paper.mp4"
    assert _json(outcome.folder / "manifest.json")["complete"] is False
    assert _mp4_frames(outcome.folder / "paper.mp4") == 11
    assert fake.arrays["t"].size == 500


@pytest.mark.parametrize("sets", [(), (STAGED_SET,)], ids=["compiled", "staged"])
def test_the_reference_and_T_phi_runs_equal_their_own_runs(sets, monkeypatch):
    """REPORT.md's attack-free reference, its run with the other observer model and Fig. 8's
    variants: after the run, one by one
    (Fig. 8's over their window) where it steps compiled, in one batch with it where it steps
    through the stage methods; each equals its own separate run (batch 1, the horizon
    of Fig. 8's window)."""
    monkeypatch.setenv("FPTFC_MJ_JIT", "1")    # the run folder's 'auto': compiled, short too
    sc = paper_with("horizon=0.2", "attacks[0].start=0.05", *sets)   # report: a 2nd run
    main, others, sim = runner.simulate(sc, report=True, figures=True, progress=False)
    fused = Simulation(sc).stepping == "compiled"
    assert sim.B == (1 if fused else 1 + 2 + len(companions.T_PHI_FACTORS) - 1)
    alone = Simulation(sc).run().arrays
    clean = Simulation(companions.attack_free(sc)).run().arrays
    flipped = Simulation(companions.observer_flipped(sc)).run().arrays
    assert not companions.observer_flipped(sc).observer.sees_attack
    for name in ("pos", "pos_hat", "u_applied", "attack"):
        np.testing.assert_allclose(main.arrays[name], alone[name], rtol=0, atol=1e-12)
        np.testing.assert_allclose(others["attack_free"][name], clean[name], rtol=0, atol=1e-12)
        np.testing.assert_allclose(others["observer_flipped"][name], flipped[name], rtol=0,
                                   atol=1e-12)
    assert np.abs(main.arrays["attack"]).max() > 0 and np.abs(clean["attack"]).max() == 0
    assert np.nanmax(np.abs(flipped["pos_hat"] - alone["pos_hat"])) > 0   # observers differ
    n = companions.t_phi_window(sc)
    for T, v in companions.t_phi_scenarios(sc):
        if v is not sc:
            own = Simulation(v).run().arrays["pos"][:n]
            np.testing.assert_allclose(others[f"T_phi={T!r}"]["pos"][:n], own, rtol=0,
                                       atol=1e-12)


def test_a_stop_in_a_companion_run_leaves_the_run_incomplete(tmp_path, monkeypatch):
    """A compiled run complete, then a stop while its attack-free reference runs: the run is
    written whole but marked incomplete (its attack effect is missing), as README's exit
    codes promise for a signal."""
    monkeypatch.setenv("FPTFC_MJ_JIT", "1")    # the run folder's 'auto': compiled, short too
    sc = paper_with("horizon=0.2", "attacks[0].start=0.05")

    fired = []

    def stop() -> bool:        # true from the time the reference run (no attacks) asks
        caller = sys._getframe(1).f_locals.get("self")
        if isinstance(caller, Simulation) and not caller.variants[0].attacks:
            fired.append(1)
        return bool(fired)

    outcome = _quick(sc, tmp_path / "r", report=True, stop_flag=stop)
    if Simulation(sc).stepping != "compiled":
        pytest.skip("staged: the reference steps in one batch with the run")
    assert not outcome.complete
    assert outcome.error.startswith("interrupted in the attack-free reference run")
    assert "attack_gain" not in _json(outcome.folder / "metrics.json")["overall"]
    assert int(trajectory.load(outcome.folder / "trajectory.npz")["steps"]) == 200


def test_a_stop_in_the_simulation_stops_the_companions_too(tmp_path):
    sc = paper_with("horizon=0.2", STAGED_SET)
    polls = []

    def stop():
        polls.append(1)
        return len(polls) > 50

    outcome = _quick(sc, tmp_path / "r", report=True, stop_flag=stop)
    assert not outcome.complete and outcome.error == "interrupted at t = 0.0500 s"
    assert "attack_gain" not in _json(outcome.folder / "metrics.json")["overall"]
    assert int(trajectory.load(outcome.folder / "trajectory.npz")["steps"]) == 51


def test_a_run_stopped_at_its_first_step_is_written_without_video(tmp_path, monkeypatch):
    import types

    fake = _FakeVideo()
    monkeypatch.setitem(sys.modules, "fptfc_mj.output.video",
                        types.SimpleNamespace(write_video=fake.write_video))
    outcome = _quick(paper_with("horizon=0.05"), tmp_path / "one", video=True,
                     stop_flag=lambda: True)
    assert not outcome.complete and fake.arrays is None
    m = _json(outcome.folder / "metrics.json")
    assert m["timing"]["video"]["skipped"].startswith("1 finite sample")
    assert int(trajectory.load(outcome.folder / "trajectory.npz")["steps"]) == 1


def test_render_gets_only_rows_with_finite_positions():
    arrays = {"t": np.arange(4.0), "pos": np.zeros((4, 3, 2)), "roles": np.ones(3),
              "names": np.array(["a", "b", "c"]), "steps": np.array(4)}
    arrays["pos"][2, 1, 0] = np.nan
    cut = render.finite_prefix(arrays)
    assert cut["t"].tolist() == [0.0, 1.0] and cut["pos"].shape == (2, 3, 2)
    assert cut["roles"] is arrays["roles"] and cut["names"].size == 3 and cut["steps"] == 2
    assert render.finite_prefix({**arrays, "pos": np.zeros((4, 3, 2))})["t"].size == 4


# ------------------------------------------------------------ every command


def test_every_command_taking_a_scenario_rejects_a_broken_one(tmp_path, capsys,
                                                              restore_signals):
    """Walks the discovered commands, so validate / compare / sweep are covered too."""
    broken = tmp_path / "broken.yaml"
    broken.write_text(PAPER.read_text().replace("horizon: 20.0", "horizon: 20.0\nhorizn: 1"))
    found = cli._commands()
    parser = cli._parser(found)
    sub = next(a for a in parser._actions if a.dest == "command")
    covered = []
    for name, p in sub.choices.items():
        positionals = [a for a in p._actions if not a.option_strings and a.dest != "help"]
        if not any("scenario" in a.dest for a in positionals):
            continue
        argv = [name] + [str(broken)] * len(positionals)
        if any(o in a.option_strings for a in p._actions for o in ("--out",)):
            argv += ["--out", str(tmp_path / f"out-{name}")]
        rc = cli.main(argv)
        err = capsys.readouterr().err
        assert rc == 2, (name, err)
        assert err.strip().splitlines() == [f"fptfc-mj: error: horizn: unknown key; keys here "
                                            f"are: {err.split('keys here are: ')[1].strip()}"]
        assert not (tmp_path / f"out-{name}").exists()
        covered.append(name)
    assert {"check", "run"} <= set(covered)


def test_a_signal_before_the_loop_asks_ends_a_run_at_once_writing_nothing(tmp_path,
                                                                          monkeypatch):
    """`run` polls its stop flag in the step loop only: a SIGTERM while a swarm's scene was
    built (a minute for 1500 robots) took effect 73 s later. Before the first poll a signal
    now raises at once, exit 128 + its number, nothing written."""
    from fptfc_mj.commands import common

    flag = common.StopFlag(until_polled=True)
    with pytest.raises(common.Interrupted) as got:
        flag._handle(signal.SIGTERM, None)
    assert got.value.signum == signal.SIGTERM
    flag = common.StopFlag(until_polled=True)
    assert not flag() and flag.polled           # asked once: a signal only sets the flag
    flag._handle(signal.SIGINT, None)
    assert flag() and flag.exit_code() == 130

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))   # nothing built before
    out = tmp_path / "swarm"   # 1500 robots: a build of a minute, so the signal lands in it
    # however late a loaded machine lets the test send it (400 took 4 s, and failed once)
    run = Tty("run", "swarm_1000", "--set", "swarm.followers=1500", "--set", "attacks=[]",
              "--horizon", "0.5", "--no-video", "--no-figures", "--no-report", "--out",
              str(out), cwd=tmp_path)
    run.wait_for("fptfc-mj: simulating")
    run.p.send_signal(signal.SIGTERM)
    start = time.monotonic()
    rc, err = run.finish()
    assert rc == 143, err
    assert time.monotonic() - start < 30, err
    assert err.rstrip().endswith("fptfc-mj: interrupted; nothing written"), err
    assert not out.exists() and not (tmp_path / "swarm.incomplete").exists()


def test_signals_counted_first_stops_second_skips_third_abandons(monkeypatch, capsys):
    from fptfc_mj.commands import common

    flag = common.StopFlag()
    later = runner._later(flag)
    flag._handle(signal.SIGTERM, None)
    assert flag() and flag.exit_code() == 143 and later()
    after_first = runner._later(flag)
    assert not after_first()
    flag._handle(signal.SIGINT, None)
    assert after_first() and flag.exit_code() == 143
    with pytest.raises(KeyboardInterrupt):
        flag._handle(signal.SIGINT, None)

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli._commands()["check"], "main", interrupted)
    assert cli.main(["check", str(PAPER)]) == 130
    assert capsys.readouterr().err == "fptfc-mj: interrupted; nothing written\n"


def test_after_the_simulation_the_first_signal_is_the_second_and_the_next_abandons():
    """README: a signal once the simulation has finished counts as the second (it skips
    what is still to come), so the next one is the third and abandons the run (it took two
    more). One signal during the simulation leaves the count as it is."""
    from fptfc_mj.commands import common

    flag = common.StopFlag()
    flag.simulation_ended()
    later = runner._later(flag)
    flag._handle(signal.SIGINT, None)
    assert flag() and later() and flag.exit_code() == 130
    with pytest.raises(KeyboardInterrupt):
        flag._handle(signal.SIGINT, None)

    flag = common.StopFlag()
    flag._handle(signal.SIGINT, None)                 # during the simulation: it stops it
    flag.simulation_ended()
    flag._handle(signal.SIGINT, None)                 # the second: skips the rest
    with pytest.raises(KeyboardInterrupt):
        flag._handle(signal.SIGINT, None)

    flag = common.StopFlag()                          # the folder published: exit code only
    flag.simulation_ended()
    flag.published()
    for _ in range(3):
        flag._handle(signal.SIGTERM, None)
    assert flag.exit_code() == 143


# ------------------------------------------------------------ the MP4 of a stopped run

def test_divergent_rerun_leaves_a_playable_mp4_and_the_good_run_intact(tmp_path):
    pytest.importorskip("fptfc_mj.output.video")
    video = [f"video.{k}={v}" for k, v in (("width", 160), ("height", 120), ("fps", 20))]
    out = tmp_path / "r"
    good = _quick(paper_with("horizon=0.2", *video), out, video=True)
    assert good.complete and _mp4_frames(out / "paper.mp4") == 4
    before = _files(out)
    bad = _quick(paper_with("horizon=1", SLOW_DIVERGENCE, *video), out, video=True)
    assert not bad.complete and "diverged at t = 0.8250 s" in bad.error
    assert bad.folder == tmp_path / "r.incomplete" and _files(out) == before
    simulated = float(trajectory.load(bad.folder / "trajectory.npz")["t"][-1])
    frames = _mp4_frames(bad.folder / "paper.mp4")
    assert frames == int(np.floor((simulated + 0.001) * 20 + 1e-9))     # frame_samples' count
    assert _json(bad.folder / "metrics.json")["complete"] is False


def test_stop_during_a_real_render(tmp_path):
    """output.video removes its partial file when the render is cut: the run says so."""
    pytest.importorskip("fptfc_mj.output.video")
    sc = paper_with("horizon=0.5", "video.width=160", "video.height=120", "video.fps=20",
                    STAGED_SET)
    outcome = _quick(sc, tmp_path / "v", video=True, stop_flag=_after_frames(4))
    stats = _json(outcome.folder / "metrics.json")["timing"]["video"]
    assert not outcome.complete and stats["stopped"].startswith("interrupted while rendering")
    assert stats["frames"] == 4 and stats["file"] is None     # the partial MP4 was removed
    assert not (outcome.folder / "paper.mp4").exists()
    assert int(trajectory.load(outcome.folder / "trajectory.npz")["steps"]) == 500


def test_compare_refuses_a_folder_that_is_not_a_run(tmp_path, capsys, restore_signals):
    home = tmp_path / "home"
    home.mkdir()
    (home / "notes.txt").write_text("keep")
    rc = cli.main(["compare", str(PAPER), "--out", str(home), "--quiet", "--horizon", "0.01",
                   "--controllers", "linear"])
    assert rc == 2 and "fptfc-mj did not write" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["home"]
    assert [p.name for p in home.iterdir()] == ["notes.txt"]


def test_write_via_leaves_no_partial_file(tmp_path):
    from fptfc_mj.output import files

    target = tmp_path / "a.txt"
    target.write_text("old")

    def failing(tmp):
        tmp.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError):
        files.write_via(target, failing)
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    files.write_via(target, lambda tmp: tmp.write_text("new"))
    assert target.read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


@pytest.mark.slow   # ~9 s of figures; the default tests cover the same run without them
def test_divergent_run_with_figures_and_report_keeps_them(tmp_path):
    outcome = _quick(paper_with("horizon=0.5", UNSTABLE), tmp_path / "d", figures=True,
                     report=True)
    assert not outcome.complete and "diverged" in outcome.error
    names = sorted(p.name for p in outcome.folder.iterdir())
    assert names == sorted([files.MARKER, "REPORT.md", "figures", "manifest.json",
                            "metrics.json", "model.xml", "trajectory.npz"])
    assert len(list((outcome.folder / "figures").glob("*.png"))) >= 10


def test_divergence_on_the_ode_plant_is_caught_before_inf():
    """The ODE plant raises no warnings: the loop's own test stops it, naming a robot."""
    result = Simulation(paper_with("horizon=1", UNSTABLE), plant="ode").run()
    assert not result.complete and result.arrays["t"].size < 1000
    assert result.error.startswith("diverged at t = ")
    assert "of follower_" in result.error and "overflows a float" in result.error
    assert np.isfinite(result.arrays["u_applied"]).all()


def test_the_metrics_of_a_run_that_overflowed_are_null_without_numpys_warnings():
    """A diverged run's last inputs are finite but their squares are not: its metrics say
    null there, and numpy says nothing on the terminal (warnings made errors here)."""
    import warnings

    from fptfc_mj.output import metrics

    sc = paper_with("horizon=1", UNSTABLE)
    result = Simulation(sc, plant="ode").run()
    u = result.arrays["u_norm"] if "u_norm" in result.arrays else result.arrays["u_applied"]
    with np.errstate(over="ignore"):
        assert np.isfinite(u).all() and not np.isfinite(np.mean(u.astype(float) ** 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = metrics.compute(result.arrays, sc, complete=False, error=result.error)
    assert m["overall"]["rms_control"] is None and m["complete"] is False


def test_second_sigint_skips_the_render_and_keeps_the_rest(tmp_path):
    pytest.importorskip("fptfc_mj.output.video")
    out = tmp_path / "run"
    run = Tty("run", str(PAPER), "--out", str(out), "--no-figures", "--no-report",
               "--horizon", str(LONG), *STAGED, cwd=tmp_path)
    run.wait_for_steps()
    run.p.send_signal(signal.SIGINT)
    run.wait_for("writing the outputs of what ran")
    run.wait_for("render:")              # the MP4's bar: inside the render
    run.p.send_signal(signal.SIGINT)
    rc, err = run.finish()
    assert rc == 130, err
    m = _json(out / "metrics.json")
    assert m["complete"] is False and m["error"].startswith("interrupted at t = ")
    assert m["timing"]["video"]["stopped"].startswith("interrupted while rendering")
    assert not (out / "paper.mp4").exists()
    assert int(trajectory.load(out / "trajectory.npz")["steps"]) > 0


# ------------------------------------------------------------ a full disk while the MP4 is written

def _used(path) -> int:
    st = os.statvfs(path)
    return (st.f_blocks - st.f_bfree) * st.f_frsize


@pytest.fixture
def tmpfs(tmp_path):
    """A real tmpfs mounted at tmp_path/disk (root only), unmounted after."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root (the file-size-limit test runs instead)")
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(disk)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def test_a_full_disk_while_the_mp4_is_written_exits_4_and_keeps_the_previous_run(tmpfs):
    """The issue's reproduction on a real tmpfs: a complete run, then a rerun into the same
    --out on a disk with room for everything but its MP4."""
    out = tmpfs / "r"
    base = ["run", str(PAPER), "--horizon", "1", "--no-figures", "--no-report", "--quiet",
            "--out", str(out)]
    first = _cli(*base, "--no-video", cwd=tmpfs.parent)
    assert first.communicate(timeout=300) and first.returncode == 0
    before = _files(out)
    used = _used(tmpfs)
    # room for the staged trajectory and model.xml (as large as the first run's) and
    # ~100 kB more: the 1 s MP4 at 1280x720 (~370 kB) does not fit
    size = (2 * used + 100_000 + 4095) // 4096 * 4096
    assert subprocess.run(["mount", "-o", f"remount,size={size}", str(tmpfs)]).returncode == 0
    second = _cli(*base, cwd=tmpfs.parent)
    _, err = second.communicate(timeout=300)
    assert second.returncode == 4, err
    assert error_lines(err) == [
        f"fptfc-mj: error: the disk is full writing {out}/paper.mp4: No space left on "
        "device; nothing was published (a previous run in the folder is kept)"]
    assert _files(out) == before
    assert sorted(p.name for p in tmpfs.iterdir()) == ["r"]


def test_a_file_size_limit_on_the_encoder_is_the_disks_error(tmp_path, monkeypatch,
                                                             restore_signals, capsys):
    """RLIMIT_FSIZE on the real ffmpeg (the way to fill a disk without root): its SIGXFSZ
    is EFBIG, exit 4, nothing published, the previous run kept."""
    import resource

    from fptfc_mj.output.video import encoder

    out = tmp_path / "r"
    base = ["run", str(PAPER), "--horizon", "0.5", "--no-figures", "--no-report", "--quiet",
            "--out", str(out)]
    assert cli.main(base + ["--no-video"]) == 0
    before = _files(out)
    popen = subprocess.Popen

    def limited(cmd, **kw):        # the encoder's ffmpeg (reading raw frames) only
        def limit():
            resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
        if "rawvideo" in cmd:
            return popen(cmd, preexec_fn=limit, **kw)
        return popen(cmd, **kw)

    monkeypatch.setattr(encoder.subprocess, "Popen", limited)
    capsys.readouterr()
    assert cli.main(base) == 4
    err = capsys.readouterr().err
    assert error_lines(err) == [
        f"fptfc-mj: error: an output could not be written writing {out}/paper.mp4: File too "
        "large; nothing was published (a previous run in the folder is kept)"]
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_a_full_disk_while_the_trajectory_is_written_beside_the_metrics_publishes_nothing(
        tmp_path, monkeypatch, restore_signals, capsys):
    """trajectory.npz is written in a thread beside the metrics: a full disk there (half a
    file written, then ENOSPC) is the command's one-line error naming the file, exit 4,
    after the metrics finished; nothing published, no staging folder left."""
    import errno

    out = tmp_path / "r"
    argv = ["run", str(PAPER), "--horizon", "0.5", "--no-video", "--no-figures",
            "--no-report", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 0
    before = _files(out)
    judged = []
    real_compute = runner.metrics.compute

    def compute(*args, **kwargs):
        judged.append(1)
        return real_compute(*args, **kwargs)

    def full(path, arrays):
        Path(path).write_bytes(b"PK" * 1000)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(runner.metrics, "compute", compute)
    monkeypatch.setattr(runner.log, "save", full)
    capsys.readouterr()
    assert cli.main(argv) == 4
    assert error_lines(capsys.readouterr().err) == [
        f"fptfc-mj: error: the disk is full writing {out}/trajectory.npz: No space left on "
        "device; nothing was published (a previous run in the folder is kept)"]
    assert judged == [1]
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


# ------------------------------------------------------------ signals while the outputs are written

@pytest.mark.parametrize("module,name,where", [
    ("fptfc_mj.trajectory", "save", "while writing the trajectory and computing the metrics"),
    ("fptfc_mj.output.metrics", "compute",
     "while writing the trajectory and computing the metrics"),
    ("fptfc_mj.output.manifest", "build", "while writing the outputs")])
def test_a_signal_while_the_outputs_are_written_shows_in_the_exit_code(
        module, name, where, tmp_path, monkeypatch, restore_signals, capsys):
    """A real SIGTERM to the command while it writes trajectory.npz, computes the metrics
    (the two beside each other) or writes the manifest: exit 143, the run published as
    incomplete beside the complete one before it (README, "Checking a scenario, exit
    codes")."""
    import importlib

    out = tmp_path / "r"
    argv = ["run", str(PAPER), "--horizon", "0.05", "--no-video", "--no-figures",
            "--no-report", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 0
    before = _files(out)
    target = importlib.import_module(module)
    real = getattr(target, name)

    sent = []

    def signalled(*args, **kwargs):
        if not sent:          # one signal (the manifest is built again for the incomplete run)
            sent.append(True)
            os.kill(os.getpid(), signal.SIGTERM)     # handled by the command's StopFlag
        return real(*args, **kwargs)

    monkeypatch.setattr(target, name, signalled)
    capsys.readouterr()
    assert cli.main(argv) == 143
    err = capsys.readouterr().err
    assert f"run incomplete: interrupted after the simulation, {where}" in err
    assert "Traceback" not in err
    assert _files(out) == before
    partial = tmp_path / "r.incomplete"
    m, man = _json(partial / "metrics.json"), _json(partial / "manifest.json")
    assert m["complete"] is False and man["complete"] is False
    assert m["error"].startswith(f"interrupted after the simulation, {where}")
    assert int(trajectory.load(partial / "trajectory.npz")["steps"]) == 50


# ------------------------------------------------------------ an error inside the simulation

class _FailsAtStep(FollowerController):
    """A follower controller (zero command) whose ``command`` raises a MuJoCo error at its
    31st call, as a MuJoCo error raised inside the loop reaches Python."""

    def __init__(self, scenario, n_followers: int):
        self.n, self.calls = n_followers, 0

    def reset(self, batch: int) -> None:
        self.s0_hat = np.zeros((batch, self.n, 2))
        self.s1_hat = np.zeros((batch, self.n, 2))
        self.calls = 0

    def observe(self, w):
        pass

    def broadcast(self):
        return self.s0_hat, self.s1_hat

    def command(self, ref, received=None):
        import mujoco

        self.calls += 1
        if self.calls > 30:
            raise mujoco.FatalError("mj_stackAlloc: insufficient memory (test)")
        return np.zeros_like(self.s0_hat)

    def advance(self, u, dt):
        pass

    def telemetry(self):
        return {}


def test_an_error_inside_the_simulation_keeps_what_ran_marked_incomplete(
        tmp_path, restore_signals, capsys):
    import fptfc_mj

    fptfc_mj.register_controller("fails_at_step_31", _FailsAtStep)
    out = tmp_path / "r"
    good = _quick(paper_with("horizon=0.05"), out)
    assert good.complete
    before = _files(out)
    argv = ["run", str(PAPER), "--horizon", "0.1", "--set", "controller.kind=fails_at_step_31",
            "--no-video", "--no-figures", "--quiet", "--out", str(out)]
    capsys.readouterr()
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == (
        "fptfc-mj: run incomplete: the simulation failed at t = 0.0300 s: controller.kind: "
        "the controller plug-in 'fails_at_step_31' raised in command(): FatalError: "
        f"mj_stackAlloc: insufficient memory (test); partial outputs in {out}.incomplete/ "
        "(complete: false)")
    assert "Traceback" not in err and _files(out) == before
    partial = tmp_path / "r.incomplete"
    m = _json(partial / "metrics.json")
    assert m["complete"] is False and m["error"].startswith("the simulation failed at t = ")
    assert _json(partial / "manifest.json")["complete"] is False
    assert (partial / "REPORT.md").is_file()
    assert int(trajectory.load(partial / "trajectory.npz")["steps"]) == 30


class _ResetFails(_FailsAtStep):
    def reset(self, batch: int) -> None:
        raise RuntimeError("no weights file")


def test_a_plugin_controller_whose_reset_raises_is_one_line_naming_it_exit_2(
        tmp_path, restore_signals, capsys):
    """reset() runs as the Simulation is built, before any step: like an exception of the
    plug-in's factory, one line naming the plug-in, exit 2, nothing written (it was a
    traceback, exit 1)."""
    import fptfc_mj

    fptfc_mj.register_controller("reset_fails", _ResetFails)
    out = tmp_path / "r"
    argv = ["run", str(PAPER), "--horizon", "0.05", "--set", "controller.kind=reset_fails",
            "--no-video", "--no-figures", "--quiet", "--out", str(out)]
    capsys.readouterr()
    assert cli.main(argv) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "fptfc-mj: error: controller.kind: the controller plug-in 'reset_fails' failed in "
        "reset(): RuntimeError: no weights file"]
    assert list(tmp_path.iterdir()) == []


class _DeltaFails:
    def __init__(self, spec, rows, dt, rng):
        self.shape = (len(rows), len(spec.axes))

    def delta(self, k, t, clean):
        if k >= 20:
            raise KeyError("no table row")
        return np.zeros(self.shape)


def test_a_plugin_attack_that_raises_mid_run_is_named_in_the_run_s_error(tmp_path):
    """The incomplete run's error names the attack plug-in whose delta() raised (it gave
    the exception alone); the exception keeps a note saying so in its traceback."""
    import fptfc_mj
    from fptfc_mj.studies import runner

    fptfc_mj.register_attack("delta_fails", _DeltaFails)
    sc = paper_with("horizon=0.05", "attacks=[{kind: delta_fails, target: actuator, "
                    "robots: [3], start: 0.0, stop: 1.0}]")
    result, _, _ = runner.simulate(sc, report=False, figures=False, progress=False)
    assert not result.complete
    assert result.error == ("the simulation failed at t = 0.0200 s: attacks.kind: the attack "
                            "plug-in 'delta_fails' raised in delta(): KeyError: 'no table row'")


def test_figures_of_an_empty_log_is_one_line_exit_2(tmp_path, restore_signals, capsys):
    out = tmp_path / "r"
    assert _quick(paper_with("horizon=0.02"), out).complete
    arrays = trajectory.load(out / "trajectory.npz")
    empty = {k: (v[:0] if v.ndim and v.shape[0] == arrays["t"].size and k not in
                 ("roles", "names") else v) for k, v in arrays.items()}
    empty["steps"] = np.array(0)
    trajectory.save(out / "trajectory.npz", empty)
    m = _json(out / "manifest.json")        # the digest made that of the emptied log
    m["files_sha256"]["trajectory.npz"] = sha256(out / "trajectory.npz")
    (out / "manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert cli.main(["figures", str(out)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"fptfc-mj: error: {out}/trajectory.npz: t: 0 sample(s); the figures need at least 1"]
    assert not (out / "figures").exists()
