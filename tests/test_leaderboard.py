"""Ratio to the cell's best, the leaderboard per case, the summary chart's numbers and the
console leaderboard, checked against independent computations from the metrics table."""

from __future__ import annotations

import html
import math
import re
import statistics as pystats

import numpy as np
import pandas as pd
import pytest

from testbench.cli.report import leaderboard_lines, summary_lines
from testbench.report.leaderboard import ERROR_METRIC, leaderboard, ratio_to_best
from testbench.report.statistics import run_statistics
from testbench.report.summary_chart import forest_svg, log_ticks, ratio_table, summary_picture
from testbench.report.svg import LEGEND_CHAR_PX, Line, Panel, render_figure

METHODS = ["cffsir", "csir", "rls", "kalman"]
CELLS = [("jturn", "clean"), ("sine", "clean"), ("jturn", "noise"), ("sine", "noise")]


def _table(repeats: int = 4, seed: int = 5) -> pd.DataFrame:
    """A tidy metrics table: per cell, method and repeat a mean absolute error, and a metric
    ``track_delay`` with other (smaller) values that must not change any ranking."""
    rng = np.random.default_rng(seed)
    level = {"cffsir": 10.0, "csir": 12.0, "rls": 9.0, "kalman": 30.0}
    rows = []
    for man, case in CELLS:
        for r in range(repeats):
            for k, m in enumerate(METHODS):
                v = level[m] * (1.5 if case == "noise" and m == "rls" else 1.0) * (1 + 0.05 * rng.standard_normal())
                for w in ("FL", "mean"):
                    key = dict(manoeuvre=man, case=case, variant="nominal", repeat=r, method=m, wheel=w)
                    rows.append(dict(key, metric="mae", value=v, unit="N"))
                    rows.append(dict(key, metric="track_delay", value=0.01 * (k + 1), unit="s"))
    return pd.DataFrame(rows)


def _means(table: pd.DataFrame) -> dict[tuple[str, str, str], float]:
    m = table[(table.metric == "mae") & (table.wheel == "mean")]
    return {k: float(np.mean(g.value)) for k, g in m.groupby(["manoeuvre", "case", "method"])}


def test_ratio_to_best_is_the_mean_over_the_lowest_mean():
    table = _table()
    ratios = ratio_to_best(run_statistics(table))
    means = _means(table)
    assert len(ratios) == len(CELLS) * len(METHODS)
    for r in ratios.itertuples():
        cell = {m: means[(r.manoeuvre, r.case, m)] for m in METHODS}
        best = min(cell, key=cell.get)
        assert r.best == best
        assert r.mean == pytest.approx(cell[r.method], rel=1e-12)
        assert r.ratio == pytest.approx(cell[r.method] / cell[best], rel=1e-12)
    assert (ratios.loc[ratios.method == ratios.best, "ratio"] == 1.0).all()


def test_leaderboard_is_the_geometric_mean_of_the_ratios_per_case():
    table = _table()
    ratios = ratio_to_best(run_statistics(table))
    board = leaderboard(ratios, pick={"noise": "csir"})
    means = _means(table)
    for case in ("clean", "noise"):
        g = board[board.case == case]
        assert list(g["rank"]) == [1, 2, 3, 4]
        expected = {}
        for m in METHODS:
            rs = []
            for man, c in CELLS:
                if c == case:
                    cell = {x: means[(man, c, x)] for x in METHODS}
                    rs.append(cell[m] / min(cell.values()))
            expected[m] = pystats.geometric_mean(rs)
        assert list(g.method) == sorted(expected, key=expected.get)
        for r in g.itertuples():
            assert r.gmean_ratio == pytest.approx(expected[r.method], rel=1e-12)
            assert r.cells == r.cells_total == 2
            assert r.pick == (case == "noise" and r.method == "csir")
    # rls is the best in both clean cells, cffsir in both noisy ones (rls is 1.5 x worse there)
    assert board[(board.case == "clean") & (board.method == "rls")].best_in.item() == 2
    assert board[(board.case == "noise") & (board.method == "cffsir")].best_in.item() == 2


def test_a_failed_method_has_no_ratio_and_ranks_last():
    table = _table()
    sel = (table.method == "cffsir") & (table.manoeuvre == "sine") & (table.case == "clean") & (table.metric == "mae")
    table.loc[sel, "value"] = np.nan
    ratios = ratio_to_best(run_statistics(table))
    r = ratios[(ratios.method == "cffsir") & (ratios.manoeuvre == "sine") & (ratios.case == "clean")]
    assert math.isnan(r.ratio.item())
    board = leaderboard(ratios)
    clean = board[board.case == "clean"]
    last = clean.iloc[-1]
    assert last.method == "cffsir" and last.cells == 1 and last.cells_total == 2


def test_other_metric_rows_change_nothing():
    table = _table()
    a = ratio_to_best(run_statistics(table))
    b = ratio_to_best(run_statistics(table[table.metric != "track_delay"]))
    pd.testing.assert_frame_equal(a, b)
    assert ERROR_METRIC == "mae"


def test_log_ticks():
    assert log_ticks(1.5, 60) == [2, 5, 10, 20, 50]
    assert log_ticks(0.5, 5e5) == [1, 10, 100, 1000, 1e4, 1e5]
    assert log_ticks(3.0, 4.0) == []  # no tick inside: the panel still has its range
    assert log_ticks(0.0, 4.0) == []


def test_forest_plot_markers_carry_statistics_csv_numbers():
    table = _table()
    stats = run_statistics(table)
    ratios = ratio_to_best(stats)
    svg = forest_svg(ratios, ["jturn", "sine"], ["nominal"], stats.repeats)
    marks = re.findall(
        r'<circle class="forest-mean[^"]*"[^>]*data-method="([^"]+)" data-mean="([^"]+)" '
        r'data-low="([^"]+)" data-high="([^"]+)"',
        svg,
    )
    assert len(marks) == len(CELLS) * len(METHODS)
    s = stats.summary
    s = s[(s.wheel == "mean") & (s.metric == "mae")]
    got = sorted((m, float(a), float(b), float(c)) for m, a, b, c in marks)
    want = sorted((r.method, r.mean, r.ci_low, r.ci_high) for r in s.itertuples())
    assert got == want  # exactly the floats of statistics.csv
    # the dots sit where the log axis puts them: within a panel, x grows with log(mean)
    for cell in re.findall(r'<g class="forest-cell"(.*?)</g>', svg, flags=re.S):
        pts = [(float(x), float(mean)) for x, mean in re.findall(r'cx="([^"]+)"[^>]*data-mean="([^"]+)"', cell)]
        pts.sort(key=lambda p: p[1])
        xs = [p[0] for p in pts]
        assert xs == sorted(xs) and xs[0] < xs[-1]
    assert svg.count('class="forest-mean best"') == len(CELLS)


def test_ratio_table_and_picture_name_every_method_and_the_pick():
    table = _table()
    stats = run_statistics(table)
    ratios = ratio_to_best(stats)
    page = ratio_table(ratios, ["jturn", "sine"], ["nominal"], pick={"clean": "csir"})
    vals = re.findall(r'data-case="([^"]+)" data-variant="nominal" data-method="([^"]+)" data-ratio="([^"]+)"', page)
    assert len(vals) == len(CELLS) * len(METHODS)
    want = {(r.case, r.method, r.manoeuvre): r.ratio for r in ratios.itertuples()}
    assert sorted(float(v) for _, _, v in vals) == sorted(want.values())
    assert page.count("\u2020</td>") == 2  # csir in the two clean cells
    pic = summary_picture(stats, ["jturn", "sine"])
    assert 'id="leaderboard"' in pic and 'id="ratio-to-best"' in pic and 'class="chart forest"' in pic
    assert summary_picture(run_statistics(table[table.metric != "mae"]), ["jturn"]) == ""


def test_console_leaderboard_lists_every_method_per_case():
    table = _table()
    stats = run_statistics(table)
    lines = leaderboard_lines(stats, pick={"clean": "rls"})
    assert lines[0].startswith("leaderboard per case: mean absolute Fx error [N]")
    means = _means(table)
    for case in ("clean", "noise"):
        i = lines.index(f"  case {case} (2 cells)")
        rows = lines[i + 2 : i + 2 + len(METHODS)]
        board = leaderboard(ratio_to_best(stats))
        g = board[board.case == case]
        for line, r in zip(rows, g.itertuples()):
            words = line.split()
            assert words[0] == str(r.rank) and words[1].rstrip("*") == r.method
            assert words[1].endswith("*") == (case == "clean" and r.method == "rls")
            assert float(words[2]) == pytest.approx(r.gmean_ratio, abs=5e-4)
            for man in ("jturn", "sine"):  # every cell's mean error, to 4 digits
                assert f"{means[(man, case, r.method)]:.4g} [" in line
    assert summary_lines(stats)[-len(lines) :] == leaderboard_lines(stats)


def test_legend_wraps_and_keeps_every_entry_whole():
    names = [
        "true Fx",
        "CFF-SIR",
        "C-SIR",
        "adaptive forgetting",
        "recursive least squares",
        "recursive instrumental variables",
        "model-based PIO",
        "classic PI observer",
        "Kalman",
    ]
    legend = [(n, "#123456", None) for n in names]
    panel = Panel(
        60, 40, 500, 100, (0.0, 1.0), (0.0, 1.0), [Line("a", np.linspace(0, 1, 50), np.linspace(0, 1, 50), "#000")]
    )
    svg = render_figure([panel], 1000, 200, "lg", "legend test", legend)
    texts = re.findall(r'<text x="([^"]+)" y="([^"]+)" class="legend">([^<]+)</text>', svg)
    assert [html.unescape(t) for _, _, t in texts] == names
    rows = {float(y) for _, y, _ in texts}
    assert len(rows) >= 2  # the nine entries need more than one row of 1000 px
    for x, _, t in texts:
        assert float(x) + LEGEND_CHAR_PX * len(t) <= 1000
    height = int(re.search(r'height="(\d+)"', svg).group(1))
    assert height == 200 + 17 * (len(rows) - 1)  # the panels moved down by the extra rows
    assert f'<g transform="translate(0 {17 * (len(rows) - 1)})">' in svg


def test_a_delay_that_never_settles_is_not_a_non_finite_error_but_a_nan_error_is():
    """track_delay is NaN when the estimate never enters its band (a measured outcome); the
    report's "non-finite metrics" (a diverged estimate) counts the error metrics only."""
    from testbench.report.tables import non_finite

    table = _table()
    table.loc[table.metric == "track_delay", "value"] = np.nan
    assert non_finite(run_statistics(table)) == []
    sel = (table.metric == "mae") & (table.method == "csir") & (table.case == "noise")
    table.loc[sel & (table.repeat == 1), "value"] = np.nan
    assert non_finite(run_statistics(table)) == [
        ("jturn", "noise", "nominal", "csir"),
        ("sine", "noise", "nominal", "csir"),
    ]


def test_a_pick_per_variant_is_shown_with_its_variants():
    from testbench.report.summary_chart import leaderboard_tables

    pick = {"noise": {"nominal": "csir", "deviated": "csir"}, "clean": {"deviated": "rls"}}
    board = leaderboard(ratio_to_best(run_statistics(_table())), pick)
    page = leaderboard_tables(board, pick=pick)
    noise = page[page.index('data-case="noise"') :]
    assert re.search(r'data-method="csir"[^\n]*?<td>pick: nominal, deviated</td>', noise)
    clean = page[page.index('data-case="clean"') : page.index('data-case="noise"')]
    assert re.search(r'data-method="rls"[^\n]*?<td>pick: deviated</td>', clean)
    assert clean.count("pick: ") == 1
