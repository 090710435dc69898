"""Every benchmark in one command: step loop, video, batched sweep, scaling — each figure
beside its physical limit measured in the same run, as ratios, with the issue's targets.

Run: python benchmarks/run_all.py [--json PATH] [--quick]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _run(script: str, *args: str) -> dict:
    with tempfile.NamedTemporaryFile(suffix=".json") as fh:
        subprocess.run([sys.executable, str(HERE / script), *args, "--json", fh.name],
                       check=True, cwd=HERE)
        return json.loads(Path(fh.name).read_text())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--json", help="write every figure here")
    p.add_argument("--quick", action="store_true", help="shorter measurements")
    a = p.parse_args()
    start = time.perf_counter()
    q = a.quick
    results = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "python": platform.python_version()},
        "loop": _run("bench_loop.py", "--horizon", "2" if q else "5"),
        "video": _run("bench_video.py", "--seconds", "2" if q else "4"),
        "sweep": _run("bench_sweep.py", "--batch", "64" if q else "256",
                      "--steps", "300" if q else "1000", "--swarm-steps", "100" if q else "300"),
    }
    results["seconds"] = time.perf_counter() - start
    print("\nsummary (ratios measured in this run)")
    loop = results["loop"]
    print(f"  step loop / mj_step            {loop['ratio']:8.1f} x    target <= 5 x")
    for size, v in results["video"].items():
        print(f"  video {size:<10} {v['video_fps']:8.1f} fps  ({v['ratio']:.2f} of bare Renderer)"
              f"  target >= 30 fps at 1280x720")
    print(f"  total {results['seconds']:.0f} s")
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
