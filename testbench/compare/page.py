"""The baseline comparison page: one self-contained HTML file (inline CSS and SVG, no script,
nothing fetched), regressions first, then improvements, each with the traces of the baseline
and of the run overlaid on demand; deterministic for given run directories.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..report.figures import fmt_value, method_label, trace_layout, trace_svg, zoom_window
from ..report.page import SEP, page, slug
from ..report.svg import colour_for, esc
from ..report.tables import case_label, unit_html
from ..rundir import CellStatus, RunData
from .comparison import BaselineComparison, CellChange

#: at most this many cells get trace figures (the page stays a few MB)
MAX_FIGURE_CELLS = 40

_PAGE_CSS = """
table.changes td.change.worse{color:var(--bad);font-weight:700}
table.changes td.change.better{color:var(--good);font-weight:700}
table.changes tr.worse td.verdict{color:var(--bad);font-weight:700}
table.changes tr.better td.verdict{color:var(--good);font-weight:700}
table.changes tr.notcomparable td.verdict{color:#e65100;font-weight:700}
details.traces{margin:2px 0 10px 0}
ul.notes{margin:4px 0 10px;padding-left:20px}
"""

_MODES = {
    "paired": "paired by repeat (the same seeds: repeat r of both runs saw the same samples, "
    "noise and excitation); change = geometric mean of the per-repeat ratios "
    "run / baseline, minus 1, with its 95 % Student t interval on the log scale",
    "unpaired": "unpaired (different seeds): change = ratio of the geometric means over the "
    "repeats, minus 1, with Welch's 95 % interval on the log scale",
    "tolerance": "one repeat on the same samples (the same seeds): the relative change "
    "run / baseline - 1 against the tolerance, without an interval",
}


def _pct(x: float) -> str:
    if math.isnan(x):
        return "\u2013"
    if math.isinf(x):
        return "+inf" if x > 0 else "-inf"
    return f"{100 * x:+.2f} %"


def _interval(c: CellChange) -> str:
    if math.isnan(c.ci_low) or math.isnan(c.ci_high):
        return "\u2013"
    return f"[{_pct(c.ci_low)}, {_pct(c.ci_high)}]"


def _cell_text(c: CellChange) -> str:
    text = f"{c.manoeuvre} / {case_label(c.case)}"
    return text + (f" / {c.variant}" if c.variant != "nominal" else "")


def _table(changes: Sequence[CellChange], table_id: str) -> str:
    head = (
        "<tr><th>verdict</th><th>method</th><th>manoeuvre</th><th>case</th><th>variant</th>"
        "<th>metric</th><th>baseline</th><th>run</th><th>unit</th><th>change</th>"
        "<th>95 % interval</th><th>mode</th><th>repeats (baseline/run)</th><th>note</th>"
        "</tr>"
    )
    rows = []
    for c in changes:
        cls = c.verdict.replace(" ", "")
        rows.append(
            f'<tr class="{cls}" data-method="{esc(c.method)}" data-manoeuvre="{esc(c.manoeuvre)}"'
            f' data-case="{esc(c.case)}" data-variant="{esc(c.variant)}" '
            f'data-metric="{esc(c.metric)}">'
            f'<td class="verdict">{esc(c.verdict)}</td><td>{esc(method_label(c.method))}</td>'
            f"<td>{esc(c.manoeuvre)}</td><td>{esc(c.case)}</td><td>{esc(c.variant)}</td>"
            f"<td>{esc(c.metric)}</td>"
            f'<td class="num">{fmt_value(c.baseline)}</td><td class="num">{fmt_value(c.run)}</td>'
            f"<td>{unit_html(c.unit)}</td>"
            f'<td class="num change {cls}">{_pct(c.change)}</td>'
            f'<td class="num">{_interval(c)}</td><td>{esc(c.mode or chr(0x2013))}</td>'
            f'<td class="num">{c.n_baseline}/{c.n_run}</td><td>{esc(c.note)}</td></tr>'
        )
    return (
        f'<table class="changes detail" id="{esc(table_id)}"><thead>{head}</thead>'
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def _find_cell(run: RunData, man: str, case: str, variant: str) -> CellStatus | None:
    """The done cell of (manoeuvre, case, variant) with the lowest repeat."""
    found = [
        (c.repeat, c.cell_id, c)
        for c in run.cells
        if (c.manoeuvre, c.case, c.variant) == (man, case, variant) and c.state == "done"
    ]
    return min(found)[2] if found else None


def _figures(comp: BaselineComparison, base: RunData, run: RunData, c: CellChange) -> str:
    """Trace overlay of one method in one cell: true Fx, the baseline's and the run's
    estimate, per wheel, inside a collapsed <details>."""
    summary = f"traces: {esc(method_label(c.method))} on {esc(_cell_text(c))}, baseline and this run overlaid"
    cb, cr = _find_cell(base, c.manoeuvre, c.case, c.variant), _find_cell(run, c.manoeuvre, c.case, c.variant)
    if cb is None or cr is None:
        why = "the baseline" if cb is None else "the run"
        return (
            f'<details class="traces"><summary>{summary}</summary><p class="note">No '
            f"finished cell in {why}: no traces.</p></details>"
        )
    tb, tr = base.load_traces(cb.cell_id), run.load_traces(cr.cell_id)
    if tb is None or tr is None:
        return f'<details class="traces"><summary>{summary}</summary><p class="note">No traces.parquet.</p></details>'
    wheels, _ = trace_layout(list(tb.columns))
    col = f"fx_{c.method}_"
    wheels = [w for w in wheels if col + w in tb.columns and col + w in tr.columns]
    t = tb["t"].to_numpy(dtype=float)
    t_run = tr["t"].to_numpy(dtype=float)
    if not wheels or t.shape != t_run.shape or not np.allclose(t, t_run, rtol=0, atol=1e-9):
        why = (
            "the traces of the two runs have different sample times"
            if wheels
            else f"no column {col}<wheel> in both runs' traces"
        )
        return (
            f'<details class="traces"><summary>{summary}</summary><p class="note">Not '
            f"overlaid: {esc(why)}.</p></details>"
        )
    true = tb[[f"fx_true_{w}" for w in wheels]].to_numpy(dtype=float)
    window = zoom_window(t, true, cb.extra.get("zoom_window") or cb.extra.get("events"))
    label = method_label(c.method)
    styles = {
        "run": (f"{label} (this run)", colour_for(c.method, 0), None),
        "baseline": (f"{label} (baseline)", "#757575", "5 3"),
    }
    figs = []
    for w in wheels:
        ident = f"cmp-{slug(cb.cell_id)}-{slug(c.method)}-{w}"
        est = {"run": tr[col + w].to_numpy(dtype=float), "baseline": tb[col + w].to_numpy(dtype=float)}
        svg = trace_svg(
            t,
            tb[f"fx_true_{w}"].to_numpy(dtype=float),
            est,
            styles,
            w,
            ident,
            f"Fx {c.method} {c.manoeuvre} {c.case} wheel {w}: baseline and run",
            window,
        )
        figs.append(
            f'<figure id="{esc(ident)}">{svg}<figcaption>{esc(cb.cell_id)} (baseline) '
            f"and {esc(cr.cell_id)} (run), wheel {w}; zoom {window.t0:.3g}\u2013"
            f"{window.t1:.3g} s ({esc(window.source)}).</figcaption></figure>"
        )
    return f'<details class="traces"><summary>{summary}</summary>{"".join(figs)}</details>'


def _section(
    comp: BaselineComparison, base: RunData, run: RunData, verdict: str, title: str, section_id: str, budget: list[int]
) -> str:
    changes = [c for c in comp.changes if c.verdict == verdict]
    if verdict == "worse":
        changes.sort(key=lambda c: -c.change if not math.isnan(c.change) else -math.inf)
    elif verdict == "better":
        changes.sort(key=lambda c: c.change if not math.isnan(c.change) else math.inf)
    out = [f'<section id="{section_id}"><h2>{esc(title)} ({len(changes)})</h2>']
    if not changes:
        out.append('<p class="note">None.</p></section>')
        return "".join(out)
    out.append(_table(changes, f"{section_id}-table"))
    cells = list(dict.fromkeys((c.manoeuvre, c.case, c.variant, c.method) for c in changes))
    for man, case, variant, method in cells:
        first = next(c for c in changes if (c.manoeuvre, c.case, c.variant, c.method) == (man, case, variant, method))
        if budget[0] <= 0:
            out.append(
                f'<p class="note">Traces of {esc(method_label(method))} on '
                f"{esc(_cell_text(first))} left out (at most {MAX_FIGURE_CELLS} cells "
                "get figures).</p>"
            )
            continue
        budget[0] -= 1
        out.append(_figures(comp, base, run, first))
    out.append("</section>")
    return "".join(out)


def _banner(comp: BaselineComparison) -> str:
    counts = [f"{comp.count(v)} {v}" for v in ("worse", "better", "unchanged", "not comparable")]
    cls = "fail" if comp.count("worse") else "pass"
    return f'<div class="verdict-banner {cls}" id="verdict">{esc(SEP.join(counts))}</div>'


def render_comparison(comp: BaselineComparison, base: RunData, run: RunData) -> str:
    """The complete HTML document of a baseline comparison.

    Parameters
    ----------
    comp : BaselineComparison
    base, run : RunData
        The baseline and the run (their traces are read for the overlays).

    Returns
    -------
    str
        HTML text; identical for identical inputs.
    """

    def who(r: RunData) -> str:
        return r.name + (f" (commit {r.git_commit[:12]})" if r.git_commit else "")

    budget = [MAX_FIGURE_CELLS]
    worse = _section(comp, base, run, "worse", "Regressions", "regressions", budget)
    better = _section(comp, base, run, "better", "Improvements", "improvements", budget)
    nc = [c for c in comp.changes if c.verdict == "not comparable"]
    same = [c for c in comp.changes if c.verdict == "unchanged"]
    notes = "".join(f"<li>{esc(n)}</li>" for n in comp.notes)
    how = (
        f"<p>Compared: every metric of every method in every cell (mean over the wheels), "
        f"{esc(_MODES.get(comp.mode, comp.mode))}. Tolerance: a relative change of "
        f"{100 * comp.tolerance:g} %. <strong>worse</strong>: the change exceeds the "
        "tolerance and, where there is an interval, the whole interval lies above 0 (beyond "
        "the noise of the repeats); a value that diverged or a cell that failed in the run "
        "is worse too. <strong>better</strong>: the mirror image. <strong>unchanged</strong>: "
        "no change beyond noise and tolerance. <strong>not comparable</strong>: the cell or "
        "method is missing on one side (named in the note). Lower is better for every metric"
        " (they are error measures).</p>"
    )
    main = (
        f"{worse}{better}"
        f'<section id="not-comparable"><h2>Not comparable ({len(nc)})</h2>'
        + (_table(nc, "not-comparable-table") if nc else '<p class="note">None.</p>')
        + "</section>"
        f'<section id="unchanged"><h2>Unchanged ({len(same)})</h2>'
        + (
            f"<details><summary>all {len(same)} unchanged values</summary>{_table(same, 'unchanged-table')}</details>"
            if same
            else '<p class="note">None.</p>'
        )
        + "</section>"
        f'<section id="method"><h2>How the runs were compared</h2>{how}'
        + (f'<ul class="notes" id="notes">{notes}</ul>' if notes else "")
        + f"<p>Baseline: <code>{esc(str(comp.baseline))}</code><br>Run: "
        f"<code>{esc(str(comp.run))}</code></p></section>"
    )
    nav = (
        '<nav><a href="#regressions">Regressions</a><a href="#improvements">Improvements</a>'
        '<a href="#not-comparable">Not comparable</a><a href="#unchanged">Unchanged</a>'
        '<a href="#method">How</a></nav>'
    )
    return page(
        f"fxbench baseline comparison \u00b7 {run.name}",
        "MiL regression check against a baseline",
        f"run {who(run)} against baseline {who(base)}",
        nav,
        main,
        verdict=_banner(comp),
        css=_PAGE_CSS,
        body="",
    )
