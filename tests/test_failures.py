"""Divergence, interrupts, atomic outputs and determinism of real runs (short horizons)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fptfc_mj import cli, trajectory
from fptfc_mj.errors import OutputError
from fptfc_mj.paths import ROOT
from fptfc_mj.sim.core import Simulation
from fptfc_mj.studies import runner
from tests.conftest import PAPER, paper_with

UNSTABLE = "observer.y1=3000"      # y1 dt = 3: the Euler observer's error grows 2x per step
SLOW_DIVERGENCE = "observer.y1=2010"    # |1 - y1 dt| = 1.01: diverges at t = 0.825 s
#: seconds from "simulating" to well inside the loop of a LONG staged run: the start-up
#: after that line (building the scene, loading the compiled kernels: ~0.4 s more than the
#: numpy path, ~1 s more at a load of 10 on two cores, measured; more while a suite runs
#: beside it at a load of 5) must have passed
STARTUP = 4.0
LONG = 120
"""Horizon (s) of the runs a signal interrupts: at least ~8 s of loop even on a quiet
machine, so the signal sent STARTUP s after start lands in it (with STAGED: ~80 µs a step;
a fused run of the paper scenario takes ~12 µs a step, and asks its stop flag every 500
steps: ``test_stop_flag_ends_a_fused_run_after_that_chunk``)."""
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
    p = _cli("run", str(PAPER), "--out", str(out), "--no-figures", "--no-report",
             "--horizon", str(LONG), *STAGED, *(SMALL_VIDEO if video else ("--no-video",)),
             cwd=tmp_path)
    first = p.stderr.readline()                 # printed once the scenario is loaded
    assert "simulating" in first, first
    time.sleep(STARTUP)                         # into the loop (20 s take several seconds)
    p.send_signal(sig)
    _, err = p.communicate(timeout=300)
    assert p.returncode == code, err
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


def test_stop_flag_ends_a_fused_run_after_that_chunk():
    """Asked after step 1 (a flag already set stops a run there, as through the stages),
    then at steps 500, 1000, ..."""
    from fptfc_mj.sim import fused

    calls = []
    sim = Simulation(paper_with("horizon=2.0"))
    result = sim.run(stop_flag=lambda: calls.append(1) or len(calls) >= 3)
    if sim.stepping != "fused":
        pytest.skip(sim.stepping)
    steps = 2 * fused.CHUNK             # asked at steps 1, CHUNK and 2 CHUNK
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
    polls = []

    def stop():                      # the loop polls once per step (500), one check after it,
        polls.append(1)              # then once per rendered frame
        return len(polls) > 500 + 1 + 10

    outcome = _quick(sc, tmp_path / "v", video=True, stop_flag=stop)
    assert not outcome.complete and outcome.error == "interrupted while rendering, after 11 frames"
    m = _json(outcome.folder / "metrics.json")
    assert m["complete"] is False and m["timing"]["video"]["frames"] == 11
    assert m["timing"]["video"]["file"] == "paper.mp4"
    assert _json(outcome.folder / "manifest.json")["complete"] is False
    assert _mp4_frames(outcome.folder / "paper.mp4") == 11
    assert fake.arrays["t"].size == 500


def test_the_reference_and_T_phi_runs_step_in_one_batch_with_the_run():
    """REPORT.md's attack-free reference and its run with the other observer model, and
    Fig. 8's variants are companions of the run in one batch; each equals its own separate
    run (a second code path, batch 1)."""
    sc = paper_with("horizon=0.2", "attacks[0].start=0.05")   # report needs two more runs
    main, others, sim = runner.simulate(sc, report=True, figures=True, progress=False)
    assert sim.B == 1 + 2 + len(runner.T_PHI_FACTORS) - 1
    alone = Simulation(sc).run().arrays
    clean = Simulation(runner.attack_free(sc)).run().arrays
    flipped = Simulation(runner.observer_flipped(sc)).run().arrays
    assert not runner.observer_flipped(sc).observer.sees_attack
    for name in ("pos", "pos_hat", "u_applied", "attack"):
        np.testing.assert_allclose(main.arrays[name], alone[name], rtol=0, atol=1e-12)
        np.testing.assert_allclose(others["attack_free"][name], clean[name], rtol=0, atol=1e-12)
        np.testing.assert_allclose(others["observer_flipped"][name], flipped[name], rtol=0,
                                   atol=1e-12)
    assert np.abs(main.arrays["attack"]).max() > 0 and np.abs(clean["attack"]).max() == 0
    assert np.nanmax(np.abs(flipped["pos_hat"] - alone["pos_hat"])) > 0   # observers differ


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
    cut = runner.finite_prefix(arrays)
    assert cut["t"].tolist() == [0.0, 1.0] and cut["pos"].shape == (2, 3, 2)
    assert cut["roles"] is arrays["roles"] and cut["names"].size == 3 and cut["steps"] == 2
    assert runner.finite_prefix({**arrays, "pos": np.zeros((4, 3, 2))})["t"].size == 4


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
    polls = []
    outcome = _quick(sc, tmp_path / "v", video=True,
                     stop_flag=lambda: polls.append(1) or len(polls) > 500 + 1 + 3)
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
    assert names == ["REPORT.md", "figures", "manifest.json", "metrics.json", "model.xml",
                     "trajectory.npz"]
    assert len(list((outcome.folder / "figures").glob("*.png"))) >= 10


def test_divergence_on_the_ode_plant_is_caught_before_inf():
    """The ODE plant raises no warnings: the loop's own test stops it, naming a robot."""
    result = Simulation(paper_with("horizon=1", UNSTABLE), plant="ode").run()
    assert not result.complete and result.arrays["t"].size < 1000
    assert result.error.startswith("diverged at t = ")
    assert "of follower_" in result.error and "overflows a float" in result.error
    assert np.isfinite(result.arrays["u_applied"]).all()


def test_second_sigint_skips_the_render_and_keeps_the_rest(tmp_path):
    pytest.importorskip("fptfc_mj.output.video")
    out = tmp_path / "run"
    p = _cli("run", str(PAPER), "--out", str(out), "--no-figures", "--no-report", "--horizon",
             str(LONG), *STAGED, cwd=tmp_path)
    assert "simulating" in p.stderr.readline()
    time.sleep(STARTUP)
    p.send_signal(signal.SIGINT)
    while "writing the outputs of what ran" not in (line := p.stderr.readline()):
        assert line, "the run ended without announcing its outputs"
    time.sleep(0.5)                      # inside a 1280x720 render of >= 1.5 s of frames
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 130, err
    m = _json(out / "metrics.json")
    assert m["complete"] is False and m["error"].startswith("interrupted at t = ")
    assert m["timing"]["video"]["stopped"].startswith("interrupted while rendering")
    assert not (out / "paper.mp4").exists()
    assert int(trajectory.load(out / "trajectory.npz")["steps"]) > 0
