"""Run a scenario end to end: step loop, then trajectory, model, metrics, video, figures,
REPORT.md and manifest, published atomically into the output folder."""

from __future__ import annotations

import dataclasses
import errno
import gc
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fptfc_mj import trajectory as log
from fptfc_mj.output import files, manifest, metrics
from fptfc_mj.scenario import Scenario
from fptfc_mj.sim.core import Simulation


@dataclass
class RunOutcome:
    folder: Path
    complete: bool
    error: str | None
    metrics: dict
    video: dict | None
    expectations: list = dataclasses.field(default_factory=list)


T_PHI_FACTORS = (0.5, 1.0, 1.5, 2.0)
"""Fig. 8's prescribed times, as multiples of the scenario's T_phi."""


def attack_free(sc: Scenario) -> Scenario:
    """The same scenario without its attacks (the reference of metrics.attack_effect)."""
    return dataclasses.replace(sc, attacks=())


def observer_flipped(sc: Scenario) -> Scenario:
    """The same scenario with ``observer.sees_attack`` the other way: REPORT.md's FDI
    verdict says how far the attack moves the followers under each observer model."""
    return dataclasses.replace(sc, observer=dataclasses.replace(
        sc.observer, sees_attack=not sc.observer.sees_attack))


def t_phi_scenarios(sc: Scenario, *, factors=T_PHI_FACTORS) -> list[tuple[float, Scenario]]:
    """Fig. 8's variants of ``sc``: (T_phi, the scenario with it), T_phi = T_phi(sc) x
    ``factors``, over the same horizon as ``sc`` (so that they step in one batch with it)."""
    T0 = sc.performance.T_phi
    return [(T0 * f, sc if f == 1.0 else dataclasses.replace(
        sc, performance=dataclasses.replace(sc.performance, T_phi=T0 * f))) for f in factors]


def t_phi_window(sc: Scenario, *, factors=T_PHI_FACTORS) -> int:
    """Control steps Fig. 8 shows: min(horizon, largest T_phi + 3 s)."""
    dt = sc.physics.timestep * sc.physics.control_divisor
    horizon = min(sc.horizon, max(sc.performance.T_phi * f for f in factors) + 3.0)
    return max(1, int(round(horizon / dt)))


def cut(arrays: dict, n: int) -> dict:
    """The first ``n`` samples of a run's arrays."""
    K = arrays["t"].size
    out = {k: (v[:n] if getattr(v, "ndim", 0) and v.shape[0] == K else v)
           for k, v in arrays.items()}
    out["steps"] = np.array(min(n, int(arrays["steps"])))
    return out


def t_phi_variants(sc: Scenario, arrays: dict | None = None, *, factors=T_PHI_FACTORS,
                   plant: str = "mujoco", runs: dict | None = None
                   ) -> list[tuple[float, dict, Scenario]]:
    """Fig. 8's runs of ``sc`` differing only in T_phi: (T_phi, arrays cut to
    :func:`t_phi_window`, scenario). ``arrays`` (a run of ``sc`` itself) stands in for the
    factor 1 run; ``runs`` maps T_phi to arrays already simulated (the runner's batch);
    the others are simulated here, together in one batch."""
    n = t_phi_window(sc, factors=factors)
    dt = sc.physics.timestep * sc.physics.control_divisor
    have = dict(runs or {})
    if arrays is not None:
        have[sc.performance.T_phi] = arrays
    todo = [(T, v) for T, v in t_phi_scenarios(sc, factors=factors) if T not in have]
    if todo:
        short = [dataclasses.replace(v, horizon=n * dt) for _, v in todo]
        results = Simulation(short, plant=plant).run()
        results = results if isinstance(results, list) else [results]
        for (T, _), r in zip(todo, results):
            have[T] = r.arrays
    return [(T, cut(have[T], n), dataclasses.replace(v, horizon=n * dt))
            for T, v in t_phi_scenarios(sc, factors=factors)]


def companions(sc: Scenario, *, report: bool, figures: bool) -> list[tuple[str, Scenario]]:
    """The runs a run folder takes besides ``sc`` itself, stepped in one batch with it:
    the attack-free reference of REPORT.md's attack effect and the run with the other
    observer model (:func:`observer_flipped`), and Fig. 8's T_phi variants."""
    out = []
    if report and sc.attacks:
        out.append(("attack_free", attack_free(sc)))
        out.append(("observer_flipped", observer_flipped(sc)))
    if figures:
        out += [(f"T_phi={T!r}", v) for T, v in t_phi_scenarios(sc) if v is not sc]
    return out


def simulate(sc: Scenario, *, plant: str = "mujoco", report: bool = True,
             figures: bool = True, progress: bool = True, stop_flag=None):
    """Run ``sc`` and its :func:`companions` in one batch: (its RunResult, the companions'
    arrays by name, or None where they did not complete, and the Simulation)."""
    extra = companions(sc, report=report, figures=figures)
    sim = Simulation([sc] + [v for _, v in extra], plant=plant,
                     threads=min(2, os.cpu_count() or 1))
    bar = _bar(sim.K, progress, "simulate")
    done = [0]

    def tick(n: int) -> None:
        bar.update(n - done[0]) if bar else None
        done[0] = n

    results = sim.run(progress=tick if bar else None, stop_flag=stop_flag)
    if bar:
        bar.close()
    results = results if isinstance(results, list) else [results]
    others = {name: (r.arrays if r.complete else None) for (name, _), r in zip(extra,
                                                                                results[1:])}
    main = results[0]
    if len(results) > 1:     # the loop time of the run itself, not of its companions
        main.loop_seconds = sim.loop_seconds / len(results)
    return main, others, sim


def run(sc: Scenario, out: Path, *, video: bool = True, figures: bool = True,
        report: bool = True, progress: bool = True, stop_flag=None, source: str | None = None,
        overrides: list[str] = (), plant: str = "mujoco", expectations=(),
        figure_formats: tuple[str, ...] = ("png",), dpi: int | None = None) -> RunOutcome:
    """Simulate ``sc`` on ``plant`` ("mujoco", "ode" or a registered plant) and write its
    outputs to ``out`` (see README, "Outputs").

    With ``report``, REPORT.md judges the paper's claims; when the scenario has attacks this
    takes one more run without them (the attack's effect is the difference). With
    ``figures``, Figures 1-16 go to ``out/figures/`` (Fig. 8 takes T_phi variants). Those
    runs step in one batch with the run itself (:func:`simulate`).

    A stop request (``stop_flag()`` true: SIGINT / SIGTERM) during the simulation ends it at
    that step; the partial run is still written, its MP4 and figures included. A request
    that comes after that (a second Ctrl-C, or the first one after the simulation finished)
    ends the MP4 and marks the run incomplete (see commands.common.StopFlag).

    ``expectations`` (fptfc_mj.studies.expect) are judged on the metrics at the end and
    recorded in metrics.json; the outcome lists the results.

    Raises OutputError before simulating when ``out`` holds something other than a run.
    """
    out = files.check_destination(out)
    result, others, sim = simulate(sc, plant=plant, report=report, figures=figures,
                                   progress=progress, stop_flag=stop_flag)
    staging = files.staging_dir(out)
    writing = None
    try:
        def write_run() -> dict:
            files.write_via(staging / "trajectory.npz", lambda tmp: log.save(tmp, result.arrays))
            files.write_text(staging / "model.xml", result.scene.xml)
            return metrics.compute(result.arrays, sc, loop_seconds=result.loop_seconds,
                                   complete=result.complete, error=result.error)

        # with a video, the trajectory, model and metrics are written while the frames
        # render (zlib and numpy release the GIL: ~2 s of the main job off its path)
        writing = _Beside(write_run) if video else None
        m = None if writing else write_run()
        complete, error = result.complete, result.error
        late_stop = _later(stop_flag)
        if not result.complete and progress and (video or figures):
            print("fptfc-mj: writing the outputs of what ran; Ctrl-C again skips the MP4 and "
                  "figures", file=sys.stderr, flush=True)

        def interrupt(reason: str) -> None:
            nonlocal complete, error
            complete, error = False, error or reason
            m["complete"], m["error"] = complete, error

        drawing = None
        if figures:
            variants = None
            if complete:
                runs = {v.performance.T_phi: others[name] for name, v in
                        companions(sc, report=False, figures=True) if others.get(name) is not None}
                variants = t_phi_variants(sc, result.arrays, plant=plant, runs=runs)
            # drawn while the frames render (another core), else here
            drawing = Figures(result.arrays, sc, staging / "figures", variants,
                              background=video, formats=figure_formats, dpi=dpi)
        stats = None
        if video:
            stats = _render(sc, sim.dt, result, staging, progress, late_stop)
            m = writing.result()
            writing = None
            m["timing"]["video"] = stats
            if stats.get("stopped"):
                interrupt(stats["stopped"])
        if report and result.complete and sc.attacks:
            clean = others.get("attack_free")
            if clean is not None:
                m["overall"].update(metrics.attack_effect(result.arrays, clean, sc))
                flipped = others.get("observer_flipped")
                if flipped is not None:
                    m["overall"].update(metrics.observer_models_effect(
                        result.arrays, flipped, clean, sc))
        if drawing is not None:
            if late_stop is not None and late_stop():
                drawing.cancel()
                interrupt("interrupted after the simulation; the figures still to come skipped")
            else:
                drawing.wait()
        judged = []
        if expectations:
            from fptfc_mj.studies import expect

            judged = expect.judge_all(list(expectations), m, sc.name)
            m["expectations"] = [expect.as_dict(r) for r in judged]
        files.write_json(staging / "metrics.json", m)
        if report:
            from fptfc_mj.output import report as rep

            rep.write(staging / "REPORT.md", m,
                      title=f"Claims of the paper on '{sc.name}' ({sc.controller.kind})")
        files.write_json(staging / "manifest.json", manifest.build(
            sc, staging, source=source, overrides=list(overrides), complete=complete,
            plant=plant))
        folder = files.publish(staging, out, complete=complete)
    except BaseException:
        import shutil

        if writing is not None:
            writing.join()
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return RunOutcome(folder, complete, error, m, stats, judged)


class _Beside:
    """``fn()`` run in a thread beside the caller; :meth:`result` waits and returns its
    value or raises what it raised."""

    def __init__(self, fn):
        import threading

        self._value = self._error = None
        self._thread = threading.Thread(target=self._run, args=(fn,), daemon=True,
                                        name="fptfc-write-run")
        self._thread.start()

    def _run(self, fn) -> None:
        try:
            self._value = fn()
        except BaseException as exc:  # noqa: BLE001  (raised again by result())
            self._error = exc

    def join(self) -> None:
        self._thread.join()

    def result(self):
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


class Figures:
    """Figures 1-16 of a run drawn into ``folder``: in a child process when ``background``
    (the parent renders the MP4 meanwhile; :meth:`wait` joins it and raises what it raised),
    else at once."""

    def __init__(self, arrays: dict, sc: Scenario, folder: Path, variants, *,
                 background: bool, formats: tuple[str, ...] = ("png",), dpi: int | None = None):
        self.process = None
        options = {"formats": tuple(formats), "dpi": dpi}
        if not background or (os.cpu_count() or 1) < 2:
            _draw(arrays, sc, folder, variants, options)
            return
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.receive, send = ctx.Pipe(duplex=False)
        self.process = ctx.Process(target=_draw_child, args=(send, arrays, sc, folder,
                                                             variants, options), daemon=True)
        self.process.start()
        send.close()

    def wait(self) -> None:
        if self.process is None:
            return
        failure = self.receive.recv() if self.receive.poll(None) else None
        self.process.join()
        if failure is None and self.process.exitcode != 0:
            failure = f"the figures' process ended with exit code {self.process.exitcode}"
        if failure:
            raise RuntimeError(f"drawing the figures failed: {failure}")

    def cancel(self) -> None:
        if self.process is not None and self.process.is_alive():
            self.process.terminate()
            self.process.join()


def _draw(arrays, sc, folder, variants, options: dict) -> None:
    from fptfc_mj.output import figures as figs

    dpi = figs.DPI if options.get("dpi") is None else options["dpi"]
    figs.draw_all(arrays, sc, folder, variants=variants, formats=options["formats"], dpi=dpi)


def _draw_child(send, arrays, sc, folder, variants, options) -> None:
    """The figures' child process: draw, then send None, or the failure as one line."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent counts the user's Ctrl-C
    try:
        import fptfc_mj  # noqa: F401  (MUJOCO_GL first)

        _draw(arrays, sc, folder, variants, options)
        send.send(None)
    except BaseException as exc:  # noqa: BLE001  (reported to the parent, which raises)
        send.send(f"{type(exc).__name__}: {exc}")
    finally:
        send.close()


def _later(stop_flag):
    """A stop flag for the stages after the simulation: it fires on a request that comes
    after now. A flag that counts requests (commands.common.StopFlag) fires on the next
    one; a plain callable fires if it was not already true (None if it was)."""
    if stop_flag is None:
        return None
    seen = getattr(stop_flag, "count", None)
    if seen is not None:
        return lambda: stop_flag.count > seen
    return None if stop_flag() else stop_flag


class _RenderStopped(Exception):
    """Raised from the render's per-frame callback when a stop was requested."""


def _render(sc: Scenario, dt: float, result, staging: Path, progress: bool, stop_flag) -> dict:
    """Write the MP4 of the logged trajectory; a stop request ends it at the current frame.

    Only the leading rows with finite positions are rendered (a run stopped for a
    non-finite state logs that state as its last row). When a stop ends the render, the
    frames written so far stay in the MP4 if it decodes, and the returned stats carry
    ``stopped``.
    """
    from fptfc_mj.output.video import write_video

    arrays = finite_prefix(result.arrays)
    if arrays["t"].size < 2:
        return {"frames": 0, "skipped": f"{arrays['t'].size} finite sample(s): too few to "
                "render"}
    v = sc.video
    vbar = _bar(int(arrays["t"].size * dt * v.fps), progress, "render")
    frames = [0]

    def on_frame(n: int) -> None:
        frames[0] += 1
        if vbar:
            vbar.update(1)
        if stop_flag is not None and stop_flag():
            raise _RenderStopped

    path = staging / f"{sc.name}.mp4"
    stopped = False
    try:
        stats = write_video(path, result.scene.xml, arrays, width=v.width, height=v.height,
                            fps=v.fps, camera=v.camera, trail=v.trail, horizon=sc.horizon,
                            progress=on_frame, inset=v.inset)
    except _RenderStopped:
        stopped = True
    except (KeyboardInterrupt, MemoryError):
        raise
    except OSError as exc:
        if exc.errno in DISK_ERRNOS:
            raise  # the disk, not rendering: the CLI's exit 4
        return _render_failed(path, exc)
    except Exception as exc:  # no working EGL, a MuJoCo renderer or ffmpeg error
        return _render_failed(path, exc)
    finally:
        if vbar:
            vbar.close()
    if not stopped:
        return dict(stats or {})
    # The writer was abandoned mid-file: once nothing refers to it, closing it (its
    # finaliser) makes ffmpeg write the index. A file that still does not decode is removed.
    gc.collect()
    playable = path.exists() and _decodes(path)
    if path.exists() and not playable:
        path.unlink()
    return {"stopped": f"interrupted while rendering, after {frames[0]} frames",
            "frames": frames[0], "file": path.name if playable else None}


DISK_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def _render_failed(path: Path, exc: BaseException) -> dict:
    """The MP4 could not be made: the partial file goes, the run keeps every other output,
    and metrics.json's timing.video.failed says why."""
    gc.collect()
    if path.exists():
        path.unlink()
    first = (str(exc).strip().splitlines() or [""])[0][:300]
    return {"frames": 0, "file": None,
            "failed": f"rendering failed ({type(exc).__name__}: {first}) with MUJOCO_GL="
                      f"{os.environ.get('MUJOCO_GL')}; EGL needs a GPU driver or Mesa's EGL"}


def _decodes(path: Path) -> bool:
    """Whether ffmpeg decodes ``path`` to at least one frame."""
    import imageio_ffmpeg

    try:
        return imageio_ffmpeg.count_frames_and_secs(str(path))[0] > 0
    except (RuntimeError, OSError):
        return False


PER_ROBOT_STATIC = ("roles", "names")


def finite_prefix(arrays: dict) -> dict:
    """``arrays`` cut to the rows before the first non-finite true position."""
    bad = ~np.isfinite(arrays["pos"]).all(axis=(1, 2))
    n = int(np.argmax(bad)) if bad.any() else bad.size
    if n == bad.size:
        return arrays
    out = {k: (v if k in PER_ROBOT_STATIC or k == "steps" else v[:n]) for k, v in arrays.items()}
    out["steps"] = np.array(n)
    return out


def _bar(total: int, enabled: bool, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step" if desc == "simulate" else "frame",
                file=sys.stderr, dynamic_ncols=True, leave=False, disable=None)
