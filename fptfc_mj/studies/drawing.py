"""The draw phase of a run folder: Figures 1-16, drawn here or by a child process.

The child is ``python -m fptfc_mj.output.figures`` (the same interpreter, the same
package first on its path), started by module path: unlike a ``multiprocessing`` spawn it
never re-imports the caller's ``__main__``, so a script or notebook calling
``run_scenario`` needs no ``if __name__ == "__main__":`` guard. It gets its job through a
pipe (a pickle of the arrays, the scenario and Fig. 8's variants, written by a thread so
that this process goes on at once), runs in its own session (a Ctrl-C at the terminal
reaches this process only, which counts it and cancels the child) at a lower priority (the
render beside it is the job's critical path), and answers one JSON line. Its stderr goes
to an anonymous temporary file, read when it fails.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import fptfc_mj
from fptfc_mj.scenario import Scenario

CHILD = "fptfc_mj.output.figures"
"""The module the child process runs."""
NICE = 10
"""Priority the child gives up (``--nice``): the render beside it comes first."""
POLL_SECONDS = 0.05
"""How often :meth:`Drawing.wait` asks the stop flag."""


class Drawing:
    """Figures 1-16 of one run drawn into ``folder``: in a child process when ``beside``
    (:meth:`wait` joins it, :meth:`cancel` ends it), else at once, here.

    Args:
        arrays: the run's trajectory arrays.
        sc: its scenario.
        folder: the figures' folder (created).
        variants: Fig. 8's (T_phi, arrays, scenario), or None.
        formats, dpi, complete: as :func:`fptfc_mj.output.figures.draw_all` (dpi None: its
            default).
        beside: draw in a child process while the caller goes on.
    """

    def __init__(self, arrays: dict, sc: Scenario, folder: Path, variants, *,
                 formats: tuple[str, ...] = ("png",), dpi: int | None = None,
                 beside: bool = False, complete: bool = True):
        from fptfc_mj.output.figures import DPI

        self.job = {"arrays": arrays, "scenario": sc, "folder": Path(folder),
                    "variants": variants, "formats": tuple(formats),
                    "dpi": DPI if dpi is None else int(dpi), "complete": bool(complete)}
        self.process: subprocess.Popen | None = None
        self.seconds: float | None = None
        if beside:
            self._start()
        else:
            start = time.perf_counter()
            from fptfc_mj.output.figures import draw_all

            job = self.job
            draw_all(job["arrays"], job["scenario"], job["folder"], variants=job["variants"],
                     formats=job["formats"], dpi=job["dpi"], complete=job["complete"])
            self.seconds = time.perf_counter() - start

    def _start(self) -> None:
        data = pickle.dumps(self.job, protocol=pickle.HIGHEST_PROTOCOL)
        root = str(Path(fptfc_mj.__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([root] + ([env["PYTHONPATH"]]
                                                      if env.get("PYTHONPATH") else []))
        self._stderr = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-m", CHILD, "--nice", str(NICE)], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self._stderr, env=env, start_new_session=True)
        self._feeder = threading.Thread(target=self._feed, args=(data,), daemon=True,
                                        name="fptfc-figures-job")
        self._feeder.start()

    def _feed(self, data: bytes) -> None:
        try:
            self.process.stdin.write(data)
            self.process.stdin.close()
        except (BrokenPipeError, OSError, ValueError):
            pass   # the child ended (or was cancelled) first: wait() reports why

    def running(self) -> bool:
        """Whether a child process is still drawing."""
        return self.process is not None and self.process.poll() is None

    def wait(self, stop_flag=None) -> bool:
        """Wait for the figures: True when drawn, False when ``stop_flag()`` became true
        first (the child is cancelled). Raises RuntimeError naming what failed."""
        if self.process is None:
            return True
        while self.process.poll() is None:
            if stop_flag is not None and stop_flag():
                self.cancel()
                return False
            try:
                self.process.wait(POLL_SECONDS)
            except subprocess.TimeoutExpired:
                pass
        self._feeder.join()
        answer = self.process.stdout.read().decode("utf-8", "replace").strip()
        self.process.stdout.close()
        try:
            reply = json.loads(answer.splitlines()[-1]) if answer else {}
        except ValueError:
            reply = {}
        if self.process.returncode == 0 and "seconds" in reply:
            self.seconds = float(reply["seconds"])
            self._stderr.close()
            return True
        failure = reply.get("error") or self._last_error_line() or (
            f"the figures' process ended with exit code {self.process.returncode}")
        self._stderr.close()
        raise RuntimeError(f"drawing the figures failed: {failure}")

    def _last_error_line(self) -> str:
        self._stderr.seek(0)
        lines = [x for x in self._stderr.read().decode("utf-8", "replace").splitlines()
                 if x.strip()]
        return lines[-1].strip()[:300] if lines else ""

    def cancel(self) -> None:
        """End a child still drawing (its partial files go with the staging folder)."""
        if self.process is None or self.process.poll() is not None:
            return
        self.process.terminate()
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        for stream in (self.process.stdout, self._stderr):
            stream.close()
