"""A run against a baseline run: the change of every metric per cell, its interval and verdict.

Whether the two runs are comparable at all, and how they are paired (by repeat with the same
seeds, unpaired otherwise), is :mod:`testbench.compare.comparability`'s.

Per manoeuvre, case, variant, method and metric (wheel mean) the change is the ratio run /
baseline minus 1 (relative change, lower is better), with its 95 % interval when there are at
least two repeats to compare (paired: the log ratio of repeat pairs; unpaired: Welch on the
logs; :mod:`testbench.report.intervals`). Verdicts (``tolerance`` is a relative change):

* ``worse``: the change exceeds ``tolerance`` and is beyond noise: its 95 % interval lies above
  0 *and* its t test stays significant after Holm's correction over all the values that differ
  between the runs (the chance of any false "worse" or "better" in the whole comparison is at
  most 5 %, however many cells there are; a value identical in every repeat is no test);
  without an interval, the change exceeds ``tolerance``; also a value that is finite in the
  baseline and not in the run (diverged) and a cell that failed in the run;
* ``better``: the mirror image;
* ``unchanged``: otherwise (no change beyond noise and tolerance);
* ``not comparable``: the cell or method is missing on one side (named in the note).

Pure logic on two :class:`~testbench.rundir.RunData`; reading and writing is the caller's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from ..report.intervals import LEVEL, holm, independent_ratio_interval, paired_ratio_interval
from ..report.statistics import check_unique
from ..rundir import RunData, with_axes
from ..sim.tracking_metrics import CENSORED
from .comparability import comparison_mode, comparison_notes

__all__ = [
    "VERDICTS",
    "CHANGE_COLUMNS",
    "CellChange",
    "BaselineComparison",
    "compare_runs",
    "DEFAULT_TOLERANCE",
]

#: verdicts in the order the comparison page shows them
VERDICTS = ("worse", "better", "unchanged", "not comparable")
#: default relative tolerance (1 %)
DEFAULT_TOLERANCE = 0.01
#: columns of compare.csv
CHANGE_COLUMNS = (
    "manoeuvre",
    "case",
    "variant",
    "method",
    "metric",
    "unit",
    "mode",
    "n_baseline",
    "n_run",
    "baseline",
    "run",
    "change",
    "ci_low",
    "ci_high",
    "p_value",
    "tolerance",
    "verdict",
    "note",
)


@dataclass(frozen=True)
class CellChange:
    """The change of one metric of one method in one cell (wheel mean).

    Attributes
    ----------
    manoeuvre, case, variant, method, metric, unit : str
    mode : str
        ``"paired"`` (by repeat, same seeds), ``"unpaired"`` (different seeds),
        ``"tolerance"`` (one repeat to compare: no interval) or ``""`` (not comparable).
    n_baseline, n_run : int
        Repeats on each side (with a value).
    baseline, run : float
        Means over the repeats used [unit of the metric]; NaN when missing.
    change : float
        Relative change run / baseline - 1 (from the log-scale ratio when repeats are
        compared); NaN when not comparable.
    ci_low, ci_high : float
        Its 95 % interval; NaN without one.
    verdict : str
        One of :data:`VERDICTS`.
    note : str
        Why, in words (missing cell or method, diverged, no interval, repeats left out).
    p_value : float
        Two-sided p-value of "no change" (the test the interval inverts); NaN without one.
    """

    manoeuvre: str
    case: str
    variant: str
    method: str
    metric: str
    unit: str
    mode: str
    n_baseline: int
    n_run: int
    baseline: float
    run: float
    change: float
    ci_low: float
    ci_high: float
    verdict: str
    note: str = ""
    p_value: float = math.nan

    @property
    def key(self) -> tuple[str, str, str, str, str]:
        """(manoeuvre, case, variant, method, metric)."""
        return (self.manoeuvre, self.case, self.variant, self.method, self.metric)

    @property
    def label(self) -> str:
        """``method manoeuvre/case[/variant] metric``, for messages and JUnit."""
        cell = f"{self.manoeuvre}/{self.case}"
        if self.variant != "nominal":
            cell += f"/{self.variant}"
        return f"{self.method} {cell} {self.metric}"


@dataclass
class BaselineComparison:
    """A run compared with a baseline.

    Attributes
    ----------
    baseline, run : Path
        The two run directories.
    mode : str
        ``"paired"``, ``"unpaired"`` or ``"tolerance"`` (see :class:`CellChange`).
    tolerance : float
        Relative tolerance used.
    changes : list of CellChange
        One per (manoeuvre, case, variant, method, metric) of either run.
    notes : list of str
        Tolerated differences between the runs (ignored keys, different selections).
    """

    baseline: Path
    run: Path
    mode: str
    tolerance: float
    changes: list[CellChange]
    notes: list[str] = field(default_factory=list)

    def count(self, verdict: str) -> int:
        """Number of changes with ``verdict``."""
        return sum(c.verdict == verdict for c in self.changes)

    @property
    def worse(self) -> list[CellChange]:
        """The regressions."""
        return [c for c in self.changes if c.verdict == "worse"]

    def table(self) -> pd.DataFrame:
        """The changes as a table with :data:`CHANGE_COLUMNS` (compare.csv)."""
        rows = [
            dict(
                manoeuvre=c.manoeuvre,
                case=c.case,
                variant=c.variant,
                method=c.method,
                metric=c.metric,
                unit=c.unit,
                mode=c.mode,
                n_baseline=c.n_baseline,
                n_run=c.n_run,
                baseline=c.baseline,
                run=c.run,
                change=c.change,
                ci_low=c.ci_low,
                ci_high=c.ci_high,
                p_value=c.p_value,
                tolerance=self.tolerance,
                verdict=c.verdict,
                note=c.note,
            )
            for c in self.changes
        ]
        return pd.DataFrame(rows, columns=list(CHANGE_COLUMNS))


# ----------------------------------------------------------------------------- changes
def _values(
    metrics: pd.DataFrame, metrics_used: Sequence[str] | None
) -> dict[tuple[str, str, str, str, str], pd.Series]:
    """(manoeuvre, case, variant, method, metric) -> wheel-mean values indexed by repeat."""
    m = with_axes(metrics)
    check_unique(m)
    m = m[m["wheel"] == "mean"]
    m = _censored_as_nan(m)
    if metrics_used is not None:
        m = m[m["metric"].isin(list(metrics_used))]
    out = {}
    for key, g in m.groupby(["manoeuvre", "case", "variant", "method", "metric"], sort=False):
        out[key] = g.set_index("repeat")["value"].astype(float).sort_index()
    return out


def _censored_as_nan(m: pd.DataFrame) -> pd.DataFrame:
    """A right-censored ``track_delay`` (``track_delay_censored`` 1: not settled, the value a
    lower bound) as NaN, what runs from before the flag recorded, and without the flag rows:
    settled against not settled is then better or worse, not settled in both unchanged."""
    flag = m["metric"] == CENSORED
    if not flag.any():
        return m
    keys = ["manoeuvre", "case", "variant", "method", "wheel", "repeat"]
    cens = m.loc[flag & (m["value"] > 0.5), keys].drop_duplicates().assign(_censored=True)
    out = m[~flag].merge(cens, on=keys, how="left")
    hit = out["_censored"].eq(True).to_numpy() & (out["metric"] == "track_delay").to_numpy()
    out.loc[hit, "value"] = np.nan
    return out.drop(columns="_censored")


def _units(metrics: pd.DataFrame) -> dict[str, str]:
    return {str(k): str(u) for k, u in zip(metrics["metric"], metrics["unit"]) if u}


def _failed_cells(run: RunData) -> dict[tuple[str, str, str], str]:
    out: dict[tuple[str, str, str], str] = {}
    for c in run.cells:
        if c.state != "done":
            out.setdefault(
                (c.manoeuvre, c.case, c.variant), f"cell {c.cell_id} {c.state}: {c.error or 'no error recorded'}"
            )
    return out


def _methods(run: RunData, values: dict) -> set[str]:
    camp = run.config.get("campaign")
    camp = camp if isinstance(camp, dict) else {}
    listed = camp.get("methods")
    listed = listed if isinstance(listed, list) else []
    return set(map(str, listed)) | {k[3] for k in values}


def _verdict(change: float, low: float, high: float, tolerance: float) -> str:
    has_iv = not (math.isnan(low) or math.isnan(high))
    if change > tolerance and (not has_iv or low > 0.0):
        return "worse"
    if change < -tolerance and (not has_iv or high < 0.0):
        return "better"
    return "unchanged"


def _one(
    key: tuple[str, str, str, str, str],
    unit: str,
    b: pd.Series,
    r: pd.Series,
    mode: str,
    tolerance: float,
    level: float,
) -> CellChange:
    man, case, variant, method, metric = key
    nan = math.nan
    notes: list[str] = []
    if mode in ("paired", "tolerance"):  # the same seeds: repeat r against repeat r
        common = sorted(set(b.index) & set(r.index))
        lost = sorted(set(b.index) ^ set(r.index))
        if lost:
            notes.append(f"repeat(s) {', '.join(map(str, lost))} on one side only: left out of the paired comparison")
        b, r = b.loc[common], r.loc[common]
    vb, vr = b.to_numpy(dtype=float), r.to_numpy(dtype=float)

    def out(
        verdict: str,
        change: float = nan,
        low: float = nan,
        high: float = nan,
        used_mode: str = mode,
        p_value: float = nan,
    ) -> CellChange:
        with np.errstate(invalid="ignore", over="ignore"):
            mb = float(np.mean(vb)) if vb.size else nan
            mr = float(np.mean(vr)) if vr.size else nan
        return CellChange(
            man,
            case,
            variant,
            method,
            metric,
            unit,
            used_mode,
            int(vb.size),
            int(vr.size),
            mb,
            mr,
            change,
            low,
            high,
            verdict,
            "; ".join(notes),
            p_value,
        )

    if vb.size == 0 or vr.size == 0:
        notes.append("no common repeat")
        return out("not comparable", used_mode="")
    fin_b, fin_r = bool(np.isfinite(vb).all()), bool(np.isfinite(vr).all())
    if not (fin_b and fin_r):
        if fin_b:
            notes.append("not finite in the run (diverged estimate?), finite in the baseline")
            return out("worse")
        if fin_r:
            notes.append("not finite in the baseline, finite in the run")
            return out("better")
        notes.append("not finite in both runs")
        return out("unchanged")
    if (vb <= 0).any() or (vr <= 0).any():
        # a perfect estimate (0): no ratio; compare the means directly
        mb, mr = float(np.mean(vb)), float(np.mean(vr))
        if mb == mr:
            notes.append("the same value in both runs")
            return out("unchanged", 0.0, used_mode="tolerance")
        if mb <= 0:
            notes.append(f"baseline value {mb:g}: no relative change")
            return out("worse" if mr > mb else "better", math.inf if mr > mb else -math.inf, used_mode="tolerance")
        change = mr / mb - 1.0
        notes.append("a value <= 0: compared by the means, no interval")
        return out(_verdict(change, nan, nan, tolerance), change, used_mode="tolerance")
    if mode == "paired" and vb.size >= 2:
        iv = paired_ratio_interval(vr, vb, level, what=("run", "baseline"))
    elif mode == "unpaired" and vb.size >= 2 and vr.size >= 2:
        iv = independent_ratio_interval(vr, vb, level, what=("run", "baseline"))
    else:
        change = float(np.mean(vr)) / float(np.mean(vb)) - 1.0
        if mode != "tolerance":
            notes.append("one repeat to compare: no interval, relative tolerance only")
        return out(_verdict(change, nan, nan, tolerance), change, used_mode="tolerance")
    if iv.note:
        notes.append(iv.note)
    change, low, high = iv.ratio - 1.0, iv.low - 1.0, iv.high - 1.0
    return out(_verdict(change, low, high, tolerance), change, low, high, p_value=iv.p_value)


def compare_runs(
    baseline: RunData,
    run: RunData,
    *,
    tolerance: float = DEFAULT_TOLERANCE,
    ignore: Iterable[str] = (),
    metrics: Sequence[str] | None = None,
    level: float = LEVEL,
) -> BaselineComparison:
    """Compare a run with a baseline run, cell by cell.

    Parameters
    ----------
    baseline, run : RunData
        The two run directories as read by :func:`testbench.rundir.load_run`.
    tolerance : float
        Relative change (>= 0) that counts as a change at all (0.01: 1 %).
    ignore : iterable of str
        Configuration keys (dotted, e.g. ``"tuning.space.cffsir"``) whose differences are
        accepted; they are listed in the comparison's notes.
    metrics : sequence of str or None
        Metrics to compare (default: every metric of the runs).
    level : float
        Confidence level of the intervals (default 0.95).

    Returns
    -------
    BaselineComparison

    Raises
    ------
    NotComparableError
        Different configuration, plant FMUs, or seeds of single-seed runs; naming each
        difference.
    ValueError
        A negative or non-finite tolerance.
    """
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite relative change >= 0 (0.01 = 1 %); got {tolerance!r}")
    ignore = list(ignore)
    vb, vr = _values(baseline.metrics, metrics), _values(run.metrics, metrics)
    mode, seeds = comparison_mode(baseline, run, vb, vr, ignore)
    notes = comparison_notes(baseline, run, ignore, mode, seeds)
    units = {**_units(baseline.metrics), **_units(run.metrics)}
    failed_run, failed_base = _failed_cells(run), _failed_cells(baseline)
    methods_run, methods_base = _methods(run, vr), _methods(baseline, vb)
    changes: list[CellChange] = []
    for key in list(vb) + [k for k in vr if k not in vb]:
        unit = units.get(key[4], "")
        if key in vb and key in vr:
            change = _one(key, unit, vb[key], vr[key], mode, tolerance, level)
            cell = key[:3]
            if cell in failed_run and cell not in failed_base:
                change = replace(
                    change,
                    verdict="worse",
                    note="; ".join(filter(None, [f"failed in the run: {failed_run[cell]}", change.note])),
                )
            changes.append(change)
        elif key in vb:
            changes.append(_one_sided(key, unit, vb[key], "run", failed_run, methods_run))
        else:
            changes.append(_one_sided(key, unit, vr[key], "baseline", failed_base, methods_base))
    changes = _family_correction(changes, level)
    return BaselineComparison(baseline.path, run.path, mode, float(tolerance), changes, notes)


def _side_mean(side: pd.Series) -> float:
    return float(np.mean(side.to_numpy(dtype=float))) if len(side) else math.nan


def _one_sided(
    key: tuple[str, str, str, str, str], unit: str, side: pd.Series, missing_in: str, failed: dict, methods: set
) -> CellChange:
    """A value only one side has; ``missing_in`` (``"run"`` or ``"baseline"``) is the side
    without it, ``failed`` and ``methods`` are that side's failed cells and methods. Worse when
    the run's cell failed, otherwise not comparable; the note says why."""
    man, case, variant, method, metric = key
    cell = (man, case, variant)
    verdict = "not comparable"
    if cell in failed:
        verdict = "worse" if missing_in == "run" else verdict
        note = f"failed in the {missing_in}: {failed[cell]}"
    elif method not in methods:
        note = f"method {method} is not in the {missing_in}"
    else:
        note = f"no value in the {missing_in}'s metrics table"
    n, mean, nan = len(side), _side_mean(side), math.nan
    sides = (n, 0, mean, nan) if missing_in == "run" else (0, n, nan, mean)
    return CellChange(*key, unit, "", *sides, nan, nan, nan, verdict, note)


def _family_correction(changes: list[CellChange], level: float) -> list[CellChange]:
    """Holm's correction over every value with an interval that differs between the runs: a
    "worse" or "better" from an interval whose test does not survive it becomes "unchanged",
    with a note. A value with the same ratio 1 in every repeat (the interval [0, 0]: identical
    in both runs) is no test: nothing about it changed."""
    tested = [
        i for i, c in enumerate(changes) if not math.isnan(c.p_value) and not (c.ci_low == 0.0 and c.ci_high == 0.0)
    ]
    rejected = holm([changes[i].p_value for i in tested], 1.0 - level)
    out = list(changes)
    for i, ok in zip(tested, rejected):
        c = out[i]
        if c.verdict in ("worse", "better") and not ok and not c.note.startswith("failed in"):
            note = (
                f"the 95 % interval excludes 0, but the change is not beyond noise once "
                f"corrected for the {len(tested)} values that differ between the runs "
                f"(Holm, family-wise {1 - level:.0%}; p = {c.p_value:.2g})"
            )
            out[i] = replace(c, verdict="unchanged", note="; ".join(filter(None, [c.note, note])))
    return out
