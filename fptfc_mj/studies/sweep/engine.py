"""Running a sweep: plan batches, run them on an executor, keep one record per variant.

- Planning (:func:`plan`): variants whose scenarios share a compiled scene (robots,
  physics, horizon: :func:`fptfc_mj.sim.core.scene_key`) are cut into batches of at most
  ``sweep.batch`` (at most ``ceil(n / workers)``, so every worker gets work, and no more
  than fit in :data:`MEMORY_PER_TASK`). A batch steps together on one
  :class:`fptfc_mj.sim.core.Simulation` (:class:`fptfc_mj.sim.datas.Datas`, or
  ``mujoco.batch.Batch`` on the numpy path), realism variants too.
- Executors (:func:`execute`, the one entry a sweep and a tune both use): ``local`` runs
  batches in worker processes (in this process when workers is 1); ``ray`` submits the same
  batches as Ray tasks. Both call :func:`run_batch` on the same plan, so they give the same
  numbers.
- Records: ``<out>/variants/<id>.json`` per finished variant (:mod:`.records`: status
  ``ok``, ``diverged`` or ``failed``, with a digest), written atomically as each batch
  returns. A rerun skips variants that have a whole record (``retry_failed`` reruns the
  failed ones) and reruns those whose record is damaged. A batch that raises is rerun one
  variant at a time, so one bad variant fails alone.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fptfc_mj.errors import InstallationError, ScenarioError
from fptfc_mj.output import files
from fptfc_mj.studies.sweep import folder, records
from fptfc_mj.studies.sweep.spec import Sweep, Variant

#: the metrics.json entries that differ between runs of the same variant
TIMING_PREFIX = "timing."


@dataclass(frozen=True)
class Task:
    """One batch: the variants' ids, params and plain scenario data."""

    ids: tuple[str, ...]
    params: tuple[dict, ...]
    data: tuple[dict, ...]


def flatten(metrics: dict, prefix: str = "") -> dict:
    """metrics.json as flat ``a.b.c`` columns; lists become JSON text."""
    out = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if not prefix and key in ("null_reasons", "expectations"):
            continue
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        elif isinstance(value, list):
            out[name] = json.dumps(value)
        else:
            out[name] = value
    return out


def run_batch(task: Task) -> list[dict]:
    """Run one batch (in any process); one record per variant.

    A record: ``id``, ``params``, ``status`` (ok / diverged / failed), ``error``,
    ``metrics`` (flat metrics.json columns), ``steps`` (control steps simulated).
    """
    import fptfc_mj  # noqa: F401  (EGL before mujoco)
    from fptfc_mj.output import metrics
    from fptfc_mj.scenario import from_dict
    from fptfc_mj.sim.core import Simulation

    records, runnable = [], []
    for vid, params, data in zip(task.ids, task.params, task.data):
        try:
            runnable.append((vid, params, from_dict(data)))
        except ScenarioError as exc:
            records.append(_record(vid, params, "failed", f"invalid scenario: {exc}"))
    if not runnable:
        return records
    scs = [sc for _, _, sc in runnable]
    try:
        results = Simulation(scs).run()
        results = results if isinstance(results, list) else [results]
    except InstallationError:
        raise       # no variant can run here (exit 7), not one failed variant after another
    except Exception:
        if len(runnable) == 1:
            vid, params, _ = runnable[0]
            return records + [_record(vid, params, "failed", _last_line())]
        for vid, params, data in zip(task.ids, task.params, task.data):
            if any(vid == r["id"] for r in records):
                continue
            records += run_batch(Task((vid,), (params,), (data,)))
        return records
    for (vid, params, sc), result in zip(runnable, results):
        try:
            m = metrics.compute(result.arrays, sc, loop_seconds=result.loop_seconds,
                                complete=result.complete, error=result.error)
        except Exception:
            records.append(_record(vid, params, "failed", _last_line()))
            continue
        status = "ok" if result.complete else "diverged"
        rec = _record(vid, params, status, result.error)
        rec["metrics"] = flatten(m)
        rec["steps"] = int(result.arrays["steps"])
        records.append(rec)
    return records


def _record(vid: str, params: dict, status: str, error: str | None) -> dict:
    return {"id": vid, "params": params, "status": status, "error": error, "metrics": {},
            "steps": 0}


def _last_line() -> str:
    """The exception being handled in one line: its traceback's last line (the notes after
    it left out), after where a plug-in's own code raised it
    (:func:`fptfc_mj.errors.raised_in`)."""
    exc = sys.exc_info()[1]
    notes = getattr(exc, "__notes__", None) or []
    lines = traceback.format_exc().strip().splitlines()
    while lines and notes and lines[-1] == notes[-1]:
        lines, notes = lines[:-1], notes[:-1]
    last = lines[-1] if lines else "unknown error"
    where = getattr(exc, "raised_in", None)
    return f"{where}: {last}" if where else last


# --------------------------------------------------------------------------- planning


MEMORY_PER_TASK = 2 * 2**30
"""Bytes one batch may take at its peak: the variants' trajectory logs and the copies made
when each is read back and judged (:data:`PEAK_BYTES_PER_ROBOT_STEP`)."""
PEAK_BYTES_PER_ROBOT_STEP = 1024
"""Peak bytes of one variant per robot and control step: its log (``fptfc_mj.trajectory``,
about 300 on the paper's robots, held below a third of this by tests/test_sweep.py) and
the copies :func:`run_batch` makes to judge it."""


def plan(spec, variants: list[Variant], workers: int, *, batch: int | None = None
         ) -> list[Task]:
    """Batches of variants that share a scene; invalid variants go alone.

    Args:
        spec: what the variants come from: its ``scenario_data(params)`` gives a variant's
            plain scenario data (a :class:`Sweep`, a tune), ``spec.batch`` the default of
            ``batch``.
        variants: the variants to run, in order.
        workers: processes the batches will share; a group is cut so that each gets work.
        batch: the most variants stepping together (default ``spec.batch``); fewer where
            their logs would take more than :data:`MEMORY_PER_TASK`.
    """
    from fptfc_mj.scenario import from_dict
    from fptfc_mj.scenario.derived import derived
    from fptfc_mj.sim.core import scene_key

    most = spec.batch if batch is None else batch
    groups: dict[str, list] = {}
    fits: dict[str, int] = {}
    for v in variants:
        data = spec.scenario_data(v.params)
        try:
            sc = from_dict(data)
            key = scene_key(sc)
            facts = derived(sc)
            fits.setdefault(key, MEMORY_PER_TASK // max(
                1, PEAK_BYTES_PER_ROBOT_STEP * facts.robots * facts.K))
        except ScenarioError:
            key = f"invalid:{v.id}"
        groups.setdefault(key, []).append((v, data))
    tasks = []
    for key, members in groups.items():
        size = max(1, min(most, fits.get(key, 1), math.ceil(len(members) / max(1, workers))))
        for i in range(0, len(members), size):
            chunk = members[i:i + size]
            tasks.append(Task(tuple(v.id for v, _ in chunk), tuple(v.params for v, _ in chunk),
                              tuple(d for _, d in chunk)))
    return tasks


EXECUTORS = ("local", "ray")


def check_executor(executor: str) -> None:
    """ScenarioError naming ``--executor`` unless it is one of :data:`EXECUTORS`."""
    if executor not in EXECUTORS:
        raise ScenarioError("--executor", f"unknown executor {executor!r}; executors are: "
                            f"{', '.join(EXECUTORS)}")


def execute(tasks: list[Task], on_done: Callable[[list[dict]], None], *,
            executor: str = "local", workers: int = 1, address: str | None = None) -> None:
    """Run every task of a :func:`plan` on ``executor``; ``on_done(records)`` is called in
    this process with each batch's records (:func:`run_batch`) as it returns.

    ``local``: in this process for one worker (or one task), else ``workers`` spawned
    processes. ``ray``: Ray tasks on the cluster at ``address`` or on a local instance
    with ``workers`` CPUs (ClusterError when a worker cannot run a batch). Both run the same
    :func:`run_batch` on the same tasks, so they give the same records.
    """
    check_executor(executor)
    if executor == "local":
        _run_local(tasks, workers, on_done)
    else:
        _run_ray(tasks, workers, on_done, address)


# --------------------------------------------------------------------------- executors


def _run_local(tasks: list[Task], workers: int, on_done: Callable) -> None:
    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            on_done(run_batch(task))
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(run_batch, task) for task in tasks]
        try:
            for future in as_completed(futures):
                on_done(future.result())
        except BaseException:       # an interrupt: the batches not started never start
            pool.shutdown(wait=False, cancel_futures=True)
            raise


RAY_CONNECT_SECONDS = 10.0
"""How long ``--address`` may take to accept a connection before the sweep gives up."""
RAY_JOIN_SECONDS = 45.0
"""How long joining the cluster at ``--address`` may take (a child process tries it first);
past it the sweep gives up with exit 5."""


def parse_address(address: str) -> tuple[str, int] | None:
    """(host, port) of a Ray ``--address`` (``host:port`` or ``ray://host:port``; None for
    ``auto``, which Ray resolves itself); ScenarioError when malformed."""
    import re

    if address == "auto":
        return None
    m = re.fullmatch(r"(?:ray://)?(\[[0-9A-Fa-f:]+\]|[A-Za-z0-9.-]+):(\d{1,5})", address)
    if m is None or not 0 < int(m.group(2)) < 65536:
        raise ScenarioError("--address", f"expected host:port (or ray://host:port, or auto), "
                            f"got {address[:80]!r}")
    return m.group(1).strip("[]"), int(m.group(2))


def check_address(address: str, timeout: float = RAY_CONNECT_SECONDS) -> None:
    """ClusterError unless something listens at ``address`` within ``timeout`` seconds."""
    import socket

    from fptfc_mj.errors import ClusterError

    where = parse_address(address)
    if where is None or address in _JOINED:
        return
    host, port = where
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ClusterError(f"no Ray cluster answers at {address} within {timeout:g} s "
                           f"({exc.strerror or exc}); start one with 'ray start --head' or "
                           "drop --address to run a local instance") from None
    # something listens there; whether it is a Ray cluster only ray.init can tell, and it
    # waits minutes on a port that is not one: ask in a child process, bounded in time
    import subprocess

    probe = ("import ray, sys; ray.init(address=sys.argv[1], log_to_driver=False, "
             "logging_level='ERROR'); ray.shutdown()")
    try:
        done = subprocess.run([sys.executable, "-c", probe, address], capture_output=True,
                              text=True, timeout=RAY_JOIN_SECONDS)
    except subprocess.TimeoutExpired:
        raise ClusterError(f"{address} accepts connections but no Ray cluster joined within "
                           f"{RAY_JOIN_SECONDS:g} s (is it a Ray head's GCS port, as "
                           "printed by 'ray start --head'?)") from None
    if done.returncode != 0:
        lines = [ln for ln in done.stderr.strip().splitlines() if ln.strip()]
        raise ClusterError(f"cannot join the Ray cluster at {address}: "
                           f"{lines[-1][:200] if lines else 'ray.init failed'}")
    _JOINED.add(address)


_JOINED: set[str] = set()
"""Addresses this process has checked (a sweep checks before its folder is created)."""


def worker_env() -> dict:
    """The runtime_env every Ray worker gets: this checkout on PYTHONPATH (a cluster on
    other machines needs the package installed there, see docs/sweeps.md)."""
    root = str(Path(__file__).resolve().parents[3])
    return {"env_vars": {"PYTHONPATH": os.pathsep.join(
        [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}}


def _run_ray(tasks: list[Task], workers: int, on_done: Callable, address: str | None) -> None:
    try:
        import ray
    except ImportError:
        raise ScenarioError("--executor", "ray is not installed; pip install 'fptfc-mj[ray]'") \
            from None
    started = False
    if not ray.is_initialized():
        env = worker_env()
        sigterm = signal.getsignal(signal.SIGTERM)
        if address:
            try:
                ray.init(address=address, runtime_env=env, log_to_driver=False)
            except (ConnectionError, RuntimeError, TimeoutError) as exc:
                from fptfc_mj.errors import ClusterError

                first = (str(exc).strip().splitlines() or [""])[0][:200]
                raise ClusterError(f"cannot join the Ray cluster at {address}: {first}") \
                    from None
        else:
            # address="local": a new instance of our own, even where a cluster runs here
            ray.init(address="local", num_cpus=max(1, workers), runtime_env=env,
                     log_to_driver=False, include_dashboard=False)
        started = True
        if sigterm is not None and threading.current_thread() is threading.main_thread():
            # ray.init makes SIGTERM sys.exit(15): the command's own handler (records kept,
            # one line, exit 143) gave way to exit 1 and Ray's stack dump
            signal.signal(signal.SIGTERM, sigterm)
    try:
        remote = ray.remote(num_cpus=1)(run_batch)
        pending = [remote.remote(task) for task in tasks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    records = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    raise worker_error(exc) from None
                on_done(records)
    finally:
        if started:
            ray.shutdown()


def worker_error(exc: Exception) -> Exception:
    """What the command raises for a Ray worker's error ``exc``: the worker's own
    InstallationError where that was the cause (exit 7 and its whole line, as a local
    sweep's), else a ClusterError of :func:`worker_failure`."""
    from fptfc_mj.errors import ClusterError

    cause = getattr(exc, "cause", None)
    if isinstance(cause, InstallationError):
        return InstallationError(f"on a Ray worker, {cause}")
    return ClusterError(worker_failure(str(exc), type(exc).__name__))


def worker_failure(text: str, kind: str) -> str:
    """The one line of a Ray worker's error ``text`` (of exception class ``kind``): its last
    line, and where the worker could not import the package, that the node lacks it (not
    wherever the text names the package: every traceback of a batch does)."""
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    last = lines[-1][:240] if lines else kind
    hint = (" (the node lacks fptfc-mj: install it on every node, docs/sweeps.md)"
            if "No module named 'fptfc_mj" in text else "")
    return (f"a Ray worker could not run a batch: {last}{hint}; the variants finished so far "
            "are recorded")


@dataclass
class Outcome:
    """What :func:`run` did: every whole record (in the sweep's order), how many variants
    ran, were skipped (recorded before) and had a damaged record (run again)."""

    records: list[dict]
    ran: int
    skipped: int
    seconds: float
    variant_steps: int
    damaged: int = 0


def run(sweep: Sweep, out: Path, *, executor: str = "local", workers: int = 1,
        address: str | None = None, retry_failed: bool = False,
        progress: bool = True, say=None) -> Outcome:
    """Run every variant of ``sweep`` that has no whole record in ``out``; all records, in
    order.

    ``out`` is checked first (files.OwnedFolder: absent, empty or a sweep folder the
    project wrote; no record a link) and every file is listed in its marker before it is
    written. A damaged record (:func:`records.read_record`) is not trusted: its variant runs
    again, and ``say(line)`` (default: print to stderr) names the records once.
    """
    check_executor(executor)
    if executor == "ray" and address:
        check_address(address)  # before anything is written
    owned = out if isinstance(out, files.OwnedFolder) else files.OwnedFolder(out, "sweep")
    out = owned.path
    folder.refuse_links(out, ["variants", "variants/*"])
    todo, skipped, damaged = [], 0, []
    for v in sweep.variants:
        rec, why = records.read_record(out, v.id, v.params)
        if why is not None:
            damaged.append(f"{records.relative(v.id)} ({why})")
        if rec is not None and not (retry_failed and rec.get("status") == "failed"):
            skipped += 1
        else:
            todo.append(v)
    if damaged:
        line = (f"sweep {sweep.name}: {len(damaged)} damaged variant record"
                f"{'s' if len(damaged) > 1 else ''} not trusted, run again: "
                + ", ".join(damaged[:3]) + (f" and {len(damaged) - 3} more"
                                            if len(damaged) > 3 else ""))
        (say or (lambda text: print(text, file=sys.stderr)))(line)
    tasks = plan(sweep, todo, workers)
    bar = _bar(len(todo), progress)
    steps = [0]

    def on_done(recs: list[dict]) -> None:
        for rec in recs:
            records.write_record(out, rec, owned)
            steps[0] += rec.get("steps", 0)
        if bar is not None:
            bar.update(len(recs))

    start = time.perf_counter()
    try:
        execute(tasks, on_done, executor=executor, workers=workers, address=address)
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - start
    found = [records.read_record(out, v.id, v.params)[0] for v in sweep.variants]
    return Outcome([r for r in found if r is not None], len(todo), skipped, seconds, steps[0],
                   len(damaged))


def _bar(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="sweep", unit="variant", file=sys.stderr, dynamic_ncols=True,
                leave=False, disable=None)
