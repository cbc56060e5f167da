"""Recursive least squares and instrumental variables on x+ = A x + B u (states measured), and
the common prefilter: planted parameters, batch formulas, consistency under output noise."""

import numpy as np
import pytest
from est_helpers import edwm_io, rel_err, simulate_lti
from scipy.signal import butter, lfilter

from estimators.errors import NotReadyError
from estimators.least_squares import RecursiveIV, RecursiveLeastSquares, batch_iv, batch_ls
from estimators.prefilter import CommonLowPass

A2 = np.array([[0.9, 0.15], [-0.1, 0.8]])
B2 = np.array([[1.0, 0.3], [0.0, 0.7]])


def _system(N, seed, noise=0.0):
    """White inputs, states measured with white output noise of std ``noise``."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((N, 2))
    x = simulate_lti(A2, B2, np.eye(2), np.zeros((2, 2)), u)
    return u, x + noise * rng.standard_normal(x.shape)


def _feed(rec, u, y):
    for t in range(len(u)):
        rec.update(u[t], y[t])
    return rec


@pytest.mark.parametrize("cls", [RecursiveLeastSquares, RecursiveIV])
@pytest.mark.parametrize("beta", [1.0, 0.99])
def test_planted_parameters_recovered_noise_free(cls, beta):
    u, y = _system(600, seed=1)
    rec = _feed(cls(2, 2, beta=beta), u, y)
    np.testing.assert_allclose(rec.model().A, A2, atol=1e-9)
    np.testing.assert_allclose(rec.model().B, B2, atol=1e-9)
    np.testing.assert_array_equal(rec.model().C, np.eye(2))


def test_planted_edwm_recovered_by_both():
    u, y, d = edwm_io(1500, seed=2)
    su, sy = np.abs(u).max(0), np.abs(y).max(0)  # scaled, as the pipeline feeds them
    for cls in (RecursiveLeastSquares, RecursiveIV):
        m = _feed(cls(2, 2), u / su, y / sy).model()
        A = m.A * sy[:, None] / sy[None, :]
        B = m.B * sy[:, None] / su[None, :]
        np.testing.assert_allclose(A, d.Ad, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(B, np.hstack([d.Bd, d.Dd]), rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("beta", [1.0, 0.995])
def test_rls_recursion_equals_batch(beta):
    u, y = _system(3000, seed=3, noise=0.3)
    rec = _feed(RecursiveLeastSquares(2, 2, beta=beta, delta=1e3), u, y)
    ref = batch_ls(u, y, beta=beta, delta=1e3)
    assert rel_err(rec.Theta, ref) < 1e-9
    assert rec.rows_ == 2999


@pytest.mark.parametrize("beta,lag", [(1.0, 1), (0.995, 1), (0.995, 3)])
def test_riv_recursion_equals_batch(beta, lag):
    u, y = _system(3000, seed=4, noise=0.3)
    rec = _feed(RecursiveIV(2, 2, beta=beta, iv_lag=lag, delta=1e3), u, y)
    ref = batch_iv(u, y, beta=beta, iv_lag=lag, delta=1e3)
    assert rel_err(rec.Theta, ref) < 1e-9
    assert rec.rows_ == 3000 - 1 - lag


def test_iv_is_consistent_under_white_output_noise_where_least_squares_is_biased():
    """Errors in variables: with white noise on the measured states, least squares converges to
    a biased A (the noise is in the regressor and in the equation error); the instruments
    [y(t-1); u(t)] are uncorrelated with the noise, so the IV error falls as 1/sqrt(N)."""
    errs_ls, errs_iv = [], []
    for N in (12_500, 200_000):
        u, y = _system(N, seed=5, noise=0.5)
        errs_ls.append(np.abs(batch_ls(u, y)[:, :2] - A2).max())
        errs_iv.append(np.abs(batch_iv(u, y)[:, :2] - A2).max())
    assert min(errs_ls) > 0.05  # biased: does not fall with N
    assert errs_ls[1] > 0.8 * errs_ls[0]
    assert errs_iv[1] < 0.02  # consistent
    assert errs_iv[1] < 0.5 * errs_iv[0]  # 16x the data: about 4x smaller


def test_breaks_drop_rows_and_instruments_across_them():
    u1, y1 = _system(400, seed=6, noise=0.1)
    u2, y2 = _system(300, seed=7, noise=0.1)
    for cls, kw in ((RecursiveLeastSquares, {}), (RecursiveIV, {"iv_lag": 2})):
        rec = _feed(cls(2, 2, delta=1e3, **kw), u1, y1)
        rec.break_sequence()
        _feed(rec, u2, y2)
        lag = kw.get("iv_lag", 0)
        assert rec.rows_ == (400 - 1 - lag) + (300 - 1 - lag)
        # the two runs' normal equations summed (prior weight 1/delta, no forgetting)
        if cls is RecursiveLeastSquares:
            X = np.vstack([np.hstack([y1[:-1], u1[:-1]]), np.hstack([y2[:-1], u2[:-1]])])
            T = np.vstack([y1[1:], y2[1:]])
            ref = np.linalg.solve(X.T @ X + np.eye(4) / 1e3, X.T @ T).T
            assert rel_err(rec.Theta, ref) < 1e-9


def test_not_ready_errors_and_options():
    rec = RecursiveLeastSquares(2, 2)
    with pytest.raises(NotReadyError, match="regression rows"):
        rec.model()
    with pytest.raises(ValueError, match="u_t must have shape"):
        rec.update([1.0, 2.0, 3.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        rec.update([np.nan, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="iv_lag"):
        RecursiveIV(2, 2, iv_lag=0)
    with pytest.raises(ValueError, match="delta"):
        RecursiveLeastSquares(2, 2, delta=0.0)
    skip = RecursiveLeastSquares(1, 1, nonfinite="skip")
    skip.update([1.0], [0.0])
    skip.update([np.inf], [0.0])
    assert skip.n_skipped_ == 1 and skip.rows_ == 0


# ------------------------------------------------------------------------------- prefilter
def test_prefilter_is_the_second_order_butterworth():
    rng = np.random.default_rng(8)
    x = rng.standard_normal((2000, 3))
    f = CommonLowPass(25.0, 1e-3, 3)
    got = np.array([f(row) for row in x])
    b, a = butter(2, 25.0, fs=1000.0)
    np.testing.assert_allclose(got, lfilter(b, a, x, axis=0), rtol=1e-10, atol=1e-12)
    f.reset()
    np.testing.assert_allclose(np.array([f(row) for row in x[:50]]), got[:50], rtol=0, atol=0)


def test_prefilter_gain_one_at_dc_and_one_over_sqrt2_at_the_cutoff():
    fc, Ts = 10.0, 1e-3
    t = np.arange(20000) * Ts
    f = CommonLowPass(fc, Ts, 2)
    out = np.array([f((1.0, np.sin(2 * np.pi * fc * tk))) for tk in t])
    assert out[-1, 0] == pytest.approx(1.0, abs=1e-12)
    amp = np.abs(out[-5000:, 1]).max()
    # bilinear transform with the cutoff prewarped: exactly -3 dB at fc (sampled sine)
    assert amp == pytest.approx(1.0 / np.sqrt(2.0), rel=1e-3)


@pytest.mark.parametrize("fc", [0.0, -1.0, 500.0, float("nan")])
def test_prefilter_cutoff_checked(fc):
    with pytest.raises(ValueError, match="cutoff"):
        CommonLowPass(fc, 1e-3, 2)


def test_prefilter_steady_start():
    f = CommonLowPass(10.0, 1e-3, 2)
    f.reset((3.0, -7.0))
    for _ in range(5):
        out = f((3.0, -7.0))
        np.testing.assert_allclose(out, [3.0, -7.0], rtol=1e-14)  # no start transient
    with pytest.raises(ValueError, match="steady must have 2 values"):
        f.reset((1.0,))
