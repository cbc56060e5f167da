"""Inline SVG line plots generated in Python: no JavaScript library, no network.

Every string placed in the SVG (titles, labels, legend entries: possibly user data such as
model or variable names) goes through :func:`html.escape`, attributes included.  Long traces
are decimated before plotting with :func:`decimate_minmax` (minimum and maximum per pixel
column), which keeps every peak visible at a fraction of the size.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: colour per method id (true Fx is black); other names get colours from _CYCLE
METHOD_COLOURS: dict[str, str] = {
    "true": "#111111",
    "cffsir": "#c62828",
    "csir": "#1565c0",
    "aff": "#2e7d32",
    "pio_model": "#6a1b9a",
    "pi_classic": "#8d6e63",
    "kalman": "#ef6c00",
}
_CYCLE = ("#00838f", "#ad1457", "#558b2f", "#4527a0", "#f9a825", "#37474f")


def colour_for(name: str, index: int = 0) -> str:
    """Stable colour of a method id (or a cycled colour for unknown ids)."""
    return METHOD_COLOURS.get(name, _CYCLE[index % len(_CYCLE)])


def esc(text: object) -> str:
    """Escape text for HTML/SVG content and attribute values."""
    return html.escape(str(text), quote=True)


def nice_ticks(lo: float, hi: float, target: int = 5) -> list[float]:
    """Round tick positions (1, 2, 5 x 10^k steps) covering [lo, hi].

    Parameters
    ----------
    lo, hi : float
        Axis range (lo < hi).
    target : int
        Approximate number of ticks.

    Returns
    -------
    list of float
        Tick values within [lo, hi].
    """
    span = hi - lo
    if not (math.isfinite(span) and span > 0):
        return [lo]
    for attempt in range(4):
        ticks = _ticks(lo, hi, target * 2**attempt)
        if len(ticks) >= 3:
            break
    return ticks


def _ticks(lo: float, hi: float, target: int) -> list[float]:
    span = hi - lo
    raw = span / max(target, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    v = first
    while v <= hi + 1e-9 * step:
        ticks.append(0.0 if abs(v) < 1e-12 * step else v)
        v += step
    return ticks


def fmt_tick(v: float, step: float | None = None) -> str:
    """Short tick label."""
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e5 or a < 1e-3:
        return f"{v:.2g}"
    if step is not None and step > 0:
        decimals = max(0, -int(math.floor(math.log10(step) + 1e-9)))
        decimals += 1 if step / 10 ** math.floor(math.log10(step) + 1e-9) == 2.5 else 0
        return f"{v:.{min(decimals, 6)}f}"
    return f"{v:.4g}"


def decimate_minmax(
    t: np.ndarray, y: np.ndarray, buckets: int, t_range: tuple[float, float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Reduce a trace to its minimum and maximum per pixel column.

    The range is cut into ``buckets`` equal intervals of t; from each interval the samples with
    the smallest and the largest y are kept, in time order.  Every local extreme that would be
    visible on screen stays exact; non-finite samples are dropped.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s], non-decreasing.
    y : ndarray, shape (n,)
        Values.
    buckets : int
        Number of intervals (typically the plot width in pixels).
    t_range : (float, float), optional
        Range to cut (default: first to last sample); samples outside are dropped.

    Returns
    -------
    (ndarray, ndarray)
        Decimated t and y, at most ``2 * buckets`` samples.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError(f"decimate_minmax: t and y must be 1-D of equal length; got shapes {t.shape} and {y.shape}")
    if buckets < 1:
        raise ValueError(f"decimate_minmax: buckets must be >= 1; got {buckets}")
    keep = np.isfinite(t) & np.isfinite(y)
    if t_range is not None:
        keep &= (t >= t_range[0]) & (t <= t_range[1])
    t, y = t[keep], y[keep]
    if t.size <= 2 * buckets:
        return t, y
    t0, t1 = (t[0], t[-1]) if t_range is None else t_range
    width = (t1 - t0) or 1.0
    b = np.clip(((t - t0) / width * buckets).astype(np.int64), 0, buckets - 1)
    if b.size and np.all(b[1:] >= b[:-1]):
        idx = _extremes_sorted(b, y)
    else:  # t out of order: group the buckets first
        order = np.lexsort((y, b))  # grouped by bucket, ascending y within a bucket
        bs = b[order]
        starts = np.flatnonzero(np.r_[True, bs[1:] != bs[:-1]])
        ends = np.r_[starts[1:], bs.size] - 1
        idx = np.unique(np.concatenate([order[starts], order[ends]]))
    return t[idx], y[idx]


def _extremes_sorted(b: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Sorted indices of each bucket's first smallest and last largest ``y``, for buckets ``b``
    that do not decrease (each bucket one contiguous stretch): the samples a sort by bucket and
    ``y`` (ties in time order) would put at each bucket's ends, in linear time."""
    starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    lengths = np.diff(np.r_[starts, b.size])
    pos = np.arange(b.size)
    lo = np.repeat(np.minimum.reduceat(y, starts), lengths)
    hi = np.repeat(np.maximum.reduceat(y, starts), lengths)
    first_min = np.minimum.reduceat(np.where(y == lo, pos, b.size), starts)
    last_max = np.maximum.reduceat(np.where(y == hi, pos, -1), starts)
    return np.unique(np.concatenate([first_min, last_max]))


@dataclass
class Line:
    """One series of a panel."""

    label: str
    x: np.ndarray
    y: np.ndarray
    colour: str
    dash: str | None = None
    width: float = 1.3


@dataclass
class Panel:
    """One axes box of a figure, placed at (left, top) with size (width, height) [px]."""

    left: float
    top: float
    width: float
    height: float
    xlim: tuple[float, float]
    ylim: tuple[float, float]
    lines: list[Line] = field(default_factory=list)
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    shade: tuple[float, float] | None = None  # highlighted x interval (e.g. the zoom window)
    zero_line: bool = False


def robust_limits(
    arrays: Sequence[np.ndarray], anchor: Sequence[np.ndarray] = (), pad: float = 0.06
) -> tuple[float, float]:
    """y-limits covering the anchor arrays fully and the others between their 1/99 % points.

    A diverging estimate thus cannot flatten the true trace; its excursions are clipped.
    """
    lo, hi = math.inf, -math.inf
    for a in anchor:
        a = np.asarray(a, dtype=float)
        a = a[np.isfinite(a)]
        if a.size:
            lo, hi = min(lo, float(a.min())), max(hi, float(a.max()))
    for a in arrays:
        a = np.asarray(a, dtype=float)
        a = a[np.isfinite(a)]
        if a.size:
            p_lo, p_hi = np.percentile(a, [1.0, 99.0])
            lo, hi = min(lo, float(p_lo)), max(hi, float(p_hi))
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return -1.0, 1.0
    if hi - lo < 1e-12 * max(1.0, abs(hi)):
        return lo - 1.0, hi + 1.0
    margin = pad * (hi - lo)
    return lo - margin, hi + margin


def _num(v: float) -> str:
    s = f"{v:.1f}"
    return s[:-2] if s.endswith(".0") else s


#: path coordinates are written as integers in units of 1/_SUB px (then scaled back)
_SUB = 2


def _path(line: Line, panel: Panel, buckets: int) -> str:
    """One decimated series as a compact path: integer sub-pixel coordinates, relative steps.

    Relative steps are differences of the rounded absolute positions, so no rounding error
    accumulates along the path.
    """
    x, y = decimate_minmax(line.x, line.y, buckets, t_range=panel.xlim)
    if x.size == 0:
        return ""
    (x0, x1), (y0, y1) = panel.xlim, panel.ylim
    sx = panel.width / ((x1 - x0) or 1.0)
    sy = panel.height / ((y1 - y0) or 1.0)
    px = panel.left + (x - x0) * sx
    # clamp far outliers so the path stays short and finite; the clip path hides them
    py = np.clip(panel.top + (y1 - y) * sy, panel.top - panel.height, panel.top + 2 * panel.height)
    ix = np.rint(px * _SUB).astype(np.int64)
    iy = np.rint(py * _SUB).astype(np.int64)
    keep = np.r_[True, (np.diff(ix) != 0) | (np.diff(iy) != 0)]  # drop repeated points
    ix, iy = ix[keep], iy[keep]
    dx, dy = np.diff(ix).tolist(), np.diff(iy).tolist()
    d = f"M{ix[0]},{iy[0]}"
    if dx:
        d += "l" + " ".join(map("%d,%d".__mod__, zip(dx, dy)))
    else:
        d += "h0.01"  # a single point still shows as a dot with round caps
    dash = f' stroke-dasharray="{esc(line.dash)}"' if line.dash else ""
    return (
        f'<path transform="scale({1 / _SUB:g})" vector-effect="non-scaling-stroke" '
        f'd="{d}" fill="none" stroke="{esc(line.colour)}" stroke-width="{line.width:g}"'
        f'{dash} stroke-linejoin="round" stroke-linecap="round">'
        f"<title>{esc(line.label)}</title></path>"
    )


def _grid_line(xa: float, ya: float, xb: float, yb: float) -> str:
    """A light grid line from (xa, ya) to (xb, yb) [px]."""
    return (
        f'<line x1="{_num(xa)}" y1="{_num(ya)}" x2="{_num(xb)}" y2="{_num(yb)}" stroke="#e6e6e6" stroke-width="0.7"/>'
    )


def _panel(panel: Panel, clip_id: str, per_px: float = 1.0) -> str:
    (x0, x1), (y0, y1) = panel.xlim, panel.ylim
    L, T, W, H = panel.left, panel.top, panel.width, panel.height
    out = [
        '<g class="panel">',
        f'<clipPath id="{esc(clip_id)}"><rect x="{_num(L)}" y="{_num(T)}" '
        f'width="{_num(W)}" height="{_num(H)}"/></clipPath>',
        f'<rect x="{_num(L)}" y="{_num(T)}" width="{_num(W)}" height="{_num(H)}" '
        f'fill="#fff" stroke="#9e9e9e" stroke-width="0.8"/>',
    ]
    if panel.shade is not None:
        a, b = max(panel.shade[0], x0), min(panel.shade[1], x1)
        if b > a:
            xa = L + (a - x0) / (x1 - x0) * W
            xb = L + (b - x0) / (x1 - x0) * W
            out.append(
                f'<rect class="zoom-window" x="{_num(xa)}" y="{_num(T)}" '
                f'width="{_num(xb - xa)}" height="{_num(H)}" fill="#fff3c4"/>'
            )
    xt = nice_ticks(x0, x1, max(3, int(W // 90)))
    yt = nice_ticks(y0, y1, max(3, int(H // 45)))
    xs = xt[1] - xt[0] if len(xt) > 1 else None
    ys = yt[1] - yt[0] if len(yt) > 1 else None
    for v in xt:
        px = L + (v - x0) / (x1 - x0) * W
        out.append(_grid_line(px, T, px, T + H))
        out.append(
            f'<text x="{_num(px)}" y="{_num(T + H + 13)}" text-anchor="middle" '
            f'class="tick">{esc(fmt_tick(v, xs))}</text>'
        )
    for v in yt:
        py = T + (y1 - v) / (y1 - y0) * H
        out.append(_grid_line(L, py, L + W, py))
        out.append(
            f'<text x="{_num(L - 5)}" y="{_num(py + 3.5)}" text-anchor="end" class="tick">{esc(fmt_tick(v, ys))}</text>'
        )
    if panel.zero_line and y0 < 0 < y1:
        py = T + y1 / (y1 - y0) * H
        out.append(
            f'<line x1="{_num(L)}" y1="{_num(py)}" x2="{_num(L + W)}" y2="{_num(py)}" '
            f'stroke="#757575" stroke-width="0.8"/>'
        )
    out.append(f'<g clip-path="url(#{esc(clip_id)})">')
    buckets = max(1, int(W * per_px))
    for line in panel.lines:
        out.append(_path(line, panel, buckets))
    out.append("</g>")
    if panel.title:
        out.append(f'<text x="{_num(L)}" y="{_num(T - 6)}" class="ptitle">{esc(panel.title)}</text>')
    if panel.xlabel:
        out.append(
            f'<text x="{_num(L + W / 2)}" y="{_num(T + H + 27)}" text-anchor="middle" '
            f'class="alabel">{esc(panel.xlabel)}</text>'
        )
    if panel.ylabel:
        cy = T + H / 2
        out.append(
            f'<text x="{_num(L - 44)}" y="{_num(cy)}" text-anchor="middle" '
            f'transform="rotate(-90 {_num(L - 44)} {_num(cy)})" class="alabel">'
            f"{esc(panel.ylabel)}</text>"
        )
    out.append("</g>")
    return "".join(out)


def render_figure(
    panels: Sequence[Panel],
    width: int,
    height: int,
    ident: str,
    label: str,
    legend: Sequence[tuple[str, str, str | None]] = (),
    per_px: float = 1.0,
) -> str:
    """Render panels as one inline ``<svg>`` element.

    Parameters
    ----------
    panels : sequence of Panel
    width, height : int
        Figure size [px] (the SVG scales to its container through its viewBox).
    ident : str
        Unique prefix for element ids (clip paths) within the HTML document.
    label : str
        Accessible name of the figure (``aria-label`` and ``<title>``).
    legend : sequence of (label, colour, dash)
        Legend entries, drawn in rows at the top (as many as they need: every entry whole).
    per_px : float
        Decimation intervals per pixel of a panel's width (1: the minimum and maximum of every
        pixel column; 0.5: of every two, half the size).

    Returns
    -------
    str
        SVG markup.
    """
    items, x, row = [], 60.0, 0
    for text, colour, dash in legend:  # wrapped into rows: every entry complete
        step = 38 + LEGEND_CHAR_PX * len(text)
        if x > 60.0 and x + step - 10 > width:
            x, row = 60.0, row + 1
        d = f' stroke-dasharray="{esc(dash)}"' if dash else ""
        y = 12 + LEGEND_ROW_PX * row
        items.append(
            f'<line x1="{_num(x)}" y1="{y}" x2="{_num(x + 22)}" y2="{y}" '
            f'stroke="{esc(colour)}" stroke-width="2.2"{d}/>'
            f'<text x="{_num(x + 27)}" y="{y + 4}" class="legend">{esc(text)}</text>'
        )
        x += step
    extra = LEGEND_ROW_PX * row  # the panels move down by the legend's further rows
    height += extra
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="plot" viewBox="0 0 {width} {height}" '
        f'width="{width}" height="{height}" role="img" aria-label="{esc(label)}" '
        f'preserveAspectRatio="xMinYMin meet">',
        f"<title>{esc(label)}</title>",
        *items,
    ]
    if extra:
        out.append(f'<g transform="translate(0 {extra})">')
    for i, panel in enumerate(panels):
        out.append(_panel(panel, f"{ident}-c{i}", per_px))
    if extra:
        out.append("</g>")
    out.append("</svg>")
    return "".join(out)


#: the legend's layout: width of a character of its 11.5 px font [px] (a generous mean, so an
#: entry never runs into the next) and the height of a legend row [px]
LEGEND_CHAR_PX = 7.0
LEGEND_ROW_PX = 17
