"""Measurement noise from identification data (estimators.noise): a planted covariance is
recovered from the one-step residuals of the model, whatever the process noise."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.edwm import EDWMParams, discretize
from estimators.noise import residual_noise_std


def _simulate(meas_std, process_std, n=60000, seed=0, runs=3):
    rng = np.random.default_rng(seed)
    d = discretize(EDWMParams(), 1e-3)
    U = np.repeat(rng.choice([20.0, 60.0], n // 50), 50)[:n]
    F = np.cumsum(rng.standard_normal(n)) + 300.0
    seg = np.repeat(np.arange(runs), n // runs)
    x = np.zeros((n, 2))
    Bd, Dd = d.Bd.ravel(), d.Dd.ravel()
    for t in range(n - 1):
        if seg[t + 1] != seg[t]:
            x[t + 1] = 0.0  # a new run from standstill
            continue
        x[t + 1] = d.Ad @ x[t] + Bd * U[t] + Dd * F[t] + process_std * rng.standard_normal(2)
    y = x + np.asarray(meas_std) * rng.standard_normal((n, 2))
    return d, y, U, F, seg


@pytest.mark.parametrize(
    "meas_std, process_std",
    [((0.5, 0.2), (0.0, 0.0)), ((2.0, 3.0), (0.3, 0.05)), ((0.05, 0.01), (0.0, 0.0))],
    ids=["noise", "with-process-noise", "small"],
)
def test_a_planted_measurement_noise_is_recovered(meas_std, process_std):
    d, y, U, F, seg = _simulate(meas_std, np.asarray(process_std))
    est = residual_noise_std(d.Ad, d.Bd, d.Dd, y, U, F, seg)
    # standard error of a lag-one covariance over 60000 samples: a few percent
    np.testing.assert_allclose(est, meas_std, rtol=0.06)


def test_without_measurement_noise_the_floor_is_returned():
    d, y, U, F, seg = _simulate((0.0, 0.0), np.array([0.1, 0.01]), n=6000)
    est = residual_noise_std(d.Ad, d.Bd, d.Dd, y, U, F, seg, floor=1e-3)
    r = y[1:] - y[:-1] @ d.Ad.T - np.outer(U[:-1], d.Bd.ravel()) - np.outer(F[:-1], d.Dd.ravel())
    assert np.all(est > 0) and np.all(est < 0.2 * np.sqrt(np.mean(r**2, axis=0)))


def test_bad_input_is_refused_with_the_argument_named():
    d = discretize(EDWMParams(), 1e-3)
    y = np.zeros((100, 2))
    with pytest.raises(ValueError, match=r"y must be \(N, 2\)"):
        residual_noise_std(d.Ad, d.Bd, d.Dd, y[:, :1], np.zeros(100), np.zeros(100))
    with pytest.raises(ValueError, match="must be finite"):
        residual_noise_std(d.Ad, d.Bd, d.Dd, y + np.nan, np.zeros(100), np.zeros(100))
    with pytest.raises(ValueError, match="at least 10 pairs"):
        residual_noise_std(d.Ad, d.Bd, d.Dd, y[:8], np.zeros(8), np.zeros(8))
