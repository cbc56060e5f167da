"""Confidence intervals over repeated runs: means, and ratios of two error measures (paired or not).

Pure numerics on arrays of values (one value per repeat); no I/O, no tables. The tables of a run
are built from these in :mod:`testbench.report.statistics`.

Method (docs/report.md, section "Repeats and intervals"):

* **Mean** of ``n`` repeats :math:`x_1..x_n`: the Student t interval

  .. math:: \\bar x \\pm t_{1-\\alpha/2,\\,n-1}\\, s / \\sqrt n,

  with :math:`s` the sample standard deviation (``ddof = 1``). It is exact for normally
  distributed repeats whatever ``n``; a metric averaged over thousands of samples is close to
  normal over repeats. A percentile bootstrap over 2..10 repeats covers far less than its
  nominal level (measured with ``benchmarks/coverage_intervals.py``: 50 % at n = 2, 83 % at n = 5,
  90 % at n = 10 for normal data, against 95 % for Student t), so it is not used.
* **Ratio** of two error measures :math:`a` and :math:`b` (e.g. CFF-SIR and C-SIR mean error)
  on the log scale. *Paired* repeats (repeat :math:`r` of both on the same samples, noise and
  excitation): the Student t interval of the mean of :math:`d_r = \\ln(a_r / b_r)`, with
  :math:`n - 1` degrees of freedom, taken back by :math:`\\exp`; the ratio shown is
  :math:`\\exp(\\bar d)`, the geometric mean of the per-repeat ratios (for one repeat the
  ratio of that repeat). *Independent* samples (no shared repeats): Welch's interval of
  :math:`\\overline{\\ln a} - \\overline{\\ln b}`, so the ratio is that of the geometric
  means. The interval is for :math:`\\exp(\\mathrm E[\\ln a] - \\mathrm E[\\ln b])`, the
  typical factor between the two on the same samples; it differs from the ratio of the
  arithmetic means by a relative :math:`(c_a^2 - c_b^2)/2` to leading order, with :math:`c` the
  coefficients of variation over repeats (a few 1e-3 for a spread of 5-10 %). Unlike Fieller's
  interval for the ratio of arithmetic means, it is never unbounded and it uses the pairing
  whatever the denominator's spread (Fieller's is unbounded as soon as the denominator's
  coefficient of variation exceeds :math:`\\sqrt n / t_{n-1}`: 11 % at n = 2, 40 % at n = 3). It
  needs positive values, which every error measure is unless the estimate is perfect.

The interval is a 95 % confidence interval for the *expected* value over the population of
repeats (seeds): in 95 % of campaigns run with fresh seeds it contains the true mean (or
ratio); it is not a range of the individual repeats.

Edge cases are reported in the ``note`` of every result, never hidden: fewer than two finite
values give no interval (``low``/``high`` NaN); zero spread gives the point itself as the
interval; a non-finite value (a diverged estimate) gives a non-finite mean and no interval; a
ratio of values that are not all positive has no interval.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
from scipy import stats as _st

__all__ = [
    "LEVEL",
    "MeanInterval",
    "RatioInterval",
    "mean_interval",
    "proportion_interval",
    "paired_ratio_interval",
    "independent_ratio_interval",
    "ratio_verdict",
    "holm",
    "counted",
    "BETTER",
    "WORSE",
    "NOT_DISTINGUISHABLE",
    "NO_VERDICT",
]

#: confidence level of every interval of the testbench
LEVEL = 0.95

#: one value per repeat
Values: TypeAlias = Sequence[float] | np.ndarray
#: the names of a ratio's two sides in notes (numerator, denominator), e.g. method ids
Sides: TypeAlias = tuple[str, str]

#: verdicts of a ratio against 1 (lower is better: every metric is an error measure)
BETTER, WORSE, NOT_DISTINGUISHABLE, NO_VERDICT = ("better", "worse", "not distinguishable", "no verdict")

_SIDES = ("numerator", "denominator")


@dataclass(frozen=True)
class MeanInterval:
    """Mean of repeated values with its confidence interval.

    Attributes
    ----------
    n : int
        Number of values given (repeats).
    mean : float
        Arithmetic mean; NaN or +-inf when a value is not finite (see ``note``).
    std : float
        Sample standard deviation (``ddof = 1``); NaN for fewer than two finite values.
    low, high : float
        Interval ends (same unit as the values); NaN when there is no interval.
    note : str
        Empty for a regular interval, otherwise why it is missing or degenerate.
    """

    n: int
    mean: float
    std: float
    low: float
    high: float
    note: str = ""

    @property
    def has_interval(self) -> bool:
        """True when ``low`` and ``high`` are numbers (not NaN)."""
        return not (math.isnan(self.low) or math.isnan(self.high))


@dataclass(frozen=True)
class RatioInterval:
    """Ratio of two error measures over repeats with its confidence interval.

    Attributes
    ----------
    n : int
        Number of pairs (paired) or the smaller sample size (independent).
    mean_a, mean_b : float
        The arithmetic means of the two sides (numerator, denominator), for display.
    ratio : float
        The ratio on the log scale (module docstring); NaN when undefined.
    low, high : float
        Interval ends; NaN when there is no interval.
    note : str
        Empty for a regular interval, otherwise why it is missing or degenerate.
    p_value : float
        Two-sided p-value of the t test of "ratio = 1" (the log ratio is 0) that the interval
        inverts (0 or 1 for zero spread); NaN without an interval.
    """

    n: int
    mean_a: float
    mean_b: float
    ratio: float
    low: float
    high: float
    note: str = ""
    p_value: float = math.nan

    @property
    def has_interval(self) -> bool:
        """True when ``low`` and ``high`` are numbers (not NaN)."""
        return not (math.isnan(self.low) or math.isnan(self.high))


@functools.lru_cache(maxsize=256)
def _t(level: float, df: float) -> float:
    """Two-sided Student t quantile ``t_{1-(1-level)/2, df}``."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"confidence level must be in (0, 1); got {level!r}")
    return float(_st.t.ppf(0.5 + level / 2.0, df))


def _p_two_sided(t: float, df: float) -> float:
    """Two-sided p-value of a t statistic."""
    return float(2.0 * _st.t.sf(abs(t), df))


def holm(p_values: Sequence[float] | np.ndarray, alpha: float = 1.0 - LEVEL) -> np.ndarray:
    """Holm's step-down rejections of several tests at a family-wise error rate ``alpha``.

    The p-values sorted ascending, :math:`p_{(k)}` (k = 1..m) is rejected when every
    :math:`p_{(j)} \\le \\alpha / (m - j + 1)` for j <= k: the probability of any false rejection
    among the m tests is at most ``alpha`` whatever their dependence.

    Parameters
    ----------
    p_values : sequence of float, shape (m,)
        NaN entries are not tests (never rejected, not counted in m).
    alpha : float
        Family-wise error rate (default 0.05).

    Returns
    -------
    numpy.ndarray of bool, shape (m,)
        True where the test is rejected.
    """
    p = np.asarray(p_values, dtype=float)
    out = np.zeros(p.shape, dtype=bool)
    idx = np.flatnonzero(~np.isnan(p))
    m = idx.size
    for k, i in enumerate(idx[np.argsort(p[idx], kind="stable")]):
        if p[i] > alpha / (m - k):
            break
        out[i] = True
    return out


def _as_array(values: Values, what: str) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"{what}: expected a 1-D sequence of values, got shape {x.shape}")
    return x


def _non_finite_mean(x: np.ndarray) -> float:
    """NaN when any value is NaN (or +inf and -inf meet), else the infinite sum's sign."""
    with np.errstate(invalid="ignore", over="ignore"):
        return float(np.mean(x))


def counted(count: int, noun: str) -> str:
    """``count`` and ``noun``, plural unless one: ``"1 repeat"``, ``"3 repeats"``."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def mean_interval(values: Values, level: float = LEVEL, lower_bound: float | None = None) -> MeanInterval:
    """Mean of repeated values and its Student t confidence interval.

    Parameters
    ----------
    values : sequence of float, shape (n,)
        One value per repeat (any unit).
    level : float
        Confidence level (default 0.95).
    lower_bound : float or None
        A value the true mean cannot be below (0 for an error measure): a lower end below it is
        raised to it, which keeps the coverage (the true mean lies in the clipped interval
        whenever it lies in the unclipped one) and is said in the note.

    Returns
    -------
    MeanInterval
        With ``note`` set when there is no interval (fewer than two values, a non-finite
        value) or it is degenerate (zero spread).
    """
    x = _as_array(values, "mean_interval")
    n = x.size
    nan = math.nan
    if n == 0:
        return MeanInterval(0, nan, nan, nan, nan, "no values")
    bad = int(np.count_nonzero(~np.isfinite(x)))
    if bad:
        return MeanInterval(
            n,
            _non_finite_mean(x),
            nan,
            nan,
            nan,
            f"{bad} of {counted(n, 'repeat')} not finite (diverged estimate?): the mean is not finite, no interval",
        )
    mean = float(np.mean(x))
    if n == 1:
        return MeanInterval(1, mean, nan, nan, nan, "1 repeat: no interval")
    std = float(np.std(x, ddof=1))
    if std == 0.0:
        return MeanInterval(
            n,
            mean,
            0.0,
            mean,
            mean,
            f"the same value in all {counted(n, 'repeat')}: zero spread, the interval is the value itself",
        )
    half = _t(level, n - 1) * std / math.sqrt(n)
    low = mean - half
    if lower_bound is not None and low < lower_bound:
        return MeanInterval(
            n,
            mean,
            std,
            float(lower_bound),
            mean + half,
            f"lower end {low:.4g} raised to {lower_bound:g}, below which the value cannot be",
        )
    return MeanInterval(n, mean, std, low, mean + half)


def proportion_interval(flags: Values, level: float = LEVEL) -> MeanInterval:
    """Fraction of repeats with a flag set and its Wilson score interval.

    With ``k`` of ``n`` flags set, :math:`\\hat p = k / n` and :math:`z` the two-sided normal
    quantile of ``level``, the interval is

    .. math:: \\frac{\\hat p + z^2 / 2n \\pm z \\sqrt{\\hat p (1 - \\hat p) / n + z^2 / 4n^2}}{1 + z^2 / n},

    which stays in [0, 1] (the Student t interval of a mean of 0/1 values leaves it near 0 and
    1) and is not degenerate when every repeat has the same flag; one repeat has an interval
    too.

    Parameters
    ----------
    flags : sequence of float, shape (n,)
        One flag per repeat, 0 or 1 (e.g. ``track_delay_censored``).
    level : float
        Confidence level (default 0.95).

    Returns
    -------
    MeanInterval
        ``mean`` the fraction, ``std`` the sample standard deviation of the flags (NaN for one),
        ``note`` naming the method; no interval without values or with a non-finite flag.

    Raises
    ------
    ValueError
        A finite flag other than 0 or 1.
    """
    x = _as_array(flags, "proportion_interval")
    n = x.size
    nan = math.nan
    if n == 0:
        return MeanInterval(0, nan, nan, nan, nan, "no values")
    if not np.isfinite(x).all():
        return MeanInterval(n, _non_finite_mean(x), nan, nan, nan, "a flag not finite: no interval")
    if not np.isin(x, (0.0, 1.0)).all():
        raise ValueError(f"proportion_interval: flags must be 0 or 1, got {sorted(set(x.tolist()) - {0.0, 1.0})}")
    k = int(np.count_nonzero(x))
    p = k / n
    z = _t(level, math.inf)  # the normal quantile
    scale = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / scale
    half = z / scale * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n))
    std = float(np.std(x, ddof=1)) if n > 1 else nan
    note = f"{k} of {counted(n, 'repeat')}: Wilson score interval of the fraction"
    low = 0.0 if k == 0 else max(0.0, centre - half)  # the exact ends, free of rounding
    high = 1.0 if k == n else min(1.0, centre + half)
    return MeanInterval(n, p, std, low, high, note)


def _pair_checks(a: np.ndarray, b: np.ndarray, n: int, what: Sides) -> RatioInterval | None:
    """The result for inputs without a regular interval (no values, non-finite or
    non-positive values), else None."""
    nan = math.nan
    if a.size == 0 or b.size == 0:
        return RatioInterval(n, nan, nan, nan, nan, nan, "no values")
    parts = []
    for x, name in ((a, what[0]), (b, what[1])):
        bad = int(np.count_nonzero(~np.isfinite(x)))
        if bad:
            parts.append(f"{bad} of {counted(x.size, 'repeat')} of the {name} not finite")
    ma, mb = _non_finite_mean(a), _non_finite_mean(b)
    if parts:
        return RatioInterval(
            n, ma, mb, nan, nan, nan, " and ".join(parts) + " (diverged estimate?): no ratio, no interval"
        )
    for x, name in ((a, what[0]), (b, what[1])):
        bad = int(np.count_nonzero(x <= 0.0))
        if bad:
            parts.append(f"{bad} of {counted(x.size, 'repeat')} of the {name} <= 0")
    if parts:
        return RatioInterval(
            n, ma, mb, nan, nan, nan, " and ".join(parts) + ": the log ratio is undefined, no interval"
        )
    return None


def paired_ratio_interval(a: Values, b: Values, level: float = LEVEL, what: Sides = _SIDES) -> RatioInterval:
    """Ratio of paired repeats of two positive error measures, with its interval.

    Parameters
    ----------
    a, b : sequence of float, shape (n,)
        Values of the numerator and the denominator (> 0, any common unit), repeat ``r`` of
        one paired with repeat ``r`` of the other (the same samples, noise and excitation).
    level : float
        Confidence level (default 0.95).
    what : (str, str)
        Names of the two sides used in notes (e.g. method ids).

    Returns
    -------
    RatioInterval
        ``ratio = exp(mean(ln(a / b)))`` with the Student t interval of the mean log ratio
        (module docstring).

    Raises
    ------
    ValueError
        When ``a`` and ``b`` differ in length.
    """
    a = _as_array(a, "paired_ratio_interval a")
    b = _as_array(b, "paired_ratio_interval b")
    if a.size != b.size:
        raise ValueError(f"paired values must have the same length; got {a.size} and {b.size}")
    n = a.size
    early = _pair_checks(a, b, n, what)
    if early is not None:
        return early
    ma, mb = float(np.mean(a)), float(np.mean(b))
    if n == 1:
        return RatioInterval(1, ma, mb, ma / mb, math.nan, math.nan, "1 repeat: no interval")
    d = np.log(a / b)
    dbar = float(np.mean(d))
    sd = float(np.std(d, ddof=1))
    if sd == 0.0:
        note = f"the same ratio in all {counted(n, 'repeat')}: zero spread, the interval is the ratio itself"
        return _zero_spread(n, ma, mb, dbar, note)
    return _log_ratio_interval(n, ma, mb, dbar, sd / math.sqrt(n), n - 1, level)


def _log_ratio_interval(n: int, ma: float, mb: float, dbar: float, se: float, df: float, level: float) -> RatioInterval:
    """The interval ``exp(dbar -+ t_df se)`` of the ratio ``exp(dbar)`` from a mean log ratio
    ``dbar`` with standard error ``se > 0`` on ``df`` degrees of freedom, and the p-value of
    the t test it inverts (means ``ma``, ``mb`` of the sides shown)."""
    half = _t(level, df) * se
    return RatioInterval(
        n, ma, mb, math.exp(dbar), math.exp(dbar - half), math.exp(dbar + half), p_value=_p_two_sided(dbar / se, df)
    )


def _zero_spread(n: int, ma: float, mb: float, dbar: float, note: str) -> RatioInterval:
    """The degenerate interval of log ratios without spread (mean log ratio ``dbar``): the
    ratio itself, p-value 1 when it is 1 and 0 otherwise."""
    ratio = math.exp(dbar)
    return RatioInterval(n, ma, mb, ratio, ratio, ratio, note, 1.0 if dbar == 0.0 else 0.0)


def independent_ratio_interval(a: Values, b: Values, level: float = LEVEL, what: Sides = _SIDES) -> RatioInterval:
    """Ratio of two independent samples of positive error measures, with its interval.

    Used when the two sides do not share their repeats (different seeds): Welch's interval of
    the difference of the mean logs.

    Parameters
    ----------
    a, b : sequence of float
        Repeats of the numerator (``n_a``) and of the denominator (``n_b``), unpaired, > 0.
    level : float
        Confidence level (default 0.95).
    what : (str, str)
        Names of the two sides used in notes.

    Returns
    -------
    RatioInterval
        ``ratio`` is the ratio of the geometric means; ``n`` the smaller sample size.
    """
    a = _as_array(a, "independent_ratio_interval a")
    b = _as_array(b, "independent_ratio_interval b")
    n = min(a.size, b.size)
    early = _pair_checks(a, b, n, what)
    if early is not None:
        return early
    ma, mb = float(np.mean(a)), float(np.mean(b))
    la, lb = np.log(a), np.log(b)
    dbar = float(np.mean(la) - np.mean(lb))
    ratio = math.exp(dbar)
    if n < 2:
        side = what[0] if a.size < 2 else what[1]
        return RatioInterval(n, ma, mb, ratio, math.nan, math.nan, f"1 repeat of the {side}: no interval")
    va = float(np.var(la, ddof=1)) / a.size
    vb = float(np.var(lb, ddof=1)) / b.size
    if va == 0.0 and vb == 0.0:
        return _zero_spread(n, ma, mb, dbar, "zero spread on both sides: the interval is the ratio itself")
    df = (va + vb) ** 2 / (va * va / (a.size - 1) + vb * vb / (b.size - 1))
    return _log_ratio_interval(n, ma, mb, dbar, math.sqrt(va + vb), df, level)


def ratio_verdict(interval: RatioInterval, threshold: float = 1.0) -> str:
    """Verdict of a ratio of error measures from its interval (lower is better).

    Parameters
    ----------
    interval : RatioInterval
    threshold : float
        The ratio that means "equal" (default 1).

    Returns
    -------
    str
        :data:`BETTER` when the whole interval lies below ``threshold``, :data:`WORSE` when it
        lies above, :data:`NOT_DISTINGUISHABLE` when it contains it, :data:`NO_VERDICT` when
        there is no interval (one repeat, a non-finite value): never from the ratio alone.
    """
    if not interval.has_interval:
        return NO_VERDICT
    if interval.high < threshold:
        return BETTER
    if interval.low > threshold:
        return WORSE
    return NOT_DISTINGUISHABLE
