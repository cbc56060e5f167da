"""Tables over repeats (testbench.report.statistics) from metrics tables built here: the means
and intervals equal the closed forms, pairs are matched by repeat (not by row order), old runs
without the variant/repeat columns are read as one nominal repeat, and problems are named."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from testbench.report.statistics import (
    PAIR_COLUMNS,
    STAT_COLUMNS,
    StatisticsError,
    compare_methods,
    parse_pairs,
    summarise,
)
from testbench.rundir import RunDirError


def table(
    values: dict[tuple[str, str, str, str], list[float]], metric: str = "mae", wheel: str = "mean", unit: str = "N"
) -> pd.DataFrame:
    """(manoeuvre, case, variant, method) -> one value per repeat, as a tidy table."""
    rows = []
    for (man, case, variant, method), vals in values.items():
        for r, v in enumerate(vals):
            rows.append(
                dict(
                    manoeuvre=man,
                    case=case,
                    variant=variant,
                    method=method,
                    wheel=wheel,
                    metric=metric,
                    value=v,
                    unit=unit,
                    repeat=r,
                )
            )
    return pd.DataFrame(rows)


def test_summarise_means_and_t_intervals():
    vals = [4.0, 4.5, 3.9, 4.2, 4.4]
    m = table({("jturn", "noise", "nominal", "cffsir"): vals, ("jturn", "noise", "deviated", "cffsir"): [5.0, 5.0]})
    s = summarise(m)
    assert list(s.columns) == list(STAT_COLUMNS)
    row = s.iloc[0]
    x = np.array(vals)
    half = stats.t.ppf(0.975, 4) * x.std(ddof=1) / math.sqrt(5)
    assert (row.manoeuvre, row.case, row.variant, row.method, row.wheel, row.metric, row.unit, row.n) == (
        "jturn",
        "noise",
        "nominal",
        "cffsir",
        "mean",
        "mae",
        "N",
        5,
    )
    assert row["mean"] == pytest.approx(x.mean(), rel=1e-15)
    assert row["std"] == pytest.approx(x.std(ddof=1), rel=1e-14)
    assert (row.ci_low, row.ci_high) == (
        pytest.approx(x.mean() - half, rel=1e-13),
        pytest.approx(x.mean() + half, rel=1e-13),
    )
    assert row.note == ""
    dev = s.iloc[1]
    assert dev.variant == "deviated" and (dev.ci_low, dev.ci_high) == (5.0, 5.0)
    assert "zero spread" in dev.note


def test_old_runs_without_axes_are_one_nominal_repeat():
    m = pd.DataFrame(
        [dict(manoeuvre="jturn", case="clean", method="csir", wheel="FL", metric="mse", value=2.5, unit="N^2")]
    )
    s = summarise(m)
    assert len(s) == 1 and s.iloc[0].variant == "nominal" and s.iloc[0].n == 1
    assert s.iloc[0]["mean"] == 2.5 and math.isnan(s.iloc[0].ci_low)
    assert s.iloc[0].note == "1 repeat: no interval"


def test_bad_repeat_and_duplicates_are_named():
    m = table({("jturn", "clean", "nominal", "csir"): [1.0, 2.0]})
    bad = m.assign(repeat=["0", "x"])
    with pytest.raises(RunDirError, match="'repeat' must hold integers >= 0; got \\['x'\\]"):
        summarise(bad)
    dup = pd.concat([m, m.iloc[[0]]])
    with pytest.raises(StatisticsError, match="2 rows that repeat the same"):
        summarise(dup)


def test_compare_methods_pairs_by_repeat_not_row_order():
    a = [2.0, 3.0, 5.0, 4.0]
    b = [4.0, 3.0, 4.0, 6.0]
    m = table({("sine", "noise", "nominal", "cffsir"): a, ("sine", "noise", "nominal", "csir"): b})
    shuffled = m.sample(frac=1.0, random_state=3)
    p = compare_methods(shuffled)
    assert list(p.columns) == list(PAIR_COLUMNS) and len(p) == 1
    row = p.iloc[0]
    d = np.log(np.array(a) / np.array(b))
    half = stats.t.ppf(0.975, 3) * d.std(ddof=1) / 2.0
    assert (row.method, row.reference, row.n) == ("cffsir", "csir", 4)
    assert row.ratio == pytest.approx(math.exp(d.mean()), rel=1e-14)
    assert row.ci_low == pytest.approx(math.exp(d.mean() - half), rel=1e-13)
    assert row.ci_high == pytest.approx(math.exp(d.mean() + half), rel=1e-13)
    assert row.mean_method == pytest.approx(3.5) and row.mean_reference == pytest.approx(4.25)
    assert row.verdict == "not distinguishable" and row.note == ""


def test_compare_methods_verdicts_and_notes():
    m = table(
        {
            ("jturn", "clean", "nominal", "cffsir"): [1.0, 1.1, 0.95],
            ("jturn", "clean", "nominal", "csir"): [2.0, 2.1, 2.05],  # cffsir better
            ("jturn", "noise", "nominal", "cffsir"): [3.0, 3.3, 3.1],
            ("jturn", "noise", "nominal", "csir"): [2.0, 2.1, 2.05],  # cffsir worse
            ("dyno", "clean", "nominal", "cffsir"): [1.0],
            ("dyno", "clean", "nominal", "csir"): [2.0],  # one repeat
            ("dyno", "noise", "nominal", "cffsir"): [1.0, math.nan, 1.0],
            ("dyno", "noise", "nominal", "csir"): [2.0, 2.0, 2.0],  # diverged once
            ("sine", "clean", "nominal", "cffsir"): [1.0, 1.2, 1.1],
            ("sine", "clean", "nominal", "aff"): [1.0, 1.0, 1.0],  # csir absent: no row
        }
    )
    m = m[~((m.manoeuvre == "jturn") & (m.case == "noise") & (m.method == "csir") & (m.repeat == 2))]  # repeat 2 lost
    p = compare_methods(m).set_index(["manoeuvre", "case"])
    assert p.loc[("jturn", "clean"), "verdict"] == "better"
    assert p.loc[("jturn", "noise"), "verdict"] == "worse"
    assert p.loc[("jturn", "noise"), "n"] == 2
    assert p.loc[("jturn", "noise"), "note"] == "repeat 2 without csir: left out"
    assert p.loc[("dyno", "clean"), "verdict"] == "no verdict"
    assert p.loc[("dyno", "clean"), "ratio"] == 0.5
    assert p.loc[("dyno", "clean"), "note"] == "1 repeat: no interval"
    assert p.loc[("dyno", "noise"), "verdict"] == "no verdict"
    assert "1 of 3 repeats of the cffsir not finite" in p.loc[("dyno", "noise"), "note"]
    assert ("sine", "clean") not in p.index


def test_configured_pairs():
    assert parse_pairs(None) == [("cffsir", "csir")]
    assert parse_pairs([["aff", "csir"], ["cffsir", "csir"]]) == [("cffsir", "csir"), ("aff", "csir")]
    m = table(
        {
            ("jturn", "clean", "nominal", "aff"): [1.0, 1.1],
            ("jturn", "clean", "nominal", "csir"): [2.0, 2.1],
            ("jturn", "clean", "nominal", "cffsir"): [1.5, 1.4],
        }
    )
    p = compare_methods(m, parse_pairs([["aff", "csir"], ["aff", "cffsir"]]))
    assert list(zip(p.method, p.reference)) == [("cffsir", "csir"), ("aff", "csir"), ("aff", "cffsir")]


@pytest.mark.parametrize(
    "raw, message",
    [
        ("aff", "expected a list of \\[method, reference\\] pairs"),
        ([["aff"]], "compare\\[0\\] must be \\[method, reference\\]"),
        ([["aff", "aff"]], "compare\\[0\\] compares 'aff' with itself"),
        ([["aff", 3]], "two method ids"),
    ],
)
def test_malformed_pairs(raw, message):
    with pytest.raises(StatisticsError, match=message):
        parse_pairs(raw, source="my.toml")


def test_the_censoring_flag_gets_the_wilson_interval_of_the_fraction_flagged():
    """track_delay_censored (0/1 per repeat): the fraction flagged with an interval inside
    [0, 1]; with 1 of 5 flagged the t interval's lower end would be below 0."""
    flags = [1.0, 0.0, 0.0, 0.0, 0.0]
    m = pd.concat(
        [
            table({("track", "clean", "nominal", "csir"): flags}, metric="track_delay_censored", unit="-"),
            table(
                {("track", "clean", "nominal", "csir"): [0.2, 0.3, 0.25, 0.22, 0.28]}, metric="track_delay", unit="s"
            ),
        ]
    )
    s = summarise(m).set_index("metric")
    flag = s.loc["track_delay_censored"]
    z, n, p = stats.norm.ppf(0.975), 5, 0.2
    centre, half = (p + z * z / (2 * n)), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert flag["mean"] == pytest.approx(0.2)
    assert (flag.ci_low, flag.ci_high) == (
        pytest.approx((centre - half) / (1 + z * z / n), rel=1e-12),
        pytest.approx((centre + half) / (1 + z * z / n), rel=1e-12),
    )
    assert 0.0 < flag.ci_low < 0.2 < flag.ci_high < 1.0 and "Wilson" in flag.note
    x = np.array(flags)
    assert x.mean() - stats.t.ppf(0.975, 4) * x.std(ddof=1) / math.sqrt(5) < 0.0  # what t would give
    delay = s.loc["track_delay"]  # the delay itself keeps the t interval
    y = np.array([0.2, 0.3, 0.25, 0.22, 0.28])
    assert delay.ci_high == pytest.approx(y.mean() + stats.t.ppf(0.975, 4) * y.std(ddof=1) / math.sqrt(5))
