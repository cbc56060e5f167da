"""Tracking metrics of identified eigenvalues on tracking runs (docs/runs.md, "Tracking runs").

The eigenvalue tracks (``identification.parquet`` rows: t, method, wheel, k, eig_re, eig_im,
true_re, true_im, scored) pair every identified discrete eigenvalue with a true one. A tracking
scenario names the eigenvalue its parameter change moves (``[tracking] eigenvalue``): at every
recorded time the pair whose *true* eigenvalue has the larger real part is the mechanical one
(the slow pole, closer to 1), the other the electrical one. With :math:`\\hat\\lambda_t` the
identified and :math:`\\lambda_t` the true value of that eigenvalue:

* ``track_delay`` [s], after a step at :math:`t_s` of size
  :math:`\\Delta = |\\lambda_{t_s^+} - \\lambda_{t_s^-}|` (the first recorded true value at or
  after the step against the last one before it): the time from :math:`t_s` to the first
  recorded time from which on :math:`|\\hat\\lambda_t - \\lambda_t| \\le 0.1\\,\\Delta` holds up
  to the end of the run; NaN when the step is zero. A method whose last recorded estimate is
  outside that band has not settled by the end of the run: its delay is *right-censored*,
  longer than the post-step stretch :math:`t_{end} - t_s` (the last recorded time after the
  step), and ``track_delay`` is that stretch, a lower bound, with ``track_delay_censored`` = 1
  (0 for a settled delay; :func:`track_delay_censored`). The paired verdicts treat censored
  values as the lower bounds they are (:mod:`testbench.report.censored`);
* ``track_spread`` [-], over a stationary stretch :math:`[t_0, t_1]`: the standard deviation of
  :math:`d_t = \\hat\\lambda_t - \\lambda_t`, :math:`\\sqrt{\\overline{|d_t - \\bar d|^2}}` (the
  identified eigenvalue's jitter about the truth; equal to the standard deviation of
  :math:`\\hat\\lambda_t` where the truth is constant); NaN when no estimate lies in the stretch.

For a forgetting recursion with factor :math:`\\beta` on stationary data, the weight of the
data before the step decays as :math:`\\beta^n` after it, so the estimate's distance to the new
value is about :math:`\\beta^n \\Delta` and ``track_delay`` is about :math:`\\tau \\ln 10` with
the memory time constant :math:`\\tau = T_s / (1 - \\beta)` (tested in
``tests/test_tracking_metrics.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from .metrics import TABLE_COLUMNS, MetricsError, _row

__all__ = [
    "TRACKING_METRICS",
    "CENSORED",
    "BAND",
    "tracked_eigenvalue",
    "track_delay",
    "track_delay_censored",
    "track_spread",
    "tracking_metrics",
]

#: the tracking metrics, in table order
TRACKING_METRICS: tuple[str, ...] = ("track_delay", "track_spread")
#: the metric flagging a right-censored ``track_delay`` of the same cell, method and wheel
#: (1: not settled by the end of the run, the value is a lower bound; 0: settled)
CENSORED = "track_delay_censored"
#: the band of ``track_delay``: this fraction of the step
BAND = 0.1


def tracked_eigenvalue(est: np.ndarray, true: np.ndarray, which: str) -> tuple[np.ndarray, np.ndarray]:
    """The ``which`` (``"mechanical"`` or ``"electrical"``) eigenvalue of paired tracks.

    Parameters
    ----------
    est, true : numpy.ndarray of complex, shape (T, 2)
        Identified and true discrete eigenvalues, paired column by column.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The identified and the true value at every time, shape (T,): per row the column whose
        true eigenvalue has the larger real part for ``"mechanical"``, the other one else.
    """
    est, true = np.asarray(est, dtype=complex), np.asarray(true, dtype=complex)
    if est.shape != true.shape or est.ndim != 2 or est.shape[1] != 2:
        raise MetricsError(f"eigenvalue tracks must be (T, 2) of equal shapes, got {est.shape} and {true.shape}")
    if which not in ("mechanical", "electrical"):
        raise MetricsError(f"tracked eigenvalue must be 'mechanical' or 'electrical', got {which!r}")
    slow = np.where(true[:, 0].real >= true[:, 1].real, 0, 1)
    col = slow if which == "mechanical" else 1 - slow
    rows = np.arange(est.shape[0])
    return est[rows, col], true[rows, col]


def track_delay(t: np.ndarray, est: np.ndarray, true: np.ndarray, step_time: float, band: float = BAND) -> float:
    """``track_delay`` [s] of one eigenvalue (module docstring): the first value of
    :func:`track_delay_censored` (a lower bound when the method did not settle)."""
    return track_delay_censored(t, est, true, step_time, band)[0]


def track_delay_censored(
    t: np.ndarray, est: np.ndarray, true: np.ndarray, step_time: float, band: float = BAND
) -> tuple[float, bool]:
    """``track_delay`` [s] of one eigenvalue and whether it is right-censored (module docstring).

    Parameters
    ----------
    t : numpy.ndarray, shape (T,)
        Recorded times [s], increasing.
    est, true : numpy.ndarray of complex, shape (T,)
        Identified and true eigenvalue at those times (NaN: no model yet).
    step_time : float
        Time of the parameter step [s].
    band : float
        Fraction of the step.

    Returns
    -------
    (float, bool)
        ``(delay, False)`` for a method that settles; ``(t_end - step_time, True)`` for one
        whose last recorded estimate is outside the band (the delay is longer than that);
        ``(nan, False)`` for a zero step.
    """
    t = np.asarray(t, dtype=float)
    est, true = np.asarray(est, dtype=complex), np.asarray(true, dtype=complex)
    before, after = t < step_time, t >= step_time
    if not before.any() or not after.any():
        raise MetricsError(f"track_delay: no recorded time before and after the step at {step_time:g} s")
    step = abs(true[after][0] - true[before][-1])
    if not step > 0:
        return float("nan"), False
    err = np.abs(est[after] - true[after])
    inside = err <= band * step  # NaN compares False: no model is outside the band
    if not inside[-1]:
        return float(t[after][-1] - step_time), True
    outside = np.flatnonzero(~inside)
    first = 0 if outside.size == 0 else int(outside[-1]) + 1
    return float(t[after][first] - step_time), False


def track_spread(t: np.ndarray, est: np.ndarray, true: np.ndarray, t0: float, t1: float) -> float:
    """``track_spread`` [-] of one eigenvalue over ``t0 <= t <= t1`` (module docstring)."""
    t = np.asarray(t, dtype=float)
    d = np.asarray(est, dtype=complex) - np.asarray(true, dtype=complex)
    sel = (t >= t0) & (t <= t1) & np.isfinite(d)
    if not sel.any():
        return float("nan")
    d = d[sel]
    return float(np.sqrt(np.mean(np.abs(d - d.mean()) ** 2)))


def tracking_metrics(
    tracks: pd.DataFrame, manoeuvre: str, case: str, spec: Mapping[str, Any], variant: str = "nominal", repeat: int = 0
) -> pd.DataFrame:
    """Tidy ``track_delay`` and ``track_spread`` rows of one tracking cell from its eigenvalue
    tracks; ``spec`` is the scenario's ``[tracking]`` table (a metric without its step or
    stationary stretch there is not computed). Every method gets a row per metric for its wheel
    and the ``mean`` row, as ``eig_err``; with a step also a :data:`CENSORED` row (1.0 or 0.0)
    after its ``track_delay`` row."""
    cell = (manoeuvre, case, variant, repeat)
    rows: list[dict] = []
    if tracks.empty or not spec:
        return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    for col in ("t", "method", "wheel", "k", "eig_re", "eig_im", "true_re", "true_im"):
        if col not in tracks:
            raise MetricsError(f"eigenvalue tracks have no column {col!r}")
    for (method, wheel), grp in tracks.groupby(["method", "wheel"], sort=True):
        grp = grp.sort_values(["t", "k"])
        n = int(grp["k"].max()) + 1
        if n != 2:
            raise MetricsError(f"tracking metrics need 2 eigenvalues, {method} has {n}")
        t = grp["t"].to_numpy()[::n]
        est = (grp["eig_re"].to_numpy() + 1j * grp["eig_im"].to_numpy()).reshape(-1, n)
        tru = (grp["true_re"].to_numpy() + 1j * grp["true_im"].to_numpy()).reshape(-1, n)
        e, tr = tracked_eigenvalue(est, tru, spec["eigenvalue"])
        values = {}
        if spec.get("step_time") is not None:
            delay, censored = track_delay_censored(t, e, tr, spec["step_time"])
            values["track_delay"] = delay
            values[CENSORED] = 1.0 if censored else 0.0
        if spec.get("stationary") is not None:
            values["track_spread"] = track_spread(t, e, tr, *spec["stationary"])
        for metric, v in values.items():
            rows += [_row(cell, method, wheel, metric, v), _row(cell, method, "mean", metric, v)]
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
