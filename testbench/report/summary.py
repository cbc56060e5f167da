"""The report's summary section: the at-a-glance list, the summary chart, the ratio overview
and, per validation manoeuvre, the summary table beside its published counterpart.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..rundir import RunData
from .criteria import Check
from .failures import failed_keys, method_failures
from .figures import fmt_value, method_label
from .intervals import BETTER, NO_VERDICT, NOT_DISTINGUISHABLE, WORSE, counted
from .leaderboard import Pick
from .page import slug
from .reference import CITATION_FULL, published_table_for
from .statistics import NOMINAL, RunStatistics
from .summary_chart import summary_picture
from .svg import esc
from .tables import (
    case_label,
    criteria_table,
    interval_text,
    non_finite,
    ratio_overview,
    summary_table,
    variant_label,
    wheel_table,
)

__all__ = ["summary_section", "validation_manoeuvres"]


def validation_manoeuvres(run: RunData) -> list[str]:
    mans = [c.manoeuvre for c in run.cells if c.kind == "validation"]
    if not run.cells:
        mans = sorted(set(run.metrics.loc[run.metrics["metric"] != "eig_err", "manoeuvre"]))
    mans = list(dict.fromkeys(mans))

    def key(man: str) -> tuple[int, str]:
        pub = published_table_for(man)
        return (pub.number if pub else 99, man)

    return sorted(mans, key=key)


def _cell_name(man: str, case: str, variant: str, stats: RunStatistics) -> str:
    text = f"{man} / {case_label(case)}"
    return text + (f" / {variant}" if len(stats.variants) > 1 else "")


def _glance(run: RunData, checks: Sequence[Check] | None, stats: RunStatistics) -> str:
    items = []
    bad = [c for c in checks or () if not c.passed]
    if bad:
        items.append(
            f"<li><strong>{counted(len(bad), 'acceptance check')} failed</strong> "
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
            f"{counted(len(rows), 'validation cell')}"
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
            f"<li><strong>{counted(len(fails), 'method failure')}</strong> (a method that "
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


def summary_section(
    run: RunData, checks: Sequence[Check] | None, stats: RunStatistics, pick: Pick | None = None
) -> str:
    out = [
        '<section id="summary"><h2>Summary</h2>',
        _glance(run, checks, stats),
        summary_picture(stats, validation_manoeuvres(run), pick),
        ratio_overview(stats, validation_manoeuvres(run)),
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
    for man in validation_manoeuvres(run):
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
