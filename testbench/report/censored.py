"""Paired verdicts on a right-censored metric: ``track_delay`` of methods that do not settle.

A method whose identified eigenvalue is still outside the band at the end of a tracking run has
a delay longer than the post-step stretch; metrics.csv holds the stretch (a lower bound) and
the flag ``track_delay_censored`` (:mod:`testbench.sim.tracking_metrics`). Dropping such a
repeat, or reading the bound as the delay, would bias the comparison, so the pair
(method ``a``, reference ``b``, paired by repeat) gets a verdict by these rules:

1. no censored value: the usual paired ratio interval and verdict
   (:func:`testbench.report.intervals.paired_ratio_interval`);
2. both censored in every repeat: ``neither settles`` (no ratio);
3. one side censored in every repeat and the other settled in every repeat: the settled one is
   faster in every repeat (its delay is at most the stretch, the other's longer), so ``better``
   when ``a`` settles and ``worse`` when ``b`` does;
4. otherwise the interval of the ratio with every censored value at its lower bound. When only
   the reference is censored, every true per-repeat log ratio is at most the bounded one, so
   the expected true log ratio is at most the expected bounded one, for which the interval is
   a 95 % interval: an upper end below 1 shows the true ratio below 1 as well (``better``),
   anything else is ``not distinguishable``. When only ``a`` is censored, symmetrically
   ``worse`` when the lower end is above 1. When both sides are censored (in some repeat together or in
   different repeats) the bounds point both ways and nothing is shown: ``not
   distinguishable``.

One repeat gives no verdict, as for every other metric. The note of every result says which
rule applied and how many repeats of each side are censored.
"""

from __future__ import annotations

import math

import numpy as np

from .intervals import (
    BETTER,
    LEVEL,
    NO_VERDICT,
    NOT_DISTINGUISHABLE,
    WORSE,
    RatioInterval,
    paired_ratio_interval,
    ratio_verdict,
)

__all__ = ["NEITHER_SETTLES", "censored_pair"]

#: verdict of a pair neither of which settles in any repeat
NEITHER_SETTLES = "neither settles"


def _with_note(iv: RatioInterval, note: str) -> RatioInterval:
    notes = "; ".join(x for x in (note, iv.note) if x)
    return RatioInterval(iv.n, iv.mean_a, iv.mean_b, iv.ratio, iv.low, iv.high, notes, iv.p_value)


def censored_pair(
    a: np.ndarray,
    b: np.ndarray,
    ca: np.ndarray,
    cb: np.ndarray,
    level: float = LEVEL,
    what: tuple[str, str] = ("numerator", "denominator"),
) -> tuple[RatioInterval, str]:
    """The ratio interval and verdict of paired, possibly right-censored values (module docstring).

    Parameters
    ----------
    a, b : numpy.ndarray, shape (n,)
        Values of the method and the reference [s], repeat by repeat; a censored value is its
        lower bound.
    ca, cb : numpy.ndarray of bool, shape (n,)
        Whether each value is censored.
    level : float
        Confidence level.
    what : (str, str)
        Names of the two sides used in notes.

    Returns
    -------
    (RatioInterval, str)
        The interval (its note says which rule applied) and the verdict.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ca, cb = np.asarray(ca, dtype=bool), np.asarray(cb, dtype=bool)
    if not (a.shape == b.shape == ca.shape == cb.shape) or a.ndim != 1:
        raise ValueError(f"censored_pair: values and flags must be 1-D of one length; got {a.shape}, {b.shape}")
    iv = paired_ratio_interval(a, b, level, what=what)
    n = a.size
    if not (ca.any() or cb.any()):
        return iv, ratio_verdict(iv)  # rule 1
    counts = (
        f"not settled by the end of the run (delay longer than the value given) in "
        f"{int(ca.sum())} of {n} repeats of the {what[0]} and {int(cb.sum())} of {n} of the {what[1]}"
    )
    if n < 2:
        return _with_note(iv, counts), NO_VERDICT
    if (ca & cb).all():  # rule 2
        nan = math.nan
        return RatioInterval(n, iv.mean_a, iv.mean_b, nan, nan, nan, counts), NEITHER_SETTLES
    if (ca ^ cb).all() and (ca.all() or cb.all()):  # rule 3
        faster = what[1] if ca.all() else what[0]
        note = f"{counts}: the {faster} settles in every repeat, the other in none, so it is faster in each"
        return _with_note(iv, note), WORSE if ca.all() else BETTER
    if not iv.has_interval:
        return _with_note(iv, counts), NO_VERDICT
    if not ca.any():  # rule 4, only the reference censored: the interval is an upper bound
        verdict = BETTER if iv.high < 1.0 else NOT_DISTINGUISHABLE
        note = f"{counts}: censored values at their lower bound, so the true ratio is at most the one shown"
    elif not cb.any():  # only the method censored: a lower bound
        verdict = WORSE if iv.low > 1.0 else NOT_DISTINGUISHABLE
        note = f"{counts}: censored values at their lower bound, so the true ratio is at least the one shown"
    else:
        verdict = NOT_DISTINGUISHABLE
        note = f"{counts}: censored on both sides, the bounds point both ways"
    return _with_note(iv, note), verdict
