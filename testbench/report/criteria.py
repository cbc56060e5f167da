"""MiL acceptance criteria: the ``[[criteria]]`` tables of a run configuration.

Syntax (TOML, in the configuration given to ``fxbench run``)::

    [[criteria]]
    name = "CFF-SIR NRMSE on the J-turn with noise"   # optional, shown in report and JUnit
    metric = "nrmse_pct"          # mae | mse | rmse | max_abs | nrmse_pct | eig_err |
                                  # track_delay | track_spread (tracking runs)
    method = "cffsir"             # method id
    manoeuvre = "jturn"           # manoeuvre id, a list of ids, or "*" (every one in the run)
    case = "noise"                # clean | noise | interference, a list, or "*"
    wheel = "mean"                # FL | FR | RL | RR | mean (default), a list, or "*" (each wheel)
    variant = "*"                 # plant variant(s) (default "*": every variant of the run)
    max = 10.0                    # passes when value <= max
    statistic = "mean"            # "mean" over the repeats (default) or "ci_high", the upper
                                  # end of its 95 % interval (a bound the run is confident of)

    [[criteria]]
    metric = "mae"
    method = "cffsir"
    manoeuvre = "*"
    case = "*"
    better_than = "csir"          # passes when value < factor * value of csir (same cell, wheel)
    factor = 1.0                  # optional, default 1.0
    # statistic = "ci_high": passes when the upper end of the 95 % interval of the paired ratio
    # cffsir / csir is below factor (better with confidence, not by the luck of one seed)

At least one of ``max``, ``min``, ``better_than`` is required; when several are given all must
hold. A ``track_delay`` that is right-censored in some repeat (``track_delay_censored``: the
method did not settle, the value is a lower bound) fails ``max`` and ``better_than``.  Every
metric is an error measure, so *lower is better*.  With repeats the value judged is the mean
over them (``statistic = "mean"``) or the upper end of its 95 % interval
(``statistic = "ci_high"``, which needs at least two repeats: with one the check is an error
saying so).  A criterion whose selectors
expand to several (manoeuvre, case, wheel) combinations gives one check per combination (one
JUnit testcase each).

Malformed criteria (unknown key or metric, wrong type, no bound) raise :class:`CriteriaError`
when parsed.  A name that does not occur in the run (a method, manoeuvre, case or wheel with no
metrics) is not an exception: its check fails with status ``"error"`` and a message listing
the names that do occur, so that the report is still written and CI still gates.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import pandas as pd
from pydantic import AfterValidator, BeforeValidator, Field, StringConstraints, model_validator

from ..rundir import CellStatus
from ..schema import Table, check, choice, did_you_mean, quantity
from ..signals import WHEELS
from ..sim.metrics import METRIC_UNITS
from ..sim.tracking_metrics import CENSORED
from .statistics import NOMINAL, RunStatistics, compare_methods, run_statistics

_DESCRIPTIONS = {
    "mae": "mean absolute error",
    "mse": "mean square error",
    "rmse": "root mean square error",
    "max_abs": "maximum absolute error",
    "nrmse_pct": "RMSE normalised by peak |Fx|",
    "eig_err": "eigenvalue tracking error",
    "track_delay": "time to follow a parameter step (tracking runs)",
    "track_spread": "spread of the tracked eigenvalue at rest (tracking runs)",
}
#: the kinds of cell whose metrics a criterion on the metric judges (the others: validation)
_KINDS = {"eig_err": ("identification", "tracking"), "track_delay": ("tracking",), "track_spread": ("tracking",)}
#: metric id -> (description, unit); the units are those of :data:`testbench.sim.metrics.METRIC_UNITS`
METRICS: dict[str, tuple[str, str]] = {m: (d, METRIC_UNITS[m]) for m, d in _DESCRIPTIONS.items()}

_SELECTORS = ("method", "manoeuvre", "case", "wheel", "variant")
#: what a criterion judges: the mean over the repeats or the upper end of its interval
STATISTICS = ("mean", "ci_high")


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
        Margin of ``better_than``: passes when ``value < factor * other`` (``statistic =
        "mean"``) or when the upper end of the interval of the paired ratio is below it
        (``"ci_high"``).
    description : str
        Optional free text.
    variant : tuple of str
        Selected plant variants (``("*",)``: every variant of the run).
    statistic : str
        ``"mean"`` (over the repeats) or ``"ci_high"`` (upper end of its 95 % interval).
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
    variant: tuple[str, ...] = ("*",)
    statistic: str = "mean"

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
        out["statistic"] = self.statistic
        if self.description:
            out["description"] = self.description
        return out


@dataclass(frozen=True)
class Check:
    """The verdict of one criterion on one (method, manoeuvre, case, variant, wheel).

    Attributes
    ----------
    criterion : Criterion
    method, manoeuvre, case, wheel : str
    value : float or None
        Value judged: the mean over the repeats or the upper end of its interval (None when it
        does not exist).
    other_value : float or None
        Value of the ``better_than`` method (its mean), when compared.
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
    variant: str = NOMINAL

    @property
    def passed(self) -> bool:
        """True when the check passed."""
        return self.status == "passed"

    @property
    def test_name(self) -> str:
        """Unique, readable test name: criterion name plus the selected combination."""
        variant = "" if self.variant == NOMINAL else f"{self.variant}/"
        return f"{self.criterion.name} [{self.method} {self.manoeuvre}/{self.case}/{variant}{self.wheel}]"

    def to_json(self) -> dict[str, Any]:
        """The check as a JSON-able dict."""
        return {
            "name": self.test_name,
            "criterion": self.criterion.index,
            "method": self.method,
            "manoeuvre": self.manoeuvre,
            "case": self.case,
            "variant": self.variant,
            "wheel": self.wheel,
            "statistic": self.criterion.statistic,
            "metric": self.criterion.metric,
            "value": _json_float(self.value),
            "other_value": _json_float(self.other_value),
            "unit": self.unit,
            "status": self.status,
            "message": self.message,
        }


def _json_float(x: float | None) -> float | str | None:
    if x is None:
        return None
    return x if math.isfinite(x) else repr(x)


def _names(what: str, valid: Sequence[str] = ()) -> Any:
    """A selector: a non-empty string, a list of them or ``"*"``, as a tuple (each in ``valid``
    when given)."""

    def names(raw: Any) -> tuple[str, ...]:
        if isinstance(raw, str) and raw:
            raw = [raw]
        if not (isinstance(raw, list) and raw and all(isinstance(v, str) and v for v in raw)):
            raise ValueError(f'expected a non-empty string, a list of strings or "*" ({what}), got {raw!r}')
        bad = [v for v in raw if valid and v not in valid]
        if bad:
            raise ValueError(f"expected one of {list(valid)} ({what}), got {bad}{did_you_mean(bad[0], valid)}")
        return tuple(raw)

    return Annotated[tuple[str, ...], BeforeValidator(names)]


def _nonblank(text: str) -> str:
    if not text.strip():
        raise ValueError(f"expected a non-empty string, got {text!r}")
    return text


class _CriterionTable(Table):
    """One ``[[criteria]]`` table as written (module docstring)."""

    name: Annotated[str, AfterValidator(_nonblank)] | None = Field(None, description="shown in report and JUnit")
    description: str = ""
    metric: Annotated[str, choice(sorted(METRICS), "metric")] = Field(..., description="the metric judged")
    method: _names("method ids") = Field(..., description="a method id such as 'cffsir'")  # type: ignore[valid-type]
    manoeuvre: _names("manoeuvre ids") = ("*",)  # type: ignore[valid-type]
    case: _names("disturbance cases") = ("*",)  # type: ignore[valid-type]
    wheel: _names("wheels", (*WHEELS, "mean", "*")) = ("mean",)  # type: ignore[valid-type]
    variant: _names("plant variants") = ("*",)  # type: ignore[valid-type]
    max: float | None = quantity(None, help="upper bound in the metric's unit")
    min: float | None = quantity(None, help="lower bound in the metric's unit")
    better_than: Annotated[str, StringConstraints(min_length=1)] | None = Field(None, description="a method id")
    factor: float = quantity(1.0, gt=0, help="margin of better_than")
    statistic: Literal["mean", "ci_high"] = "mean"

    @model_validator(mode="after")
    def _consistent(self) -> _CriterionTable:
        problems = []
        if self.max is not None and self.min is not None and self.min > self.max:
            problems.append(f"'min' ({self.min:g}) is larger than 'max' ({self.max:g}); no value can pass")
        if self.better_than is not None and self.better_than in self.method:
            problems.append(f"'better_than' = {self.better_than!r} is also the method judged")
        if "factor" in self.model_fields_set and self.better_than is None:
            problems.append("'factor' is only meaningful with 'better_than'")
        if self.max is None and self.min is None and self.better_than is None:
            problems.append("give at least one of 'max', 'min', 'better_than'")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def default_name(self) -> str:
        """``cffsir mae <= 10 better than csir x0.9``: the criterion in words."""
        parts = [
            f"{'/'.join(self.method)} {self.metric}" + (" (upper 95 % bound)" if self.statistic == "ci_high" else "")
        ]
        if self.max is not None:
            parts.append(f"<= {self.max:g}")
        if self.min is not None:
            parts.append(f">= {self.min:g}")
        if self.better_than is not None:
            parts.append(f"better than {self.better_than}" + (f" x{self.factor:g}" if self.factor != 1.0 else ""))
        return " ".join(parts)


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
        Listing every problem found (``<source>: criteria[i].key: ...``: unknown keys with the
        valid ones and the close matches, unknown metric, missing bound, wrong types).
    """
    if raw is None:
        return []
    if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
        raise CriteriaError(f"{source}: 'criteria' must be an array of tables ([[criteria]]); got {type(raw).__name__}")
    problems: list[str] = []
    file = check(_Criteria, {"criteria": raw}, f"{source}:", problems, tables=False)
    if file is None:
        raise CriteriaError("invalid acceptance criteria:\n  " + "\n  ".join(problems))
    keys = ("method", "manoeuvre", "case", "wheel", "max", "min", "better_than", "factor", "description", "variant")
    return [
        Criterion(i, t.name or t.default_name(), t.metric, statistic=t.statistic, **{k: getattr(t, k) for k in keys})
        for i, t in enumerate(file.criteria)
    ]


class _Criteria(Table):
    """The ``[[criteria]]`` tables of a configuration, each checked (every problem at once)."""

    criteria: list[_CriterionTable]


def _expand(selected: Sequence[str], available: Iterable[str]) -> list[str]:
    avail = list(dict.fromkeys(available))
    out: list[str] = []
    for name in selected:
        out.extend(avail if name == "*" else [name])
    return list(dict.fromkeys(out))


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _no_match(crit: Criterion, man: str, case: str, what: str, seen: str) -> Check:
    """The error check of a criterion whose selection matches no ``what`` (manoeuvre, case,
    ...); ``seen`` lists what the run has."""
    return Check(
        crit,
        "/".join(crit.method),
        man,
        case,
        "/".join(crit.wheel),
        None,
        None,
        METRICS[crit.metric][1],
        "error",
        f"the selection matches no {what} with metric {crit.metric!r}; {seen}",
    )


def evaluate_criteria(
    criteria: Sequence[Criterion],
    metrics: pd.DataFrame,
    cells: Sequence[CellStatus] = (),
    stats: RunStatistics | None = None,
) -> list[Check]:
    """Evaluate criteria against a run's metrics.

    Parameters
    ----------
    criteria : sequence of Criterion
    metrics : pandas.DataFrame
        Tidy metrics (columns manoeuvre, case, method, wheel, metric, value, unit; optionally
        variant, repeat).
    cells : sequence of CellStatus
        The run's cells; a failed cell's error is quoted when its values are missing, and ``"*"``
        also expands to cells without metrics (so a failed cell fails the criterion).
    stats : RunStatistics or None
        The run's means and intervals (computed from ``metrics`` when not given).

    Returns
    -------
    list of Check
        In criterion order, then manoeuvre, case, variant, wheel, method.
    """
    if stats is None:
        stats = run_statistics(metrics)
    extra = sorted(
        {
            (m, c.better_than)
            for c in criteria
            if c.statistic == "ci_high" and c.better_than
            for m in c.method
            if m != "*"
        }
        - set(stats.pairs)
    )
    stars = any(c.statistic == "ci_high" and c.better_than and "*" in c.method for c in criteria)
    if stars:
        extra += [
            (m, c.better_than)
            for c in criteria
            if c.statistic == "ci_high" and c.better_than and "*" in c.method
            for m in sorted(set(stats.summary["method"]))
            if m != c.better_than
        ]
    pairs = compare_methods(metrics, list(dict.fromkeys(extra))) if extra else None
    table = stats.summary
    checks: list[Check] = []
    for crit in criteria:
        m = table[table["metric"] == crit.metric]
        kinds = _KINDS.get(crit.metric, ("validation",))
        cell_manoeuvres = [c.manoeuvre for c in cells if c.kind in kinds]
        manoeuvres = _expand(crit.manoeuvre, [*sorted(set(m["manoeuvre"])), *cell_manoeuvres])
        all_mans = sorted(set(table["manoeuvre"]) | {c.manoeuvre for c in cells})
        all_cases = sorted(set(table["case"]) | {c.case for c in cells})
        all_methods = sorted(set(table["method"]))
        all_variants = list(dict.fromkeys(table["variant"])) or [NOMINAL]

        seen = f"manoeuvres in this run: {all_mans}, cases: {all_cases}, methods: {all_methods}"
        if not manoeuvres:
            checks.append(_no_match(crit, "*", "/".join(crit.case), "manoeuvre", seen))
        for man in manoeuvres:
            mm = m[m["manoeuvre"] == man]
            cases = _expand(crit.case, [*sorted(set(mm["case"])), *[c.case for c in cells if c.manoeuvre == man]])
            if not cases:
                checks.append(_no_match(crit, man, "*", "case", seen))
            for case in cases:
                mc = mm[mm["case"] == case]
                variants = _expand(crit.variant, list(dict.fromkeys(mc["variant"])) or [NOMINAL])
                for variant in variants:
                    mv = mc[mc["variant"] == variant]
                    wheels_here = [w for w in WHEELS if w in set(mv["wheel"])]
                    wheels = _expand(crit.wheel, wheels_here if wheels_here else ["mean"])
                    methods = _expand(crit.method, sorted(set(mv["method"]))) or ["*"]
                    for wheel in wheels:
                        for method in methods:
                            checks.append(
                                _check_one(
                                    crit,
                                    stats,
                                    pairs,
                                    method,
                                    man,
                                    case,
                                    variant,
                                    wheel,
                                    cells,
                                    (all_mans, all_cases, all_methods, all_variants),
                                )
                            )
    return checks


def _fmt_row(row: dict[str, Any], unit: str) -> str:
    """``4.72 N`` or, with an interval, ``4.72 N (mean over 5 repeats, 95 % interval 4.6 to
    4.8 N)``."""
    text = f"{_fmt(row['mean'])} {unit}"
    if row["n"] > 1:
        text += f" (mean over {row['n']} repeats"
        if not (math.isnan(row["ci_low"]) or math.isnan(row["ci_high"])):
            text += f", 95 % interval {_fmt(row['ci_low'])} to {_fmt(row['ci_high'])} {unit}"
        text += ")"
    return text


def _censored_repeats(
    stats: RunStatistics, metric: str, man: str, case: str, variant: str, method: str, wheel: str
) -> str:
    """``"k of n repeats"`` when ``metric`` is ``track_delay`` and k > 0 of its repeats are
    right-censored (``track_delay_censored``), else ``""``."""
    if metric != "track_delay":
        return ""
    row = stats.mean(man, case, variant, method, CENSORED, wheel)
    if row is None or not row["n"] or not math.isfinite(row["mean"]) or row["mean"] <= 0.0:
        return ""
    return f"{round(row['mean'] * row['n'])} of {int(row['n'])} repeats"


def _check_one(
    crit: Criterion,
    stats: RunStatistics,
    pairs: pd.DataFrame | None,
    method: str,
    man: str,
    case: str,
    variant: str,
    wheel: str,
    cells: Sequence[CellStatus],
    names: tuple[list[str], list[str], list[str], list[str]],
) -> Check:
    all_mans, all_cases, all_methods, all_variants = names
    default_unit = METRICS[crit.metric][1]
    cell = f"{man}/{case}" + ("" if variant == NOMINAL else f"/{variant}")
    where = f"{crit.metric} of {method} on {cell} (wheel {wheel})"

    def error(msg: str) -> Check:
        return Check(crit, method, man, case, wheel, None, None, default_unit, "error", msg, variant)

    row = stats.mean(man, case, variant, method, crit.metric, wheel)
    if row is None:
        if man not in all_mans:
            return error(f"unknown manoeuvre {man!r}; manoeuvres in this run: {all_mans}")
        if case not in all_cases:
            return error(f"unknown case {case!r}; cases in this run: {all_cases}")
        if variant not in all_variants:
            return error(f"unknown variant {variant!r}; variants in this run: {all_variants}")
        failed = [c for c in cells if c.manoeuvre == man and c.case == case and c.state != "done"]
        if failed:
            c = failed[0]
            return error(f"no value for {where}: cell {c.cell_id} {c.state}: {c.error}")
        if method not in all_methods:
            return error(f"unknown method {method!r}; methods in this run: {all_methods}")
        return error(f"no value for {where} in the metrics table")
    unit = row["unit"] or default_unit
    high = crit.statistic == "ci_high"
    bounded = crit.max is not None or crit.min is not None
    if high and bounded and math.isnan(row["ci_high"]) and math.isfinite(row["mean"]):
        return error(
            f"{where}: {row['note'] or 'no interval'}; statistic = 'ci_high' needs "
            "an interval ([campaign] repeats >= 2)"
        )
    high_value = high and bounded and math.isfinite(row["mean"])
    value = row["ci_high"] if high_value else row["mean"]
    failures: list[str] = []
    notes: list[str] = []
    other: float | None = None
    if not math.isfinite(value):
        failures.append(f"value is {value!r} (estimator diverged?)")
    censored = _censored_repeats(stats, crit.metric, man, case, variant, method, wheel)
    if censored and (crit.max is not None or crit.better_than is not None):
        # a right-censored delay is a lower bound: no upper bound or comparison can pass on it
        failures.append(f"not settled by the end of the run in {censored} (its delay is longer than the value)")
    if crit.max is not None and not value <= crit.max:
        failures.append(f"> max {_fmt(crit.max)} {unit}")
    elif crit.max is not None:
        notes.append(f"<= max {_fmt(crit.max)} {unit}")
    if crit.min is not None and not value >= crit.min:
        failures.append(f"< min {_fmt(crit.min)} {unit}")
    elif crit.min is not None:
        notes.append(f">= min {_fmt(crit.min)} {unit}")
    if crit.better_than is not None:
        orow = stats.mean(man, case, variant, crit.better_than, crit.metric, wheel)
        if orow is None:
            if crit.better_than not in all_methods:
                return error(
                    f"unknown method {crit.better_than!r} in 'better_than'; methods in this run: {all_methods}"
                )
            return error(f"no value of {crit.better_than} to compare {where} with")
        other = orow["mean"]
        scaled = f"{_fmt(crit.factor)} x " if crit.factor != 1.0 else ""
        if high:
            pr = stats.pair(man, case, variant, method, crit.better_than, crit.metric, wheel)
            if pr is None and pairs is not None:
                sel = pairs[
                    (pairs["manoeuvre"] == man)
                    & (pairs["case"] == case)
                    & (pairs["variant"] == variant)
                    & (pairs["method"] == method)
                    & (pairs["reference"] == crit.better_than)
                    & (pairs["wheel"] == wheel)
                    & (pairs["metric"] == crit.metric)
                ]
                pr = None if sel.empty else sel.iloc[0].to_dict()
            if pr is None or math.isnan(pr["ci_high"]):
                why = pr["note"] if pr is not None and pr["note"] else "no interval"
                return error(
                    f"{where}: ratio to {crit.better_than}: {why}; statistic = "
                    "'ci_high' needs an interval ([campaign] repeats >= 2)"
                )
            text = (
                f"ratio to {crit.better_than} {_fmt(pr['ratio'])}, 95 % interval "
                f"{_fmt(pr['ci_low'])} to {_fmt(pr['ci_high'])} over {pr['n']} paired "
                "repeats"
            )
            if not pr["ci_high"] < crit.factor:
                failures.append(
                    f"not confidently better than {crit.better_than}: {text} (upper end not below {_fmt(crit.factor)})"
                )
            else:
                notes.append(f"better than {crit.better_than}: {text}")
        else:
            bound = crit.factor * other
            text = f"{crit.better_than} {scaled}{_fmt_row(orow, unit)}"
            if not value < bound:
                failures.append(f"not better than {text}")
            else:
                notes.append(f"better than {text}")
    what = f"upper end of the 95 % interval of {where}" if high_value else where
    measured = f"{what} = {_fmt(value)} {unit}" if high_value else f"{what} = {_fmt_row(row, unit)}"
    status = "failed" if failures else "passed"
    return Check(
        crit,
        method,
        man,
        case,
        wheel,
        value,
        other,
        unit,
        status,
        f"{measured}: " + "; ".join(failures or notes),
        variant,
    )
