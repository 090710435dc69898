"""The searched value of a trial, and the metrics an objective or constraint may name.

The optimiser minimises ``value = s * objective + penalty * sum_c v_c / (1 + v_c)`` with
s = +-1 and v_c how far metric c is past its bound in units of max(1, |bound_c|) (a metric
that is missing, e.g. the convergence time of a run that never converges, violates fully:
v_c / (1 + v_c) = 1; a diverged or failed run violates every constraint so). Each violated
constraint adds less than ``penalty``, more the further it is past its bound: a constraint
no trial can meet adds nearly the same to every trial and hardly steers the search away
from the objective, while a nearly met one still pulls towards its bound. With the
objective missing, ``value = penalty * (1 + sum)``. The value is always a finite float
(``penalty`` is at most 1e12 and finite; a non-finite sum is replaced by the largest float),
so every trial is told and the search ends.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any

from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.overrides import is_number, shown
from fptfc_mj.studies.tune.spec import Tune


def probe(tune: Tune) -> dict[str, Any]:
    """The flat metrics.json of a three-step run of the base (with ``set``): the names and
    kinds of values a trial will have."""
    from fptfc_mj.scenario import from_dict
    from fptfc_mj.scenario.derived import derived
    from fptfc_mj.studies.sweep.engine import Task, run_batch

    data = tune.scenario_data({})
    sc = from_dict(data)
    data["horizon"] = 3 * derived(sc).dt
    return run_batch(Task(("probe",), ({},), (data,)))[0]["metrics"]


def check_metrics(tune: Tune, metrics: dict[str, Any]) -> None:
    """ScenarioError naming the key of an objective or constraint whose metric is not in
    ``metrics`` (a :func:`probe`), is a measurement of the machine (``timing.*``: it differs
    between runs of one trial, and a tune is reproducible), or is not a number there (a
    string, a list as JSON text). A metric that is null in the probe (nothing after T_phi in
    three steps) is taken as numeric: a trial where it is not a number counts it missing."""
    from fptfc_mj.studies.sweep.engine import TIMING_PREFIX

    wanted = [(f"objective.{'minimize' if tune.sign > 0 else 'maximize'}", tune.objective)]
    wanted += [(f"constraints.{c.metric}", c.metric) for c in tune.constraints]
    overall = sorted(n for n in metrics if n.startswith("overall."))
    for where, name in wanted:
        if name not in metrics:
            raise ScenarioError(where, f"no metric {shown(name, 80)} in metrics.json; overall "
                                f"metrics are: {', '.join(overall)}")
        if name.startswith(TIMING_PREFIX):
            raise ScenarioError(where, f"{name} is a measurement of the machine (it differs "
                                "between runs of one trial); a tune is reproducible, so it "
                                "searches the simulation's metrics")
        value = metrics[name]
        if value is not None and not _real(value):
            raise ScenarioError(where, f"{name} is not a number in metrics.json (it is "
                                f"{type(value).__name__} {shown(value)}); name a numeric metric")


def _real(value: Any) -> bool:
    """A finite number (a flag counts as 0 / 1)."""
    return isinstance(value, bool) or is_number(value)


@dataclass
class Evaluation:
    """A trial's outcome: the value searched, feasibility and the record."""

    value: float
    objective: float | None
    violations: dict[str, float]
    record: dict

    @property
    def feasible(self) -> bool:
        """Ran to the end, with a value of the objective (a trial where it is null counts
        it missing, as a failed one does), and met every constraint."""
        return self.record["status"] == "ok" and self.objective is not None and \
            not any(self.violations.values())


def evaluate(tune: Tune, record: dict) -> Evaluation:
    """The searched value of one sweep-engine record (see the module docstring)."""
    m = record.get("metrics", {})
    ok = record["status"] == "ok"

    def number(name: str) -> float | None:
        v = m.get(name) if ok else None
        return float(v) if v is not None and _real(v) else None

    viol = {c.metric: c.violation(number(c.metric)) if ok else math.inf
            for c in tune.constraints}
    obj = number(tune.objective)
    total = sum(_share(v) for v in viol.values()) + (0.0 if ok else 1.0)
    if obj is None:
        value = tune.penalty * (1.0 + total)
    else:
        value = tune.sign * obj + tune.penalty * total
    if not math.isfinite(value):      # an objective near the float limit
        value = math.copysign(sys.float_info.max, value) if not math.isnan(value) \
            else sys.float_info.max
    return Evaluation(float(value), obj, viol, record)


def _share(v: float) -> float:
    """v / (1 + v), 1 for an infinite violation: each constraint adds less than penalty."""
    return 1.0 if math.isinf(v) or math.isnan(v) else v / (1.0 + v)
