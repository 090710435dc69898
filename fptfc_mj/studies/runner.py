"""Run a scenario end to end into its run folder, one phase after another (:class:`RunFolder`):
simulate, write, judge, draw, render, publish."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import shutil
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from fptfc_mj import trajectory as log
from fptfc_mj.output import files, manifest, metrics
from fptfc_mj.scenario import Scenario
from fptfc_mj.scenario.derived import check_horizon
from fptfc_mj.sim.core import Simulation
from fptfc_mj.studies import companions as extra_runs
from fptfc_mj.studies.drawing import Drawing
from fptfc_mj.studies.feedback import Feedback
from fptfc_mj.studies.render import render

PHASES = ("simulate", "write", "judge", "draw", "render", "publish")
"""The phases of a run folder, each timed into ``metrics.json``'s ``timing.phases``."""


@dataclass
class RunOutcome:
    """What :func:`run` wrote: the folder it published, whether the run is complete (and
    why not), its metrics, the video's stats and the judged expectations."""

    folder: Path
    complete: bool
    error: str | None
    metrics: dict
    video: dict | None
    expectations: list = dataclasses.field(default_factory=list)


def run(sc: Scenario, out: Path, *, video: bool = True, figures: bool = True,
        report: bool = True, progress: bool = True, stop_flag=None, source: str | None = None,
        overrides: list[str] = (), plant: str = "mujoco", expectations=(),
        figure_formats: tuple[str, ...] = ("png",), dpi: int | None = None) -> RunOutcome:
    """Simulate ``sc`` on ``plant`` ("mujoco", "ode" or a registered plant) and write its
    run folder ``out`` (see README, "Outputs", and :class:`RunFolder`).

    With ``report``, REPORT.md judges the paper's claims; when the scenario has attacks this
    takes one more run without them (the attack's effect is the difference). With
    ``figures``, Figures 1-16 go to ``out/figures/`` (Fig. 8 takes T_phi variants). Those
    runs step with the run itself or after it (:func:`simulate`). ``expectations``
    (fptfc_mj.studies.expect) are judged on the metrics at the end and recorded in
    metrics.json; the outcome lists the results. ``progress`` shows a status line per phase
    and bars on a terminal.

    Raises ScenarioError when the horizon holds no control step and OutputError when
    ``out`` holds something other than a run, both before simulating; OSError when an
    output cannot be written (nothing is published then).
    """
    return RunFolder(sc, out, video=video, figures=figures, report=report, plant=plant,
                     progress=progress, stop_flag=stop_flag, source=source,
                     overrides=overrides, expectations=expectations,
                     figure_formats=figure_formats, dpi=dpi).run()


def simulate(sc: Scenario, *, plant: str = "mujoco", report: bool = True,
             figures: bool = True, progress: bool = True, stop_flag=None,
             feedback: Feedback | None = None):
    """Run ``sc`` and its companions (:func:`fptfc_mj.studies.companions.companions`): (its
    RunResult, the companions' arrays by name, or None where they did not complete, and
    the run's Simulation).

    A run that steps compiled (:attr:`Simulation.stepping`) runs alone, then each companion
    alone, Fig. 8's over their window only (the paper's scenario: 3.9 s for the five runs,
    against 12.3 s in one batch over the horizon, measured at a load of 5 on two cores); a
    run through the stage methods steps in one batch with them (paper_realistic: 14.6 s,
    against 21.0 s one by one). A stop request while a companion runs leaves the run
    itself incomplete (what REPORT.md and Fig. 8 compare it with is missing). Every
    Simulation here is ``compiled="auto"`` (:func:`fptfc_mj.sim.core.compiled_path`): a
    run of fewer than ``AUTO_COMPILED_STEPS`` (2000) physics steps steps on the numpy path
    and never imports numba.

    An exception the simulation raises while stepping (a MuJoCo error in the compiled
    loop, a plug-in controller's) ends it there: the steps done so far are kept and every
    variant still running is marked incomplete with that error (:func:`failed_results`).
    """
    feedback = feedback or Feedback(progress)
    extra = extra_runs.companions(sc, report=report, figures=figures)
    feedback.status("preparing the simulation (the scene, the compiled kernels)")
    sim = Simulation(sc, plant=plant, compiled="auto")
    if extra and sim.stepping != "compiled":
        sim = Simulation([sc] + [v for _, v in extra], plant=plant, compiled="auto",
                         threads=min(2, os.cpu_count() or 1))
        results = _stepped(sim, feedback, stop_flag)    # loop_seconds: each one's share
        return results[0], {name: (r.arrays if r.complete else None)
                            for (name, _), r in zip(extra, results[1:])}, sim
    (main,) = _stepped(sim, feedback, stop_flag)
    others: dict = {}
    if main.complete and extra:
        feedback.status("the runs REPORT.md and Fig. 8 compare it with, one by one")
    for name, v in extra if main.complete else ():
        if name != "attack_free":            # Fig. 8 shows their first seconds only
            v = dataclasses.replace(v, horizon=extra_runs.t_phi_window(sc) * sim.dt)
        (r,) = _stepped(Simulation(v, plant=plant, scene=sim.scene, compiled="auto"), None,
                        stop_flag)
        others[name] = r.arrays if r.complete else None
        if not r.complete and stop_flag is not None and stop_flag():
            what = ("the attack-free reference run" if name == "attack_free" else
                    f"Fig. 8's run at {name}")
            main = dataclasses.replace(main, complete=False, error=f"interrupted in {what} "
                                       f"({r.error}); the run itself is complete")
            break
    return main, others, sim


def _stepped(sim: Simulation, feedback: Feedback | None, stop_flag) -> list:
    """``sim.run`` (with a bar on a terminal) as a list of RunResults; an exception while
    stepping becomes :func:`failed_results`."""
    bar = None if feedback is None else feedback.bar(sim.K, "simulate", "step")
    done = [0]

    def tick(n: int) -> None:
        bar.update(n - done[0])
        done[0] = n

    start = time.perf_counter()
    try:
        results = sim.run(progress=tick if bar is not None else None, stop_flag=stop_flag)
        return results if isinstance(results, list) else [results]
    except Exception as exc:  # noqa: BLE001  (what ran is kept, marked incomplete)
        return failed_results(sim, exc, time.perf_counter() - start)
    finally:
        if bar is not None:
            bar.close()


def failed_results(sim: Simulation, exc: Exception, seconds: float) -> list:
    """Every variant's RunResult after ``sim.run`` raised ``exc`` ``seconds`` into the
    loop: the steps each had done, and those still running marked incomplete with
    ``exc`` (a variant that had already stopped keeps its own error). Raises ``exc``
    again when not even that can be read."""
    try:
        results = sim.results()
    except Exception:  # noqa: BLE001
        raise exc from None
    what = (str(exc).strip().splitlines() or [""])[0][:300]
    out = []
    for r in results:
        r = dataclasses.replace(r, loop_seconds=seconds / len(results))
        if r.error is None:
            t = int(r.arrays["steps"]) * sim.dt
            where = getattr(exc, "raised_in", None)    # a plug-in's own code raised
            r = dataclasses.replace(r, complete=False, error=f"the simulation failed at t = "
                                    f"{t:.4f} s: {where + ': ' if where else ''}"
                                    f"{type(exc).__name__}: {what}")
        out.append(r)
    return out


class RunFolder:
    """One run folder, written phase by phase into a staging folder beside ``out`` and
    then published (:func:`fptfc_mj.output.files.publish`):

    1. ``simulate``: the run and its companions, REPORT.md's attack-free reference and
       Fig. 8's T_phi variants (:func:`simulate`);
    2. ``write``: ``trajectory.npz`` (its SHA-256 taken as it is written) and
       ``model.xml``, in a thread beside ``judge`` (zlib, the hash and the file writes
       release the GIL, as the metrics' array code does): the two overlap on a second
       core, and their times in ``timing.phases`` overlap too;
    3. ``judge``: the metrics, and the attack's effect against the reference run;
    4. ``draw``: Figures 1-16 and their INDEX.md. With an MP4 to render and a second
       core, in a child process started by module path right after the simulation, so
       that they draw while this process writes, judges and renders; else here, in turn;
    5. ``render``: the MP4;
    6. ``publish``: the expectations, REPORT.md, manifest.json and metrics.json (with each
       phase's wall time in ``timing.phases``, s), then the folder renamed into place.

    A stop request (``stop_flag()`` true: SIGINT / SIGTERM) during the simulation ends it at
    that step; the partial run is still written, its MP4 and figures included. A request
    that comes after the simulation ended (a second Ctrl-C, or the first one after it
    finished) skips the draw and render still to come (an MP4 being rendered ends at its
    frame, figures being drawn are cancelled), writes the rest and marks the run
    incomplete (see commands.common.StopFlag). Nothing of this needs the caller's
    ``if __name__ == "__main__":`` guard.
    """

    def __init__(self, sc: Scenario, out: Path, *, video: bool = True, figures: bool = True,
                 report: bool = True, plant: str = "mujoco", progress: bool = True,
                 stop_flag=None, source: str | None = None, overrides=(), expectations=(),
                 figure_formats: tuple[str, ...] = ("png",), dpi: int | None = None):
        check_horizon(sc)
        self.out = files.check_destination(out, kind="run")
        self.sc, self.plant, self.stop_flag = sc, plant, stop_flag
        self.video, self.figures, self.report = video, figures, report
        self.source, self.overrides = source, list(overrides)
        self.expectations = list(expectations)
        self.formats, self.dpi = tuple(figure_formats), dpi
        self.feedback = Feedback(progress)
        self.progress = progress
        self.timing: dict[str, float] = {}
        self.staging: Path | None = None
        self.drawing: Drawing | None = None
        self.video_stats: dict | None = None
        self.complete, self.error = True, None
        self._late = None
        self._writer: _Beside | None = None
        self.sha256: dict[str, str] = {}

    # ------------------------------------------------------------------ the phases
    def run(self) -> RunOutcome:
        """Every phase in turn; the staging folder (and a figures process) go on failure."""
        self.simulate()
        self.staging = files.staging_dir(self.out)
        try:
            beside = self.figures and self.video and (os.cpu_count() or 1) >= 2
            if beside:
                self.draw(beside=True)
            self.write()
            self.judge()
            self.finish_writing()
            if self.figures and not beside:
                self.draw(beside=False)
            if self.video:
                self.render()
            if self.drawing is not None:
                self.finish_drawing()
            return self.publish()
        except OSError as exc:
            self._discard()
            raise self._where(exc) from None
        except BaseException:
            self._discard()
            raise

    def simulate(self) -> None:
        with self._phase("simulate"):
            self.result, self.others, self.sim = simulate(
                self.sc, plant=self.plant, report=self.report, figures=self.figures,
                stop_flag=self.stop_flag, feedback=self.feedback)
        self.complete, self.error = self.result.complete, self.result.error
        self._late = _later(self.stop_flag)
        if hasattr(self.stop_flag, "simulation_ended"):   # a signal now counts as the second
            self.stop_flag.simulation_ended()
        if not self.complete and self.progress and (self.video or self.figures):
            print("fptfc-mj: writing the outputs of what ran; Ctrl-C again skips the MP4 and "
                  "figures", file=sys.stderr, flush=True)

    def write(self) -> None:
        """Start writing trajectory.npz and model.xml in a thread (:meth:`finish_writing`
        joins it)."""
        self.feedback.status("writing trajectory.npz and model.xml (beside the metrics)")
        self._writer = _Beside(self._write, "fptfc-mj: write")

    def _write(self) -> None:
        with self._phase("write"):
            self.sha256["trajectory.npz"] = files.write_via(
                self.staging / "trajectory.npz", lambda tmp: log.save(tmp, self.result.arrays))
            files.write_text(self.staging / "model.xml", self.result.scene.xml)

    def finish_writing(self) -> None:
        """Wait for the write phase; what it raised is raised here. A stop that came
        during it or the judge phase beside it is seen here."""
        writer, self._writer = self._writer, None
        writer.join()
        self._stopped("while writing the trajectory and computing the metrics")

    def judge(self) -> None:
        with self._phase("judge", "computing the metrics"):
            r = self.result
            self.m = metrics.compute(r.arrays, self.sc, loop_seconds=r.loop_seconds,
                                     complete=r.complete, error=r.error)
            clean = self.others.get("attack_free")
            if self.report and r.complete and self.sc.attacks and clean is not None:
                effects = [metrics.attack_effect(r.arrays, clean, self.sc)]
                flipped = self.others.get("observer_flipped")
                if flipped is not None:
                    effects.append(metrics.observer_models_effect(r.arrays, flipped, clean,
                                                                  self.sc))
                for effect in effects:
                    self.m["overall"].update(effect)
                    self.m["null_reasons"].update(metrics.effect_reasons(effect))

    def draw(self, *, beside: bool) -> None:
        if self._stopped("before the figures") or self.result.arrays["t"].size == 0:
            return          # (a simulation that failed at its first step has nothing to draw)
        where = "beside the MP4, in a child process" if beside else "here"
        with self._phase("draw", f"drawing Figures 1-16 ({where})"):
            variants = None
            if self.result.complete:
                runs = {v.performance.T_phi: self.others[name] for name, v in
                        extra_runs.companions(self.sc, report=False, figures=True)
                        if self.others.get(name) is not None}
                variants = extra_runs.t_phi_variants(self.sc, self.result.arrays,
                                                     plant=self.plant, runs=runs)
            self.drawing = Drawing(self.result.arrays, self.sc, self.staging / "figures",
                                   variants, formats=self.formats, dpi=self.dpi,
                                   beside=beside, complete=self.result.complete)

    def render(self) -> None:
        if self._stopped("before the MP4"):
            return
        with self._phase("render"):
            self.feedback.status("rendering the MP4")
            self.video_stats = render(self.sc, self.sim.dt, self.result.scene.xml,
                                      self.result.arrays, self.staging,
                                      feedback=self.feedback, stop_flag=self._late)
        if self.video_stats.get("stopped"):
            self._incomplete(self.video_stats["stopped"])

    def finish_drawing(self) -> None:
        """Wait for a figures process (a stop cancels it); its own time is ``draw``'s."""
        start = time.perf_counter()
        if self.drawing.running():
            self.feedback.status("waiting for the figures")
        finished = self.drawing.wait(stop_flag=self._late)
        self.timing["draw_wait"] = time.perf_counter() - start
        if self.drawing.seconds is not None:
            self.timing["draw"] = self.drawing.seconds
        if not finished:
            self._incomplete("interrupted after the simulation; the figures still to come "
                             "skipped")

    def publish(self) -> RunOutcome:
        self._stopped("while writing the outputs")
        start = time.perf_counter()
        self.feedback.status("writing " + ("REPORT.md, " if self.report else "")
                             + f"manifest.json and metrics.json into {self.out}/")
        if self.video_stats is not None:
            self.m["timing"]["video"] = self.video_stats
        before = (self.complete, self.error)
        judged = self._records()
        self._stopped("while writing the outputs")
        if (self.complete, self.error) != before:   # a stop came while they were written
            judged = self._records()
        self.timing["publish"] = time.perf_counter() - start
        self.m["timing"]["phases"] = {name: self.timing[name] for name in
                                      (*PHASES, "draw_wait") if name in self.timing}
        files.write_json(self.staging / "metrics.json", self.m)
        folder = files.publish(self.staging, self.out, complete=self.complete)
        return RunOutcome(folder, self.complete, self.error, self.m, self.video_stats, judged)

    def _records(self) -> list:
        """The expectations judged, REPORT.md and manifest.json, as the run stands now."""
        m = self.m
        m["complete"], m["error"] = self.complete, self.error
        judged = []
        if self.expectations:
            from fptfc_mj.studies import expect

            judged = expect.judge_all(self.expectations, m, self.sc.name)
            m["expectations"] = [expect.as_dict(r) for r in judged]
        if self.report:
            from fptfc_mj.output import report as rep

            rep.write(self.staging / "REPORT.md", m, title=f"Claims of the paper on "
                      f"'{self.sc.name}' ({self.sc.controller.kind})",
                      figures=(self.staging / "figures" / "INDEX.md").is_file())
        files.write_json(self.staging / "manifest.json", manifest.build(
            self.sc, self.staging, source=self.source, overrides=self.overrides,
            complete=self.complete, plant=self.plant, hashed=self.sha256))
        return judged

    # ------------------------------------------------------------------ helpers
    def _discard(self) -> None:
        """The staging folder (and a figures process) go: nothing is published."""
        if self.drawing is not None:
            self.drawing.cancel()
        if self._writer is not None:        # its files go with the folder, once written
            self._writer.wait()
        shutil.rmtree(self.staging, ignore_errors=True)

    def _where(self, exc: OSError) -> OSError:
        """``exc`` naming the file in the destination folder rather than in the staging
        folder, without a temporary name's decoration."""
        try:
            rel = Path(exc.filename).relative_to(self.staging)
        except (TypeError, ValueError):
            return exc
        name = re.sub(r"^\.(.+?)(\.\d+\.[0-9a-f]+\.tmp|\.partial)$", r"\1", rel.name)
        shown = self.out / rel.parent / name
        return OSError(exc.errno, exc.strerror, str(shown))

    @contextlib.contextmanager
    def _phase(self, name: str, status: str | None = None):
        if status is not None:
            self.feedback.status(status)
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timing[name] = self.timing.get(name, 0.0) + time.perf_counter() - start

    def _stopped(self, where: str) -> bool:
        """Whether a stop came after the simulation; the first one seen marks the run
        incomplete, saying ``where`` it came and what it skips."""
        if self._late is None or not self._late():
            return False
        skipped = [what for what, todo in (
            ("the MP4", self.video and self.video_stats is None),
            ("the figures", self.figures and self.drawing is None)) if todo]
        self._incomplete(f"interrupted after the simulation, {where}"
                         + (f"; {' and '.join(skipped)} skipped" if skipped else ""))
        return True

    def _incomplete(self, reason: str) -> None:
        if self.complete:
            self.complete, self.error = False, reason
        elif self.error is None:
            self.error = reason


class _Beside:
    """``fn()`` in a thread of its own, started at once; :meth:`join` waits for it and
    raises what it raised."""

    def __init__(self, fn, name: str):
        self._fn, self._raised = fn, None
        self._thread = threading.Thread(target=self._body, name=name, daemon=True)
        self._thread.start()

    def _body(self) -> None:
        try:
            self._fn()
        except BaseException as exc:  # noqa: BLE001  (raised again by join)
            self._raised = exc

    def wait(self) -> None:
        self._thread.join()

    def join(self) -> None:
        self.wait()
        if self._raised is not None:
            raise self._raised


def _later(stop_flag):
    """A stop flag for the phases after the simulation: it fires on a request that comes
    after now. A flag that counts requests (commands.common.StopFlag) fires on the next
    one; a plain callable fires if it was not already true (None if it was)."""
    if stop_flag is None:
        return None
    seen = getattr(stop_flag, "count", None)
    if seen is not None:
        return lambda: stop_flag.count > seen
    return None if stop_flag() else stop_flag
