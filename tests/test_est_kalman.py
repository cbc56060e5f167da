"""Kalman baseline: consistency (NEES, NIS) on data drawn from its own model."""

import numpy as np
import pytest
from est_helpers import TS, assert_nonfinite_policy
from scipy.stats import chi2

from estimators.edwm import EDWMParams, discretize
from estimators.kalman import FxKalmanFilter

P = EDWMParams()
KW = dict(meas_std=(2.0, 0.05), process_std=(0.5, 0.01), fx_rate_std=3000.0, fx0=500.0, fx0_std=200.0)


def _monte_carlo(M=40, T=250, seed=0):
    d = discretize(P, TS)
    rng = np.random.default_rng(seed)
    probe = FxKalmanFilter.from_params(P, TS, **KW)
    Q, R, F, G = probe.Q, probe.R, probe.F, probe.Gu
    nees = np.empty((M, T - 1))
    nis = []
    for mc in range(M):
        kf = FxKalmanFilter(d.Ad, d.Bd, d.Dd, TS, **KW)
        z = np.array([50.0, 20.0, rng.normal(500.0, 200.0)])
        for t in range(T):
            U = 120.0 + 10.0 * np.sin(0.02 * t)
            y = z[:2] + rng.multivariate_normal(np.zeros(2), R)
            kf.update(U, y)
            if t > 0:
                nis.append(kf.nis)
            z = F @ z + G * U + rng.multivariate_normal(np.zeros(3), Q)
            if t < T - 1:
                err = z - kf.z  # predicted estimate against the truth at t+1
                nees[mc, t] = err @ np.linalg.solve(kf.Pz, err)
    return nees, np.array(nis)


def test_kalman_is_consistent_nees_and_nis():
    M = 40
    nees, nis = _monte_carlo(M=M)
    avg = nees.mean(axis=0)  # per time: chi2(3 M) / M if consistent
    lo, hi = chi2.ppf([0.025, 0.975], 3 * M) / M
    inside = np.mean((avg > lo) & (avg < hi))
    assert inside > 0.88  # 95 % expected
    assert nees.mean() == pytest.approx(3.0, abs=0.15)
    # NIS: mean 2 (2 outputs); innovations are white so the mean is tight
    assert nis.mean() == pytest.approx(2.0, abs=0.1)


def test_kalman_recovers_constant_force_noise_free():
    d = discretize(P, TS)
    kf = FxKalmanFilter(d.Ad, d.Bd, d.Dd, TS, fx0=0.0, fx0_std=2000.0)
    x = np.zeros(2)
    for t in range(1500):
        U = 120.0 + 10.0 * np.sin(0.01 * t)
        fx = kf.update(U, x)
        x = d.Ad @ x + d.Bd[:, 0] * U + d.Dd[:, 0] * 800.0
    assert fx == pytest.approx(800.0, rel=1e-4)
    Pz = kf.Pz
    np.testing.assert_array_equal(Pz, Pz.T)
    assert np.all(np.linalg.eigvalsh(Pz) > 0)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(meas_std=(0.0, 1.0)), "meas_std must be > 0"),
        (dict(process_std=(1.0,)), "process_std must be 2 finite values"),
        (dict(fx_rate_std=-1.0), "fx_rate_std must be finite and >= 0"),
        (dict(nonfinite="ignore"), "nonfinite must be 'raise' or 'skip'"),
        (dict(fx_rate_std="fast"), r"fx_rate_std must be a finite number \[N/sqrt\(s\)\], got 'fast'"),
        (dict(fx0=float("nan")), r"fx0 must be a finite number \[N\], got nan"),
        (dict(fx0_std=None), r"fx0_std must be a finite number \[N\], got None"),
    ],
)
def test_kalman_bad_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        FxKalmanFilter.from_params(P, TS, **kw)


def test_kalman_nonfinite_policy():
    assert_nonfinite_policy(lambda **options: FxKalmanFilter.from_params(P, TS, **options), "Pz")
