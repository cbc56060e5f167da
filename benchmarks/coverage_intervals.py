"""Coverage of candidate 95 % intervals over 2..10 repeats: the evidence behind the choice in
testbench/report/intervals.py (Student t for means, the log ratio for paired ratios).

Prints, per number of repeats n, the measured coverage (fraction of simulated campaigns whose
interval contains the true value) of

* the mean: Student t and the percentile bootstrap (1000 resamples), for normal repeats and for
  skewed (log-normal) repeats;
* the paired ratio of two error measures: the log-ratio interval of the testbench and Fieller's
  interval for the ratio of arithmetic means (with how often Fieller's is unbounded), for normal
  repeats with a 5 % and a 20 % spread, correlation 0.8 between the pair.

Usage: ``python benchmarks/coverage_intervals.py [--draws 20000]``. Seeded: the figures are
reproducible. A coverage figure from D draws has a binomial standard error of about
sqrt(0.95 * 0.05 / D) (0.0015 for D = 20000).
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy import stats

from testbench.report.intervals import paired_ratio_interval


def t_mean_coverage(x: np.ndarray, mu: float) -> float:
    """Coverage of the Student t interval of the mean, rows of ``x`` as campaigns."""
    n = x.shape[1]
    m, s = x.mean(1), x.std(1, ddof=1)
    h = stats.t.ppf(0.975, n - 1) * s / math.sqrt(n)
    return float(np.mean((m - h <= mu) & (mu <= m + h)))


def bootstrap_mean_coverage(x: np.ndarray, mu: float, rng: np.random.Generator, resamples: int = 1000) -> float:
    """Coverage of the percentile bootstrap interval of the mean."""
    n = x.shape[1]
    hits = 0
    for row in x:
        means = row[rng.integers(0, n, (resamples, n))].mean(1)
        lo, hi = np.quantile(means, [0.025, 0.975])
        hits += lo <= mu <= hi
    return hits / x.shape[0]


def fieller_paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Fieller's interval for mean(a) / mean(b), paired; (-inf, inf) when unbounded."""
    n = a.size
    q = stats.t.ppf(0.975, n - 1) ** 2 / n
    c = np.cov(a, b)
    ma, mb = a.mean(), b.mean()
    A, B, C = mb * mb - q * c[1, 1], ma * mb - q * c[0, 1], ma * ma - q * c[0, 0]
    if A <= 0:
        return -math.inf, math.inf
    root = math.sqrt(max(B * B - A * C, 0.0))
    return (B - root) / A, (B + root) / A


def ratio_coverage(n: int, spread: float, draws: int, rng: np.random.Generator) -> tuple[float, float, float]:
    """(log-ratio coverage, Fieller coverage, Fieller unbounded fraction) of mu_a / mu_b."""
    mu_a, mu_b, corr = 8.0, 10.0, 0.8
    sa, sb = spread * mu_a, spread * mu_b
    cov = [[sa * sa, corr * sa * sb], [corr * sa * sb, sb * sb]]
    hits_log = hits_f = unbounded = 0
    for _ in range(draws):
        x = rng.multivariate_normal([mu_a, mu_b], cov, size=n)
        a, b = np.abs(x[:, 0]), np.abs(x[:, 1])
        iv = paired_ratio_interval(a, b)
        hits_log += iv.low <= 0.8 <= iv.high
        lo, hi = fieller_paired(a, b)
        hits_f += lo <= 0.8 <= hi
        unbounded += math.isinf(hi)
    return hits_log / draws, hits_f / draws, unbounded / draws


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=20000, help="simulated campaigns per row")
    args = parser.parse_args()
    rng = np.random.default_rng(2026)
    d = args.draws
    print(f"coverage of nominal 95 % intervals, {d} simulated campaigns per figure (bootstrap: {min(d, 2000)})")
    print("mean over n repeats: Student t | percentile bootstrap")
    for name, gen, mu in (
        ("normal", lambda s: rng.normal(10.0, 1.0, s), 10.0),
        ("log-normal sigma=0.5", lambda s: rng.lognormal(0.0, 0.5, s), math.exp(0.125)),
    ):
        for n in range(2, 11):
            x = gen((d, n))
            print(
                f"  {name:22s} n={n:2d}  t {t_mean_coverage(x, mu):.3f}  bootstrap "
                f"{bootstrap_mean_coverage(x[:2000], mu, rng):.3f}"
            )
    print("paired ratio mu_a/mu_b (normal repeats, correlation 0.8): log ratio | Fieller | Fieller unbounded")
    for spread in (0.05, 0.20):
        for n in (2, 3, 5, 10):
            log_c, f_c, unb = ratio_coverage(n, spread, min(d, 5000), rng)
            print(f"  spread {spread:4.0%} n={n:2d}  log ratio {log_c:.3f}  Fieller {f_c:.3f}  unbounded {unb:.3f}")


if __name__ == "__main__":
    main()
