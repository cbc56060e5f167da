"""The report of a run with repeats and plant variants (synthetic, tests/report_fixtures.py):
statistics.csv and paired.csv against an independent computation, the tables show the means
with their intervals, the verdicts come from the intervals, criteria can bound the interval's
upper end."""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest
from html_structure import parse
from report_fixtures import FixtureSpec, write_run
from scipy import stats

from testbench.report import finish_run
from testbench.report.criteria import evaluate_criteria, parse_criteria
from testbench.report.figures import fmt_value
from testbench.report.statistics import PAIR_COLUMNS, STAT_COLUMNS
from testbench.rundir import load_run

REPEATS = 4
WORSE_CELL = ("jturn", "noise")  # cffsir planted worse than csir there


@pytest.fixture(scope="module")
def repeats_run(tmp_path_factory):
    spec = FixtureSpec(
        repeats=REPEATS,
        variants=("nominal", "deviated"),
        n=600,
        validation=("jturn", "dyno_validation"),
        cases=("clean", "noise"),
        cell_errors={WORSE_CELL: {"cffsir": (5.0, 2.0)}, ("jturn", "clean"): {"cffsir": (2.0, 4.0)}},
    )
    run = write_run(tmp_path_factory.mktemp("repeats"), spec)
    outcome = finish_run(run)
    text = outcome.index_html.read_text(encoding="utf-8")
    return run, outcome, text, parse(text)


def test_statistics_csv_against_an_independent_computation(repeats_run):
    run = repeats_run[0]
    m = pd.read_csv(run / "metrics.csv")
    st = pd.read_csv(run / "statistics.csv", keep_default_na=False, na_values=[""])
    assert list(st.columns) == list(STAT_COLUMNS)
    keys = ["manoeuvre", "case", "variant", "method", "wheel", "metric"]
    g = m.groupby(keys)["value"]
    mine = st.set_index(keys)
    assert len(mine) == g.ngroups
    for key, vals in g:
        row = mine.loc[key]
        x = vals.to_numpy()
        half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
        assert row["n"] == REPEATS == x.size
        assert row["mean"] == pytest.approx(x.mean(), rel=1e-14)
        assert row["ci_low"] == pytest.approx(x.mean() - half, rel=1e-12, abs=1e-15)
        assert row["ci_high"] == pytest.approx(x.mean() + half, rel=1e-12, abs=1e-15)


def test_paired_csv_and_verdicts(repeats_run):
    run = repeats_run[0]
    m = pd.read_csv(run / "metrics.csv")
    p = pd.read_csv(run / "paired.csv", keep_default_na=False, na_values=[""])
    assert list(p.columns) == list(PAIR_COLUMNS)
    assert set(zip(p.method, p.reference)) == {("cffsir", "csir")}
    mean = p[(p.wheel == "mean") & (p.metric == "mae")].set_index(["manoeuvre", "case", "variant"])
    for (man, case, variant), row in mean.iterrows():
        sel = m[
            (m.manoeuvre == man) & (m.case == case) & (m.variant == variant) & (m.wheel == "mean") & (m.metric == "mae")
        ]
        a = sel[sel.method == "cffsir"].sort_values("repeat").value.to_numpy()
        b = sel[sel.method == "csir"].sort_values("repeat").value.to_numpy()
        d = np.log(a / b)
        half = stats.t.ppf(0.975, REPEATS - 1) * d.std(ddof=1) / math.sqrt(REPEATS)
        assert row.ratio == pytest.approx(math.exp(d.mean()), rel=1e-12)
        assert row.ci_high == pytest.approx(math.exp(d.mean() + half), rel=1e-12)
        expected = "worse" if d.mean() - half > 0 else "better" if d.mean() + half < 0 else "not distinguishable"
        assert row.verdict == expected
    assert mean.loc[(*WORSE_CELL, "nominal"), "verdict"] == "worse"
    assert mean.loc[("jturn", "clean", "nominal"), "verdict"] == "not distinguishable"
    assert mean.loc[("dyno_validation", "clean", "nominal"), "verdict"] == "better"


def test_tables_show_means_with_intervals_and_verdicts(repeats_run):
    run, _, text, s = repeats_run
    st = pd.read_csv(run / "statistics.csv").set_index(["manoeuvre", "case", "variant", "method", "wheel", "metric"])
    p = pd.read_csv(run / "paired.csv").set_index(
        ["manoeuvre", "case", "variant", "method", "reference", "wheel", "metric"]
    )
    assert "summary-jturn" not in s.tables
    for variant in ("nominal", "deviated"):
        rows = s.tables[f"summary-jturn-{variant}"]
        assert rows[0][2] == f"this run (mean over wheels and {REPEATS} repeats, 95 % interval)"
        assert ("published reference values" in " ".join(rows[0])) == (variant == "nominal")
        noise = [r for r in rows if r and r[0] == "with noise"][0]
        assert noise[1] == "CFF-SIR"
        row = st.loc[("jturn", "noise", variant, "cffsir", "mean", "mae")]
        assert noise[2] == f"{fmt_value(row['mean'])} [{fmt_value(row.ci_low)}, {fmt_value(row.ci_high)}]"
        ratio = next(r for r in rows[rows.index(noise) :] if r[0] == "CFF-SIR / C-SIR")
        pr = p.loc[("jturn", "noise", variant, "cffsir", "csir", "mean", "mae")]
        assert ratio[1] == f"{fmt_value(pr.ratio)} [{fmt_value(pr.ci_low)}, {fmt_value(pr.ci_high)}] {pr.verdict}"
    assert 'class="num ratio bad"' in text and 'class="num ratio good"' in text
    grid = s.tables["ratio-overview"]
    jturn_nominal = next(r for r in grid if r[0] == "jturn nominal")
    pr = p.loc[("jturn", "noise", "nominal", "cffsir", "csir", "mean", "mae")]
    assert jturn_nominal[2].startswith(
        f"{fmt_value(pr.ratio)} [{fmt_value(pr.ci_low)}, {fmt_value(pr.ci_high)}] worse (published"
    )
    jturn_dev = next(r for r in grid if r[0] == "jturn deviated")
    assert "published" not in jturn_dev[2]


def test_glance_counts_verdicts_from_the_intervals(repeats_run):
    run, _, _, s = repeats_run
    text = " ".join(" ".join(s.text).split())
    p = pd.read_csv(run / "paired.csv")
    p = p[(p.wheel == "mean") & (p.metric == "mae")]
    n = {v: int((p.verdict == v).sum()) for v in ("better", "worse", "not distinguishable")}
    assert (
        f"better in {n['better']}, worse in {n['worse']}, not distinguishable in "
        f"{n['not distinguishable']} of {len(p)} validation cells"
    ) in text
    assert "jturn / with noise / nominal: ratio" in text
    assert "No verdict" not in text


def test_figures_of_one_repeat_per_cell(repeats_run):
    _, _, text, s = repeats_run
    # 2 manoeuvres x 2 cases x 2 variants validation cells, one repeat each, and dyno_ident in
    # 2 cases x 2 variants: index.html draws the first variant's, one wheel each (jturn FL, the
    # dynamometer's one), and links a page for every cell not drawn whole (every wheel): the
    # nominal jturn cells (2) and every deviated cell (2 jturn, 2 dynamometer, 2 identification)
    assert text.count('class="wfig') == 2 * 2 + 2
    assert len(re.findall(r'<p class="wheels note"><a href="pages/[^"]+\.html"', text)) == 2 + 6
    pages = sorted(p.name for p in (repeats_run[0] / "pages").iterdir())
    assert len(pages) == 8 and all(p.endswith("__r0.html") for p in pages)
    assert sum("deviated" in p for p in pages) == 6
    page = (repeats_run[0] / "pages" / "jturn__noise__deviated__r0.html").read_text(encoding="utf-8")
    assert page.count('<figure class="wfig single"') == 4 and 'href="../index.html#tr-jturn"' in page
    assert "jturn \u00b7 with noise \u00b7 plant variant deviated \u00b7 repeat 0 of 0..3" in text


def test_criteria_can_bound_the_upper_end_of_the_interval(repeats_run):
    run = repeats_run[0]
    data = load_run(run)
    st = pd.read_csv(run / "statistics.csv").set_index(["manoeuvre", "case", "variant", "method", "wheel", "metric"])
    row = st.loc[("jturn", "noise", "nominal", "cffsir", "mean", "mae")]
    between = (row["mean"] + row.ci_high) / 2  # the mean passes, the upper end not
    cffsir = {"metric": "mae", "method": "cffsir"}
    on_noise = {**cffsir, "manoeuvre": "jturn", "case": "noise", "variant": "nominal"}
    better = {"better_than": "csir", "statistic": "ci_high"}
    crit = parse_criteria(
        [
            {**on_noise, "max": between},
            {**on_noise, "max": between, "statistic": "ci_high"},
            {**cffsir, "manoeuvre": "dyno_validation", "case": "clean", **better},
            {**cffsir, "manoeuvre": "jturn", "case": "clean", "variant": "nominal", **better},
        ]
    )
    checks = evaluate_criteria(crit, data.metrics, data.cells)
    by = {(c.criterion.index, c.variant): c for c in checks}
    assert by[(0, "nominal")].status == "passed"
    assert by[(0, "nominal")].value == pytest.approx(row["mean"], rel=1e-12)
    assert f"(mean over {REPEATS} repeats, 95 % interval" in by[(0, "nominal")].message
    high = by[(1, "nominal")]
    assert high.status == "failed" and high.value == pytest.approx(row.ci_high, rel=1e-12)
    assert high.message.startswith("upper end of the 95 % interval of mae of cffsir on jturn/noise (wheel mean)")
    assert by[(2, "nominal")].status == "passed" and by[(2, "deviated")].status == "passed"
    assert "better than csir: ratio to csir" in by[(2, "nominal")].message
    assert by[(2, "deviated")].test_name.endswith("[cffsir dyno_validation/clean/deviated/mean]")
    nd = by[(3, "nominal")]
    assert nd.status == "failed" and "not confidently better than csir" in nd.message


def test_ci_high_without_repeats_is_an_error_said_plainly(tmp_path):
    run = write_run(tmp_path, FixtureSpec(validation=("jturn",), identification=(), cases=("clean",), n=300))
    data = load_run(run)
    crit = parse_criteria(
        [
            {"metric": "mae", "method": "cffsir", "max": 100.0, "statistic": "ci_high"},
            {"metric": "mae", "method": "cffsir", "better_than": "csir", "statistic": "ci_high"},
        ]
    )
    checks = evaluate_criteria(crit, data.metrics, data.cells)
    assert [c.status for c in checks] == ["error", "error"]
    assert (
        "1 repeat: no interval; statistic = 'ci_high' needs an interval ([campaign] repeats >= 2)" in checks[0].message
    )
    assert "ratio to csir: 1 repeat: no interval" in checks[1].message


def test_malformed_statistic_is_named():
    from testbench.report.criteria import CriteriaError

    with pytest.raises(
        CriteriaError,
        match=r"criteria\[0\]\.statistic: expected one of \['mean', 'ci_high'\], got 'median'",
    ):
        parse_criteria([{"metric": "mae", "method": "cffsir", "max": 1.0, "statistic": "median"}])


@pytest.mark.parametrize(
    "value, message",
    [
        ('[["aff", "csir"]]', None),
        (
            '[["aff", "nope"]]',
            r"\[campaign\].compare: method\(s\) \['nope'\] not in this "
            r"campaign's methods",
        ),
        ('[["aff"]]', r"compare\[0\] must be \[method, reference\]"),
        ('"aff"', r"\[campaign\].compare: expected list"),
    ],
)
def test_compare_key_is_checked_before_the_run(tmp_path, value, message):
    from testbench.campaign import ConfigError
    from testbench.cli.run import load_campaign

    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[campaign]\ncompare = {value}\n")
    if message is None:
        assert load_campaign(cfg).raw["campaign"]["compare"] == [["aff", "csir"]]
    else:
        with pytest.raises(ConfigError, match=message):
            load_campaign(cfg)


def test_configured_pair_in_report_and_paired_csv(tmp_path):
    spec = FixtureSpec(repeats=2, validation=("jturn",), identification=(), cases=("clean",), n=300, criteria_toml="")
    run = write_run(tmp_path, spec)
    cfg = run / "config.toml"
    cfg.write_text(cfg.read_text().replace("[campaign]\n", '[campaign]\ncompare = [["pio_model", "csir"]]\n'))
    s = parse(finish_run(run).index_html.read_text(encoding="utf-8"))
    p = pd.read_csv(run / "paired.csv")
    assert set(zip(p.method, p.reference)) == {("cffsir", "csir"), ("pio_model", "csir")}
    rows = [r[0] for r in s.tables["summary-jturn"]]
    assert "CFF-SIR / C-SIR" in rows and "model-based PIO / C-SIR" in rows
