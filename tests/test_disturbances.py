"""Disturbance generators: stated statistics, reproducibility, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbench.sim.disturbances import (
    CASES,
    DisturbanceCase,
    DisturbanceError,
    InterferenceParams,
    channel_rng,
    interference,
    make_disturbance,
)

DT = 1e-3


def test_clean_is_zero():
    d = DisturbanceCase("clean").generate(1000, DT, 10.0, channel_rng(1, "clean", "i_FL"))
    np.testing.assert_array_equal(d, np.zeros(1000))


def test_noise_mean_and_rms_ratio():
    n, ref, level = 400_000, 30.0, 0.05
    d = DisturbanceCase("noise", level).generate(n, DT, ref, channel_rng(3, "noise", "i_FL"))
    sigma = level * ref
    # sample mean ~ N(0, sigma^2/n): 5 standard errors
    assert abs(d.mean()) < 5 * sigma / math.sqrt(n)
    # RMS ratio: relative standard error of the RMS of n Gaussians is 1/sqrt(2n) (about 0.1 %)
    assert np.sqrt(np.mean(d**2)) / ref == pytest.approx(level, rel=5 / math.sqrt(2 * n))
    # white: lag-1 autocorrelation ~ N(0, 1/n)
    r1 = np.corrcoef(d[:-1], d[1:])[0, 1]
    assert abs(r1) < 5 / math.sqrt(n)


def test_same_seed_bit_identical_and_other_seed_differs():
    case = DisturbanceCase("interference")
    refs = {"U_FL": 50.0, "i_FL": 30.0}
    a = make_disturbance(case, refs, 5000, DT, seed=11)
    b = make_disturbance(case, refs, 5000, DT, seed=11)
    c = make_disturbance(case, refs, 5000, DT, seed=12)
    for ch in refs:
        assert a[ch].tobytes() == b[ch].tobytes()
        assert not np.array_equal(a[ch], c[ch])
    # independent streams per channel (not a scaled copy)
    na = make_disturbance(DisturbanceCase("noise"), {"x": 1.0, "y": 1.0}, 100_000, DT, seed=5)
    assert abs(np.corrcoef(na["x"], na["y"])[0, 1]) < 5 / math.sqrt(100_000)


def test_spike_rate_and_heights():
    p = InterferenceParams(spike_rate=20.0, spike_min=2.0, spike_max=5.0, burst_rate=0.0, offset_rate=0.0)
    n, a = 1_000_000, 1.5  # 1000 s
    d = interference(n, DT, a, p, np.random.default_rng(0))
    spikes = np.flatnonzero(d)
    expected = p.spike_rate * n * DT  # 20000, Poisson-like sd ~ 141
    assert abs(spikes.size - expected) < 5 * math.sqrt(expected)
    h = np.abs(d[spikes])
    assert h.min() >= p.spike_min * a - 1e-12 and h.max() <= p.spike_max * a + 1e-12
    # symmetric signs, so zero mean in expectation
    assert abs(np.mean(np.sign(d[spikes]))) < 5 / math.sqrt(spikes.size)


def test_burst_coverage_matches_poisson_coverage():
    p = InterferenceParams(spike_rate=0.0, burst_rate=0.5, burst_min_s=0.02, burst_max_s=0.1, offset_rate=0.0)
    n = 2_000_000  # 2000 s, about 1000 bursts
    d = interference(n, DT, 1.0, p, np.random.default_rng(1))
    frac = np.mean(d != 0)
    mean_len = 0.5 * (p.burst_min_s + p.burst_max_s)
    expected = 1 - math.exp(-p.burst_rate * mean_len)  # coverage of a Poisson process of intervals
    assert frac == pytest.approx(expected, rel=0.15)
    # inside bursts: zero-mean noise of sd burst_sigma * a
    inside = d[d != 0]
    assert np.std(inside) == pytest.approx(p.burst_sigma, rel=0.05)


def test_offsets_bounded_piecewise_constant_and_start_at_zero():
    p = InterferenceParams(spike_rate=0.0, burst_rate=0.0, offset_rate=0.5, offset_max=1.0)
    n, a = 2_000_000, 2.0
    d = interference(n, DT, a, p, np.random.default_rng(2))
    assert np.max(np.abs(d)) <= p.offset_max * a
    jumps = np.count_nonzero(np.diff(d))
    expected = p.offset_rate * n * DT
    assert abs(jumps - expected) < 5 * math.sqrt(expected)
    first_jump = np.flatnonzero(np.diff(d))[0]
    assert np.all(d[: first_jump + 1] == d[0])
    # uniform in [-a, a]: RMS a/sqrt(3) (time-weighted; about 1000 segments)
    assert np.sqrt(np.mean(d**2)) == pytest.approx(a * p.offset_max / math.sqrt(3), rel=0.1)


def test_interference_level_scales_linearly():
    case = DisturbanceCase("interference", level=0.05)
    d1 = case.generate(10_000, DT, 10.0, channel_rng(4, "interference", "w"))
    d2 = case.generate(10_000, DT, 20.0, channel_rng(4, "interference", "w"))
    np.testing.assert_allclose(d2, 2 * d1, rtol=1e-12, atol=0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"spike_rate": -1.0}, "spike_rate"),
        ({"spike_min": 3.0, "spike_max": 2.0}, "spike_min <= spike_max"),
        ({"burst_min_s": 0.0}, "burst_min_s"),
    ],
    ids=["negative-rate", "spike-range", "burst-range"],
)
def test_bad_interference_params(kwargs, match):
    with pytest.raises(DisturbanceError, match=match):
        InterferenceParams(**kwargs)


def test_bad_case_and_unknown_key():
    with pytest.raises(DisturbanceError, match=r"unknown disturbance case 'noisy'.*clean"):
        DisturbanceCase("noisy")
    with pytest.raises(DisturbanceError, match=r"unknown key 'spikes'; valid keys: \[.*\(did you mean .*'spike_rate'"):
        InterferenceParams.from_mapping({"spikes": 3})
    with pytest.raises(DisturbanceError, match=r"\[x\]\.spike_rate: expected float, got 'often' \(mean number"):
        InterferenceParams.from_mapping({"spike_rate": "often"}, "[x]")
    with pytest.raises(DisturbanceError, match=r"\[x\]: must be a table, got 3"):
        InterferenceParams.from_mapping(3, "[x]")
    # every problem at once, each with its unit and range; the order of a pair once the values are numbers
    with pytest.raises(DisturbanceError, match=r"burst_rate: expected a number >= 0 1/s, got -1.*; .*offset_max"):
        InterferenceParams.from_mapping({"burst_rate": -1, "offset_max": "big"})
    with pytest.raises(DisturbanceError, match=r"\[x\]: interference parameters need spike_min <= spike_max, got 6.0"):
        InterferenceParams.from_mapping({"spike_min": 6}, "[x]")
    assert InterferenceParams.from_mapping({"spike_rate": 4}) == InterferenceParams(spike_rate=4.0)
    with pytest.raises(DisturbanceError, match="too high"):
        interference(10, 0.1, 1.0, InterferenceParams(spike_rate=20.0), np.random.default_rng(0))
    assert CASES == ("clean", "noise", "interference")
