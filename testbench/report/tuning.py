"""The tuning as the report shows it: the ranges searched, the edge hits, the testbench's pick.

Everything is read from ``metadata.json`` (``tuning``: the spaces, and per identification case
and method the record of the search, as the campaign writes it) and from the run's statistics:

* :func:`tuning_records`: one row per identification case (case, variant, repeat) and method:
  its held-out score, chosen knob values, edge hits and evaluations.
* :func:`picks`: per case and variant, **the pick**: the identified method with the lowest mean
  held-out tuning score over the repeats, the estimator the testbench recommends without looking
  at validation data (only methods tuned in every repeat compete).
* :func:`edge_hits`: every chosen knob at an end of its range, with why the range ends there.
* :func:`pick_lines`: the picks as ``fxbench run`` prints them.
* :func:`tuning_section`: the report's section: the spaces, the picks beside every method's
  validation error and its ratio to the cell's best (the reference of the cell, an oracle:
  labelled as such), and the edge hits.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .figures import fmt_value, method_label, order_methods
from .svg import esc

__all__ = [
    "parse_case_key",
    "tuning_records",
    "identified_methods",
    "picks",
    "edge_hits",
    "tuning_section",
    "pick_lines",
]

_REPEAT = re.compile(r"^r(\d+)$")


def parse_case_key(key: str) -> tuple[str, str, int]:
    """``(case, variant, repeat)`` of a key of ``tuning.chosen`` (an identification cell's id
    without its manoeuvre: ``clean``, ``noise__deviated``, ``clean__r3``, ``noise__deviated__r3``)."""
    parts = str(key).split("__")
    case, variant, repeat = parts[0], "nominal", 0
    for p in parts[1:]:
        m = _REPEAT.match(p)
        if m:
            repeat = int(m.group(1))
        else:
            variant = p
    return case, variant, repeat


def tuning_records(metadata: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row per identification case and method (module docstring); [] without a record."""
    tuning = metadata.get("tuning") if isinstance(metadata, Mapping) else None
    chosen = tuning.get("chosen") if isinstance(tuning, Mapping) else None
    if not isinstance(chosen, Mapping):
        return []
    rows = []
    for key, per_method in chosen.items():
        if not isinstance(per_method, Mapping):
            continue
        case, variant, repeat = parse_case_key(key)
        for method, rec in per_method.items():
            if not isinstance(rec, Mapping):
                continue
            score = rec.get("score")
            rows.append(
                {
                    "key": key,
                    "case": case,
                    "variant": variant,
                    "repeat": repeat,
                    "method": method,
                    "score": float(score) if isinstance(score, (int, float)) else None,
                    "knobs": rec.get("chosen_knobs") or {},
                    "at_edge": rec.get("at_edge") or {},
                    "evaluations": rec.get("evaluations"),
                    "space": rec.get("space") or {},
                    "meas_std": rec.get("meas_std"),
                }
            )
    return rows


def identified_methods(metadata: Mapping[str, Any]) -> list[str]:
    """The run's methods identified from the dynamometer data (``metadata.json``
    ``identified_methods``, written by the campaign); a run from before that record: the
    methods whose tuning record holds the quality of an identified model."""
    recorded = metadata.get("identified_methods") if isinstance(metadata, Mapping) else None
    if isinstance(recorded, list):
        return [str(m) for m in recorded]
    chosen = (metadata.get("tuning") or {}).get("chosen") if isinstance(metadata, Mapping) else None
    found = {
        m
        for per_method in (chosen.values() if isinstance(chosen, Mapping) else ())
        if isinstance(per_method, Mapping)
        for m, rec in per_method.items()
        if isinstance(rec, Mapping) and rec.get("quality") is not None
    }
    return sorted(found)


def picks(
    metadata: Mapping[str, Any], candidates: Sequence[str] | None = None
) -> dict[tuple[str, str], dict[str, Any]]:
    """Per (case, variant): ``{"method": the pick or None, "scores": {method: mean held-out
    score}, "repeats": n}`` over the identified ``candidates`` (default: the run's,
    :func:`identified_methods`) tuned in every repeat (module docstring)."""
    if candidates is None:
        candidates = identified_methods(metadata)
    rows = [r for r in tuning_records(metadata) if r["method"] in candidates]
    out: dict[tuple[str, str], dict[str, Any]] = {}
    groups: dict[tuple[str, str], dict[str, dict[int, float | None]]] = {}
    for r in rows:
        groups.setdefault((r["case"], r["variant"]), {}).setdefault(r["method"], {})[r["repeat"]] = r["score"]
    for key, per_method in groups.items():
        repeats = sorted({rep for scores in per_method.values() for rep in scores})
        scores: dict[str, float] = {}
        for m, s in per_method.items():
            given = [v for rep in repeats if (v := s.get(rep)) is not None]
            if len(given) == len(repeats):  # a score in every repeat
                scores[m] = float(np.mean(given))
        ordered = [m for m in candidates if m in scores]
        best = min(ordered, key=lambda m: scores[m]) if ordered else None
        out[key] = {"method": best, "scores": scores, "repeats": len(repeats)}
    return out


def case_picks(metadata: Mapping[str, Any]) -> dict[str, dict[str, str]]:
    """The pick as the leaderboard and the ratio table mark it: case -> {variant: method}
    (cases and variants without a pick left out)."""
    out: dict[str, dict[str, str]] = {}
    for (case, variant), c in picks(metadata).items():
        if c["method"] is not None:
            out.setdefault(case, {})[variant] = c["method"]
    return out


def edge_hits(metadata: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Every chosen knob at an end of its range: key, case, variant, repeat, method, knob,
    ``edge`` (``"low"``/``"high"``), the value, and ``why`` the range ends there."""
    out = []
    for r in tuning_records(metadata):
        for knob, edge in r["at_edge"].items():
            if edge:
                spec = r["space"].get(knob, {})
                out.append(
                    {
                        "key": r["key"],
                        "case": r["case"],
                        "variant": r["variant"],
                        "repeat": r["repeat"],
                        "method": r["method"],
                        "knob": knob,
                        "edge": edge,
                        "value": r["knobs"].get(knob),
                        "why": spec.get("why", ""),
                    }
                )
    return out


def _space_table(metadata: Mapping[str, Any]) -> str:
    spaces: dict[str, Any] = {}
    for r in tuning_records(metadata):
        spaces.setdefault(r["method"], r["space"])
    if not spaces:
        return ""
    rows = []
    for method in order_methods(list(spaces)):
        for knob, spec in spaces[method].items():
            rows.append(
                f"<tr><td>{esc(method_label(method))}</td><td>{esc(knob)}</td>"
                f'<td class="num">{esc(fmt_value(spec.get("low")))}</td>'
                f'<td class="num">{esc(fmt_value(spec.get("high")))}'
                f"{' = off' if spec.get('off_high') else ''}</td>"
                f"<td>{esc(spec.get('scale', ''))}{' (integer)' if spec.get('integer') else ''}</td>"
                f"<td>{esc(spec.get('why', ''))}</td></tr>"
            )
        if not spaces[method]:
            rows.append(
                f'<tr><td>{esc(method_label(method))}</td><td colspan="5">nothing '
                "searched (fixed hyperparameters only)</td></tr>"
            )
    return (
        '<table class="detail" id="tuning-spaces"><thead><tr><th>method</th><th>knob</th>'
        "<th>low</th><th>high</th><th>scale</th><th>why the range ends there</th></tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def _pick_table(metadata: Mapping[str, Any], stats: Any, metric: str = "mae") -> str:
    """Per validation cell: every method's mean error, its ratio to the cell's best, the pick."""
    chosen = picks(metadata)
    summary = getattr(stats, "summary", None)
    if summary is None or summary.empty or not chosen:
        return ""
    s = summary[(summary["wheel"] == "mean") & (summary["metric"] == metric)]
    methods = order_methods(list(dict.fromkeys(s["method"])))
    head = "".join(f"<th>{esc(method_label(m))}</th>" for m in methods)
    rows = []
    for (man, case, variant), cell in s.groupby(["manoeuvre", "case", "variant"], sort=False):
        pick = chosen.get((case, variant), {}).get("method")
        if pick is None and (case, variant) not in chosen:
            continue  # not a validation cell of a tuned case
        by = {r["method"]: r for r in cell.to_dict("records")}
        best = next(iter(by.values()))["best_method"] if by else ""
        tds = []
        for m in methods:
            r = by.get(m)
            if r is None or not np.isfinite(r["mean"]):
                tds.append('<td class="num">&ndash;</td>')
                continue
            cls = " pick" if m == pick else ""
            tds.append(
                f'<td class="num{cls}">{esc(fmt_value(r["mean"]))} <small>({r["ratio_to_best"]:.2f}x)</small></td>'
            )
        rows.append(
            f"<tr><td>{esc(man)}</td><td>{esc(case)}</td><td>{esc(variant)}</td>"
            f"<td>{esc(method_label(pick) if pick else 'none')}</td>"
            f"<td>{esc(method_label(best) if best else '')}</td>{''.join(tds)}</tr>"
        )
    if not rows:
        return ""
    unit = next((u for u in s["unit"] if isinstance(u, str) and u), "")
    return (
        '<table class="detail" id="tuning-picks"><thead><tr><th>manoeuvre</th><th>case</th>'
        "<th>variant</th><th>the pick</th><th>best in the cell (oracle)</th>"
        f"{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
        f'<p class="note">Mean {esc(metric)} [{esc(unit)}] of the wheel mean over the repeats; '
        "in brackets the ratio to the cell's best method. The pick is chosen by the held-out "
        "tuning score on the identification data only; the best in the cell is chosen on the "
        "validation values themselves (an oracle no user has): a reference, not a "
        "recommendation.</p>"
    )


def _score_table(metadata: Mapping[str, Any]) -> str:
    chosen = picks(metadata)
    if not chosen:
        return ""
    methods = order_methods(sorted({m for c in chosen.values() for m in c["scores"]}))
    head = "".join(f"<th>{esc(method_label(m))}</th>" for m in methods)
    rows = []
    for (case, variant), c in chosen.items():
        tds = "".join(
            f'<td class="num{" pick" if m == c["method"] else ""}">'
            f"{esc(fmt_value(c['scores'][m])) if m in c['scores'] else '&ndash;'}</td>"
            for m in methods
        )
        rows.append(
            f"<tr><td>{esc(case)}</td><td>{esc(variant)}</td>"
            f"<td>{esc(method_label(c['method']) if c['method'] else 'none')}</td>{tds}</tr>"
        )
    return (
        '<table class="detail" id="tuning-scores"><thead><tr><th>case</th><th>variant</th>'
        f"<th>the pick</th>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
    )


def _edge_table(metadata: Mapping[str, Any]) -> str:
    hits = edge_hits(metadata)
    total = sum(len(r["at_edge"]) for r in tuning_records(metadata))
    if not total:
        return ""
    counts: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for h in hits:
        counts.setdefault((h["method"], h["knob"], h["edge"]), []).append(h)
    text = (
        f'<p id="tuning-edges">{len(hits)} of {total} chosen knob values (every method, case '
        "and repeat) sit at an end of their range.</p>"
    )
    if not hits:
        return text
    rows = []
    for (method, knob, edge), hs in sorted(counts.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        cases = ", ".join(sorted({h["key"] for h in hs}))
        rows.append(
            f"<tr><td>{esc(method_label(method))}</td><td>{esc(knob)}</td><td>{esc(edge)}</td>"
            f'<td class="num">{len(hs)}</td><td>{esc(hs[0]["why"])}</td>'
            f"<td><small>{esc(cases)}</small></td></tr>"
        )
    return (
        text + '<table class="detail" id="tuning-edge-table"><thead><tr><th>method</th>'
        "<th>knob</th><th>end</th><th>hits</th><th>why the range ends there</th>"
        f"<th>cases</th></tr></thead><tbody>{''.join(rows)}</tbody></table>"
    )


def tuning_section(metadata: Mapping[str, Any], stats: Any) -> str:
    """The report's tuning section (empty without a tuning record of the search)."""
    if not any(r["space"] or r["evaluations"] for r in tuning_records(metadata)):
        return ""
    tuning = metadata.get("tuning", {})
    budget = tuning.get("budget")
    out = [
        '<section id="tuning"><h2>Tuning and the pick</h2>',
        f'<p class="note">Every method was searched over the ranges below by the same tuner '
        f"with at most {esc(budget)} evaluations each, scored on the held-out identification "
        "run only (metadata.json, tuning).</p>",
        "<h3>The pick per case</h3>",
        _pick_table(metadata, stats),
        "<h3>Held-out tuning scores</h3>",
        _score_table(metadata),
        "<h3>Search spaces</h3>",
        _space_table(metadata),
        "<h3>Edge hits</h3>",
        _edge_table(metadata),
        "</section>",
    ]
    return "".join(out)


def pick_lines(metadata: Mapping[str, Any]) -> list[str]:
    """The console's lines of the pick: per case and variant the pick and every identified
    method's mean held-out tuning score (no line without a tuning record)."""
    chosen = picks(metadata)
    if not chosen:
        return []
    out = ["the pick (best mean held-out tuning score of the identified methods; validation data unseen):"]
    for (case, variant), c in chosen.items():
        scores = ", ".join(f"{m} {s:.4g}" for m, s in sorted(c["scores"].items(), key=lambda kv: kv[1]))
        out.append(f"  {case:<13}{variant:<10}{c['method'] or 'none':<8}({scores})")
    return out
