"""A sweep's variant records: ``<out>/variants/<id>.json``, one per finished variant.

A record holds the variant's ``id``, ``params``, ``status`` (ok / diverged / failed),
``error``, ``metrics`` (flat metrics.json columns) and ``steps``, and a ``digest``: the
SHA-256 of the rest in canonical JSON. A rerun trusts a record only when it reads back
whole: a file that is not JSON, has another shape, another id, or content that no longer
matches its digest (a cut write, a flipped byte, an edit), whose ``params`` are not those
of the variant its id names (the digest is unkeyed: an edit can recompute it), or whose
values are not of the kinds a run writes (:func:`_values_problem`), is *damaged*, and its
variant runs again (the variant's numbers are a function of its scenario, so rerunning
restores exactly what was lost; the record is the project's own file). A record that is a
symbolic link is refused (:func:`fptfc_mj.studies.sweep.folder.refuse_links`): the project
never reads or writes through a link it did not make.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from fptfc_mj.output import files

MAX_RECORD_BYTES = 16 * 2**20
"""A record larger than this is not one the project wrote (damaged)."""
STATUSES = ("ok", "diverged", "failed")


def record_path(out: Path, vid: str) -> Path:
    return Path(out) / "variants" / f"{vid}.json"


def relative(vid: str) -> str:
    """The record's path inside the sweep folder, as its marker lists it."""
    return f"variants/{vid}.json"


def digest(rec: dict) -> str:
    """SHA-256 of ``rec`` (without its ``digest``) in canonical JSON (sorted keys, no
    whitespace, no NaN)."""
    body = {k: v for k, v in rec.items() if k != "digest"}
    return hashlib.sha256(_canonical(body).encode()).hexdigest()


def read_record(out: Path, vid: str, params: dict | None = None
                ) -> tuple[dict | None, str | None]:
    """(record, None) for a whole record of variant ``vid``; (None, None) when there is
    none; (None, why) when the file is damaged (the variant then runs again).

    With ``params`` (the variant's), a record whose params differ is damaged too: the
    digest is unkeyed, so an edit that recomputes it passes, and results.csv would show
    params that the record's numbers are not of."""
    path = record_path(out, vid)
    try:
        if not path.exists() and not path.is_symlink():
            return None, None
        if not path.is_file() or path.is_symlink():
            return None, "not a regular file"
        if path.stat().st_size > MAX_RECORD_BYTES:
            return None, f"larger than {MAX_RECORD_BYTES >> 20} MiB"
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, RecursionError) as exc:
        return None, f"unreadable: {type(exc).__name__}"
    except ValueError:
        return None, "not JSON, a cut write?"
    if not isinstance(rec, dict) or rec.get("id") != vid or \
            rec.get("status") not in STATUSES or not isinstance(rec.get("metrics"), dict) or \
            not isinstance(rec.get("params"), dict):
        return None, "not a variant record of this sweep"
    if "digest" not in rec:
        return None, "no digest: written by an earlier fptfc-mj"
    problem = _values_problem(rec)
    if problem is not None:
        return None, problem
    try:
        whole = rec["digest"] == digest(rec)
    except (TypeError, ValueError):
        whole = False
    if not whole:
        return None, "content does not match its digest"
    if params is not None and _canonical(rec["params"]) != _canonical(_clean(params)):
        return None, "its params are not those of its variant"
    return rec, None


JUDGED = ("overall.", "followers.")
"""Metric columns that --expect, expect: and the plots compare as numbers."""


def _values_problem(rec: dict) -> str | None:
    """Why ``rec``'s values are not those of a record the project writes (None: they are):
    ``steps`` a count, ``error`` null or text, every metric a JSON scalar, a number within
    a float's range, and the judged columns (:data:`JUDGED`) numbers, true/false or null.
    The digest is unkeyed, so an edit that recomputes it passes it: a metric 10**400 or a
    list ended the rerun's plots or expectations in a traceback."""
    steps = rec.get("steps", 0)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        return "its steps are not a count"
    if rec.get("error") is not None and not isinstance(rec["error"], str):
        return "its error is not text"
    for key, value in rec["metrics"].items():
        if isinstance(value, str):
            if key.startswith(JUDGED):
                return f"its metric {key[:80]!r} is text, not a number"
            continue
        if value is not None and not isinstance(value, (bool, int, float)):
            return f"its metric {key[:80]!r} is not a number, text or null"
        if isinstance(value, int):   # (a float beyond the range is read as inf: the
            try:                      # digest's canonical JSON refuses it)
                float(value)
            except OverflowError:
                return f"its metric {key[:80]!r} is beyond a float's range"
    return None


def _canonical(x) -> str:
    """``x`` as canonical JSON text: what the digest hashes (1, 1.0 and true differ)."""
    return json.dumps(x, sort_keys=True, separators=(",", ":"), allow_nan=False)


def write_record(out: Path, rec: dict, owned: files.OwnedFolder | None = None) -> None:
    """Write ``rec`` (non-finite floats as null) with its digest, atomically; listed in
    ``owned``'s marker first."""
    path = record_path(out, rec["id"])
    if owned is not None:
        owned.claim(relative(rec["id"]))
    path.parent.mkdir(parents=True, exist_ok=True)
    body = _clean({k: v for k, v in rec.items() if k != "digest"})
    body["digest"] = digest(body)
    files.write_text(path, json.dumps(body, indent=1, sort_keys=True, allow_nan=False) + "\n")


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x
