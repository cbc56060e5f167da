"""The page every report view is built on: one self-contained HTML file with the report's style
sheet (inline CSS) and a Content-Security-Policy that forbids every network fetch, so a page can
never load anything from outside, even if a string slipped through escaping; the run report,
its per-cell pages and the baseline comparison alike.
"""

from __future__ import annotations

import hashlib
import re

from .. import __version__
from .svg import esc

__all__ = ["SEP", "CSP", "CSS", "slug", "page"]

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
