"""The report's sections of per-cell figures: the Fx traces of the validation cells and the
eigenvalue tracks of the identification cells, the first wheel (and plant variant) inline and
every wheel on the cell's own page (``pages/<cell>.html``, linked under its figure).
"""

from __future__ import annotations

from ..rundir import CellStatus, RunData, traces_kept
from .failures import method_failures
from .figures import eigen_figure, fx_figure, trace_layout, zoom_window
from .page import SEP, page, slug
from .statistics import NOMINAL, RunStatistics
from .summary import validation_manoeuvres
from .svg import esc
from .tables import case_label, eig_error_table, identification_quality_table, order_cases

__all__ = ["traces_section", "identification_section", "cell_page_path", "PAGES_DIR", "FIGURE_PER_PX"]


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


def traces_section(run: RunData, stats: RunStatistics, pages: dict[str, str] | None = None) -> tuple[str, int]:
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
    order = {m: i for i, m in enumerate(validation_manoeuvres(run))}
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


def identification_section(run: RunData, stats: RunStatistics, pages: dict[str, str] | None = None) -> tuple[str, int]:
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
