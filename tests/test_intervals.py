"""Confidence intervals over repeats (testbench.report.intervals) against theory: closed forms,
the defining t-test inequality solved independently, coverage of known-variance simulations
within a binomial band, the variance reduction of pairing, and the edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.optimize import brentq

from testbench.report.intervals import (
    BETTER,
    NO_VERDICT,
    NOT_DISTINGUISHABLE,
    WORSE,
    RatioInterval,
    holm,
    independent_ratio_interval,
    mean_interval,
    paired_ratio_interval,
    proportion_interval,
    ratio_verdict,
)

DRAWS = 4000


def binomial_band(p: float, draws: int, z: float = 4.0) -> tuple[float, float]:
    """Where an observed coverage must lie: nominal p +- z binomial standard deviations."""
    sd = math.sqrt(p * (1 - p) / draws)
    return p - z * sd, p + z * sd


def test_mean_interval_closed_form():
    # [1, 2, 3]: mean 2, s = 1; with 2 degrees of freedom the t quantile has the closed form
    # t_p = (2p - 1) / sqrt(2 p (1 - p))
    iv = mean_interval([1.0, 2.0, 3.0])
    p = 0.975
    half = (2 * p - 1) / math.sqrt(2 * p * (1 - p)) / math.sqrt(3.0)
    assert iv.n == 3 and iv.mean == 2.0 and iv.std == pytest.approx(1.0, rel=1e-15)
    assert iv.low == pytest.approx(2.0 - half, rel=1e-12)
    assert iv.high == pytest.approx(2.0 + half, rel=1e-12)
    assert iv.note == "" and iv.has_interval


@pytest.mark.parametrize("n", [2, 3, 5, 10])
def test_mean_interval_coverage_normal(n):
    rng = np.random.default_rng(100 + n)
    mu, sigma = 12.5, 3.0
    hits = 0
    for _ in range(DRAWS):
        iv = mean_interval(rng.normal(mu, sigma, n))
        hits += iv.low <= mu <= iv.high
    lo, hi = binomial_band(0.95, DRAWS)
    assert lo <= hits / DRAWS <= hi


def _paired_normal(rng, n, mu_a, mu_b, sd_a, sd_b, corr):
    cov = [[sd_a**2, corr * sd_a * sd_b], [corr * sd_a * sd_b, sd_b**2]]
    x = rng.multivariate_normal([mu_a, mu_b], cov, size=n)
    return x[:, 0], x[:, 1]


def test_paired_ratio_closed_form():
    a, b = np.array([2.0, 3.0, 5.0]), np.array([4.0, 3.0, 4.0])
    d = np.log(a / b)
    half = stats.t.ppf(0.975, 2) * d.std(ddof=1) / math.sqrt(3)
    r = paired_ratio_interval(a, b)
    assert r.ratio == pytest.approx((2 * 3 * 5 / (4 * 3 * 4)) ** (1 / 3), rel=1e-14)
    assert r.low == pytest.approx(math.exp(d.mean() - half), rel=1e-13)
    assert r.high == pytest.approx(math.exp(d.mean() + half), rel=1e-13)
    assert (r.mean_a, r.mean_b) == (pytest.approx(10 / 3), pytest.approx(11 / 3))


@pytest.mark.parametrize("n, corr", [(2, 0.9), (3, 0.8), (5, 0.8), (10, 0.0), (10, -0.5)])
def test_paired_ratio_coverage_lognormal(n, corr):
    # log a, log b bivariate normal: the interval is for exp(mu_a - mu_b), exactly
    rng = np.random.default_rng(7 * n + int(10 * corr))
    mu_a, mu_b = math.log(8.0), math.log(10.0)
    hits = 0
    for _ in range(DRAWS):
        la, lb = _paired_normal(rng, n, mu_a, mu_b, 0.2, 0.3, corr)
        iv = paired_ratio_interval(np.exp(la), np.exp(lb))
        hits += iv.low <= 0.8 <= iv.high
    lo, hi = binomial_band(0.95, DRAWS)
    assert lo <= hits / DRAWS <= hi


def test_paired_ratio_coverage_of_the_ratio_of_means_for_metric_like_repeats():
    # normal repeats with a 5 % spread (an error measure averaged over many samples): the
    # interval covers the ratio of the arithmetic means at the stated level
    rng = np.random.default_rng(21)
    hits = 0
    for _ in range(DRAWS):
        a, b = _paired_normal(rng, 5, 8.0, 10.0, 0.4, 0.5, 0.7)
        iv = paired_ratio_interval(a, b)
        hits += iv.low <= 0.8 <= iv.high
    lo, hi = binomial_band(0.95, DRAWS)
    assert lo <= hits / DRAWS <= hi


@pytest.mark.parametrize("na, nb", [(5, 5), (3, 8), (10, 4)])
def test_independent_ratio_coverage_lognormal(na, nb):
    rng = np.random.default_rng(na * 31 + nb)
    hits = 0
    for _ in range(DRAWS):
        a = np.exp(rng.normal(math.log(6.0), 0.1, na))
        b = np.exp(rng.normal(math.log(10.0), 0.25, nb))
        iv = independent_ratio_interval(a, b)
        hits += iv.low <= 0.6 <= iv.high
    # Welch's degrees of freedom are an approximation: a slightly wider band (z = 5)
    lo, hi = binomial_band(0.95, DRAWS, z=5.0)
    assert lo <= hits / DRAWS <= hi


def test_paired_ratio_contains_one_exactly_when_the_paired_t_test_does_not_reject():
    rng = np.random.default_rng(11)
    judged = 0
    for _ in range(400):
        la, lb = _paired_normal(rng, 5, 2.25, 2.3, 0.1, 0.1, 0.9)
        iv = paired_ratio_interval(np.exp(la), np.exp(lb))
        p = stats.ttest_rel(la, lb).pvalue
        if abs(p - 0.05) < 1e-9:
            continue
        assert (iv.low <= 1.0 <= iv.high) == (p >= 0.05)
        assert ratio_verdict(iv) == (NOT_DISTINGUISHABLE if p >= 0.05 else BETTER if iv.ratio < 1 else WORSE)
        judged += 1
    assert judged > 390


@pytest.mark.parametrize("corr", [0.9, 0.0])
def test_pairing_narrows_the_interval_when_repeats_are_correlated(corr):
    # half-width = t * sqrt(Var(d) / n); paired Var(d) = sa^2 + sb^2 - 2 corr sa sb with n - 1
    # degrees of freedom, independent Var = sa^2 + sb^2 with Welch's ~ 2 (n - 1) here
    n, sd = 10, 0.1
    theory = math.sqrt((2 - 2 * corr) / 2) * stats.t.ppf(0.975, n - 1) / stats.t.ppf(0.975, 2 * (n - 1))
    rng = np.random.default_rng(5)
    widths = []
    for _ in range(2000):
        la, lb = _paired_normal(rng, n, 2.0, 2.2, sd, sd, corr)
        p = paired_ratio_interval(np.exp(la), np.exp(lb))
        q = independent_ratio_interval(np.exp(la), np.exp(lb))
        widths.append(math.log(p.high / p.low) / math.log(q.high / q.low))
    med = float(np.median(widths))
    assert med == pytest.approx(theory, rel=0.1)
    if corr > 0.5:
        assert med < 0.5  # pairing more than halves the interval here (theory 0.34)


def test_one_repeat_gives_no_interval_said_plainly():
    iv = mean_interval([4.2])
    assert iv.mean == 4.2 and math.isnan(iv.low) and math.isnan(iv.high)
    assert not iv.has_interval and iv.note == "1 repeat: no interval"
    r = paired_ratio_interval([1.0], [2.0])
    assert r.ratio == 0.5 and not r.has_interval and r.note == "1 repeat: no interval"
    assert ratio_verdict(r) == NO_VERDICT
    r = independent_ratio_interval([1.0, 1.2], [2.0], what=("run", "baseline"))
    assert not r.has_interval and "1 repeat of the baseline" in r.note


def test_zero_variance_gives_the_point():
    iv = mean_interval([3.0, 3.0, 3.0])
    assert (iv.low, iv.mean, iv.high, iv.std) == (3.0, 3.0, 3.0, 0.0)
    assert "zero spread" in iv.note
    r = paired_ratio_interval([0.3, 0.7, 1.1], [0.3, 0.7, 1.1])
    assert (r.low, r.ratio, r.high) == (1.0, 1.0, 1.0) and "zero spread" in r.note
    assert ratio_verdict(r) == NOT_DISTINGUISHABLE
    r = paired_ratio_interval([2.0, 3.0, 5.0, 7.0], [4.0, 6.0, 10.0, 14.0])
    assert r.low == r.ratio == r.high == pytest.approx(0.5, rel=1e-15)
    assert ratio_verdict(r) == BETTER
    r = independent_ratio_interval([5.0] * 3, [4.0] * 3)
    assert r.low == r.high == pytest.approx(1.25, rel=1e-15) and ratio_verdict(r) == WORSE


def test_identical_values_of_large_magnitude_give_exactly_one():
    x = np.array([1234.5678, 1234.9, 1301.25, 1188.0]) * 1e6
    r = paired_ratio_interval(x, x.copy())
    assert (r.low, r.ratio, r.high) == (1.0, 1.0, 1.0)


def test_non_finite_values_are_reported_not_averaged_away():
    iv = mean_interval([1.0, math.inf, 2.0])
    assert iv.mean == math.inf and not iv.has_interval
    assert iv.note.startswith("1 of 3 repeats not finite")
    iv = mean_interval([1.0, math.nan])
    assert math.isnan(iv.mean) and not iv.has_interval
    r = paired_ratio_interval([1.0, 2.0, math.nan], [1.0, 2.0, 3.0], what=("cffsir", "csir"))
    assert not r.has_interval and math.isnan(r.ratio)
    assert r.note.startswith("1 of 3 repeats of the cffsir not finite") and "csir not" not in r.note
    assert ratio_verdict(r) == NO_VERDICT


def test_non_positive_values_have_no_log_ratio():
    r = paired_ratio_interval([1.0, 0.0, 2.0], [1.0, 2.0, 3.0], what=("run", "baseline"))
    assert not r.has_interval and "1 of 3 repeats of the run <= 0" in r.note
    assert ratio_verdict(r) == NO_VERDICT


def test_empty_and_malformed_input():
    assert mean_interval([]).note == "no values"
    assert paired_ratio_interval([], []).note == "no values"
    with pytest.raises(ValueError, match="same length"):
        paired_ratio_interval([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="level"):
        mean_interval([1.0, 2.0], level=95)
    with pytest.raises(ValueError, match="1-D"):
        mean_interval([[1.0, 2.0]])


def test_verdict_from_the_interval_not_the_ratio():
    def r(ratio, low, high):
        return RatioInterval(5, ratio, 1.0, ratio, low, high)

    assert ratio_verdict(r(0.8, 0.7, 0.95)) == BETTER
    assert ratio_verdict(r(0.8, 0.5, 1.1)) == NOT_DISTINGUISHABLE  # ratio < 1, no verdict
    assert ratio_verdict(r(1.2, 1.05, 1.4)) == WORSE
    assert ratio_verdict(r(1.2, 0.9, 1.4)) == NOT_DISTINGUISHABLE
    assert ratio_verdict(r(0.8, math.nan, math.nan)) == NO_VERDICT


def test_holm_closed_form_and_family_wise_error_rate():
    # m = 4: sorted 0.005 <= 0.05/4, 0.01 <= 0.05/3, 0.03 > 0.05/2 stops; NaN is no test
    assert holm([0.01, 0.04, 0.03, 0.005, math.nan]).tolist() == [True, False, False, True, False]
    assert holm([]).tolist() == []
    # 50 true null hypotheses per family (t tests of 5 paired log ratios without a change):
    # the chance of any rejection in a family is at most 5 %, that of single tests 1 - 0.95^50
    rng = np.random.default_rng(17)
    families = 2000
    d = rng.normal(0.0, 0.1, (families, 50, 5))
    t = d.mean(axis=2) / (d.std(axis=2, ddof=1) / math.sqrt(5))
    p = 2 * stats.t.sf(np.abs(t), 4)
    any_single = int((p < 0.05).any(axis=1).sum())
    any_holm = sum(bool(holm(row).any()) for row in p)
    assert any_holm / families <= 0.05 + 4 * math.sqrt(0.05 * 0.95 / families)
    assert any_single / families == pytest.approx(1 - 0.95**50, abs=0.05)


def test_p_value_is_the_test_the_interval_inverts():
    rng = np.random.default_rng(4)
    for _ in range(200):
        la, lb = _paired_normal(rng, 6, 1.0, 1.02, 0.05, 0.05, 0.7)
        r = paired_ratio_interval(np.exp(la), np.exp(lb))
        assert r.p_value == pytest.approx(stats.ttest_rel(la, lb).pvalue, rel=1e-9)
        assert (r.p_value < 0.05) == (not r.low <= 1.0 <= r.high)
        u = independent_ratio_interval(np.exp(la), np.exp(lb))
        assert u.p_value == pytest.approx(stats.ttest_ind(la, lb, equal_var=False).pvalue, rel=1e-9)


def test_lower_bound_clips_without_losing_coverage():
    # an error measure with a large spread over 3 repeats: the t interval reaches below 0
    iv = mean_interval([1.0, 9.0, 0.5], lower_bound=0.0)
    raw = mean_interval([1.0, 9.0, 0.5])
    assert raw.low < 0 and iv.low == 0.0 and iv.high == raw.high and iv.mean == raw.mean
    assert iv.note.startswith(f"lower end {raw.low:.4g} raised to 0")
    assert mean_interval([4.0, 4.2], lower_bound=0.0).note == ""
    rng = np.random.default_rng(8)
    mu, hits = 1.0, 0
    for _ in range(DRAWS):
        x = rng.normal(mu, 1.5, 3)
        c = mean_interval(x, lower_bound=0.0)
        hits += c.low <= mu <= c.high
    lo, hi = binomial_band(0.95, DRAWS)
    assert lo <= hits / DRAWS <= hi


@pytest.mark.parametrize(
    "k, n, low, high",
    # Wilson score intervals at 95 % published by Newcombe (Statistics in Medicine 17:857, 1998,
    # Table I, method 3), to the 4 decimals printed there
    [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)],
)
def test_proportion_interval_is_the_published_wilson_interval(k, n, low, high):
    iv = proportion_interval([1.0] * k + [0.0] * (n - k))
    assert (iv.n, iv.mean) == (n, k / n)
    assert (round(iv.low, 4), round(iv.high, 4)) == (low, high)
    assert iv.note == f"{k} of {n} repeats: Wilson score interval of the fraction"


@pytest.mark.parametrize("n", [1, 2, 3, 5, 10])
def test_proportion_interval_inverts_the_score_test_and_stays_in_0_1(n):
    """The ends solve |p^ - p| = z sqrt(p (1 - p) / n) (root-found here, not the closed form),
    and lie in [0, 1], where the t interval of the same 0/1 values does not."""
    z = stats.norm.ppf(0.975)
    for k in range(n + 1):
        flags = np.r_[np.ones(k), np.zeros(n - k)]
        iv = proportion_interval(flags)
        p_hat = k / n

        def score(p, p_hat=p_hat):
            return abs(p_hat - p) - z * math.sqrt(p * (1.0 - p) / n)

        inside = min(max(p_hat, 1e-15), 1.0 - 1e-15)  # the score is negative there
        lo = 0.0 if k == 0 else brentq(score, 1e-15, inside)
        hi = 1.0 if k == n else brentq(score, inside, 1.0 - 1e-15)
        assert (iv.low, iv.high) == (pytest.approx(lo, abs=1e-12), pytest.approx(hi, abs=1e-12))
        assert 0.0 <= iv.low <= p_hat <= iv.high <= 1.0
        if 0 < k < n and n > 2:
            t = mean_interval(flags)
            assert iv.low > 0.0 and (t.low < 0.0 or t.high > 1.0 or iv.high < 1.0)
    assert proportion_interval(np.zeros(n)).low == 0.0 and proportion_interval(np.ones(n)).high == 1.0


def test_proportion_interval_refuses_values_that_are_not_flags():
    with pytest.raises(ValueError, match=r"flags must be 0 or 1, got \[0.5\]"):
        proportion_interval([1.0, 0.5, 0.0])
    assert proportion_interval([]).note == "no values"
    nan = proportion_interval([1.0, math.nan])
    assert math.isnan(nan.low) and "not finite" in nan.note
