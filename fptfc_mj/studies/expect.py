"""Expectations: bounds on a run's metrics, for CI smoke tests.

An expectation is one string ``KEY OP VALUE``: KEY a metrics.json key, ``overall.NAME`` or
``followers.FOLLOWER.NAME`` (or ``complete``); OP one of ``< <= > >= == !=``; VALUE a number,
``true``, ``false`` or ``null``. They come from a scenario's ``expect:`` list and from
``--expect`` (run, compare, sweep). A run completes and writes everything whatever they say;
each is then printed as pass or fail, and a failed one makes the command exit
:data:`EXIT_EXPECTATION`. A KEY that no run of the scenario can have is refused before
anything runs (:func:`check_names`; ``run``, ``compare``, and ``sweep``, where no variant
can have it). A metric that is null (the
horizon cannot support it, or the run diverged) fails every comparison but ``== null``,
with the metric's reason. Of a run that did not complete (it diverged, or was stopped) only
``complete`` is judged: every other expectation fails, saying so, since the metrics cover
only the part that ran (a bound met by a diverged run is no pass).
"""

from __future__ import annotations

import math
import operator
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from fptfc_mj.errors import OutputError, ScenarioError
from fptfc_mj.scenario.schema import EXPECT_PATTERN

EXIT_EXPECTATION = 3
OPS = {"<=": operator.le, ">=": operator.ge, "==": operator.eq, "!=": operator.ne,
       "<": operator.lt, ">": operator.gt}
SYNTAX = re.compile(EXPECT_PATTERN)
JUNIT_MARK = "<!-- written by fptfc-mj: expectations -->"


@dataclass(frozen=True)
class Expectation:
    text: str
    key: str
    op: str
    value: float | bool | None


@dataclass(frozen=True)
class Result:
    expectation: Expectation
    subject: str        # what was judged: the scenario, a controller, a sweep variant
    passed: bool
    actual: object
    reason: str


def parse(text: str, where: str = "--expect") -> Expectation:
    """One expectation; ScenarioError naming ``where`` when it is not ``KEY OP VALUE``."""
    m = SYNTAX.fullmatch(text) if isinstance(text, str) else None
    if m is None:
        raise ScenarioError(where, f"expected 'KEY OP VALUE' with KEY overall.NAME, "
                            f"followers.NAME.METRIC or complete and OP one of "
                            f"{' '.join(OPS)}, got {str(text)[:80]!r}")
    raw = m.group(3)
    if raw in ("true", "false"):
        value: float | bool | None = raw == "true"
    elif raw == "null":
        value = None
    else:
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ScenarioError(where, f"VALUE is a finite number, true, false or null, got "
                                f"{raw[:40]!r}")
    if value is None and m.group(2) not in ("==", "!="):
        raise ScenarioError(where, "null is compared with == or != only")
    return Expectation(text.strip(), m.group(1), m.group(2), value)


def parse_all(texts, where: str) -> list[Expectation]:
    return [parse(t, f"{where}[{i}]" if where != "--expect" else where)
            for i, t in enumerate(texts)]


def did_you_mean(name: str, names, prefix: str = "") -> str:
    """``"; did you mean a, b?"`` with the (at most three) of ``names`` nearest ``name``,
    each shown after ``prefix``; "" when none is near."""
    import difflib

    near = difflib.get_close_matches(name, sorted(names), n=3)
    return f"; did you mean {', '.join(prefix + n for n in near)}?" if near else ""


def check_names(keys: list[str], wheres: list[str], scenarios, companions: bool = True
                ) -> None:
    """ScenarioError naming the first of the metric ``keys`` (``wheres``: where each came
    from) that no run of ``scenarios`` can have (:func:`fptfc_mj.output.metrics.names`), with
    the nearest names: a misspelt key is refused before anything runs, not judged missing
    after. ``scenarios`` is one scenario, or a sweep's variants: a key is refused when no
    variant can have it (the names are made variant by variant, only until every key is
    found). A follower's metric is checked by its name only (the follower by the run); keys
    outside ``overall.`` and ``followers.`` are left to the run. ``companions=False`` (a
    sweep: its variants run no attack companions) leaves out the companions' names."""
    from fptfc_mj.output import metrics

    if not isinstance(scenarios, (list, tuple)):
        scenarios = [scenarios]
    wanted = []
    for key, where in zip(keys, wheres):
        if key.startswith("overall."):
            wanted.append((key, where, "overall.", 0))
        elif key.startswith("followers."):
            wanted.append((key, where, key.rpartition(".")[0] + ".", 1))
    pools: tuple[set, set] = (set(), set())
    for sc in scenarios:
        if not wanted:
            return
        known = metrics.names(sc, companions)
        if known is None:
            return
        pools[0].update(known[0])
        pools[1].update(known[1])
        wanted = [w for w in wanted if w[0].removeprefix(w[2]) not in pools[w[3]]]
    for key, where, prefix, pool in wanted:
        raise ScenarioError(where, f"no metric {key!r} in a run of this "
                            f"{'scenario' if len(scenarios) == 1 else 'sweep'}"
                            f"{did_you_mean(key.removeprefix(prefix), pools[pool], prefix)}")


def lookup(metrics: dict, key: str) -> tuple[bool, object]:
    """(found, value) of ``key`` in a metrics.json dict."""
    if key == "complete":
        return "complete" in metrics, metrics.get("complete")
    head, _, rest = key.partition(".")
    if head == "overall":
        section = metrics.get("overall", {})
        return rest in section, section.get(rest)
    follower, _, name = rest.rpartition(".")
    section = metrics.get("followers", {}).get(follower)
    if not isinstance(section, dict):
        return False, None
    return name in section, section.get(name)


def judge(e: Expectation, metrics: dict, subject: str) -> Result:
    found, actual = lookup(metrics, e.key)
    if not found:
        head, _, rest = e.key.partition(".")
        hint = (did_you_mean(rest, metrics.get("overall", {})) if head == "overall" else
                did_you_mean(e.key, [f"followers.{f}" for f in metrics.get("followers", {})]))
        return Result(e, subject, False, None, f"no metric {e.key!r}{hint}")
    if e.key != "complete" and metrics.get("complete") is False:
        why = metrics.get("error") or "it did not complete"
        return Result(e, subject, False, actual, f"not judged: the run is incomplete "
                      f"({why}), so its metrics cover only the part that ran")
    if e.value is None or actual is None:
        ok = e.value is None and (actual is None) == (e.op == "==")
        reason = (metrics.get("null_reasons", {}).get(e.key) or "null") if actual is None \
            else ""
        return Result(e, subject, ok, actual, reason)
    if isinstance(actual, bool) != isinstance(e.value, bool):
        return Result(e, subject, False, actual, f"{e.key} is {actual!r}, not comparable "
                      f"with {e.value!r}")
    return Result(e, subject, bool(OPS[e.op](actual, e.value)), actual, "")


def judge_all(expectations: list[Expectation], metrics: dict, subject: str) -> list[Result]:
    return [judge(e, metrics, subject) for e in expectations]


def as_dict(r: Result) -> dict:
    """A result as metrics.json records it."""
    return {"expect": r.expectation.text, "subject": r.subject, "passed": r.passed,
            "actual": r.actual if isinstance(r.actual, (int, float, bool)) or r.actual is None
            else str(r.actual), "reason": r.reason or None}


def format_result(r: Result) -> str:
    actual = "null" if r.actual is None else (f"{r.actual:.6g}" if isinstance(r.actual, float)
                                              else str(r.actual))
    tail = f" ({r.reason})" if r.reason else ""
    return (f"expect {'pass' if r.passed else 'FAIL'}: {r.subject}: {r.expectation.text} "
            f"(actual {actual}){tail}")


def check_junit_path(path: Path | None, out: Path | None = None) -> Path | None:
    """OutputError (naming --junit) unless ``path`` can take the report: absent or a JUnit
    report this project wrote (it is never allowed to replace another file); outside the
    command's output folder ``out`` and outside every folder the project wrote (one with a
    marker, ``files.MARKER``: the report in it is a file the folder's marker does not list,
    so every later command into that folder was refused); and in a folder where a file
    can really be made (:func:`fptfc_mj.output.files.check_new_file`: ``os.access``
    says yes to root anywhere, so ``/proc/x.xml`` passed and failed after the outputs were
    published)."""
    if path is None:
        return None
    from fptfc_mj.output import files

    path = files.canonical(path)
    if path.exists() or path.is_symlink():
        if path.is_symlink() or not path.is_file():
            raise OutputError(f"--junit {str(path)!r} exists and is not a file")
        try:
            with open(path, encoding="utf-8", errors="replace") as fh:
                head = fh.read(200)
        except OSError as exc:
            raise OutputError(f"--junit {str(path)!r}: {exc.strerror}") from None
        if JUNIT_MARK not in head:
            raise OutputError(f"--junit {str(path)!r} exists and was not written by fptfc-mj; "
                              "choose another path")
    if out is not None and files.canonical(out) in (path, *path.parents):
        raise OutputError(f"--junit {str(path)!r} is inside the output folder "
                          f"{str(files.canonical(out))!r}, which holds only what fptfc-mj "
                          "writes there (a rerun would be refused); give a path outside it")
    files.check_new_file(path, "--junit")
    return path


def write_junit(path: Path, results: list[Result], suite: str) -> None:
    """A JUnit XML report: one test case per expectation and subject."""
    from fptfc_mj.output import files

    root = ET.Element("testsuites")
    failures = sum(not r.passed for r in results)
    ts = ET.SubElement(root, "testsuite", name=suite, tests=str(len(results)),
                       failures=str(failures), errors="0")
    for r in results:
        case = ET.SubElement(ts, "testcase", classname=f"{suite}.{r.subject}",
                             name=r.expectation.text)
        if not r.passed:
            ET.SubElement(case, "failure", message=format_result(r)).text = format_result(r)
    text = ('<?xml version="1.0" encoding="utf-8"?>\n' + JUNIT_MARK + "\n"
            + ET.tostring(root, encoding="unicode") + "\n")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    files.write_text(path, text)
