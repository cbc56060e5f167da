"""HTML tables of the report: per-manoeuvre summary (paper Tables 1-3 layout), criteria,
per-wheel metrics, eigenvalue tracking error, cells, metadata.

Every value that comes from a run (names, messages, metadata) is escaped here.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Sequence

import pandas as pd

from ..disturbances import CASES
from ..signals import WHEELS
from .criteria import METRICS, Check
from .figures import fmt_value, method_label, order_methods
from .reference import CITATION, published_table_for
from ..rundir import RunData
from .svg import esc

#: disturbance cases in display order, with their paper names
CASE_ORDER = CASES
CASE_LABELS = {"clean": "without noise or interference", "noise": "with noise",
               "interference": "with interference"}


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


def non_finite(run: RunData) -> list[tuple[str, str, str]]:
    """(manoeuvre, case, method) of validation metrics (wheel mean) that are NaN or inf."""
    m = run.metrics[(run.metrics["wheel"] == "mean") & (run.metrics["metric"] != "eig_err")]
    bad = m[~m["value"].map(lambda v: math.isfinite(v))]
    out = sorted({(r.manoeuvre, r.case, r.method) for r in bad.itertuples()})
    return out


@dataclass(frozen=True)
class Comparison:
    """CFF-SIR against C-SIR in one validation cell (wheel mean)."""

    manoeuvre: str
    case: str
    mae: tuple[float, float]   # (cffsir, csir)
    mse: tuple[float, float]

    @property
    def beats(self) -> bool:
        """True when CFF-SIR has both the lower mean error and the lower MSE."""
        return self.mae[0] < self.mae[1] and self.mse[0] < self.mse[1]


def _value(m: pd.DataFrame, **sel: str) -> float | None:
    rows = m
    for k, v in sel.items():
        rows = rows[rows[k] == v]
    return None if rows.empty else float(rows["value"].iloc[0])


def comparisons(run: RunData) -> list[Comparison]:
    """CFF-SIR vs C-SIR per validation cell where both have mean error and MSE."""
    out = []
    m = run.metrics[run.metrics["wheel"] == "mean"]
    for cell in run.cells:
        if cell.kind != "validation":
            continue
        mc = m[(m["manoeuvre"] == cell.manoeuvre) & (m["case"] == cell.case)]
        vals = [_value(mc, method=meth, metric=met)
                for met in ("mae", "mse") for meth in ("cffsir", "csir")]
        if all(v is not None and math.isfinite(v) for v in vals):
            out.append(Comparison(cell.manoeuvre, cell.case, (vals[0], vals[1]),
                                  (vals[2], vals[3])))
    return out


def _ratio(a: float | None, b: float | None) -> float | None:
    """a / b; None when a value is missing, NaN when one is not finite or b is 0."""
    if a is None or b is None:
        return None
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return math.nan
    return a / b


def _ratio_cell(r: float | None, published: bool = False) -> str:
    """A ratio cell; ratios >= 1 (CFF-SIR not better) are marked "bad"."""
    pub = " pub" if published else ""
    if r is None or math.isnan(r):
        return f'<td class="num{pub}">{fmt_value(r)}</td>'
    cls = "bad" if r >= 1 else "good"
    return f'<td class="num ratio {cls}{pub}">{fmt_value(r)}</td>'


def summary_table(run: RunData, manoeuvre: str, table_id: str) -> str:
    """The summary table of one validation manoeuvre.

    Rows: per case, one row per method, then the CFF-SIR / C-SIR ratio row.  Columns: our mean
    absolute error [N], MSE [N^2], RMSE [N], NRMSE [%] (wheel mean), then the published mean
    error and mean square error of the matching paper table and their ratio.
    """
    m = run.metrics[(run.metrics["manoeuvre"] == manoeuvre) & (run.metrics["wheel"] == "mean")]
    cells = [c for c in run.cells if c.manoeuvre == manoeuvre]
    cases = order_cases(sorted({c.case for c in cells} | set(m["case"])))
    methods = order_methods(sorted(set(m["method"])))
    kind = cells[0].kind if cells else "validation"
    pub = published_table_for(manoeuvre, kind)
    units = {k: unit_html(metric_unit(run.metrics, k)) for k in ("mae", "mse", "rmse",
                                                                 "nrmse_pct")}
    head = (f'<table class="summary" id="{esc(table_id)}" data-manoeuvre="{esc(manoeuvre)}">'
            "<thead><tr>"
            '<th rowspan="2">working condition</th><th rowspan="2">method</th>'
            f'<th colspan="4" class="ours">this run (mean over wheels)</th>')
    if pub is not None:
        head += (f'<th colspan="2" class="pub">published reference values<br>'
                 f"<span class=\"cite\">{esc(CITATION)}, Table {pub.number}</span></th>")
    head += "</tr><tr>"
    head += (f'<th class="ours">mean error [{units["mae"]}]</th>'
             f'<th class="ours">MSE [{units["mse"]}]</th>'
             f'<th class="ours">RMSE [{units["rmse"]}]</th>'
             f'<th class="ours">NRMSE [{units["nrmse_pct"]}]</th>')
    if pub is not None:
        head += ('<th class="pub">mean error [unit not stated]</th>'
                 '<th class="pub">MSE [unit not stated]</th>')
    head += "</tr></thead>"
    body = []
    ncols = 6 + (2 if pub is not None else 0)
    for case in cases:
        cell = next((c for c in cells if c.case == case), None)
        mc = m[m["case"] == case]
        meths = [x for x in methods if not mc[mc["method"] == x].empty]
        if cell is not None and cell.state != "done" and not meths:
            body.append(f'<tbody data-case="{esc(case)}"><tr class="failed">'
                        f"<th>{esc(case_label(case))}</th>"
                        f'<td colspan="{ncols - 1}">cell {esc(cell.cell_id)} {esc(cell.state)}: '
                        f"<code>{esc(cell.error or 'no error recorded')}</code></td></tr></tbody>")
            continue
        rows = []
        for i, meth in enumerate(meths):
            vals = {k: _value(mc, method=meth, metric=k) for k in ("mae", "mse", "rmse",
                                                                    "nrmse_pct")}
            tr = f'<tr data-method="{esc(meth)}">'
            if i == 0:
                span = len(meths) + (1 if {"cffsir", "csir"} <= set(meths) else 0)
                tr += f'<th rowspan="{span}" class="case">{esc(case_label(case))}</th>'
            tr += f"<td>{esc(method_label(meth))}</td>"
            tr += "".join(f'<td class="num" data-metric="{k}">{fmt_value(v)}</td>'
                          for k, v in vals.items())
            if pub is not None:
                pv = pub.get(case, meth)
                # as printed in the paper (4 decimals)
                tr += (f'<td class="num pub">{pv.mean_error:.4f}</td>'
                       f'<td class="num pub">{pv.mean_square_error:.4f}</td>'
                       if pv is not None else '<td class="pub"></td><td class="pub"></td>')
            rows.append(tr + "</tr>")
        if {"cffsir", "csir"} <= set(meths):
            ours = {k: _ratio(_value(mc, method="cffsir", metric=k),
                              _value(mc, method="csir", metric=k))
                    for k in ("mae", "mse", "rmse", "nrmse_pct")}
            tr = '<tr class="ratio-row" data-method="ratio"><td>CFF-SIR / C-SIR</td>'
            tr += "".join(_ratio_cell(r) for r in ours.values())
            if pub is not None:
                a, b = pub.get(case, "cffsir"), pub.get(case, "csir")
                if a is not None and b is not None:
                    tr += (_ratio_cell(a.mean_error / b.mean_error, published=True)
                           + _ratio_cell(a.mean_square_error / b.mean_square_error,
                                         published=True))
                else:
                    tr += '<td class="pub"></td><td class="pub"></td>'
            rows.append(tr + "</tr>")
        if cell is not None and cell.state != "done":
            rows.append(f'<tr class="failed"><td colspan="{ncols}">cell {esc(cell.cell_id)} '
                        f"{esc(cell.state)}: <code>{esc(cell.error or '')}</code></td></tr>")
        body.append(f'<tbody data-case="{esc(case)}">' + "".join(rows) + "</tbody>")
    return head + "".join(body) + "</table>"


def wheel_table(run: RunData, manoeuvre: str) -> str:
    """All metrics of one manoeuvre per case, method and wheel (FL..RR and mean)."""
    m = run.metrics[run.metrics["manoeuvre"] == manoeuvre]
    if m.empty:
        return "<p>No metrics.</p>"
    metrics = [k for k in METRICS if k in set(m["metric"])]
    wheels = [w for w in (*WHEELS, "mean") if w in set(m["wheel"])]
    head = "<tr><th>case</th><th>method</th><th>metric</th>" + "".join(
        f"<th>{esc(w)}</th>" for w in wheels) + "</tr>"
    rows = []
    for case in order_cases(sorted(set(m["case"]))):
        for meth in order_methods(sorted(set(m[m["case"] == case]["method"]))):
            for k in metrics:
                sel = m[(m["case"] == case) & (m["method"] == meth) & (m["metric"] == k)]
                if sel.empty:
                    continue
                unit = unit_html(metric_unit(run.metrics, k))
                vals = "".join(
                    f'<td class="num">{fmt_value(_value(sel, wheel=w))}</td>' for w in wheels)
                rows.append(f"<tr><td>{esc(case)}</td><td>{esc(method_label(meth))}</td>"
                            f"<td>{esc(k)} [{unit}]</td>{vals}</tr>")
    return f'<table class="detail"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'


def criteria_table(checks: Sequence[Check]) -> str:
    """Pass/fail table of the acceptance criteria."""
    rows = []
    for c in checks:
        word = {"passed": "PASS", "failed": "FAIL", "error": "ERROR"}[c.status]
        value = "\u2013" if c.value is None else f"{fmt_value(c.value)} {unit_html(c.unit)}"
        rows.append(f'<tr class="{c.status}"><td class="verdict">{word}</td>'
                    f"<td>{esc(c.criterion.name)}</td>"
                    f"<td>{esc(c.method)}</td><td>{esc(c.manoeuvre)}</td><td>{esc(c.case)}</td>"
                    f"<td>{esc(c.wheel)}</td><td>{esc(c.criterion.metric)}</td>"
                    f'<td class="num">{value}</td><td>{esc(c.message)}</td></tr>')
    return ('<table class="criteria" id="criteria-table"><thead><tr><th>verdict</th>'
            "<th>criterion</th><th>method</th><th>manoeuvre</th><th>case</th><th>wheel</th>"
            "<th>metric</th><th>value</th><th>detail</th></tr></thead>"
            f'<tbody>{"".join(rows)}</tbody></table>')


def eig_error_table(run: RunData) -> str:
    """Eigenvalue tracking error per identification cell and method (wheel mean)."""
    m = run.metrics[(run.metrics["metric"] == "eig_err")]
    if m.empty:
        return "<p>No eigenvalue tracking error in the metrics table.</p>"
    unit = unit_html(metric_unit(run.metrics, "eig_err"))
    wheels = [w for w in (*WHEELS, "mean") if w in set(m["wheel"])]
    head = "<tr><th>manoeuvre</th><th>case</th><th>method</th>" + "".join(
        f"<th>{esc(w)} [{unit}]</th>" for w in wheels) + "</tr>"
    rows = []
    for man in sorted(set(m["manoeuvre"])):
        mm = m[m["manoeuvre"] == man]
        for case in order_cases(sorted(set(mm["case"]))):
            mc = mm[mm["case"] == case]
            for meth in order_methods(sorted(set(mc["method"]))):
                sel = mc[mc["method"] == meth]
                vals = "".join(f'<td class="num">{fmt_value(_value(sel, wheel=w))}</td>'
                               for w in wheels)
                rows.append(f"<tr><td>{esc(man)}</td><td>{esc(case)}</td>"
                            f"<td>{esc(method_label(meth))}</td>{vals}</tr>")
    return (f'<table class="detail" id="eig-error-table"><thead>{head}</thead>'
            f'<tbody>{"".join(rows)}</tbody></table>')


def cells_table(run: RunData) -> str:
    """Every cell with its kind, state, wall time and error."""
    rows = []
    for c in run.cells:
        wall = "\u2013" if c.wall_time_s is None else f"{c.wall_time_s:.2f}"
        err = f"<code>{esc(c.error)}</code>" if c.error else ""
        rows.append(f'<tr class="{"done" if c.state == "done" else "failed"}">'
                    f"<td>{esc(c.cell_id)}</td><td>{esc(c.manoeuvre)}</td><td>{esc(c.case)}</td>"
                    f"<td>{esc(c.kind)}</td><td>{esc(c.state)}</td><td class=\"num\">{wall}</td>"
                    f"<td>{err}</td></tr>")
    return ('<table class="detail" id="cells-table"><thead><tr><th>cell</th><th>manoeuvre</th>'
            "<th>case</th><th>kind</th><th>state</th><th>wall time [s]</th><th>error</th></tr>"
            f'</thead><tbody>{"".join(rows)}</tbody></table>')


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
        if len(value) <= 6 and all(_is_scalar(v) and len(_scalar(v)) <= 40
                                   for v in value.values()):
            return "; ".join(f"<span class=\"k\">{esc(k)}</span> = {esc(_scalar(v))}"
                             for k, v in value.items())
        rows = "".join(f'<tr><th>{esc(k)}</th><td>{value_html(v, depth + 1)}</td></tr>'
                       for k, v in value.items())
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
            score_txt = fmt_value(float(score)) if isinstance(score, (int, float)) else \
                esc(_scalar(score))
            rows.append(f"<tr><td>{esc(case)}</td><td>{esc(method_label(method))}</td>"
                        f"<td>{params}</td><td class=\"num\">{score_txt}</td>"
                        f"<td class=\"num\">{esc(_scalar(rec.get('points')))}</td></tr>")
    return ('<table class="detail" id="hyper-table"><thead><tr><th>case</th><th>method</th>'
            "<th>chosen hyperparameters</th><th>score</th><th>grid points</th></tr></thead>"
            f'<tbody>{"".join(rows)}</tbody></table>')


def ratio_overview(run: RunData, manoeuvres: Sequence[str]) -> str:
    """Manoeuvre x case table of the CFF-SIR / C-SIR ratio of the mean error (ours, and the
    published one beside it); empty string when no cell has both methods."""
    m = run.metrics[(run.metrics["wheel"] == "mean") & (run.metrics["metric"] == "mae")]
    cases = order_cases(sorted({c.case for c in run.cells if c.kind == "validation"}
                               | set(m["case"])))
    rows, any_value = [], False
    for man in manoeuvres:
        pub = published_table_for(man)
        tds = []
        for case in cases:
            mc = m[(m["manoeuvre"] == man) & (m["case"] == case)]
            ours = _ratio(_value(mc, method="cffsir"), _value(mc, method="csir"))
            any_value |= ours is not None
            cell = (f'<span class="ours-ratio">{fmt_value(ours)}</span>'
                    if ours is None or math.isnan(ours) else
                    f'<span class="ours-ratio {"bad" if ours >= 1 else "good"}">'
                    f"{fmt_value(ours)}</span>")
            a, b = (pub.get(case, "cffsir"), pub.get(case, "csir")) if pub else (None, None)
            if a is not None and b is not None:
                ratio = a.mean_error / b.mean_error
                cell += f' <span class="pub-ratio">(published {ratio:.3f})</span>'
            tds.append(f'<td class="num" data-case="{esc(case)}">{cell}</td>')
        rows.append(f'<tr data-manoeuvre="{esc(man)}"><th>{esc(man)}</th>{"".join(tds)}</tr>')
    if not any_value:
        return ""
    head = "<tr><th>manoeuvre</th>" + "".join(
        f"<th>{esc(case_label(c))}</th>" for c in cases) + "</tr>"
    return ('<table class="overview" id="ratio-overview"><caption>Mean error ratio CFF-SIR / '
            "C-SIR per validation cell (below 1: CFF-SIR better); in brackets the ratio of the "
            f"published reference values ({esc(CITATION)})</caption><thead>{head}</thead>"
            f'<tbody>{"".join(rows)}</tbody></table>')
