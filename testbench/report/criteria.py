"""MiL acceptance criteria: the ``[[criteria]]`` tables of a run configuration.

Syntax (TOML, in the configuration given to ``fxbench run``)::

    [[criteria]]
    name = "CFF-SIR NRMSE on the J-turn with noise"   # optional, shown in report and JUnit
    metric = "nrmse_pct"          # mae | mse | rmse | max_abs | nrmse_pct | eig_err
    method = "cffsir"             # method id
    manoeuvre = "jturn"           # manoeuvre id, a list of ids, or "*" (every one in the run)
    case = "noise"                # clean | noise | interference, a list, or "*"
    wheel = "mean"                # FL | FR | RL | RR | mean (default), a list, or "*" (each wheel)
    max = 10.0                    # passes when value <= max

    [[criteria]]
    metric = "mae"
    method = "cffsir"
    manoeuvre = "*"
    case = "*"
    better_than = "csir"          # passes when value < factor * value of csir (same cell, wheel)
    factor = 1.0                  # optional, default 1.0

At least one of ``max``, ``min``, ``better_than`` is required; when several are given all must
hold.  Every metric is an error measure, so *lower is better*.  A criterion whose selectors
expand to several (manoeuvre, case, wheel) combinations gives one check per combination (one
JUnit testcase each).

Malformed criteria (unknown key or metric, wrong type, no bound) raise :class:`CriteriaError`
when parsed.  A name that does not occur in the run (a method, manoeuvre, case or wheel with no
metrics) is not an exception: its check fails with status ``"error"`` and a message listing
the names that do occur, so that the report is still written and CI still gates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import pandas as pd

from ..metrics import METRIC_UNITS
from ..signals import WHEELS
from ..rundir import CellStatus

_DESCRIPTIONS = {
    "mae": "mean absolute error",
    "mse": "mean square error",
    "rmse": "root mean square error",
    "max_abs": "maximum absolute error",
    "nrmse_pct": "RMSE normalised by peak |Fx|",
    "eig_err": "eigenvalue tracking error",
}
#: metric id -> (description, unit); the units are those of :data:`testbench.metrics.METRIC_UNITS`
METRICS: dict[str, tuple[str, str]] = {m: (d, METRIC_UNITS[m]) for m, d in _DESCRIPTIONS.items()}

_SELECTORS = ("method", "manoeuvre", "case", "wheel")
_KEYS = {"name", "description", "metric", *_SELECTORS, "max", "min", "better_than", "factor"}


class CriteriaError(ValueError):
    """A ``[[criteria]]`` table of a configuration is malformed."""


@dataclass(frozen=True)
class Criterion:
    """One parsed ``[[criteria]]`` table.

    Attributes
    ----------
    index : int
        Position in the configuration (0-based).
    name : str
        Display name (given or generated).
    metric : str
        Metric id (key of :data:`METRICS`).
    method, manoeuvre, case, wheel : tuple of str
        Selected names; ``("*",)`` selects every name occurring in the run.
    max, min : float or None
        Absolute bounds in the metric's unit.
    better_than : str or None
        Method id that the selected method must beat.
    factor : float
        Margin of ``better_than``: passes when ``value < factor * other``.
    description : str
        Optional free text.
    """

    index: int
    name: str
    metric: str
    method: tuple[str, ...]
    manoeuvre: tuple[str, ...]
    case: tuple[str, ...]
    wheel: tuple[str, ...]
    max: float | None = None
    min: float | None = None
    better_than: str | None = None
    factor: float = 1.0
    description: str = ""

    def spec(self) -> dict[str, Any]:
        """The criterion as a JSON-able dict (for criteria.json)."""
        out: dict[str, Any] = {"name": self.name, "metric": self.metric}
        for key in _SELECTORS:
            vals = getattr(self, key)
            out[key] = vals[0] if len(vals) == 1 else list(vals)
        for key in ("max", "min", "better_than"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.better_than is not None:
            out["factor"] = self.factor
        if self.description:
            out["description"] = self.description
        return out


@dataclass(frozen=True)
class Check:
    """The verdict of one criterion on one (method, manoeuvre, case, wheel).

    Attributes
    ----------
    criterion : Criterion
    method, manoeuvre, case, wheel : str
    value : float or None
        Measured value (None when it does not exist).
    other_value : float or None
        Value of the ``better_than`` method, when compared.
    unit : str
    status : str
        ``"passed"``, ``"failed"`` (a bound is violated) or ``"error"`` (no value to judge).
    message : str
        Human-readable verdict with the measured value.
    """

    criterion: Criterion
    method: str
    manoeuvre: str
    case: str
    wheel: str
    value: float | None
    other_value: float | None
    unit: str
    status: str
    message: str

    @property
    def passed(self) -> bool:
        """True when the check passed."""
        return self.status == "passed"

    @property
    def test_name(self) -> str:
        """Unique, readable test name: criterion name plus the selected combination."""
        return f"{self.criterion.name} [{self.method} {self.manoeuvre}/{self.case}/{self.wheel}]"

    def to_json(self) -> dict[str, Any]:
        """The check as a JSON-able dict."""
        return {
            "name": self.test_name, "criterion": self.criterion.index, "method": self.method,
            "manoeuvre": self.manoeuvre, "case": self.case, "wheel": self.wheel,
            "metric": self.criterion.metric, "value": _json_float(self.value),
            "other_value": _json_float(self.other_value), "unit": self.unit,
            "status": self.status, "message": self.message,
        }


def _json_float(x: float | None) -> float | str | None:
    if x is None:
        return None
    return x if math.isfinite(x) else repr(x)


def _names(raw: Any, key: str, where: str, problems: list[str]) -> tuple[str, ...]:
    if isinstance(raw, str) and raw:
        return (raw,)
    if isinstance(raw, list) and raw and all(isinstance(v, str) and v for v in raw):
        return tuple(raw)
    problems.append(f"{where}: '{key}' must be a non-empty string, a list of strings or \"*\"; "
                    f"got {raw!r}")
    return ("*",)


def _number(raw: Any, key: str, where: str, problems: list[str]) -> float | None:
    if raw is None:
        return None
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        problems.append(f"{where}: '{key}' must be a finite number; got {raw!r}")
        return None
    return float(raw)


def parse_criteria(raw: Any, source: str = "config.toml") -> list[Criterion]:
    """Parse the ``criteria`` array of a configuration.

    Parameters
    ----------
    raw : list of dict or None
        ``config["criteria"]`` as read from TOML (None or absent: no criteria).
    source : str
        File name used in error messages.

    Returns
    -------
    list of Criterion

    Raises
    ------
    CriteriaError
        Listing every problem found (unknown keys with the valid ones, unknown metric with the
        valid ones, missing bound, wrong types).
    """
    if raw is None:
        return []
    if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
        raise CriteriaError(f"{source}: 'criteria' must be an array of tables ([[criteria]]); "
                            f"got {type(raw).__name__}")
    problems: list[str] = []
    out: list[Criterion] = []
    for i, table in enumerate(raw):
        where = f"{source}: criteria[{i}]"
        unknown = sorted(set(table) - _KEYS)
        if unknown:
            problems.append(f"{where}: unknown key(s) {unknown}; valid keys: {sorted(_KEYS)}")
        metric = table.get("metric")
        if metric not in METRICS:
            problems.append(f"{where}: 'metric' must be one of {sorted(METRICS)}; got {metric!r}")
            metric = "mae"
        if "method" not in table:
            problems.append(f"{where}: 'method' is required (a method id such as 'cffsir')")
        method = _names(table.get("method", "?"), "method", where, problems)
        manoeuvre = _names(table.get("manoeuvre", "*"), "manoeuvre", where, problems)
        case = _names(table.get("case", "*"), "case", where, problems)
        wheel = _names(table.get("wheel", "mean"), "wheel", where, problems)
        bad_wheels = [w for w in wheel if w not in (*WHEELS, "mean", "*")]
        if bad_wheels:
            problems.append(f"{where}: 'wheel' must be one of {[*WHEELS, 'mean', '*']}; "
                            f"got {bad_wheels}")
        vmax = _number(table.get("max"), "max", where, problems)
        vmin = _number(table.get("min"), "min", where, problems)
        if vmax is not None and vmin is not None and vmin > vmax:
            problems.append(f"{where}: 'min' ({vmin:g}) is larger than 'max' ({vmax:g}); "
                            "no value can pass")
        better = table.get("better_than")
        if better is not None and (not isinstance(better, str) or not better):
            problems.append(f"{where}: 'better_than' must be a method id string; got {better!r}")
            better = None
        if better is not None and better in method:
            problems.append(f"{where}: 'better_than' = {better!r} is also the method judged")
        factor = _number(table.get("factor", 1.0), "factor", where, problems)
        if factor is not None and factor <= 0:
            problems.append(f"{where}: 'factor' must be > 0; got {factor!r}")
        if "factor" in table and "better_than" not in table:
            problems.append(f"{where}: 'factor' is only meaningful with 'better_than'")
        if vmax is None and vmin is None and better is None and not any(
                k in table for k in ("max", "min", "better_than")):
            problems.append(f"{where}: give at least one of 'max', 'min', 'better_than'")
        name = table.get("name")
        if name is not None and (not isinstance(name, str) or not name.strip()):
            problems.append(f"{where}: 'name' must be a non-empty string; got {name!r}")
            name = None
        desc = table.get("description", "")
        if not isinstance(desc, str):
            problems.append(f"{where}: 'description' must be a string; got {desc!r}")
            desc = ""
        if name is None:
            parts = [f"{'/'.join(method)} {metric}"]
            if vmax is not None:
                parts.append(f"<= {vmax:g}")
            if vmin is not None:
                parts.append(f">= {vmin:g}")
            if better is not None:
                parts.append(f"better than {better}" + (f" x{factor:g}" if factor != 1.0 else ""))
            name = " ".join(parts)
        out.append(Criterion(i, name, metric, method, manoeuvre, case, wheel, vmax, vmin,
                             better, factor if factor is not None else 1.0, desc))
    if problems:
        raise CriteriaError("invalid acceptance criteria:\n  " + "\n  ".join(problems))
    return out


def _expand(selected: Sequence[str], available: Iterable[str]) -> list[str]:
    avail = list(dict.fromkeys(available))
    out: list[str] = []
    for name in selected:
        out.extend(avail if name == "*" else [name])
    return list(dict.fromkeys(out))


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def evaluate_criteria(criteria: Sequence[Criterion], metrics: pd.DataFrame,
                      cells: Sequence[CellStatus] = ()) -> list[Check]:
    """Evaluate criteria against a run's metrics table.

    Parameters
    ----------
    criteria : sequence of Criterion
    metrics : pandas.DataFrame
        Tidy metrics (columns manoeuvre, case, method, wheel, metric, value, unit).
    cells : sequence of CellStatus
        The run's cells; a failed cell's error is quoted when its values are missing, and ``"*"``
        also expands to cells without metrics (so a failed cell fails the criterion).

    Returns
    -------
    list of Check
        In criterion order, then manoeuvre, case, wheel, method.
    """
    checks: list[Check] = []
    for crit in criteria:
        m = metrics[metrics["metric"] == crit.metric]
        want_kind = "identification" if crit.metric == "eig_err" else "validation"
        cell_manoeuvres = [c.manoeuvre for c in cells if c.kind == want_kind]
        manoeuvres = _expand(crit.manoeuvre, [*sorted(set(m["manoeuvre"])), *cell_manoeuvres])
        all_mans = sorted(set(metrics["manoeuvre"]) | {c.manoeuvre for c in cells})
        all_cases = sorted(set(metrics["case"]) | {c.case for c in cells})
        all_methods = sorted(set(metrics["method"]))
        def nothing(man: str, case: str, what: str) -> Check:
            return Check(crit, "/".join(crit.method), man, case, "/".join(crit.wheel), None,
                         None, METRICS[crit.metric][1], "error",
                         f"the selection matches no {what} with metric {crit.metric!r}; "
                         f"manoeuvres in this run: {all_mans}, cases: {all_cases}, "
                         f"methods: {all_methods}")

        if not manoeuvres:
            checks.append(nothing("*", "/".join(crit.case), "manoeuvre"))
        for man in manoeuvres:
            mm = m[m["manoeuvre"] == man]
            cases = _expand(crit.case, [*sorted(set(mm["case"])),
                                        *[c.case for c in cells if c.manoeuvre == man]])
            if not cases:
                checks.append(nothing(man, "*", "case"))
            for case in cases:
                mc = mm[mm["case"] == case]
                wheels_here = [w for w in WHEELS if w in set(mc["wheel"])]
                wheels = _expand(crit.wheel, wheels_here if wheels_here else ["mean"])
                methods = _expand(crit.method, sorted(set(mc["method"])))
                if not methods:
                    methods = ["*"]
                for wheel in wheels:
                    for method in methods:
                        checks.append(_check_one(crit, mc, method, man, case, wheel,
                                                 cells, all_mans, all_cases, all_methods))
    return checks


def _lookup(mc: pd.DataFrame, method: str, wheel: str) -> tuple[float | None, str]:
    rows = mc[(mc["method"] == method) & (mc["wheel"] == wheel)]
    if rows.empty:
        return None, ""
    return float(rows["value"].iloc[0]), str(rows["unit"].iloc[0])


def _check_one(crit: Criterion, mc: pd.DataFrame, method: str, man: str, case: str,
               wheel: str, cells: Sequence[CellStatus], all_mans: list[str],
               all_cases: list[str], all_methods: list[str]) -> Check:
    default_unit = METRICS[crit.metric][1]
    where = f"{crit.metric} of {method} on {man}/{case} (wheel {wheel})"

    def error(msg: str) -> Check:
        return Check(crit, method, man, case, wheel, None, None, default_unit, "error", msg)

    value, unit = _lookup(mc, method, wheel)
    unit = unit or default_unit
    if value is None:
        if man not in all_mans:
            return error(f"unknown manoeuvre {man!r}; manoeuvres in this run: {all_mans}")
        if case not in all_cases:
            return error(f"unknown case {case!r}; cases in this run: {all_cases}")
        cell = next((c for c in cells if c.manoeuvre == man and c.case == case), None)
        if cell is not None and cell.state != "done":
            return error(f"no value for {where}: cell {cell.cell_id} {cell.state}: {cell.error}")
        if method not in all_methods:
            return error(f"unknown method {method!r}; methods in this run: {all_methods}")
        return error(f"no value for {where} in the metrics table")
    failures: list[str] = []
    notes: list[str] = []
    other: float | None = None
    if not math.isfinite(value):
        failures.append(f"value is {value!r} (estimator diverged?)")
    if crit.max is not None and not value <= crit.max:
        failures.append(f"> max {_fmt(crit.max)} {unit}")
    elif crit.max is not None:
        notes.append(f"<= max {_fmt(crit.max)} {unit}")
    if crit.min is not None and not value >= crit.min:
        failures.append(f"< min {_fmt(crit.min)} {unit}")
    elif crit.min is not None:
        notes.append(f">= min {_fmt(crit.min)} {unit}")
    if crit.better_than is not None:
        other, _ = _lookup(mc, crit.better_than, wheel)
        if other is None:
            if crit.better_than not in all_methods:
                return error(f"unknown method {crit.better_than!r} in 'better_than'; methods "
                             f"in this run: {all_methods}")
            return error(f"no value of {crit.better_than} to compare {where} with")
        bound = crit.factor * other
        scaled = f"{_fmt(crit.factor)} x " if crit.factor != 1.0 else ""
        text = f"{crit.better_than} {scaled}{_fmt(other)} {unit}"
        if not value < bound:
            failures.append(f"not better than {text}")
        else:
            notes.append(f"better than {text}")
    measured = f"{where} = {_fmt(value)} {unit}"
    if failures:
        return Check(crit, method, man, case, wheel, value, other, unit, "failed",
                     f"{measured}: " + "; ".join(failures))
    return Check(crit, method, man, case, wheel, value, other, unit, "passed",
                 f"{measured}: " + "; ".join(notes))
