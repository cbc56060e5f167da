"""The summary as a picture: a forest plot of every method's mean error with its 95 % interval
per validation cell (log axis), the method x cell table of ratios to the cell's best method,
and the leaderboard per case.

The numbers come from :mod:`testbench.report.leaderboard` (the rows of ``statistics.csv``);
nothing is recomputed here. Every marker of the forest plot carries its numbers as data
attributes (``data-mean``, ``data-low``, ``data-high``, ``data-ratio``, written with ``repr``:
the float of ``statistics.csv`` exactly), so a reader or a test can check what is drawn.
Inline SVG and HTML only: drawn by the browser as the page is parsed, no script, no network.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from .figures import fmt_value, method_label, order_methods
from .leaderboard import CELL_COLUMNS, ERROR_METRIC, Pick, leaderboard, picked, ratio_to_best
from .statistics import RunStatistics
from .svg import colour_for, esc
from .tables import case_label, order_cases

__all__ = ["summary_picture", "forest_svg", "ratio_table", "leaderboard_tables", "log_ticks"]

#: forest plot layout [px]
_LABEL_W = 222  # method names, left of the first column of panels
_PANEL_W = 250
_GAP_X = 20
_ROW_H = 15  # one method
_HEAD_H = 34  # panel title
_AXIS_H = 30  # ticks below a panel
_TOP = 50  # the figure's title line and the cases' names


def _num(v: float) -> str:
    return f"{v:.1f}"


def log_ticks(lo: float, hi: float) -> list[float]:
    """Tick values of a log axis over [lo, hi] (lo > 0): the decades, and 2 and 5 times them
    when the range spans less than three decades."""
    if not (0 < lo < hi and math.isfinite(hi)):
        return []
    d0, d1 = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    mult = (1.0,) if d1 - d0 > 3 else (1.0, 2.0, 5.0)
    ticks = [m * 10.0**d for d in range(d0, d1 + 1) for m in mult]
    return [t for t in ticks if lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9)]


def _fmt_tick(v: float) -> str:
    return f"{v:g}" if 1e-3 <= v < 1e5 else f"{v:.0e}"


def _cells(
    ratios: pd.DataFrame, manoeuvres: Sequence[str], variants: Sequence[str]
) -> tuple[list[str], list[tuple[str, str]]]:
    """Cases (columns) and (manoeuvre, variant) rows of the forest plot, in display order."""
    cases = order_cases(sorted(set(ratios["case"])))
    mans = [m for m in manoeuvres if m in set(ratios["manoeuvre"])]
    mans += sorted(set(ratios["manoeuvre"]) - set(mans))
    vs = [v for v in variants if v in set(ratios["variant"])] or sorted(set(ratios["variant"]))
    rows = [(m, v) for m in mans for v in vs if not ratios[(ratios["manoeuvre"] == m) & (ratios["variant"] == v)].empty]
    return cases, rows


def _axis_range(g: pd.DataFrame) -> tuple[float, float] | None:
    """Log axis range of a column of panels: every finite positive mean and interval end."""
    vals = np.concatenate([g[c].to_numpy(dtype=float) for c in ("mean", "ci_low", "ci_high")])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size == 0:
        return None
    lo, hi = float(vals.min()), float(vals.max())
    if hi <= lo * 1.05:
        lo, hi = lo / 1.5, hi * 1.5
    span = math.log10(hi / lo)
    return lo / 10 ** (0.04 * span), hi * 10 ** (0.04 * span)


def forest_svg(
    ratios: pd.DataFrame, manoeuvres: Sequence[str], variants: Sequence[str], repeats: int, ident: str = "forest"
) -> str:
    """The forest plot: one panel per validation cell (columns: cases, rows: manoeuvre and
    plant variant), one row per method: its mean error (dot) and 95 % interval (bar) on a log
    axis shared by the panels of a case; the cell's best method is drawn filled and larger.

    Parameters
    ----------
    ratios : pandas.DataFrame
        :func:`testbench.report.leaderboard.ratio_to_best`.
    manoeuvres, variants : sequence of str
        Display order.
    repeats : int
        Repeats per cell (the caption says whether there are intervals).
    ident : str
        Element id of the ``<svg>``.

    Returns
    -------
    str
        SVG markup ("" when there is no validation cell).
    """
    if ratios.empty:
        return ""
    cases, rows = _cells(ratios, manoeuvres, variants)
    methods = order_methods(sorted(set(ratios["method"])))
    panel_h = _HEAD_H + _ROW_H * len(methods) + 6
    block_h = panel_h + _AXIS_H
    width = _LABEL_W + len(cases) * (_PANEL_W + _GAP_X)
    height = _TOP + len(rows) * block_h + 26
    several = len(set(ratios["variant"])) > 1
    what = "mean absolute Fx error [N] over the wheels"
    what += f" and {repeats} repeats; bar: 95 % interval" if repeats > 1 else "; one repeat: no interval"
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="chart forest" id="{esc(ident)}" '
        f'viewBox="0 0 {width} {height}" width="{width}" height="{height}" role="img" '
        f'aria-label="forest plot of every method\'s {esc(what)} per validation cell" '
        'preserveAspectRatio="xMinYMin meet">',
        f"<title>Every method's {esc(what)} per validation cell; log axis</title>",
        f'<text x="{_LABEL_W}" y="16" class="ptitle">{esc(what)}; log axis; filled: the cell\'s lowest</text>',
    ]
    for j, case in enumerate(cases):
        col = ratios[ratios["case"] == case]
        rng = _axis_range(col)
        x0 = _LABEL_W + j * (_PANEL_W + _GAP_X)
        out.append(
            f'<text x="{_num(x0 + _PANEL_W / 2)}" y="{_TOP - 10}" text-anchor="middle" '
            f'class="ptitle case">{esc(case_label(case))}</text>'
        )
        for i, (man, var) in enumerate(rows):
            top = _TOP + i * block_h
            g = col[(col["manoeuvre"] == man) & (col["variant"] == var)]
            title = man + (f" \u00b7 {var}" if several else "")
            out.append(
                _panel(
                    g, methods, title, x0, top, panel_h, rng, j == 0, {"manoeuvre": man, "case": case, "variant": var}
                )
            )
    out.append("</svg>")
    return "".join(out)


def _panel(
    g: pd.DataFrame,
    methods: Sequence[str],
    title: str,
    x0: float,
    top: float,
    panel_h: float,
    rng: tuple[float, float] | None,
    labels: bool,
    cell: Mapping[str, str],
) -> str:
    """One cell of the forest plot."""
    attrs = "".join(f' data-{k}="{esc(v)}"' for k, v in cell.items())
    out = [
        f'<g class="forest-cell"{attrs}>',
        f'<text x="{_num(x0)}" y="{_num(top + 20)}" class="ptitle">{esc(title)}</text>',
    ]
    y_top = top + _HEAD_H - 8
    out.append(
        f'<rect x="{_num(x0)}" y="{_num(y_top)}" width="{_PANEL_W}" '
        f'height="{_num(panel_h - _HEAD_H + 8)}" fill="#fff" stroke="#bbb"/>'
    )
    if rng is None:
        out.append(f'<text x="{_num(x0 + 8)}" y="{_num(y_top + 20)}" class="tick">no finite mean error</text></g>')
        return "".join(out)
    lo, hi = rng
    la, lb = math.log10(lo), math.log10(hi)

    def x_of(v: float) -> float:
        return x0 + (math.log10(v) - la) / (lb - la) * _PANEL_W

    bottom = y_top + panel_h - _HEAD_H + 8
    for t in log_ticks(lo, hi):
        x = x_of(t)
        out.append(
            f'<line x1="{_num(x)}" y1="{_num(y_top)}" x2="{_num(x)}" y2="{_num(bottom)}" '
            'stroke="#eee"/>'
            f'<text x="{_num(x)}" y="{_num(bottom + 12)}" text-anchor="middle" '
            f'class="tick">{_fmt_tick(t)}</text>'
        )
    by_method = {r.method: r for r in g.itertuples()}
    for k, m in enumerate(methods):
        y = top + _HEAD_H + _ROW_H * k + _ROW_H / 2
        if labels:
            out.append(
                f'<text x="{_num(x0 - 8)}" y="{_num(y + 4)}" text-anchor="end" '
                f'class="legend">{esc(method_label(m))}</text>'
            )
        r = by_method.get(m)
        if r is None:
            continue
        mean, low, high, ratio = (float(r.mean), float(r.ci_low), float(r.ci_high), float(r.ratio))
        colour = colour_for(m, k)
        data = (
            f' data-method="{esc(m)}" data-mean="{mean!r}" data-low="{low!r}" '
            f'data-high="{high!r}" data-ratio="{ratio!r}"'
        )
        if not (math.isfinite(mean) and mean > 0):
            out.append(
                f'<text class="forest-missing tick" x="{_num(x0 + 6)}" y="{_num(y + 4)}"'
                f"{data}>{esc(method_label(m))}: {esc(fmt_value(mean))}</text>"
            )
            continue
        tip = (
            f"{method_label(m)}: {fmt_value(mean)} N"
            + (f" [{fmt_value(low)}, {fmt_value(high)}]" if math.isfinite(high) else "")
            + (f", {ratio:.3g} \u00d7 the best" if math.isfinite(ratio) else "")
        )
        if math.isfinite(low) and math.isfinite(high):
            xa = x_of(max(low, lo))  # an interval reaching 0 runs off the log axis: open end
            xb = x_of(min(high, hi))
            cls = "forest-ci open" if low <= lo else "forest-ci"
            out.append(
                f'<line class="{cls}" x1="{_num(xa)}" y1="{_num(y)}" x2="{_num(xb)}" '
                f'y2="{_num(y)}" stroke="{colour}" stroke-width="2"/>'
            )
        best = str(r.best) == m
        out.append(
            f'<circle class="forest-mean{" best" if best else ""}" cx="{_num(x_of(mean))}" '
            f'cy="{_num(y)}" r="{4.5 if best else 3.5}" '
            f'fill="{colour if best else "#fff"}" stroke="{colour}" stroke-width="1.6"'
            f"{data}><title>{esc(tip)}</title></circle>"
        )
    out.append("</g>")
    return "".join(out)


def _ratio_style(ratio: float) -> str:
    """Background of a ratio: white at 1, towards red at 4 and above (log scale)."""
    if not math.isfinite(ratio):
        return "background:#eceff1"
    f = min(max(math.log(max(ratio, 1.0)) / math.log(4.0), 0.0), 1.0)
    g = int(round(255 - f * (255 - 120)))
    return f"background:rgb(255,{g},{g})"


def ratio_table(
    ratios: pd.DataFrame,
    manoeuvres: Sequence[str],
    variants: Sequence[str],
    pick: Pick | None = None,
    ident: str = "ratio-to-best",
) -> str:
    """Method x validation cell table of each method's mean error over the cell's best (1 for
    the best, bold); a case's ``pick`` is marked with a dagger."""
    if ratios.empty:
        return ""
    pick = dict(pick or {})
    cases, rows = _cells(ratios, manoeuvres, variants)
    methods = order_methods(sorted(set(ratios["method"])))
    several = len(set(ratios["variant"])) > 1
    cols = [(c, m, v) for c in cases for m, v in rows]
    index = {(r.manoeuvre, r.case, r.variant, r.method): r for r in ratios.itertuples()}
    head1 = (
        '<tr><th rowspan="2">method</th>'
        + "".join(f'<th colspan="{len(rows)}">{esc(case_label(c))}</th>' for c in cases)
        + "</tr>"
    )
    head2 = (
        "<tr>"
        + "".join(
            f"<th>{esc(m)}" + (f'<span class="ci">{esc(v)}</span>' if several else "") + "</th>" for _, m, v in cols
        )
        + "</tr>"
    )
    body = []
    for meth in methods:
        tds = []
        for c, man, var in cols:
            r = index.get((man, c, var, meth))
            if r is None:
                tds.append("<td></td>")
                continue
            ratio = float(r.ratio)
            text = "best" if str(r.best) == meth else (f"{ratio:.2f}" if math.isfinite(ratio) else "n/a")
            mark = " \u2020" if picked(pick, c, meth, var) else ""
            tds.append(
                f'<td class="num{" best" if str(r.best) == meth else ""}" '
                f'style="{_ratio_style(ratio)}" data-manoeuvre="{esc(man)}" '
                f'data-case="{esc(c)}" data-variant="{esc(var)}" data-method="{esc(meth)}" '
                f'data-ratio="{ratio!r}" title="{esc(fmt_value(float(r.mean)))} N">'
                f"{text}{mark}</td>"
            )
        body.append(f"<tr><th>{esc(method_label(meth))}</th>{''.join(tds)}</tr>")
    note = " \u2020: the pick of the case (and variant)." if pick else ""
    return (
        f'<table class="overview ratio-best" id="{esc(ident)}"><caption>Mean error over the '
        "cell's lowest mean error (1 = the best; darker: further from it). Means over the "
        f"repeats; the intervals are in the forest plot above.{note}</caption>"
        f"<thead>{head1}{head2}</thead><tbody>{''.join(body)}</tbody></table>"
    )


def _pick_text(pick: Pick | None, case: str, method: str) -> str:
    """ "pick", or with per-variant picks "pick: nominal, deviated" (the variants it is the
    pick of)."""
    p = (pick or {}).get(case)
    if isinstance(p, Mapping):
        variants = [v for v, m in p.items() if m == method]
        return "pick: " + ", ".join(variants) if variants else ""
    return "pick"


def leaderboard_tables(board: pd.DataFrame, ident: str = "leaderboard", pick: Pick | None = None) -> str:
    """One table per case: every method ranked by its geometric-mean ratio to the best, the
    cells it is best in, and the pick when one is given (with the variants it is the pick of,
    when ``pick`` gives them)."""
    if board.empty:
        return ""
    with_pick = bool(board["pick"].any())
    out = [f'<div class="leaderboards" id="{esc(ident)}">']
    for case, g in board.groupby("case", sort=False):
        rows = []
        for r in g.itertuples():
            gm = f"{r.gmean_ratio:.3f}" if math.isfinite(r.gmean_ratio) else "n/a"
            partial = (
                "" if r.cells == r.cells_total else f' <span class="ci">over {r.cells} of {r.cells_total} cells</span>'
            )
            mark = f"<td>{esc(_pick_text(pick, str(case), r.method)) if r.pick else ''}</td>"
            pick_td = mark if with_pick else ""
            rows.append(
                f'<tr data-method="{esc(r.method)}" data-gmean="{r.gmean_ratio!r}" '
                f'data-rank="{r.rank}"><td class="num">{r.rank}</td>'
                f'<th>{esc(method_label(r.method))}</th><td class="num">{gm}{partial}</td>'
                f'<td class="num">{r.best_in} of {r.cells_total}</td>{pick_td}</tr>'
            )
        head = (
            '<tr><th>#</th><th>method</th><th>ratio to the best<span class="ci">geometric '
            "mean</span></th><th>best in</th>" + ("<th>pick</th>" if with_pick else "") + "</tr>"
        )
        out.append(
            f'<table class="leaderboard" data-case="{esc(case)}"><caption>'
            f"{esc(case_label(str(case)))}</caption><thead>{head}</thead>"
            f"<tbody>{''.join(rows)}</tbody></table>"
        )
    out.append("</div>")
    return "".join(out)


def summary_picture(stats: RunStatistics, manoeuvres: Sequence[str], pick: Pick | None = None) -> str:
    """The block at the top of the summary: leaderboards per case, the forest plot and the
    ratio-to-best table ("" when the run has no validation cell with a mean error)."""
    ratios = ratio_to_best(stats, ERROR_METRIC)
    ratios = ratios[ratios["manoeuvre"].isin(list(manoeuvres))] if manoeuvres else ratios
    if ratios.empty:
        return ""
    cases = order_cases(sorted(set(ratios["case"])))
    board = leaderboard(ratios, pick, cases)
    n_cells = len(ratios.drop_duplicates(list(CELL_COLUMNS)))
    return (
        '<div class="picture" id="every-method"><h3>Every method, every cell</h3>'
        '<p class="note">Ranked per disturbance case by the geometric mean, over the '
        "case's validation cells, of each method's mean absolute Fx error divided by the "
        f"lowest one of the cell ({n_cells} cells; 1 = the best in every cell). The ratios "
        "are of means over the repeats; whether two methods differ beyond the spread of the "
        "repeats is what the intervals below and the paired ratios tell.</p>"
        + leaderboard_tables(board, pick=pick)
        + f'<figure class="chart">{forest_svg(ratios, manoeuvres, stats.variants, stats.repeats)}'
        "<figcaption>Forest plot: per validation cell, every method's mean error with its "
        "95 % interval over the repeats (Student t; an interval reaching 0 runs off the log "
        "axis to the left). The axis is shared by the cells of a case.</figcaption></figure>"
        + ratio_table(ratios, manoeuvres, stats.variants, pick)
        + "</div>"
    )
