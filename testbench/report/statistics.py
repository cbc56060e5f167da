"""Statistics over the repeats of a run: the tables written as ``statistics.csv`` and
``paired.csv`` (layout in docs/report.md, section "Repeats and intervals").

Pure table arithmetic on the tidy metrics table (pandas in, pandas out, no I/O); the numerics
are :mod:`testbench.report.intervals`.

* :func:`summarise`: per manoeuvre, case, variant, method, wheel and metric, the mean over the
  repeats with its 95 % Student t interval (``ci_low``, ``ci_high``); for the censoring flag
  ``track_delay_censored`` the fraction of repeats flagged with its Wilson score interval.
* :func:`compare_methods`: per cell, wheel and metric, the ratio of a method's error to a
  reference method's (CFF-SIR / C-SIR and every pair the configuration names), paired by repeat,
  with its interval and a verdict (better, worse, not distinguishable, no verdict).

A metrics table without the columns ``variant`` and ``repeat`` (a run from before those axes)
is read as variant ``"nominal"``, repeat 0 (:func:`testbench.rundir.with_axes`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ..rundir import AXES, with_axes
from ..sim.tracking_metrics import CENSORED
from .censored import censored_pair
from .intervals import (
    LEVEL,
    MeanInterval,
    RatioInterval,
    mean_interval,
    paired_ratio_interval,
    proportion_interval,
    ratio_verdict,
)

__all__ = [
    "NOMINAL",
    "DEFAULT_PAIRS",
    "CELL_KEYS",
    "STAT_COLUMNS",
    "PAIR_COLUMNS",
    "StatisticsError",
    "check_unique",
    "summarise",
    "with_reference",
    "compare_methods",
    "parse_pairs",
    "RunStatistics",
    "run_statistics",
]

#: variant of runs without a plant-variant axis
NOMINAL = AXES["variant"]
#: the comparison every run makes when both methods are present (method, reference)
DEFAULT_PAIRS: tuple[tuple[str, str], ...] = (("cffsir", "csir"),)
#: what identifies a value apart from its repeat
CELL_KEYS = ("manoeuvre", "case", "variant", "method", "wheel", "metric")
#: columns of statistics.csv
STAT_COLUMNS = (
    "manoeuvre",
    "case",
    "variant",
    "method",
    "wheel",
    "metric",
    "unit",
    "n",
    "mean",
    "std",
    "ci_low",
    "ci_high",
    "note",
    "best_method",
    "ratio_to_best",
)
#: columns of paired.csv
PAIR_COLUMNS = (
    "manoeuvre",
    "case",
    "variant",
    "method",
    "reference",
    "wheel",
    "metric",
    "unit",
    "n",
    "mean_method",
    "mean_reference",
    "ratio",
    "ci_low",
    "ci_high",
    "verdict",
    "note",
)


class StatisticsError(ValueError):
    """A metrics table or a comparison specification cannot be summarised."""


def check_unique(m: pd.DataFrame) -> None:
    """Raise :class:`StatisticsError` when two rows of a table with axes share their cell,
    method, wheel, metric and repeat."""
    dup = m.duplicated(list(CELL_KEYS) + ["repeat"], keep=False)
    if dup.any():
        first = m.loc[dup, list(CELL_KEYS) + ["repeat"]].iloc[0].to_dict()
        raise StatisticsError(
            f"the metrics table holds {int(dup.sum())} rows that repeat the "
            f"same (manoeuvre, case, variant, method, wheel, metric, repeat), "
            f"e.g. {first}"
        )


def summarise(metrics: pd.DataFrame, level: float = LEVEL) -> pd.DataFrame:
    """Mean over the repeats and its confidence interval, per cell, method, wheel and metric.

    Parameters
    ----------
    metrics : pandas.DataFrame
        Tidy metrics table (manoeuvre, case, method, wheel, metric, value, unit, and optionally
        variant, repeat).
    level : float
        Confidence level (default 0.95).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`STAT_COLUMNS`, in the order in which the cells first occur: ``n`` the
        number of repeats, ``mean`` and ``std`` (sample, ``ddof = 1``) in the metric's unit,
        ``ci_low``/``ci_high`` the Student t interval (NaN without one; its lower end at
        least 0, every metric being an error measure; the flag ``track_delay_censored``: the
        Wilson score interval of the fraction flagged, in [0, 1]), ``note`` why an interval is missing,
        degenerate or clipped at 0 (empty otherwise); ``best_method`` the method with the lowest
        mean of the cell, wheel and metric (the reference of the cell, chosen on these very
        values: an oracle, not a recommendation) and ``ratio_to_best`` this row's mean over its.
    """
    m = with_axes(metrics)
    check_unique(m)
    rows: list[dict[str, Any]] = []
    values, units = m["value"].to_numpy(dtype=float), m["unit"].to_numpy(dtype=object)
    for key, idx in _groups(m, CELL_KEYS, m["repeat"].to_numpy()):
        if key[-1] == CENSORED:  # a 0/1 flag per repeat: the fraction flagged, in [0, 1]
            iv = proportion_interval(values[idx], level)
        else:  # every metric is an error measure (>= 0): an interval reaching below 0 is clipped
            iv = mean_interval(values[idx], level, lower_bound=0.0)
        rows.append(
            dict(
                zip(CELL_KEYS, key),
                unit=_unit(units[np.sort(idx)]),
                mean=iv.mean,
                std=iv.std,
                note=iv.note,
                **_interval_columns(iv),
            )
        )
    return with_reference(pd.DataFrame(rows, columns=list(STAT_COLUMNS)))


def with_reference(summary: pd.DataFrame) -> pd.DataFrame:
    """``best_method`` and ``ratio_to_best`` of every row of a summary (:func:`summarise`): per
    manoeuvre, case, variant, wheel and metric the method with the lowest finite mean (ties: the
    first in table order) and each method's mean over it (NaN without a finite mean; when the
    best mean is 0: 1 for a mean of 0, inf for the others). The one place the reference of a
    cell is computed: the report's leaderboard reads these columns."""
    out = summary.copy()
    out["best_method"], out["ratio_to_best"] = "", np.nan
    if out.empty:
        return out
    keys = [k for k in CELL_KEYS if k != "method"]
    means = out["mean"].to_numpy(dtype=float)
    best_method = np.full(len(out), "", dtype=object)
    ratio = np.full(len(out), np.nan)
    for _, idx in _groups(out, keys, np.zeros(len(out))):
        idx = np.sort(idx)
        finite = idx[np.isfinite(means[idx])]
        if finite.size == 0:
            continue
        b = finite[np.argmin(means[finite])]
        best_method[idx] = out["method"].iat[b]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = means[idx] / means[b] if means[b] > 0 else np.where(means[idx] == 0, 1.0, np.inf)
        ratio[idx] = np.where(np.isfinite(means[idx]), r, np.nan)
    out["best_method"], out["ratio_to_best"] = best_method, ratio
    return out


def _groups(m: pd.DataFrame, keys: Sequence[str], within: np.ndarray) -> Iterator[tuple[tuple, np.ndarray]]:
    """``(key values, row positions)`` of every group of rows sharing ``keys``, the groups in
    the order of their first row, the rows of a group ordered by ``within`` (ties in table
    order): what ``m.groupby(keys, sort=False)`` with a sort by ``within`` per group gives,
    without a DataFrame per group."""
    codes = m.groupby(list(keys), sort=False).ngroup().to_numpy()
    order = np.lexsort((np.arange(codes.size), within, codes))
    bounds = np.flatnonzero(np.diff(codes[order])) + 1
    cols = [m[k].to_numpy(dtype=object) for k in keys]
    for idx in np.split(order, bounds) if order.size else []:
        first = int(idx.min())
        yield tuple(c[first] for c in cols), idx


def _interval_columns(iv: MeanInterval | RatioInterval) -> dict[str, Any]:
    """The columns both tables take from an interval: ``n`` (repeats), ``ci_low``, ``ci_high``."""
    return {"n": iv.n, "ci_low": iv.low, "ci_high": iv.high}


def _unit(units: np.ndarray) -> str:
    """The first non-empty unit of a group's rows (in table order), else ``""``."""
    return next((u for u in units if isinstance(u, str) and u), "")


def parse_pairs(raw: Any, source: str = "config.toml") -> list[tuple[str, str]]:
    """The method pairs to compare: :data:`DEFAULT_PAIRS` and ``[campaign] compare``.

    Parameters
    ----------
    raw : list of [str, str] or None
        ``config["campaign"]["compare"]``: pairs ``[method, reference]``, the ratio is
        method / reference.
    source : str
        File named in error messages.

    Returns
    -------
    list of (str, str)
        The default pair first, then the configured ones, each once.

    Raises
    ------
    StatisticsError
        When ``raw`` is not a list of two different method id strings per entry.
    """
    pairs = list(DEFAULT_PAIRS)
    if raw is None:
        return pairs
    if not isinstance(raw, list):
        raise StatisticsError(
            f"{source} [campaign].compare: expected a list of "
            f'[method, reference] pairs, e.g. [["aff", "csir"]]; got {raw!r}'
        )
    problems = []
    for i, pair in enumerate(raw):
        if not isinstance(pair, list) or len(pair) != 2 or not all(isinstance(p, str) and p for p in pair):
            problems.append(f"compare[{i}] must be [method, reference] (two method ids); got {pair!r}")
        elif pair[0] == pair[1]:
            problems.append(f"compare[{i}] compares {pair[0]!r} with itself")
        elif tuple(pair) not in pairs:
            pairs.append((pair[0], pair[1]))
    if problems:
        raise StatisticsError(f"{source} [campaign].compare: " + "; ".join(problems))
    return pairs


def _repeats_text(reps: Iterable[int]) -> str:
    reps = sorted(reps)
    return ("repeat " if len(reps) == 1 else "repeats ") + ", ".join(map(str, reps))


def compare_methods(
    metrics: pd.DataFrame, pairs: Sequence[tuple[str, str]] = DEFAULT_PAIRS, level: float = LEVEL
) -> pd.DataFrame:
    """Ratio of a method's error to a reference method's, paired by repeat, per cell.

    Parameters
    ----------
    metrics : pandas.DataFrame
        Tidy metrics table (as :func:`summarise`).
    pairs : sequence of (method, reference)
        Pairs to compare; a pair whose methods do not both occur in a cell is left out there.
    level : float
        Confidence level (default 0.95).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`PAIR_COLUMNS`: ``n`` the number of repeats with both methods,
        ``mean_method``/``mean_reference`` their arithmetic means, ``ratio`` the geometric mean
        of the per-repeat ratios with its interval ``ci_low``/``ci_high``
        (:func:`testbench.report.intervals.paired_ratio_interval`), ``verdict`` of the method
        against the reference from the interval (``better``: the whole interval below 1,
        ``worse``: above 1, ``not distinguishable``: it contains 1, ``no verdict``: no
        interval), ``note`` why (repeats left out, one repeat, non-finite values).
    """
    m = with_axes(metrics)
    check_unique(m)
    rows: list[dict[str, Any]] = []
    cell_keys = [k for k in CELL_KEYS if k != "method"]
    values, units = m["value"].to_numpy(dtype=float), m["unit"].to_numpy(dtype=object)
    methods, repeats = m["method"].to_numpy(dtype=object), m["repeat"].to_numpy()
    censored = _censor_flags(m)
    for key, idx in _groups(m, cell_keys, repeats):
        if key[-1] == CENSORED:  # a flag of track_delay, compared with it (no ratio of its own)
            continue
        by_method: dict[str, dict[int, float]] = {}
        for i in idx:  # rows in repeat order: each method's repeats ascending
            by_method.setdefault(methods[i], {})[int(repeats[i])] = values[i]
        unit = _unit(units[np.sort(idx)])
        for meth, ref in pairs:
            if meth not in by_method or ref not in by_method:
                continue
            a, b = by_method[meth], by_method[ref]
            common = sorted(set(a) & set(b))
            va = np.array([a[r] for r in common], dtype=float)
            vb = np.array([b[r] for r in common], dtype=float)
            flags = censored.get(key[:-1]) if key[-1] == "track_delay" else None
            if flags:  # a right-censored metric (testbench.report.censored)
                ca = np.array([flags.get((meth, r), False) for r in common], dtype=bool)
                cb = np.array([flags.get((ref, r), False) for r in common], dtype=bool)
                iv, verdict = censored_pair(va, vb, ca, cb, level, what=(meth, ref))
            else:
                iv = paired_ratio_interval(va, vb, level, what=(meth, ref))
                verdict = ratio_verdict(iv)
            notes = [iv.note] if iv.note else []
            for side, other, name in ((a, b, ref), (b, a, meth)):
                lost = sorted(set(side) - set(other))
                if lost:
                    notes.append(f"{_repeats_text(lost)} without {name}: left out")
            row = dict(zip(cell_keys, key))
            rows.append(
                dict(
                    row,
                    method=meth,
                    reference=ref,
                    unit=unit,
                    mean_method=iv.mean_a,
                    mean_reference=iv.mean_b,
                    ratio=iv.ratio,
                    verdict=verdict,
                    note="; ".join(notes),
                    **_interval_columns(iv),
                )
            )
    return pd.DataFrame(rows, columns=list(PAIR_COLUMNS))


def _censor_flags(m: pd.DataFrame) -> dict[tuple, dict[tuple[str, int], bool]]:
    """The ``track_delay_censored`` flags of a metrics table: per (manoeuvre, case, variant,
    wheel), ``{(method, repeat): censored}``."""
    sel = m[m["metric"] == CENSORED]
    out: dict[tuple, dict[tuple[str, int], bool]] = {}
    cols = [sel[k].to_numpy(dtype=object) for k in ("manoeuvre", "case", "variant", "wheel", "method")]
    for man, case, variant, wheel, meth, rep, v in zip(*cols, sel["repeat"].to_numpy(), sel["value"].to_numpy()):
        out.setdefault((man, case, variant, wheel), {})[(meth, int(rep))] = bool(v > 0.5)
    return out


@dataclass(frozen=True)
class RunStatistics:
    """The statistics of one run: what ``statistics.csv`` and ``paired.csv`` hold.

    Attributes
    ----------
    summary : pandas.DataFrame
        :func:`summarise` of the run's metrics (columns :data:`STAT_COLUMNS`).
    paired : pandas.DataFrame
        :func:`compare_methods` for :attr:`pairs` (columns :data:`PAIR_COLUMNS`).
    pairs : list of (str, str)
        The compared (method, reference) pairs.
    repeats : int
        The largest number of repeats of any value (1 for a run without repeats).
    variants : list of str
        The plant variants in the run, in order of occurrence.
    """

    summary: pd.DataFrame
    paired: pd.DataFrame
    pairs: list[tuple[str, str]]
    repeats: int
    variants: list[str]
    _means: dict[tuple, dict[str, Any]] = field(init=False, repr=False, compare=False)
    _pairs: dict[tuple, dict[str, Any]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_means", {tuple(r[k] for k in CELL_KEYS): r for r in self.summary.to_dict("records")})
        keys = ("manoeuvre", "case", "variant", "method", "reference", "wheel", "metric")
        object.__setattr__(self, "_pairs", {tuple(r[k] for k in keys): r for r in self.paired.to_dict("records")})

    def mean(
        self, manoeuvre: str, case: str, variant: str, method: str, metric: str, wheel: str = "mean"
    ) -> dict[str, Any] | None:
        """The row of :attr:`summary` of one value (None if there is none)."""
        return self._means.get((manoeuvre, case, variant, method, wheel, metric))

    def pair(
        self, manoeuvre: str, case: str, variant: str, method: str, reference: str, metric: str, wheel: str = "mean"
    ) -> dict[str, Any] | None:
        """The row of :attr:`paired` of one comparison (None if there is none)."""
        return self._pairs.get((manoeuvre, case, variant, method, reference, wheel, metric))


def run_statistics(
    metrics: pd.DataFrame, config: dict[str, Any] | None = None, source: str = "config.toml", level: float = LEVEL
) -> RunStatistics:
    """Means, intervals and paired comparisons of a run.

    Parameters
    ----------
    metrics : pandas.DataFrame
        The run's tidy metrics table.
    config : dict or None
        The run's configuration (``[campaign] compare`` names extra pairs).
    source : str
        File named in error messages.
    level : float
        Confidence level (default 0.95).

    Raises
    ------
    StatisticsError
        A malformed ``repeat`` column, duplicate rows or a malformed ``compare`` key.
    """
    camp = (config or {}).get("campaign")
    pairs = parse_pairs(camp.get("compare") if isinstance(camp, dict) else None, source)
    summary = summarise(metrics, level)
    paired = compare_methods(metrics, pairs, level)
    repeats = int(summary["n"].max()) if not summary.empty else 0
    variants = list(dict.fromkeys(summary["variant"])) if not summary.empty else []
    return RunStatistics(summary, paired, pairs, repeats, variants)
