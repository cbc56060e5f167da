"""The report's tracking block: what the tracking runs measured (docs/runs.md, "Tracking runs").

Per tracking manoeuvre: a table of ``eig_err``, ``track_delay`` [s] and ``track_spread`` [-]
per case and method (wheel mean; the mean over the repeats with its 95 % interval), the paired
ratios CFF-SIR / C-SIR and each recursive identifier / RLS with their verdicts, on a run with
a step the memory-knob sweep (``track_delay`` against ``track_spread`` per knob value, table
and figure, 95 % intervals over the repeats; status.json ``memory_sweep``), and the
eigenvalue trajectories of one repeat (true against identified, per method, the mechanical and
the electrical eigenvalue on their own axes); then the verdict on the paper's claim that
CFF-SIR tracks time-varying parameters better than C-SIR, counted over the tracking cells.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..rundir import RunData
from ..sim.tracking_metrics import CENSORED
from .censored import NEITHER_SETTLES
from .figures import fmt_value, identical_tracks, method_label, order_methods
from .intervals import mean_interval
from .statistics import RunStatistics
from .svg import Line, Panel, colour_for, esc, render_figure, robust_limits
from .tables import case_label, interval_text, mean_html, order_cases, ratio_html

__all__ = ["TRACKING_METRICS", "tracking_section"]

#: the columns of the tracking table: metric, heading
TRACKING_METRICS = (
    ("eig_err", "eig_err [-]"),
    ("track_delay", "track_delay [s]"),
    ("track_spread", "track_spread [-]"),
)
#: the paired comparisons shown (method, reference)
_PAIRS = (("cffsir", "csir"), ("csir", "rls"), ("cffsir", "rls"), ("aff", "rls"), ("riv", "rls"))


def _table(stats: RunStatistics, man: str, variant: str) -> str:
    sm = stats.summary
    m = sm[(sm["manoeuvre"] == man) & (sm["variant"] == variant) & (sm["wheel"] == "mean")]
    metrics = [(k, h) for k, h in TRACKING_METRICS if k in set(m["metric"])]
    head = "<tr><th>case</th><th>method</th>" + "".join(f"<th>{esc(h)}</th>" for _, h in metrics) + "</tr>"
    rows = []
    for case in order_cases(sorted(set(m["case"]))):
        mc = m[m["case"] == case]
        for meth in order_methods(sorted(set(mc["method"]))):
            vals = "".join(
                f'<td class="num">{mean_html(stats.mean(man, case, variant, meth, k))}'
                f"{_censored_html(stats, man, case, variant, meth) if k == 'track_delay' else ''}</td>"
                for k, _ in metrics
            )
            rows.append(f"<tr><td>{esc(case_label(case))}</td><td>{esc(method_label(meth))}</td>{vals}</tr>")
        for meth, ref in _PAIRS:
            pairs = [stats.pair(man, case, variant, meth, ref, k) for k, _ in metrics]
            if all(p is None for p in pairs):
                continue
            cells = []
            for p in pairs:
                cls, text = ratio_html(p)
                if p is not None and p["verdict"] == NEITHER_SETTLES:  # no ratio to show
                    text = f'<span class="verdict-word">{esc(NEITHER_SETTLES)}</span>'
                cells.append(f'<td class="num {cls}">{text}</td>')
            rows.append(
                f'<tr class="ratio"><td>{esc(case_label(case))}</td><td>'
                f"{esc(method_label(meth))} / {esc(method_label(ref))}</td>{''.join(cells)}</tr>"
            )
    return f'<table class="tracking"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'


def _censored_html(stats: RunStatistics, man: str, case: str, variant: str, meth: str) -> str:
    """`` (not settled in k of n)`` after a ``track_delay`` mean whose repeats are censored:
    the mean is then one of lower bounds (testbench.sim.tracking_metrics)."""
    row = stats.mean(man, case, variant, meth, CENSORED)
    if row is None or not row["n"] or not math.isfinite(row["mean"]) or row["mean"] <= 0.0:
        return ""
    k, n = round(row["mean"] * row["n"]), int(row["n"])
    return f' <span class="censored">(not settled in {k} of {n}: at least)</span>'


def _figure(rows: pd.DataFrame, fid: str, title: str) -> str:
    """The mechanical (left) and electrical (right) eigenvalue's real part per method."""
    row_h, gap = 110, 50
    panels = []
    methods, label = identical_tracks(rows)  # the frozen models drawn once
    for r, m in enumerate(methods):
        g = rows[rows["method"] == m].sort_values(["t", "k"])
        n = int(g["k"].max()) + 1
        if n != 2:
            continue
        t = g["t"].to_numpy(dtype=float)[::2]
        est = g["eig_re"].to_numpy(dtype=float).reshape(-1, 2)
        tru = g["true_re"].to_numpy(dtype=float).reshape(-1, 2)
        slow = np.where(tru[:, 0] >= tru[:, 1], 0, 1)
        at = np.arange(t.size)
        tl = (float(t.min()), float(t.max())) if t.size > 1 else (0.0, 1.0)
        for j, (name, col) in enumerate((("mechanical", slow), ("electrical", 1 - slow))):
            e, tv = est[at, col], tru[at, col]
            lines = [
                Line(f"{label[m]} {name}", t, e, colour_for(m, r), width=1.4),
                Line(f"true {name}", t, tv, colour_for("true"), dash="5 3", width=1.2),
            ]
            panels.append(
                Panel(
                    62 + j * 492,
                    44 + r * (row_h + gap),
                    430,
                    row_h,
                    tl,
                    robust_limits([e], anchor=[tv]),
                    lines,
                    title=f"{label[m]}: {name} eigenvalue, Re(\u03bb)",
                    xlabel="t [s]" if r == len(methods) - 1 else "",
                    ylabel="Re(\u03bb) [-]",
                )
            )
    legend = [("true (plant, from R(t), b(t), J(t))", colour_for("true"), "5 3")] + [
        (label[m], colour_for(m, i), None) for i, m in enumerate(methods)
    ]
    return render_figure(panels, 1000, 40 + len(methods) * (row_h + gap), fid, title, legend)


def _why(row: pd.Series) -> str:
    """Why one CFF-SIR / C-SIR comparison does not support the claim, from its paired row."""
    v, ratio, lo, hi = row["verdict"], row["ratio"], row["ci_low"], row["ci_high"]
    means = f"CFF-SIR {fmt_value(row['mean_method'])}, C-SIR {fmt_value(row['mean_reference'])}"
    if v == NEITHER_SETTLES:
        return f"neither settles within 10 % of the step by the end of the run in any repeat ({means}, lower bounds)"
    if v == "worse":
        return f"CFF-SIR is worse: ratio {fmt_value(ratio)} {interval_text(lo, hi)} ({means})"
    if v == "not distinguishable":
        if "not settled" in str(row["note"]):  # censored delays (testbench.report.censored)
            return f"not distinguishable with censored delays: {row['note']} ({means})"
        return (
            f"the interval {interval_text(lo, hi)} of the ratio {fmt_value(ratio)} contains 1: the repeats "
            f"do not separate the two ({means})"
        )
    return f"no verdict: {row['note'] or 'no interval'} ({means})"


def _claim(stats: RunStatistics, mans: list[str], variant: str) -> str:
    """The verdict on the paper's claim, counted over the tracking cells and metrics, with
    every comparison that does not support it and why (all from paired.csv)."""
    p = stats.paired
    sel = p[
        (p["method"] == "cffsir")
        & (p["reference"] == "csir")
        & (p["wheel"] == "mean")
        & p["manoeuvre"].isin(mans)
        & (p["variant"] == variant)
        & p["metric"].isin([k for k, _ in TRACKING_METRICS])
    ]
    if sel.empty:
        return '<p class="note">No CFF-SIR / C-SIR comparison on the tracking runs.</p>'
    items = []
    for metric, _ in TRACKING_METRICS:
        s = sel[sel["metric"] == metric]
        if s.empty:
            continue
        counts = s["verdict"].value_counts()
        words = ", ".join(f"{esc(v)} in {int(c)}" for v, c in counts.items())
        items.append(f"<li><b>{esc(metric)}</b> (CFF-SIR against C-SIR, {len(s)} cells): {words}</li>")
    better = int((sel["verdict"] == "better").sum())
    worse = int((sel["verdict"] == "worse").sum())
    if better and not worse:
        text = "The claim holds on these runs: where the comparison has a verdict, CFF-SIR is better."
    elif worse and not better:
        text = "The claim does not hold on these runs: where the comparison has a verdict, CFF-SIR is worse than C-SIR."
    elif better and worse:
        text = "The claim holds in some cells and fails in others (listed above)."
    else:
        text = "The claim is not shown on these runs: no comparison distinguishes CFF-SIR from C-SIR at 95 %."
    fails = sel[sel["verdict"] != "better"]
    why = ""
    if not fails.empty:
        lis = "".join(
            f"<li>{esc(r['manoeuvre'])}, {esc(case_label(r['case']))}, <b>{esc(r['metric'])}</b>: {esc(_why(r))}</li>"
            for _, r in fails.iterrows()
        )
        head = f"Where the claim is not supported ({len(fails)} of {len(sel)} comparisons), and why:"
        why = f"<p>{head}</p><ul>{lis}</ul>"
    return (
        "<h3>The paper's claim: CFF-SIR tracks time-varying parameters better than C-SIR</h3>"
        f'<ul class="claim-counts">{"".join(items)}</ul><p>{esc(text)}</p>{why}'
    )


def _sweep_frame(cells: list) -> pd.DataFrame:
    """The memory-sweep records of the done tracking cells (status.json ``memory_sweep``)."""
    rows = []
    for c in cells:
        for rec in c.extra.get("memory_sweep") or []:
            if isinstance(rec, dict):
                rows.append({**rec, "manoeuvre": c.manoeuvre, "case": c.case, "repeat": c.repeat})
    if not rows:
        return pd.DataFrame()
    df = pd.DataFrame(rows)
    for k in ("track_delay", "track_spread", "eig_err", "value"):
        df[k] = pd.to_numeric(df[k], errors="coerce")
    # censored: a delay recorded as its lower bound; runs from before the flag recorded None
    flag = df["track_delay_censored"] if "track_delay_censored" in df else pd.Series(None, index=df.index)
    df["censored"] = [
        bool(f) if f is not None and f == f else not math.isfinite(d) for f, d in zip(flag, df["track_delay"])
    ]
    return df


def _interval(values: np.ndarray) -> tuple[float, float, float, int]:
    """Mean and 95 % interval of the finite values (NaN ends for fewer than two), their count."""
    v = values[np.isfinite(values)]
    if v.size == 0:
        return math.nan, math.nan, math.nan, 0
    mi = mean_interval(v, lower_bound=0.0)
    return float(mi.mean), float(mi.low), float(mi.high), int(v.size)


def _bound_mean(values: np.ndarray) -> float:
    """The mean of the finite values (censored delays: a mean of lower bounds), NaN without any."""
    v = values[np.isfinite(values)]
    return float(v.mean()) if v.size else math.nan


def _sweep_block(df: pd.DataFrame, man: str) -> str:
    """Trade-off table and figure (track_delay against track_spread per knob value)."""
    out = []
    for case in order_cases(sorted(set(df["case"]))):
        d = df[(df["manoeuvre"] == man) & (df["case"] == case)]
        if d.empty:
            continue
        rows, panels_lines = [], []
        all_x, all_y = [], []
        for r, m in enumerate(order_methods(sorted(set(d["method"])))):
            dm = d[d["method"] == m]
            xs, ys = [], []
            points = list(dict.fromkeys(zip(dm["knob"], dm["value"].fillna(-1.0))))
            for knob, v in points:
                dv = dm[(dm["knob"] == knob) & (dm["value"].fillna(-1.0) == v)]
                n = len(dv)
                cens = dv["censored"].to_numpy(dtype=bool)
                delays = dv["track_delay"].to_numpy(dtype=float)
                # censored repeats: the mean of lower bounds, no interval, not on the frontier
                dl = _interval(delays) if not cens.any() else (_bound_mean(delays), math.nan, math.nan, 0)
                sp = _interval(dv["track_spread"].to_numpy(dtype=float))
                ee = _interval(dv["eig_err"].to_numpy(dtype=float))
                cells = "".join(
                    f'<td class="num">{"at least " if x is dl and cens.any() else ""}{fmt_value(x[0])} '
                    f'<span class="ci">{interval_text(x[1], x[2])}</span></td>'
                    for x in (dl, sp, ee)
                )
                shown = "none" if v < 0 else str(int(v)) if float(v).is_integer() else f"{v:g}"
                rows.append(
                    f"<tr><td>{esc(method_label(m))}</td><td>{esc(dv['knob'].iloc[0])} = "
                    f'{esc(shown)}</td><td class="num">{int((~cens).sum())} of {n}</td>{cells}</tr>'
                )
                if knob != "prefilter" and dl[3] and sp[3] and sp[0] > 0:  # the memory points
                    x, y = math.log10(sp[0]), dl[0]
                    xs.append(x)
                    ys.append(y)
                    col = colour_for(m, r)
                    if math.isfinite(dl[1]):  # an error bar with caps (never of zero width)
                        c = 0.01
                        panels_lines.append(
                            Line(
                                f"{m} {v} delay interval",
                                np.array([x - c, x + c, x, x, x - c, x + c]),
                                np.array([dl[1], dl[1], dl[1], dl[2], dl[2], dl[2]]),
                                col,
                                width=1.0,
                            )
                        )
                    if math.isfinite(sp[1]) and sp[1] > 0:
                        panels_lines.append(
                            Line(f"{m} {v} spread interval", np.log10([sp[1], sp[2]]), np.array([y, y]), col, width=1.0)
                        )
                        all_x += [math.log10(sp[1]), math.log10(sp[2])]
                    if math.isfinite(dl[1]):
                        all_y += [dl[1], dl[2]]
            if xs:
                panels_lines.append(Line(method_label(m), np.array(xs), np.array(ys), colour_for(m, r), width=1.8))
                all_x += xs
                all_y += ys
        head = (
            "<tr><th>method</th><th>knob (others as chosen)</th><th>settled</th><th>track_delay [s]</th>"
            "<th>track_spread [-]</th><th>eig_err [-]</th></tr>"
        )
        out.append(
            f"<h4>Memory-knob sweep and the prefilter lever, {esc(case_label(case))}</h4>"
            f'<table class="tracking-sweep"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'
        )
        if all_x and all_y:
            xl = (min(all_x) - 0.1, max(all_x) + 0.1)
            yl = robust_limits([], anchor=[np.array(all_y)])
            panel = Panel(
                70,
                44,
                860,
                300,
                xl,
                yl,
                panels_lines,
                title="track_delay against track_spread, one point per knob value "
                "(mean over the repeats, 95 % interval whiskers)",
                xlabel="log10 track_spread [-]",
                ylabel="track_delay [s]",
            )
            legend = [
                (method_label(m), colour_for(m, i), None) for i, m in enumerate(order_methods(sorted(set(d["method"]))))
            ]
            fid = f"sweep-{man}-{case}".replace("_", "-")
            out.append(
                f'<figure class="wfig single" id="{esc(fid)}">'
                + render_figure([panel], 1000, 390, fid, f"trade-off {man} {case}", legend)
                + "<figcaption>Lower left dominates: faster and steadier. A knob value that "
                "does not settle in every repeat has a censored delay (at least the value in "
                "the table) and is left out of the figure.</figcaption></figure>"
            )
    return "".join(out)


def tracking_section(run: RunData, stats: RunStatistics) -> str:
    """The tracking block (``<section id="tracking">``), empty when the run has no tracking cells."""
    cells = [c for c in run.cells if c.kind == "tracking"]
    if not cells:
        return ""
    variant = cells[0].variant
    mans = list(dict.fromkeys(c.manoeuvre for c in cells))
    out = [
        '<section id="tracking"><h2>Tracking</h2>',
        '<p class="note">Dynamometer runs on which the plant\'s parameters change in a known '
        "way (winding heating, a step or a periodic variation of the wheel's drag and "
        "inertia), with the identification runs' excitation and the measured force. Every "
        "identifier runs over each run from scratch with the hyperparameters its "
        "identification cell chose; the model-based methods keep their fixed (datasheet) "
        "model. eig_err: mean distance of the identified discrete eigenvalues to the true "
        "ones; track_delay: after the step, the time until the tracked eigenvalue stays "
        "within 10 % of the step of its true value (a method still outside the band at the end "
        "of the run has a censored delay: the post-step stretch is shown as a lower bound, "
        "and the paired verdicts treat it as one); track_spread: the "
        "standard deviation of its error over a stationary stretch. Means over the repeats "
        "with 95 % intervals; ratios paired by repeat (lower is better).</p>",
    ]
    ident = run.identification
    for man in mans:
        out.append(f"<h3>{esc(man)}</h3>" + _table(stats, man, variant))
        sweep = _sweep_frame([c for c in cells if c.state == "done"])
        if not sweep.empty and man in set(sweep["manoeuvre"]):
            out.append(_sweep_block(sweep, man))
        done = [c for c in cells if c.manoeuvre == man and c.state == "done"]
        if not done or ident is None:
            continue
        first = order_cases(sorted({c.case for c in done}))[0]  # clean when there is one
        cell = min((c for c in done if c.case == first), key=lambda c: c.repeat)
        rows = ident[(ident["cell_id"] == cell.cell_id) & (ident["wheel"] == "FL")]
        if rows.empty:
            continue
        fid = f"track-{cell.cell_id}".replace("_", "-")
        out.append(
            f'<figure class="wfig single" id="{esc(fid)}">'
            f"{_figure(rows, fid, f'eigenvalue trajectories {cell.cell_id}')}"
            f"<figcaption>{esc(cell.cell_id)}: true (dashed) against identified eigenvalues."
            "</figcaption></figure>"
        )
    out.append(_claim(stats, mans, variant))
    out.append("</section>")
    return "".join(out)
