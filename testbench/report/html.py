"""Assembling ``index.html``: one self-contained file (inline CSS, inline SVG), deterministic
for a given run directory, and beside it ``pages/<cell>.html``, one page per four-wheel cell
with the traces of every wheel (index.html draws the first wheel and links to the page).

The page carries a Content-Security-Policy that forbids every network fetch, so a report can
never load anything from outside, even if a string slipped through escaping.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence

from .. import __version__
from ..rundir import CellStatus, RunData, traces_kept
from .criteria import Check
from .failures import failed_keys, failures_table, method_failures
from .figures import eigen_figure, fmt_value, fx_figure, method_label, trace_layout, zoom_window
from .intervals import BETTER, NO_VERDICT, NOT_DISTINGUISHABLE, WORSE
from .leaderboard import Pick
from .reference import CITATION_FULL, published_table_for
from .statistics import NOMINAL, RunStatistics
from .summary_chart import summary_picture
from .svg import esc
from .tables import (
    case_label,
    cells_table,
    criteria_table,
    eig_error_table,
    hyperparameter_table,
    identification_quality_table,
    interval_text,
    non_finite,
    order_cases,
    ratio_overview,
    summary_table,
    value_html,
    variant_label,
    wheel_table,
)
from .tracking import tracking_section
from .tuning import tuning_section

#: separator of facts on one line
SEP = " \u00b7 "
#: Content-Security-Policy of every page: nothing may be fetched
CSP = (
    "default-src 'none'; style-src 'unsafe-inline'; script-src 'unsafe-inline'; "
    "img-src data:; base-uri 'none'; form-action 'none'"
)

#: the pages' style sheet (the run report and the baseline comparison, :func:`page`)
CSS = """
:root{--fg:#1b1b1b;--muted:#5f6368;--line:#d5d8dc;--bg:#fafafa;--accent:#0d47a1;
--good:#1b5e20;--goodbg:#e8f5e9;--bad:#b71c1c;--badbg:#fdecea;--pub:#f4f1fa}
*{box-sizing:border-box}
body{margin:0;font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;
color:var(--fg);background:var(--bg)}
header{background:#fff;border-bottom:1px solid var(--line);padding:14px 28px 10px}
header h1{margin:0 0 2px;font-size:21px}
header .sub{color:var(--muted);font-size:13px}
nav{position:sticky;top:0;z-index:5;background:#fff;border-bottom:1px solid var(--line);
padding:6px 28px;display:flex;gap:18px;align-items:center;flex-wrap:wrap;font-size:13px}
nav a{color:var(--accent);text-decoration:none}
nav label{margin-left:auto}
main{padding:8px 28px 40px;max-width:1180px}
h2{font-size:18px;margin:26px 0 8px;border-bottom:2px solid var(--accent);padding-bottom:3px}
h3{font-size:15px;margin:20px 0 6px}
h4{font-size:14px;margin:14px 0 4px;color:#333}
p.note{color:var(--muted);font-size:12.5px;margin:4px 0 10px}
.verdict-banner{margin:10px 0 4px;padding:9px 14px;border-radius:4px;font-weight:600}
.verdict-banner.pass{background:var(--goodbg);color:var(--good);border:1px solid #a5d6a7}
.verdict-banner.fail{background:var(--badbg);color:var(--bad);border:1px solid #ef9a9a}
.verdict-banner.none{background:#eef2f7;color:#37474f;border:1px solid #cfd8dc}
.glance{background:#fff;border:1px solid var(--line);border-left:4px solid var(--accent);
padding:8px 14px;margin:10px 0}
.glance ul{margin:4px 0;padding-left:20px}
table{border-collapse:collapse;background:#fff;margin:6px 0 12px;font-size:13px}
th,td{border:1px solid var(--line);padding:3px 8px;vertical-align:top}
thead th{background:#eceff1;font-weight:600;text-align:center}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
th.pub,td.pub{background:var(--pub)}
tbody th{text-align:left}
th.case{text-align:left;font-weight:600;background:#f7f7f7;max-width:150px}
tr.ratio-row td{border-top:1.5px solid #9e9e9e;font-style:italic}
td.ratio.good{color:var(--good)} td.ratio.bad{color:var(--bad);font-weight:700}
span.ci{display:block;font-size:11px;color:var(--muted);font-style:normal}
span.verdict-word{display:block;font-size:11px;font-weight:700;font-style:normal}
tr.failed td,tr.failed th{background:var(--badbg)}
a.failed-word{color:var(--bad);font-weight:700;font-size:11px}
tr.error td{background:#fff8e1}
.criteria tr.passed td.verdict{color:var(--good);font-weight:700}
.criteria tr.failed td.verdict{color:var(--bad);font-weight:700}
.criteria tr.error td.verdict{color:#e65100;font-weight:700}
span.cite{font-weight:400;font-size:11.5px;color:var(--muted)}
span.k{color:#455a64}
table.overview caption{caption-side:top;text-align:left;font-size:12.5px;color:var(--muted);
padding:2px 0 4px}
table.overview td{min-width:150px}
.ours-ratio{font-weight:700} .ours-ratio.good{color:var(--good)} .ours-ratio.bad{color:var(--bad)}
.ours-ratio.nd{color:#37474f}
.pub-ratio{color:var(--muted);font-size:12px}
table.kv{margin:0;font-size:12.5px} table.kv th{text-align:left;background:#f7f7f7;font-weight:600}
code,pre{font-family:ui-monospace,"DejaVu Sans Mono",monospace;font-size:12px}
pre{background:#fff;border:1px solid var(--line);padding:8px;overflow:auto;max-height:420px}
figure{margin:8px 0 18px;background:#fff;border:1px solid var(--line);padding:6px}
figcaption{font-size:12.5px;color:var(--muted);margin-top:2px}
svg.plot{display:block;max-width:100%;height:auto}
svg.plot text{font-family:system-ui,"DejaVu Sans",sans-serif;fill:#333}
svg.plot .tick{font-size:10px} svg.plot .ptitle{font-size:12px;font-weight:600}
svg.plot .alabel{font-size:11px} svg.plot .legend{font-size:11.5px}
.wfig{display:none}
body[data-wheel="FL"] .wfig[data-wheel="FL"],body[data-wheel="FR"] .wfig[data-wheel="FR"],
body[data-wheel="RL"] .wfig[data-wheel="RL"],body[data-wheel="RR"] .wfig[data-wheel="RR"],
.wfig.single{display:block}
details{margin:4px 0 10px} summary{cursor:pointer;color:var(--accent)}
.leaderboards{display:flex;gap:14px;flex-wrap:wrap;align-items:flex-start}
table.leaderboard caption{caption-side:top;text-align:left;font-weight:600;padding:2px 0}
table.leaderboard tbody tr:first-child{background:var(--goodbg)}
svg.chart{display:block;max-width:100%;height:auto}
svg.chart text{font-family:system-ui,"DejaVu Sans",sans-serif;fill:#333}
svg.chart .tick{font-size:10px} svg.chart .ptitle{font-size:12px;font-weight:600}
svg.chart .legend{font-size:11.5px}
table.ratio-best td.best{font-weight:700}
p.wheels a{font-weight:600}
footer{color:var(--muted);font-size:12px;padding:14px 28px;border-top:1px solid var(--line)}
@media print{
 body{background:#fff;font-size:11px} nav{display:none} main{max-width:none;padding:0 8px}
 header{padding:4px 8px} h2{break-after:avoid} figure,table{break-inside:avoid}
 pre{max-height:none;white-space:pre-wrap} details > *{display:block}
 .verdict-banner,th.pub,td.pub,tr.failed td{-webkit-print-color-adjust:exact;
 print-color-adjust:exact}
}
"""


def slug(text: str) -> str:
    """An id-safe form of a name; names that needed changes get a short hash (unique ids)."""
    safe = re.sub(r"[^A-Za-z0-9_-]+", "-", text).strip("-") or "x"
    if safe != text:
        safe += "-" + hashlib.sha1(text.encode("utf-8")).hexdigest()[:8]
    return safe


def _n(count: int, noun: str) -> str:
    """'1 cell', '3 cells'."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _validation_manoeuvres(run: RunData) -> list[str]:
    mans = [c.manoeuvre for c in run.cells if c.kind == "validation"]
    if not run.cells:
        mans = sorted(set(run.metrics.loc[run.metrics["metric"] != "eig_err", "manoeuvre"]))
    mans = list(dict.fromkeys(mans))

    def key(man: str) -> tuple[int, str]:
        pub = published_table_for(man)
        return (pub.number if pub else 99, man)

    return sorted(mans, key=key)


def _verdict(checks: Sequence[Check] | None, run: RunData) -> str:
    failed_cells = [c for c in run.cells if c.state != "done"]
    parts = []
    cls = "none"
    if checks:
        bad = [c for c in checks if not c.passed]
        cls = "fail" if bad else "pass"
        parts.append(
            f"Acceptance criteria: {len(checks) - len(bad)} of {len(checks)} checks "
            f"passed" + (f", {len(bad)} FAILED" if bad else "")
        )
    else:
        parts.append("No acceptance criteria declared in the configuration")
    missing = run.missing_cells
    planned = len(run.planned_cells or run.cells)
    if missing:
        cls = "fail"
        parts.append(f"INCOMPLETE: {len(missing)} of {planned} cells missing (the run has not finished)")
    if failed_cells:
        cls = "fail"
        parts.append(f"{len(failed_cells)} of {planned} cells FAILED")
    elif not missing:
        parts.append(f"all {planned} cells completed")
    return f'<div class="verdict-banner {cls}" id="verdict">{esc(SEP.join(parts))}</div>'


def _cell_name(man: str, case: str, variant: str, stats: RunStatistics) -> str:
    text = f"{man} / {case_label(case)}"
    return text + (f" / {variant}" if len(stats.variants) > 1 else "")


def _glance(run: RunData, checks: Sequence[Check] | None, stats: RunStatistics) -> str:
    items = []
    bad = [c for c in checks or () if not c.passed]
    if bad:
        items.append(
            f"<li><strong>{_n(len(bad), 'acceptance check')} failed</strong> "
            '(<a href="#criteria">all criteria</a>):<ul>'
            + "".join(f"<li>{esc(c.test_name)}: {esc(c.message)}</li>" for c in bad)
            + "</ul></li>"
        )
    p = stats.paired
    p = p[(p["method"] == "cffsir") & (p["reference"] == "csir") & (p["wheel"] == "mean") & (p["metric"] == "mae")]
    if p.empty:
        items.append(
            "<li>No validation cell has both CFF-SIR and C-SIR results, so the two cannot be compared in this run.</li>"
        )
    elif (p["verdict"] == NO_VERDICT).all() and stats.repeats <= 1:
        items.append(
            "<li><strong>No verdict on CFF-SIR against C-SIR</strong>: every cell ran "
            "once, with one seed, and a single ratio cannot tell a method's advantage "
            "from the luck of one noise realisation, excitation sequence and "
            "interference pattern. With <code>[campaign] repeats = 5</code> the report "
            "gives 95 % intervals and a verdict per cell; the single-seed ratios are in "
            "the tables below.</li>"
        )
    else:
        rows = list(p.itertuples())

        def listing(sel: list) -> str:
            return (
                "<ul>"
                + "".join(
                    f"<li>{esc(_cell_name(r.manoeuvre, r.case, r.variant, stats))}: ratio "
                    f"{fmt_value(r.ratio)} {interval_text(r.ci_low, r.ci_high)}, mean error "
                    f"{fmt_value(r.mean_method)} N vs {fmt_value(r.mean_reference)} N"
                    + (f" ({esc(r.note)})" if r.note else "")
                    + "</li>"
                    for r in sel
                )
                + "</ul>"
            )

        counts = {v: [r for r in rows if r.verdict == v] for v in (BETTER, WORSE, NOT_DISTINGUISHABLE, NO_VERDICT)}
        head = (
            f"<li><strong>CFF-SIR against C-SIR</strong> (mean error, paired over "
            f"{stats.repeats} repeats, 95 % interval of the ratio CFF-SIR / C-SIR): "
            f"<strong>better in {len(counts[BETTER])}, worse in {len(counts[WORSE])}, not "
            f"distinguishable in {len(counts[NOT_DISTINGUISHABLE])}</strong> of "
            f"{_n(len(rows), 'validation cell')}"
        )
        if counts[NO_VERDICT]:
            head += f", no verdict in {len(counts[NO_VERDICT])} (no interval)"
        items.append(head + ".</li>")
        for verdict, title in (
            (WORSE, "C-SIR better (the interval lies above 1)"),
            (NOT_DISTINGUISHABLE, "not distinguishable (the interval contains 1)"),
            (BETTER, "CFF-SIR better (the interval lies below 1)"),
            (NO_VERDICT, "no verdict"),
        ):
            if counts[verdict]:
                items.append(f"<li>{esc(title)}:{listing(counts[verdict])}</li>")
    fails = method_failures(run)
    if fails:
        items.append(
            f"<li><strong>{_n(len(fails), 'method failure')}</strong> (a method that "
            "stopped inside a finished cell: its metrics from then on are NaN, not a "
            "result): "
            + esc("; ".join(f"{method_label(f.method)} in {f.where}" for f in fails))
            + ' (reasons under <a href="#method-failures">method failures</a>).</li>'
        )
    explained = failed_keys(fails)
    nan = [k for k in non_finite(stats) if k not in explained]
    if nan:
        items.append(
            "<li><strong>Non-finite metrics</strong> (NaN or inf in at least one "
            "repeat: the estimate diverged or broke down) for "
            + esc(
                ", ".join(
                    f"{method_label(meth)} on {_cell_name(man, case, var, stats)}" for man, case, var, meth in nan
                )
            )
            + ".</li>"
        )
    failed = [c for c in run.cells if c.state != "done"]
    if failed:
        items.append(
            "<li><strong>Failed cells:</strong> "
            + esc(", ".join(c.cell_id for c in failed))
            + " (errors in the run facts).</li>"
        )
    return '<div class="glance" id="at-a-glance"><strong>At a glance</strong><ul>' + "".join(items) + "</ul></div>"


def _summary_section(
    run: RunData, checks: Sequence[Check] | None, stats: RunStatistics, pick: Pick | None = None
) -> str:
    out = [
        '<section id="summary"><h2>Summary</h2>',
        _glance(run, checks, stats),
        summary_picture(stats, _validation_manoeuvres(run), pick),
        ratio_overview(stats, _validation_manoeuvres(run)),
    ]
    if stats.repeats > 1:
        spread = (
            f"With {stats.repeats} repeats per cell (seeds derived from the campaign "
            "seed; all methods of a repeat on the same samples) every figure is the mean "
            "over the repeats, and the bracket after it its 95 % Student t interval (the "
            "expected value over seeds lies in it in 95 % of campaigns). A ratio is paired "
            "by repeat: the geometric mean of the per-repeat ratios with the t interval of "
            "the mean log ratio; <em>better</em> means the whole interval lies below 1, "
            "<em>worse</em> above 1, <em>not distinguishable</em> that it contains 1. "
            "Every interval is in <code>statistics.csv</code> and "
            "<code>paired.csv</code>."
        )
    else:
        spread = (
            "Every cell ran once (one seed): the figures have no interval and a ratio is "
            "a single value, not a verdict (<code>[campaign] repeats</code> gives both)."
        )
    out.append(
        '<p class="note">Our figures: <em>mean error</em> is the mean absolute error of the '
        "estimated Fx against the plant's true Fx [N], MSE its mean square [N\u00b2], NRMSE the "
        "RMSE as a percentage of the peak |Fx|, each averaged over the wheels, on validation "
        f"runs that no estimator saw during identification or tuning. {spread} The columns on a "
        "violet background are <strong>published reference values</strong> from the paper ("
        + esc(CITATION_FULL)
        + "), printed numbers without intervals; the paper does not state "
        "their units or how its mean error is formed, so compare ratios, not magnitudes. A "
        "ratio CFF-SIR / C-SIR below 1 means CFF-SIR has the lower error.</p>"
    )
    for man in _validation_manoeuvres(run):
        pub = published_table_for(man)
        caption = f"Table {pub.number} of the paper: {pub.title}" if pub else "no published counterpart"
        out.append(
            f'<h3 id="sum-{esc(slug(man))}">Manoeuvre {esc(man)} <span class="cite">({esc(caption)})</span></h3>'
        )
        for variant in stats.variants or [NOMINAL]:
            tid = f"summary-{slug(man)}" if len(stats.variants) <= 1 else f"summary-{slug(man)}-{slug(variant)}"
            if len(stats.variants) > 1:
                out.append(f"<h4>plant variant {esc(variant)}</h4>")
            out.append(summary_table(run, stats, man, variant, tid))
            out.append(
                f"<details><summary>all metrics of {esc(man)}"
                f"{esc(variant_label(variant, stats))} per wheel</summary>"
                f"{wheel_table(stats, man, variant)}</details>"
            )
    if checks:
        out.append('<h3 id="criteria">Acceptance criteria</h3>' + criteria_table(checks))
    out.append("</section>")
    return "".join(out)


def _hint(cell) -> object:
    for key in ("zoom_window", "events", "event_times"):
        if key in cell.extra:
            return cell.extra[key]
    return None


def _shown_cells(run: RunData, kind: str) -> list[CellStatus]:
    """One cell of ``kind`` per manoeuvre, case and variant: the done cell with the lowest
    repeat (the lowest failed one when none is done); figures of every repeat would multiply
    the page's size without showing anything new."""
    best: dict[tuple[str, str, str], tuple[tuple[int, int], CellStatus]] = {}
    for c in run.cells:
        if c.kind != kind:
            continue
        key = (c.manoeuvre, c.case, c.variant)
        rank = (0 if c.state == "done" else 1, c.repeat)
        if key not in best or rank < best[key][0]:
            best[key] = (rank, c)
    return [c for _, c in best.values()]


def _cell_heading(cell: CellStatus, stats: RunStatistics) -> str:
    text = f"{cell.manoeuvre} \u00b7 {case_label(cell.case)}"
    if len(stats.variants) > 1:
        text += f" \u00b7 plant variant {cell.variant}"
    if stats.repeats > 1:
        text += f" \u00b7 repeat {cell.repeat} of 0..{stats.repeats - 1}"
    return text


def cell_page_path(cell_id: str) -> str:
    """Where the page of a cell's traces of every wheel lies, relative to index.html."""
    return f"{PAGES_DIR}/{slug(cell_id)}.html"


#: folder of the per-cell pages, beside index.html
PAGES_DIR = "pages"


def _traces_section(run: RunData, stats: RunStatistics, pages: dict[str, str] | None = None) -> tuple[str, int]:
    """The traces section (the first wheel of every cell inline); with ``pages``, the page of
    every wheel of each four-wheel cell is added to it (path relative to index.html -> HTML)."""
    out = [
        '<section id="traces"><h2>Fx traces</h2>',
        '<p class="note">True Fx (black) against every estimate, for wheel FL here (the '
        "dynamometer runs have one wheel); every wheel of a four-wheel cell is on the cell's "
        "own page, linked under its figure. Right: zoom on the "
        "interesting window (shaded yellow on the left), taken from the scenario metadata "
        "when it names one, otherwise the window of the largest |dFx/dt| after the first 5 % "
        "of the run. Below: the error estimate \u2212 true. Traces are decimated for "
        "plotting (minimum and maximum per pixel column, which keeps every peak); the metrics "
        "use every sample.</p>",
    ]
    figures = 0
    vcells = _shown_cells(run, "validation")
    first_variant = (stats.variants or [NOMINAL])[0]  # drawn inline; every variant on its page
    if len(stats.variants) > 1:
        out.append(
            f'<p class="note">Drawn here: the plant variant {esc(first_variant)}; the '
            "cells of the other variants are on their pages, linked below.</p>"
        )
    order = {m: i for i, m in enumerate(_validation_manoeuvres(run))}
    case_rank = {c: i for i, c in enumerate(order_cases(sorted({x.case for x in vcells})))}
    var_rank = {v: i for i, v in enumerate(stats.variants)}
    vcells.sort(key=lambda c: (order.get(c.manoeuvre, 99), var_rank.get(c.variant, 99), case_rank[c.case]))
    current = None
    for cell in vcells:
        if cell.manoeuvre != current:
            current = cell.manoeuvre
            out.append(f'<h3 id="tr-{esc(slug(current))}">{esc(current)}</h3>')
        out.append(f"<h4>{esc(_cell_heading(cell, stats))}</h4>")
        traces = run.load_traces(cell.cell_id) if cell.state == "done" else None
        if traces is None:
            why = (
                f"cell {cell.state}: {cell.error}"
                if cell.state != "done"
                else "no traces.parquet"
                if traces_kept(cell)
                else "not kept: [campaign] traces of the run"
            )
            out.append(f'<p class="note">No traces ({esc(why)}).</p>')
            continue
        wheels, methods = trace_layout(list(traces.columns))
        if not wheels:
            out.append('<p class="note">The traces hold no fx_true_&lt;wheel&gt; column.</p>')
            continue
        t = traces["t"].to_numpy(dtype=float)
        true = traces[[f"fx_true_{w}" for w in wheels]].to_numpy(dtype=float)
        window = zoom_window(t, true, _hint(cell))
        methods = [m for m in methods if all(f"fx_{m}_{w}" in traces.columns for w in wheels)]
        inline = cell.variant == first_variant
        paged = pages is not None and (len(wheels) > 1 or not inline)  # else: all inline
        shown = []
        for w in wheels if paged else wheels[:1] if inline else ():
            ident = f"fx-{slug(cell.cell_id)}-{w}"
            fig = fx_figure(
                traces, w, methods, ident, f"Fx {cell.manoeuvre} {cell.case} wheel {w}", window, FIGURE_PER_PX
            )
            shown.append(_trace_figure(cell, fig, ident))
        if inline:
            out.append(shown[0])
            figures += 1
        if paged and pages is not None:
            page = cell_page_path(cell.cell_id)
            pages[page] = _cell_page(run, cell, stats, shown)
            what = f"every wheel ({', '.join(wheels)})" if len(wheels) > 1 else "wheel " + wheels[0]
            out.append(
                f'<p class="wheels note"><a href="{esc(page)}" data-cell="'
                f'{esc(cell.cell_id)}">{esc(cell.cell_id)}: {esc(what)}</a></p>'
            )
    out.append("</section>")
    return "".join(out), figures


#: decimation of the report's figures (intervals per pixel: 0.5, the minimum and maximum of
#: every two pixel columns, which halves the page's size and keeps every peak)
FIGURE_PER_PX = 0.5


def _trace_figure(cell: CellStatus, fig, ident: str) -> str:
    window = fig.window
    return (
        f'<figure class="wfig single" data-wheel="{fig.wheel}" id="{esc(ident)}">{fig.svg}'
        f"<figcaption>{esc(cell.cell_id)}, wheel {fig.wheel}: {fig.samples} samples; zoom "
        f"{window.t0:.3g}\u2013{window.t1:.3g} s ({esc(window.source)}).</figcaption>"
        "</figure>"
    )


def _cell_page(
    run: RunData, cell: CellStatus, stats: RunStatistics, figures: list[str], what: str = "Fx traces", back: str = ""
) -> str:
    """The page of one cell's figures, every wheel at full resolution (in pages/, beside
    index.html; links relative)."""
    back = back or f"../index.html#tr-{slug(cell.manoeuvre)}"
    links = [f'<a href="{esc(back)}">back to the report</a>']
    if (run.path / "cells" / cell.cell_id / "traces.parquet").is_file():
        links.append(
            f'the traces: <a href="../cells/{esc(cell.cell_id)}/traces.parquet">'
            f"cells/{esc(cell.cell_id)}/traces.parquet</a>"
        )
    body = f'<p class="note">{SEP.join(links)}</p>' + "".join(figures)
    return page(
        f"fxbench \u00b7 {run.name} \u00b7 {cell.cell_id}",
        f"{what}: {_cell_heading(cell, stats)}",
        f"run {run.name}",
        "",
        body,
    )


def page(
    title: str,
    heading: str,
    sub: str,
    nav: str,
    main: str,
    verdict: str = "",
    footer: str | None = None,
    css: str = "",
    body: str = ' data-wheel="FL"',
) -> str:
    """A complete self-contained page with the report's style sheet and
    Content-Security-Policy: the run report, its cell pages and the baseline comparison.

    ``title``, ``heading``, ``sub`` and ``footer`` are text (escaped here); ``nav``, ``main`` and
    ``verdict`` are HTML (``verdict`` closes the header); ``footer`` replaces the default footer
    line; ``css`` is appended to the style sheet; ``body`` holds the attributes of ``<body>``
    (HTML, with its leading space; the report's wheel selector by default)."""
    footer = f"Generated by fxbench {__version__}." if footer is None else footer
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="fxbench {esc(__version__)}">'
        f"<title>{esc(title)}</title>"
        f"<style>{CSS}{css}</style></head>\n"
        f"<body{body}>"
        f"<header><h1>{esc(heading)}</h1>"
        f'<div class="sub">{esc(sub)}</div>{verdict}</header>{nav}\n'
        f"<main>{main}</main>\n"
        f"<footer>{esc(footer)}</footer></body></html>\n"
    )


def _identification_section(run: RunData, stats: RunStatistics, pages: dict[str, str] | None = None) -> tuple[str, int]:
    """The identification section; with ``pages``, the page of each identification cell's
    eigenvalue figures is added to it (the first plant variant's are drawn inline)."""
    out = [
        '<section id="identification"><h2>Identification</h2>',
        '<p class="note">Eigenvalues of the identified discrete model A over the '
        "identification runs (coloured) against the plant's true eigenvalues computed from "
        "its time-varying winding resistance (black, dashed); one row per method, real parts "
        "left, imaginary parts right. Below: the tracking error per method.</p>",
    ]
    figures = 0
    icells = _shown_cells(run, "identification")
    ident = run.identification
    first_variant = (stats.variants or [NOMINAL])[0]
    for cell in icells:
        out.append(f"<h3>{esc(_cell_heading(cell, stats))}</h3>")
        rows = None if ident is None else ident[ident["cell_id"] == cell.cell_id]
        if rows is None or rows.empty:
            why = (
                f"cell {cell.state}: {cell.error}"
                if cell.state != "done"
                else "no eigenvalue tracks in identification.parquet"
            )
            out.append(f'<p class="note">No eigenvalue trajectories ({esc(why)}).</p>')
            continue
        wheels = [w for w in ("FL", "FR", "RL", "RR") if w in set(rows["wheel"].unique())]
        inline = cell.variant == first_variant
        paged = pages is not None and (len(wheels) > 1 or not inline)  # else: all inline
        page_figures = []
        for w in wheels:
            fid = f"eig-{slug(cell.cell_id)}-{w}"
            name = f"eigenvalues {cell.manoeuvre} {cell.case} wheel {w}"
            if not (inline or paged):
                continue
            svg = eigen_figure(rows[rows["wheel"] == w], fid, name, FIGURE_PER_PX)
            caption = f"<figcaption>{esc(cell.cell_id)}, wheel {w}.</figcaption></figure>"
            if paged:
                page_figures.append(f'<figure class="wfig single" data-wheel="{w}" id="{esc(fid)}">{svg}' + caption)
            if inline:
                cls = "wfig single" if len(wheels) == 1 else "wfig"
                figures += 1
                out.append(f'<figure class="{cls}" data-wheel="{w}" id="{esc(fid)}">{svg}' + caption)
        if paged and pages is not None:
            page = cell_page_path(cell.cell_id)
            pages[page] = _cell_page(run, cell, stats, page_figures, "Eigenvalues", "../index.html#identification")
            out.append(
                f'<p class="wheels note"><a href="{esc(page)}" data-cell="'
                f'{esc(cell.cell_id)}">{esc(cell.cell_id)}: eigenvalues</a></p>'
            )
    if not icells:
        out.append('<p class="note">This run has no identification cells.</p>')
    out.append("<h3>Eigenvalue tracking error</h3>" + eig_error_table(stats, method_failures(run)))
    tuning = run.metadata.get("tuning") if isinstance(run.metadata, dict) else None
    quality = identification_quality_table(tuning.get("chosen") if isinstance(tuning, dict) else None)
    if quality:
        out.append(
            "<h3>Identified models against the plant</h3>"
            '<p class="note">The model each identified method validated with (the winning point '
            "of the tuning) against the plant's exact zero-order-hold model at the mean winding "
            "resistance of the training runs: eigenvalues, the force column's entries over the "
            "plant's (the observer reads Fx through the wheel-speed entry; 1 is right), and the "
            "one-step prediction error of [i, w] on the held-out identification run with its "
            "measured force, beside the plant model's own (what the sensors and disturbance "
            "leave).</p>" + quality
        )
    out.append("</section>")
    return "".join(out), figures


_FACT_KEYS = (
    ("git", "Git"),
    ("git_commit", "Git commit"),
    ("versions", "Versions"),
    ("fmus", "FMUs (names and hashes)"),
    ("seeds", "Seeds"),
    ("hyperparameters", "Hyperparameters"),
    ("tuning", "How hyperparameters were chosen"),
    ("hyperparameter_selection", "How hyperparameters were chosen"),
    ("start_time", "Start time"),
    ("end_time", "End time"),
    ("wall_time_s", "Wall time [s]"),
)


def _facts_section(run: RunData) -> str:
    meta = run.metadata
    out = ['<section id="facts"><h2>Run facts</h2>']
    rows = [f"<tr><th>run directory</th><td>{esc(run.name)}</td></tr>"]
    shown = set()
    for key, label in _FACT_KEYS:
        if key not in meta:
            continue
        shown.add(key)
        value = meta[key]
        if key == "tuning" and isinstance(value, dict) and "chosen" in value:
            table = hyperparameter_table(value["chosen"])
            if table is not None:
                rest = {k: v for k, v in value.items() if k != "chosen"}
                rows.append(
                    f"<tr><th>{esc(label)}</th><td>{value_html(rest)}"
                    f"<h4>chosen per identification case</h4>{table}</td></tr>"
                )
                continue
        rows.append(f"<tr><th>{esc(label)}</th><td>{value_html(value)}</td></tr>")
    for key, value in meta.items():
        if key == "config":  # the same as config.toml, shown verbatim below
            rows.append('<tr><th>config</th><td>see <a href="#config-text">the configuration as run</a></td></tr>')
        elif key not in shown:
            rows.append(f"<tr><th>{esc(key)}</th><td>{value_html(value)}</td></tr>")
    out.append(f'<table class="kv" id="facts-table">{"".join(rows)}</table>')
    out.append("<h3>Cells</h3>" + cells_table(run))
    fails = method_failures(run)
    if fails:
        out.append(
            '<h3 id="method-failures">Method failures</h3><p class="note">Methods that '
            "stopped inside a finished cell (the other methods and wheels ran to the "
            "end); the whole message is in the cell's status.json.</p>" + failures_table(fails)
        )
    out.append("<h3>Configuration as run (config.toml)</h3>")
    out.append(f'<pre id="config-text">{esc(run.config_text) or "(no config.toml)"}</pre>')
    out.append("</section>")
    return "".join(out)


def render_report(run: RunData, checks: Sequence[Check] | None, stats: RunStatistics, pick: Pick | None = None) -> str:
    """``index.html`` of a run (:func:`render_pages` without the per-cell pages)."""
    return _render(run, checks, stats, None, pick)


def render_pages(
    run: RunData, checks: Sequence[Check] | None, stats: RunStatistics, pick: Pick | None = None
) -> dict[str, str]:
    """Every page of a run's report: ``"index.html"`` and the per-cell pages
    (``pages/<cell>.html``: the traces of every wheel), path relative to the run directory ->
    HTML text; the same arguments as :func:`render_report`."""
    pages: dict[str, str] = {}
    index = _render(run, checks, stats, pages, pick)
    return {"index.html": index, **pages}


def _render(
    run: RunData, checks: Sequence[Check] | None, stats: RunStatistics, pages: dict[str, str] | None, pick: Pick | None
) -> str:
    """The complete HTML document of a run.

    Parameters
    ----------
    run : RunData
    checks : sequence of Check or None
        Evaluated acceptance criteria (None or empty: none declared).
    stats : RunStatistics
        Means, intervals and paired comparisons of the run.
    pages : dict or None
        Filled with the per-cell pages (None: none made, no links to them).
    pick : mapping case -> method, optional
        The method to mark per case in the leaderboard and ratio table (given, not chosen here).

    Returns
    -------
    str
        HTML text; identical for identical inputs (no render time is embedded).
    """
    summary = _summary_section(run, checks, stats, pick)
    traces, _ = _traces_section(run, stats, pages)
    ident, _ = _identification_section(run, stats, pages)
    ident += tuning_section(run.metadata if isinstance(run.metadata, dict) else {}, stats)
    ident += tracking_section(run, stats)  # empty without tracking cells
    facts = _facts_section(run)
    commit = run.git_commit
    sub = [f"run {run.name}"]
    versions = run.metadata.get("versions")
    ran_with = versions.get("fxbench") if isinstance(versions, dict) else None
    if ran_with:  # the version that ran the cells (the footer names the one writing this page)
        sub.append(f"fxbench {ran_with}")
    if commit:
        sub.append(f"commit {commit}")
    if "wall_time_s" in run.metadata and isinstance(run.metadata["wall_time_s"], (int, float)):
        sub.append(f"wall time {run.metadata['wall_time_s']:.1f} s")
    nav = (
        '<nav><a href="#summary">Summary</a><a href="#traces">Fx traces</a>'
        '<a href="#identification">Identification</a><a href="#facts">Run facts</a></nav>'
    )
    return page(
        f"fxbench report \u00b7 {run.name}",
        "Longitudinal tire force estimation: MiL report",
        SEP.join(sub),
        nav,
        f"{summary}\n{traces}\n{ident}\n{facts}",
        _verdict(checks, run),
        f"Generated by fxbench {__version__} from the run directory {run.name}. "
        f"Published reference values: {CITATION_FULL}.",
    )
