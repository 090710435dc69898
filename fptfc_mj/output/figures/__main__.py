"""``python -m fptfc_mj.output.figures``: draw one run's figures from a job on stdin.

The run folder's draw phase (:mod:`fptfc_mj.studies.drawing`) starts this process by module
path, so that the figures draw on another core while the MP4 renders, without the
``multiprocessing`` start methods that re-import the caller's ``__main__``. The job is a
pickle written by that parent into the pipe: ``{"arrays", "scenario", "folder",
"variants", "formats", "dpi", "complete"}`` (:func:`fptfc_mj.output.figures.draw_all`'s arguments).
One JSON line on stdout answers: ``{"seconds": s}``, or ``{"error": "Type: message"}`` with
exit code 1. Ctrl-C is the parent's to count (it cancels this process), so SIGINT is
ignored here. ``--nice N`` lowers this process's priority by N first (the parent's render
is the job's critical path: the figures take the cycles it leaves).
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import sys
import time


def main(argv: list[str] | None = None) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--nice"] and hasattr(os, "nice"):
        os.nice(int(argv[1]))
    start = time.perf_counter()
    try:
        job = pickle.load(sys.stdin.buffer)
        from fptfc_mj.output.figures.registry import draw_all

        draw_all(job["arrays"], job["scenario"], job["folder"], variants=job["variants"],
                 formats=job["formats"], dpi=job["dpi"], complete=job["complete"])
    except BaseException as exc:  # noqa: BLE001  (answered to the parent, which raises)
        first = (str(exc).strip().splitlines() or [""])[0][:300]
        print(json.dumps({"error": f"{type(exc).__name__}: {first}"}), flush=True)
        return 1
    print(json.dumps({"seconds": time.perf_counter() - start}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
