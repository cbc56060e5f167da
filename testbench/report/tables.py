"""HTML tables of the report: per-manoeuvre summary (paper Tables 1-3 layout), criteria,
per-wheel metrics, eigenvalue tracking error, cells, metadata.

Every value that comes from a run (names, messages, metadata) is escaped here.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import pandas as pd

from ..rundir import RunData
from ..signals import WHEELS
from ..sim.disturbances import CASES
from .censored import NEITHER_SETTLES
from .criteria import METRICS, Check
from .failures import MethodFailure, failed_keys, method_failures
from .figures import fmt_value, method_label, order_methods
from .intervals import BETTER, NO_VERDICT, NOT_DISTINGUISHABLE, WORSE
from .reference import CITATION, published_table_for
from .statistics import NOMINAL, RunStatistics
from .svg import esc

#: disturbance cases in display order, with their paper names
CASE_ORDER = CASES
CASE_LABELS = {"clean": "without noise or interference", "noise": "with noise", "interference": "with interference"}


def order_cases(cases: Sequence[str]) -> list[str]:
    """Cases in display order: clean, noise, interference, then others sorted."""
    known = [c for c in CASE_ORDER if c in cases]
    return known + sorted(set(cases) - set(known))


def case_label(case: str) -> str:
    """Display name of a case id."""
    return CASE_LABELS.get(case, case)


def metric_unit(metrics: pd.DataFrame, metric: str) -> str:
    """Unit of a metric as written in the table (fallback: the documented unit)."""
    units = metrics.loc[metrics["metric"] == metric, "unit"]
    units = [u for u in units if u]
    return units[0] if units else METRICS.get(metric, ("", ""))[1]


def unit_html(unit: str) -> str:
    """Unit with ``^2`` shown as a superscript."""
    return esc(unit).replace("^2", "\u00b2")


#: metrics that are finite for every method that did not fail (``nrmse_pct`` is NaN where the
#: true force has no range, ``track_delay`` where the estimate never settles)
FINITE_METRICS = ("mae", "mse", "rmse", "max_abs")


def non_finite(stats: RunStatistics) -> list[tuple[str, str, str, str]]:
    """(manoeuvre, case, variant, method) of error metrics (:data:`FINITE_METRICS`, wheel mean)
    whose mean over the repeats is NaN or inf (a repeat diverged)."""
    m = stats.summary[(stats.summary["wheel"] == "mean") & stats.summary["metric"].isin(FINITE_METRICS)]
    bad = m[~m["mean"].map(lambda v: math.isfinite(v))]
    return sorted({(r.manoeuvre, r.case, r.variant, r.method) for r in bad.itertuples()})


def interval_text(low: float, high: float) -> str:
    """``[low, high]`` in the table number format."""
    return f"[{fmt_value(low)}, {fmt_value(high)}]"


def mean_html(row: dict[str, Any] | None) -> str:
    """The mean of a value over the repeats and, when there is one, its 95 % interval."""
    if row is None:
        return fmt_value(None)
    text = fmt_value(row["mean"])
    if not (math.isnan(row["ci_low"]) or math.isnan(row["ci_high"])):
        text += f' <span class="ci">{interval_text(row["ci_low"], row["ci_high"])}</span>'
    return text


#: CSS class and short word of each verdict of a paired comparison
VERDICT_STYLE = {
    BETTER: ("good", "better"),
    WORSE: ("bad", "worse"),
    NOT_DISTINGUISHABLE: ("nd", "not distinguishable"),
    NO_VERDICT: ("single", ""),
    NEITHER_SETTLES: ("nd", "neither settles"),  # track_delay (testbench.report.censored)
}


def ratio_html(row: dict[str, Any] | None) -> tuple[str, str]:
    """(CSS class, content) of a paired ratio: the ratio, its interval and its verdict
    (nothing but the ratio without an interval: one number is not a verdict)."""
    if row is None:
        return "single", fmt_value(None)
    cls, word = VERDICT_STYLE.get(row["verdict"], ("single", ""))
    text = fmt_value(row["ratio"])
    if not (math.isnan(row["ci_low"]) or math.isnan(row["ci_high"])):
        text += f' <span class="ci">{interval_text(row["ci_low"], row["ci_high"])}</span>'
    if word:
        text += f' <span class="verdict-word">{esc(word)}</span>'
    return cls, text


def _pub_ratio_cell(r: float) -> str:
    """A cell of a published ratio (of two printed numbers: no interval, no verdict)."""
    return f'<td class="num pub">{fmt_value(r)}</td>'


def variant_label(variant: str, stats: RunStatistics) -> str:
    """`` (plant variant X)`` when the run has more than one variant, else empty."""
    return f" (plant variant {variant})" if len(stats.variants) > 1 else ""


def _failed(run: RunData, manoeuvre: str, case: str, variant: str) -> list[Any]:
    return [
        c for c in run.cells if (c.manoeuvre, c.case, c.variant) == (manoeuvre, case, variant) and c.state != "done"
    ]


_SUMMARY_METRICS = ("mae", "mse", "rmse", "nrmse_pct")
#: beside a method that failed in a cell of the row (the reason: the method failures table)
FAILED_MARK = ' <a class="failed-word" href="#method-failures">failed</a>'


def summary_table(run: RunData, stats: RunStatistics, manoeuvre: str, variant: str, table_id: str) -> str:
    """The summary table of one validation manoeuvre (and plant variant).

    Rows: per case, one row per method, then one row per compared pair (CFF-SIR / C-SIR first).
    Columns: our mean absolute error [N], MSE [N^2], RMSE [N], NRMSE [%] (wheel mean; with
    repeats the mean over them and its 95 % interval), then the published mean error and mean
    square error of the matching paper table (nominal plant only) and their ratio. A ratio row
    shows the paired ratio with its interval and verdict.
    """
    sm = stats.summary
    m = sm[(sm["manoeuvre"] == manoeuvre) & (sm["variant"] == variant) & (sm["wheel"] == "mean")]
    cells = [c for c in run.cells if c.manoeuvre == manoeuvre and c.variant == variant]
    cases = order_cases(sorted({c.case for c in cells} | set(m["case"])))
    failed_methods = {k for k in failed_keys(method_failures(run)) if (k[0], k[2]) == (manoeuvre, variant)}
    methods = order_methods(sorted(set(m["method"]) | {k[3] for k in failed_methods}))
    kind = cells[0].kind if cells else "validation"
    pub = published_table_for(manoeuvre, kind) if variant == NOMINAL else None
    units = {k: unit_html(metric_unit(run.metrics, k)) for k in _SUMMARY_METRICS}
    over = f"mean over wheels and {stats.repeats} repeats, 95 % interval" if stats.repeats > 1 else "mean over wheels"
    head = (
        f'<table class="summary" id="{esc(table_id)}" data-manoeuvre="{esc(manoeuvre)}" '
        f'data-variant="{esc(variant)}"><thead><tr>'
        '<th rowspan="2">working condition</th><th rowspan="2">method</th>'
        f'<th colspan="4" class="ours">this run ({over})</th>'
    )
    if pub is not None:
        head += (
            f'<th colspan="2" class="pub">published reference values<br>'
            f'<span class="cite">{esc(CITATION)}, Table {pub.number}</span></th>'
        )
    head += "</tr><tr>"
    head += (
        f'<th class="ours">mean error [{units["mae"]}]</th>'
        f'<th class="ours">MSE [{units["mse"]}]</th>'
        f'<th class="ours">RMSE [{units["rmse"]}]</th>'
        f'<th class="ours">NRMSE [{units["nrmse_pct"]}]</th>'
    )
    if pub is not None:
        head += '<th class="pub">mean error [unit not stated]</th><th class="pub">MSE [unit not stated]</th>'
    head += "</tr></thead>"
    body = []
    ncols = 6 + (2 if pub is not None else 0)
    for case in cases:
        failed = _failed(run, manoeuvre, case, variant)
        mc = m[m["case"] == case]
        meths = [
            x for x in methods if not mc[mc["method"] == x].empty or (manoeuvre, case, variant, x) in failed_methods
        ]  # failed: never absent
        failures = "; ".join(f"cell {c.cell_id} {c.state}: {c.error or 'no error recorded'}" for c in failed)
        if failed and not meths:
            body.append(
                f'<tbody data-case="{esc(case)}"><tr class="failed">'
                f"<th>{esc(case_label(case))}</th>"
                f'<td colspan="{ncols - 1}"><code>{esc(failures)}</code></td></tr>'
                "</tbody>"
            )
            continue
        pairs = [(a, b) for a, b in stats.pairs if a in meths and b in meths]
        rows = []
        for i, meth in enumerate(meths):
            tr = f'<tr data-method="{esc(meth)}">'
            if i == 0:
                tr += f'<th rowspan="{len(meths) + len(pairs)}" class="case">{esc(case_label(case))}</th>'
            mark = FAILED_MARK if (manoeuvre, case, variant, meth) in failed_methods else ""
            tr += f"<td>{esc(method_label(meth))}{mark}</td>"
            tr += "".join(
                f'<td class="num" data-metric="{k}">{mean_html(stats.mean(manoeuvre, case, variant, meth, k))}</td>'
                for k in _SUMMARY_METRICS
            )
            if pub is not None:
                pv = pub.get(case, meth)
                # as printed in the paper (4 decimals)
                tr += (
                    f'<td class="num pub">{pv.mean_error:.4f}</td><td class="num pub">{pv.mean_square_error:.4f}</td>'
                    if pv is not None
                    else '<td class="pub"></td><td class="pub"></td>'
                )
            rows.append(tr + "</tr>")
        for a, b in pairs:
            tr = (
                f'<tr class="ratio-row" data-method="{esc(a)}/{esc(b)}">'
                f"<td>{esc(method_label(a))} / {esc(method_label(b))}</td>"
            )
            for k in _SUMMARY_METRICS:
                cls, text = ratio_html(stats.pair(manoeuvre, case, variant, a, b, k))
                tr += f'<td class="num ratio {cls}" data-metric="{k}">{text}</td>'
            if pub is not None:
                pa, pb = pub.get(case, a), pub.get(case, b)
                if pa is not None and pb is not None:
                    tr += _pub_ratio_cell(pa.mean_error / pb.mean_error) + _pub_ratio_cell(
                        pa.mean_square_error / pb.mean_square_error
                    )
                else:
                    tr += '<td class="pub"></td><td class="pub"></td>'
            rows.append(tr + "</tr>")
        if failed:
            rows.append(f'<tr class="failed"><td colspan="{ncols}"><code>{esc(failures)}</code></td></tr>')
        body.append(f'<tbody data-case="{esc(case)}">' + "".join(rows) + "</tbody>")
    return head + "".join(body) + "</table>"


def wheel_table(stats: RunStatistics, manoeuvre: str, variant: str) -> str:
    """All metrics of one manoeuvre per case, method and wheel (FL..RR and mean); with repeats
    the mean over them (the intervals are in statistics.csv)."""
    sm = stats.summary
    m = sm[(sm["manoeuvre"] == manoeuvre) & (sm["variant"] == variant)]
    if m.empty:
        return "<p>No metrics.</p>"
    metrics = [k for k in METRICS if k in set(m["metric"])]
    wheels = [w for w in (*WHEELS, "mean") if w in set(m["wheel"])]
    head = "<tr><th>case</th><th>method</th><th>metric</th>" + "".join(f"<th>{esc(w)}</th>" for w in wheels) + "</tr>"
    rows = []
    for case in order_cases(sorted(set(m["case"]))):
        for meth in order_methods(sorted(set(m[m["case"] == case]["method"]))):
            for k in metrics:
                got = [stats.mean(manoeuvre, case, variant, meth, k, wheel=w) for w in wheels]
                if all(g is None for g in got):
                    continue
                unit = unit_html(next(g["unit"] for g in got if g is not None) or METRICS.get(k, ("", ""))[1])
                vals = "".join(f'<td class="num">{fmt_value(None if g is None else g["mean"])}</td>' for g in got)
                rows.append(
                    f"<tr><td>{esc(case)}</td><td>{esc(method_label(meth))}</td><td>{esc(k)} [{unit}]</td>{vals}</tr>"
                )
    return f'<table class="detail"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'


def criteria_table(checks: Sequence[Check]) -> str:
    """Pass/fail table of the acceptance criteria."""
    rows = []
    for c in checks:
        word = {"passed": "PASS", "failed": "FAIL", "error": "ERROR"}[c.status]
        value = "\u2013" if c.value is None else f"{fmt_value(c.value)} {unit_html(c.unit)}"
        rows.append(
            f'<tr class="{c.status}"><td class="verdict">{word}</td>'
            f"<td>{esc(c.criterion.name)}</td>"
            f"<td>{esc(c.method)}</td><td>{esc(c.manoeuvre)}</td><td>{esc(c.case)}</td>"
            f"<td>{esc(c.wheel)}</td><td>{esc(c.criterion.metric)}</td>"
            f'<td class="num">{value}</td><td>{esc(c.message)}</td></tr>'
        )
    return (
        '<table class="criteria" id="criteria-table"><thead><tr><th>verdict</th>'
        "<th>criterion</th><th>method</th><th>manoeuvre</th><th>case</th><th>wheel</th>"
        "<th>metric</th><th>value</th><th>detail</th></tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def eig_error_table(stats: RunStatistics, failures: Sequence[MethodFailure] = ()) -> str:
    """Eigenvalue tracking error per identification cell and method (per wheel and the wheel
    mean; with repeats the mean over them); a method that failed in an identification cell
    (no track, so no value) gets a row with the reason."""
    sm = stats.summary
    m = sm[sm["metric"] == "eig_err"]
    ident_failures = [f for f in failures if f.kind == "identification"]
    if m.empty and not ident_failures:
        return "<p>No eigenvalue tracking error in the metrics table.</p>"
    unit = unit_html(next((u for u in m["unit"] if u), "-"))
    wheels = [w for w in (*WHEELS, "mean") if w in set(m["wheel"])]
    several = len(set(m["variant"])) > 1
    head = (
        "<tr><th>manoeuvre</th><th>case</th>"
        + ("<th>variant</th>" if several else "")
        + "<th>method</th>"
        + "".join(f"<th>{esc(w)} [{unit}]</th>" for w in wheels)
        + "</tr>"
    )
    rows = []
    for man in sorted(set(m["manoeuvre"])):
        mm = m[m["manoeuvre"] == man]
        for case in order_cases(sorted(set(mm["case"]))):
            mc = mm[mm["case"] == case]
            for variant in dict.fromkeys(mc["variant"]):
                mv = mc[mc["variant"] == variant]
                for meth in order_methods(sorted(set(mv["method"]))):
                    vals = "".join(
                        f'<td class="num">{mean_html(stats.mean(man, case, variant, meth, "eig_err", w))}</td>'
                        for w in wheels
                    )
                    var = f"<td>{esc(variant)}</td>" if several else ""
                    rows.append(
                        f"<tr><td>{esc(man)}</td><td>{esc(case)}</td>{var}<td>{esc(method_label(meth))}</td>{vals}</tr>"
                    )
    have = set(zip(m["manoeuvre"], m["case"], m["variant"], m["method"]))
    for f in ident_failures:
        if f.key not in have:
            var = f"<td>{esc(f.variant)}</td>" if several else ""
            rows.append(
                f'<tr class="failed"><td>{esc(f.manoeuvre)}</td><td>{esc(f.case)}</td>'
                f"{var}<td>{esc(method_label(f.method))}{FAILED_MARK}</td>"
                f'<td colspan="{max(len(wheels), 1)}"><code>{esc(f.where)}: '
                f"{esc(f.reason)}</code></td></tr>"
            )
    return f'<table class="detail" id="eig-error-table"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'


def cells_table(run: RunData) -> str:
    """Every cell with its kind, state, wall time and error."""
    rows = []
    for c in run.cells:
        wall = "\u2013" if c.wall_time_s is None else f"{c.wall_time_s:.2f}"
        err = f"<code>{esc(c.error)}</code>" if c.error else ""
        rows.append(
            f'<tr class="{"done" if c.state == "done" else "failed"}">'
            f"<td>{esc(c.cell_id)}</td><td>{esc(c.manoeuvre)}</td><td>{esc(c.case)}</td>"
            f'<td>{esc(c.kind)}</td><td>{esc(c.state)}</td><td class="num">{wall}</td>'
            f"<td>{err}</td></tr>"
        )
    return (
        '<table class="detail" id="cells-table"><thead><tr><th>cell</th><th>manoeuvre</th>'
        "<th>case</th><th>kind</th><th>state</th><th>wall time [s]</th><th>error</th></tr>"
        f"</thead><tbody>{''.join(rows)}</tbody></table>"
    )


def _is_scalar(v: Any) -> bool:
    return v is None or isinstance(v, (str, int, float, bool))


def value_html(value: Any, depth: int = 0) -> str:
    """Any JSON value as nested HTML, every string escaped.

    Small dicts of scalars (at most 6 entries) are written inline as ``key = value; ...``,
    other dicts as key/value tables, lists of scalars comma-separated.
    """
    if isinstance(value, dict):
        if not value:
            return "<em>empty</em>"
        if len(value) <= 6 and all(_is_scalar(v) and len(_scalar(v)) <= 40 for v in value.values()):
            return "; ".join(f'<span class="k">{esc(k)}</span> = {esc(_scalar(v))}' for k, v in value.items())
        rows = "".join(f"<tr><th>{esc(k)}</th><td>{value_html(v, depth + 1)}</td></tr>" for k, v in value.items())
        return f'<table class="kv">{rows}</table>'
    if isinstance(value, list):
        if all(not isinstance(v, (dict, list)) for v in value):
            return esc(", ".join(_scalar(v) for v in value)) if value else "<em>none</em>"
        if depth > 6:
            return f"<code>{esc(json.dumps(value))}</code>"
        return "<ol>" + "".join(f"<li>{value_html(v, depth + 1)}</li>" for v in value) + "</ol>"
    return esc(_scalar(value))


def _scalar(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.10g}"
    return str(v)


def hyperparameter_table(chosen: Any) -> str | None:
    """The chosen hyperparameters as a (case, method) table, or None for another layout.

    Expects ``{case: {method: {"chosen": {name: value}, "score": float, "points": int}}}``
    (``metadata.json`` -> ``tuning.chosen`` as written by the campaign).
    """
    if not isinstance(chosen, dict) or not chosen:
        return None
    rows = []
    for case, per_method in chosen.items():
        if not isinstance(per_method, dict):
            return None
        for method in order_methods(list(per_method)):
            rec = per_method[method]
            if not isinstance(rec, dict) or not isinstance(rec.get("chosen"), dict):
                return None
            params = "; ".join(f"{esc(k)} = {esc(_scalar(v))}" for k, v in rec["chosen"].items())
            score = rec.get("score")
            score_txt = fmt_value(float(score)) if isinstance(score, (int, float)) else esc(_scalar(score))
            rows.append(
                f"<tr><td>{esc(case)}</td><td>{esc(method_label(method))}</td>"
                f'<td>{params}</td><td class="num">{score_txt}</td>'
                f'<td class="num">{esc(_scalar(_count(rec.get("points"))))}</td></tr>'
            )
    return (
        '<table class="detail" id="hyper-table"><thead><tr><th>case</th><th>method</th>'
        "<th>chosen hyperparameters</th><th>score</th><th>points tried</th></tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def _count(points: Any) -> Any:
    """The number of grid points: ``points`` itself, or the length of the list of points the
    campaign records (the points are in ``tuning.json`` of the identification cell)."""
    return len(points) if isinstance(points, (list, tuple)) else points


def _complex_list(re: Any, im: Any) -> str:
    parts = []
    for a, b in zip(re, im):
        parts.append(f"{a:.4f}" if abs(b) < 1e-12 else f"{a:.4f}{b:+.4f}j")
    return ", ".join(parts)


def identification_quality_table(chosen: Any) -> str:
    """The winning identified models against the plant's, per identification case and method.

    Reads ``metadata.json`` -> ``tuning.chosen[cell][method]["quality"]`` (written by the
    campaign from :func:`estimators.quality.identification_quality`; ``cell`` is the
    identification cell id without its manoeuvre, ``case[__variant][__r<k>]``), nominal plant
    first, then by repeat and case; empty string when no method carries one (model-based
    methods, older runs).
    """
    if not isinstance(chosen, dict):
        return ""

    def order(key: str) -> tuple:
        # keys are identification cell ids without the manoeuvre: case[__variant][__r<k>]
        parts = str(key).split("__")
        rep = [p for p in parts[1:] if p[:1] == "r" and p[1:].isdigit()]
        var = [p for p in parts[1:] if p not in rep]
        case_rank = CASE_ORDER.index(parts[0]) if parts[0] in CASE_ORDER else len(CASE_ORDER)
        return (0 if not var or var[0] == NOMINAL else 1, var, int(rep[0][1:]) if rep else 0, case_rank, parts[0])

    rows = []
    for case in sorted(chosen, key=order):
        per_method = chosen[case]
        if not isinstance(per_method, dict):
            continue
        for method in order_methods(list(per_method)):
            q = per_method[method].get("quality") if isinstance(per_method[method], dict) else None
            if not isinstance(q, dict):
                continue
            try:
                ev = _complex_list(q["eigenvalues_re"], q["eigenvalues_im"])
                ref = _complex_list(q["reference_eigenvalues_re"], q["reference_eigenvalues_im"])
                ratio = q["force_ratio"]
                R = q.get("reference_R", {})
                pe, pr = q.get("prediction_rmse"), q.get("reference_prediction_rmse")
            except (KeyError, TypeError):
                continue
            pred = (
                ""
                if pe is None or pr is None
                else (
                    f'<td class="num">{fmt_value(pe[0])} / {fmt_value(pr[0])}</td>'
                    f'<td class="num">{fmt_value(pe[1])} / {fmt_value(pr[1])}</td>'
                )
            )
            if not pred:
                pred = "<td></td><td></td>"
            r_txt = (
                f"R = {R['mean']:.4f} \u03a9 ({R['min']:.3f}\u2013{R['max']:.3f})"
                if {"mean", "min", "max"} <= set(R)
                else ""
            )
            rows.append(
                f"<tr><td>{esc(case)}</td><td>{esc(method_label(method))}</td>"
                f'<td class="num">{esc(ev)}</td><td class="num">{esc(ref)}<br>'
                f'<span class="note">{esc(r_txt)}</span></td>'
                f'<td class="num">{ratio[1]:.3f}</td><td class="num">{ratio[0]:.3g}</td>'
                f"{pred}</tr>"
            )
    if not rows:
        return ""
    return (
        '<table class="detail" id="ident-quality"><thead><tr><th>case</th><th>method</th>'
        "<th>identified eigenvalues</th><th>plant's eigenvalues (mean R of the training "
        "runs)</th><th>force column, w entry / plant's</th><th>force column, i entry / "
        "plant's</th><th>one-step prediction RMSE of i [A], held-out run: identified / "
        "plant's model</th><th>same, w [rad/s]</th></tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def ratio_overview(stats: RunStatistics, manoeuvres: Sequence[str]) -> str:
    """Manoeuvre (x plant variant) x case table of the CFF-SIR / C-SIR ratio of the mean error:
    the paired ratio with its 95 % interval and verdict (the ratio alone with one repeat), and
    the ratio of the published values beside it (nominal plant); empty string when no cell has
    both methods."""
    p = stats.paired[
        (stats.paired["method"] == "cffsir")
        & (stats.paired["reference"] == "csir")
        & (stats.paired["wheel"] == "mean")
        & (stats.paired["metric"] == "mae")
    ]
    if p.empty:
        return ""
    vs = stats.summary[(stats.summary["wheel"] == "mean") & (stats.summary["metric"] != "eig_err")]
    cases = order_cases(sorted(set(vs[vs["manoeuvre"].isin(list(manoeuvres))]["case"])))
    rows = []
    for man in manoeuvres:
        pub = published_table_for(man)
        for variant in stats.variants:
            tds = []
            for case in cases:
                cls, text = ratio_html(stats.pair(man, case, variant, "cffsir", "csir", "mae"))
                cell = f'<span class="ours-ratio {cls}">{text}</span>'
                a, b = (pub.get(case, "cffsir"), pub.get(case, "csir")) if pub and variant == NOMINAL else (None, None)
                if a is not None and b is not None:
                    cell += f' <span class="pub-ratio">(published {a.mean_error / b.mean_error:.3f})</span>'
                tds.append(f'<td class="num" data-case="{esc(case)}">{cell}</td>')
            label = esc(man) + (f' <span class="cite">{esc(variant)}</span>' if len(stats.variants) > 1 else "")
            rows.append(
                f'<tr data-manoeuvre="{esc(man)}" data-variant="{esc(variant)}"><th>{label}</th>{"".join(tds)}</tr>'
            )
    head = "<tr><th>manoeuvre</th>" + "".join(f"<th>{esc(case_label(c))}</th>" for c in cases) + "</tr>"
    what = (
        f"paired over {stats.repeats} repeats, with the 95 % interval and the verdict it "
        "gives (better: the whole interval below 1; worse: above 1; not distinguishable: "
        "it contains 1)"
        if stats.repeats > 1
        else "one repeat per cell: single ratios without an interval, so no verdict"
    )
    return (
        '<table class="overview" id="ratio-overview"><caption>Mean error ratio CFF-SIR / '
        f"C-SIR per validation cell ({what}); in brackets the ratio of the published "
        f"reference values ({esc(CITATION)})</caption><thead>{head}</thead>"
        f"<tbody>{''.join(rows)}</tbody></table>"
    )
