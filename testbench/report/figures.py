"""The report's figures: Fx traces with zoom and error, eigenvalue trajectories.

Builds :class:`~testbench.report.svg.Panel` layouts from run data and renders them with
:mod:`testbench.report.svg`.  Numerics here are limited to choosing what to show (method and
wheel discovery, the zoom window); metrics are never recomputed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from estimators.pipeline import METHODS

from ..signals import WHEELS
from .svg import Line, Panel, colour_for, render_figure, robust_limits

#: preferred display order of method ids (others follow alphabetically)
METHOD_ORDER = METHODS
#: display names of method ids
METHOD_LABELS = {
    "cffsir": "CFF-SIR",
    "csir": "C-SIR",
    "aff": "adaptive forgetting",
    "rls": "recursive least squares",
    "riv": "recursive instrumental variables",
    "pio_model": "model-based PIO",
    "pi_classic": "classic PI observer",
    "kalman": "Kalman",
    "pio_adapt": "PIO, adapted R",
}
_FX = re.compile(r"^fx_(?P<m>.+)_(?P<w>FL|FR|RL|RR)$")


def method_label(method: str) -> str:
    """Display name of a method id (the id itself when unknown)."""
    return METHOD_LABELS.get(method, method)


def order_methods(methods: Sequence[str]) -> list[str]:
    """Methods in display order: the known ids first, then the rest sorted."""
    known = [m for m in METHOD_ORDER if m in methods]
    return known + sorted(set(methods) - set(known))


def trace_layout(columns: Sequence[str]) -> tuple[list[str], list[str]]:
    """Wheels and methods found in trace columns ``fx_true_<w>`` and ``fx_<m>_<w>``.

    Returns
    -------
    (list of str, list of str)
        Wheels in FL, FR, RL, RR order, methods in display order.
    """
    wheels, methods = set(), set()
    for col in columns:
        m = _FX.match(col)
        if m:
            if m["m"] == "true":
                wheels.add(m["w"])
            else:
                methods.add(m["m"])
    return [w for w in WHEELS if w in wheels], order_methods(sorted(methods))


@dataclass(frozen=True)
class ZoomWindow:
    """The interval shown enlarged, and where it came from."""

    t0: float
    t1: float
    source: str  # human-readable origin, e.g. "largest |dFx/dt| at t = 2.31 s"


def zoom_window(
    t: np.ndarray, fx_true: np.ndarray, hint: Any = None, fraction: float = 0.12, skip_start: float = 0.05
) -> ZoomWindow:
    """Choose the interesting window of a trace.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    fx_true : ndarray, shape (n,) or (n, k)
        True Fx [N] of one or several wheels.
    hint : optional
        From the cell's metadata: a ``[t0, t1]`` pair (used as is), or a list of event times
        [s] (the window is centred on the first event after the start).
    fraction : float
        Window width as a fraction of the duration.
    skip_start : float
        Fraction of the run at its start ignored by the detection (start-up transients).

    Returns
    -------
    ZoomWindow
        Without a usable hint: the window around the largest |dFx/dt| (summed over wheels,
        smoothed over 0.5 % of the run), a third before it and two thirds after.
    """
    t = np.asarray(t, dtype=float)
    ta, tb = float(t[0]), float(t[-1])
    duration = tb - ta
    width = max(duration * fraction, 20 * (duration / max(t.size - 1, 1)))

    def around(tc: float, source: str) -> ZoomWindow:
        lo = tc - width / 3
        lo = min(max(lo, ta), tb - width)
        return ZoomWindow(max(lo, ta), min(lo + width, tb), source)

    if (
        isinstance(hint, (list, tuple))
        and len(hint) == 2
        and all(isinstance(v, (int, float)) for v in hint)
        and hint[1] > hint[0]
    ):
        return ZoomWindow(float(max(hint[0], ta)), float(min(hint[1], tb)), "scenario metadata")
    if isinstance(hint, (list, tuple)) and hint and all(isinstance(v, (int, float)) for v in hint):
        events = [float(v) for v in hint if ta < v < tb]
        if events:
            return around(events[0], f"scenario event at t = {events[0]:.3g} s")
    fx = np.asarray(fx_true, dtype=float)
    if fx.ndim == 1:
        fx = fx[:, None]
    if t.size < 8 or duration <= 0:
        return ZoomWindow(ta, tb, "whole run (too short to zoom)")
    rate = np.abs(np.diff(fx, axis=0)) / np.maximum(np.diff(t), 1e-12)[:, None]
    rate = np.nan_to_num(rate, nan=0.0, posinf=0.0, neginf=0.0).sum(axis=1)
    k = max(5, int(0.005 * rate.size))
    smooth = np.convolve(rate, np.ones(k) / k, mode="same")
    start = int(skip_start * smooth.size)
    if not np.any(smooth[start:] > 0):
        return around(ta + duration / 2, "middle of the run (Fx constant)")
    i = start + int(np.argmax(smooth[start:]))
    tc = 0.5 * (t[i] + t[i + 1])
    return around(tc, f"largest |dFx/dt| at t = {tc:.3g} s")


@dataclass(frozen=True)
class TraceFigure:
    """One rendered Fx figure of a cell and wheel."""

    wheel: str
    svg: str
    samples: int
    window: ZoomWindow


_W, _H = 1000, 470
_LEFT_W, _RIGHT_W = 560, 300
_L1, _L2 = 62, 62 + 560 + 62
_TOP1, _TOP_H = 52, 190
_TOP2, _BOT_H = 52 + 190 + 60, 125


def fx_figure(
    traces: pd.DataFrame,
    wheel: str,
    methods: Sequence[str],
    ident: str,
    title: str,
    window: ZoomWindow,
    per_px: float = 1.0,
) -> TraceFigure:
    """Fx of one wheel: true vs estimates (full run and zoom) with the error below.

    Parameters
    ----------
    traces : pandas.DataFrame
        A cell's traces (columns ``t``, ``fx_true_<w>``, ``fx_<m>_<w>``).
    wheel : str
        Wheel name.
    methods : sequence of str
        Methods to draw (their columns must exist).
    ident : str
        Unique id prefix.
    title : str
        Accessible figure name.
    window : ZoomWindow
        The zoom interval.
    per_px : float
        Decimation intervals per pixel (:func:`testbench.report.svg.render_figure`).
    """
    t = traces["t"].to_numpy(dtype=float)
    est = {m: traces[f"fx_{m}_{wheel}"].to_numpy(dtype=float) for m in methods}
    styles = {m: (method_label(m), colour_for(m, i), None) for i, m in enumerate(methods)}
    svg = trace_svg(
        t, traces[f"fx_true_{wheel}"].to_numpy(dtype=float), est, styles, wheel, ident, title, window, per_px
    )
    return TraceFigure(wheel, svg, int(t.size), window)


def trace_svg(
    t: np.ndarray,
    true: np.ndarray,
    est: dict[str, np.ndarray],
    styles: dict[str, tuple[str, str, str | None]],
    wheel: str,
    ident: str,
    title: str,
    window: ZoomWindow,
    per_px: float = 1.0,
) -> str:
    """The four panels of a trace figure: Fx (whole run, zoom) and error (whole run, zoom).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    true : ndarray, shape (n,)
        True Fx [N].
    est : dict name -> ndarray, shape (n,)
        Estimates [N], in legend order (the first is drawn on top).
    styles : dict name -> (label, colour, dash)
        How each estimate is drawn (dash None: solid).
    wheel, ident, title : str
        Wheel name (panel titles), unique id prefix, accessible figure name.
    window : ZoomWindow
        The zoom interval.
    per_px : float
        Decimation intervals per pixel (:func:`testbench.report.svg.render_figure`).

    Returns
    -------
    str
        SVG markup.
    """
    names = list(est)
    err = {m: est[m] - true for m in names}
    full = (float(t[0]), float(t[-1])) if t[-1] > t[0] else (float(t[0]), float(t[0]) + 1.0)
    zoom = (window.t0, window.t1) if window.t1 > window.t0 else full
    inz = (t >= zoom[0]) & (t <= zoom[1])

    def lines(values: dict[str, np.ndarray], with_true: bool) -> list[Line]:
        # drawn last = on top: the first estimate in legend order on top of the others, the
        # true trace on top of all
        out = [Line(styles[m][0], t, values[m], styles[m][1], dash=styles[m][2], width=1.1) for m in reversed(names)]
        if with_true:
            out.append(Line("true Fx", t, true, colour_for("true"), width=1.5))
        return out

    fx_lim = robust_limits(list(est.values()), anchor=[true])
    fxz_lim = robust_limits([v[inz] for v in est.values()], anchor=[true[inz]])
    e_lim = robust_limits(list(err.values()))
    ez_lim = robust_limits([v[inz] for v in err.values()])
    panels = [
        Panel(
            _L1,
            _TOP1,
            _LEFT_W,
            _TOP_H,
            full,
            fx_lim,
            lines(est, True),
            title=f"Fx, wheel {wheel}: whole run",
            ylabel="Fx [N]",
            shade=zoom,
        ),
        Panel(
            _L2, _TOP1, _RIGHT_W, _TOP_H, zoom, fxz_lim, lines(est, True), title=f"zoom {zoom[0]:.3g}-{zoom[1]:.3g} s"
        ),
        Panel(
            _L1,
            _TOP2,
            _LEFT_W,
            _BOT_H,
            full,
            e_lim,
            lines(err, False),
            title="error: estimate - true",
            xlabel="t [s]",
            ylabel="error [N]",
            shade=zoom,
            zero_line=True,
        ),
        Panel(
            _L2,
            _TOP2,
            _RIGHT_W,
            _BOT_H,
            zoom,
            ez_lim,
            lines(err, False),
            title="error in the zoom",
            xlabel="t [s]",
            zero_line=True,
        ),
    ]
    legend = [("true Fx", colour_for("true"), None)] + [styles[m] for m in names]
    return render_figure(panels, _W, _H, ident, title, legend, per_px)


def identical_tracks(track: pd.DataFrame) -> tuple[list[str], dict[str, str]]:
    """The methods of an eigenvalue track (rows of identification.parquet) with methods whose
    tracks are equal value for value drawn once: (the first of each group, in report order;
    its label naming every method of the group). The model-based methods share the datasheet
    model, so their identical rows would repeat one figure row each."""
    groups: dict[bytes, list[str]] = {}
    for m in order_methods(sorted(set(track["method"].unique()))):
        g = track[track["method"] == m].sort_values(["t", "k"])
        key = g["eig_re"].to_numpy(dtype=float).tobytes() + g["eig_im"].to_numpy(dtype=float).tobytes()
        groups.setdefault(key, []).append(m)
    firsts = [grp[0] for grp in groups.values()]
    return firsts, {grp[0]: " = ".join(method_label(x) for x in grp) for grp in groups.values()}


def eigen_figure(track: pd.DataFrame, ident: str, title: str, per_px: float = 1.0) -> str:
    """Eigenvalue trajectories of identified models against the plant's true eigenvalues.

    Parameters
    ----------
    track : pandas.DataFrame
        Rows of identification.parquet for one cell and wheel (columns t, method, k, eig_re,
        eig_im, true_re, true_im).
    ident : str
        Unique id prefix.
    title : str
        Accessible figure name.
    per_px : float
        Decimation intervals per pixel (:func:`testbench.report.svg.render_figure`).

    Returns
    -------
    str
        SVG markup: one row per method, real parts left and imaginary parts right (the real
        parts span the row when the method's and the plant's eigenvalues are all real).
    """
    methods, label = identical_tracks(track)
    row_h, gap = 130, 56
    height = 40 + len(methods) * (row_h + gap)
    panels = []
    for r, m in enumerate(methods):
        rows = track[track["method"] == m].sort_values(["k", "t"])
        top = 44 + r * (row_h + gap)
        t = rows["t"].to_numpy(dtype=float)
        tl = (float(t.min()), float(t.max())) if t.size and t.max() > t.min() else (0.0, 1.0)
        im = rows[["eig_im", "true_im"]].to_numpy(dtype=float)
        real_only = bool(np.all(np.abs(im[np.isfinite(im)]) < 1e-12))
        parts = (("eig_re", "true_re"),) if real_only else (("eig_re", "true_re"), ("eig_im", "true_im"))
        width = 922 if real_only else 430
        for j, (part, tpart) in enumerate(parts):
            lines, est_vals, true_vals = [], [], []
            for k, grp in rows.groupby("k", sort=True):
                tk = grp["t"].to_numpy(dtype=float)
                est_vals.append(grp[part].to_numpy(dtype=float))
                true_vals.append(grp[tpart].to_numpy(dtype=float))
                lines.append(Line(f"{label[m]} eigenvalue {k}", tk, est_vals[-1], colour_for(m, r), width=1.4))
                lines.append(Line(f"true eigenvalue {k}", tk, true_vals[-1], colour_for("true"), dash="5 3", width=1.2))
            lim = robust_limits(est_vals, anchor=true_vals)
            name = "Re" if j == 0 else "Im"
            note = " (all eigenvalues real)" if real_only else ""
            panels.append(
                Panel(
                    _L1 + j * (430 + 62),
                    top,
                    width,
                    row_h,
                    tl,
                    lim,
                    lines,
                    title=f"{label[m]}: {name}(\u03bb) of A{note}",
                    xlabel="t [s]" if r == len(methods) - 1 else "",
                    ylabel=f"{name}(\u03bb) [-]",
                )
            )
    legend = [("true (plant, from R(t))", colour_for("true"), "5 3")] + [
        (label[m], colour_for(m, i), None) for i, m in enumerate(methods)
    ]
    return render_figure(panels, 1000, height, ident, title, legend, per_px)


def fmt_value(v: float | None) -> str:
    """Table number format: 4 significant digits without exponent below 1e6."""
    if v is None:
        return "\u2013"
    if math.isnan(v):
        return "NaN"
    if not math.isfinite(v):
        return "inf" if v > 0 else "-inf"
    a = abs(v)
    if a == 0:
        return "0"
    if a >= 1e6 or a < 1e-4:
        return f"{v:.3e}"
    decimals = max(0, 3 - int(math.floor(math.log10(a))))
    return f"{v:.{decimals}f}"
