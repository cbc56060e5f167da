"""The electrically adapted PIO (``pio_adapt``, estimators.electrical_adapt) against theory:
the forgetting least squares of R equals the batch weighted least squares computed here, a
planted R ramp is followed with the lag of the memory and recovered after it, the rebuilt model
and gains are those of the EDWM with that R, compiled and interpreted kernels agree."""

import numpy as np
import pytest

from estimators import _jit
from estimators.edwm import EDWMParams, discretize
from estimators.electrical_adapt import I_REF, W_REF, ElectricalAdaptFxEstimator, regression_rows
from estimators.observer import PIObserver
from estimators.pipeline import make_estimator

P = EDWMParams()
TS = 1e-3


def _inputs(N, seed=0):
    """Voltage [V] and force [N] of a drive: slow swings and a 3 Hz square wave (no random
    level every sample: the trapezoidal rule's error stays small)."""
    t = np.arange(N) * TS
    U = 60.0 + 40.0 * np.sin(2 * np.pi * 0.5 * t) + 10.0 * np.sign(np.sin(2 * np.pi * 3.1 * t))
    F = 300.0 + 200.0 * np.sin(2 * np.pi * 0.3 * t + seed)
    return U, F


def _simulate(U, F, R):
    """The EDWM with a winding resistance R[t] held over each sample (exact ZOH per sample)."""
    x = np.zeros(2)
    out = np.empty((len(U), 2))
    for t in range(len(U)):
        out[t] = x
        d = discretize(P.with_R(float(R[t])), TS)
        x = d.Ad @ x + d.Bd[:, 0] * U[t] + d.Dd[:, 0] * F[t]
    return out


def _run(est, U, y):
    R = np.empty(len(U))
    K = np.empty(len(U))
    fx = np.empty(len(U))
    for k in range(len(U)):
        fx[k] = est.update(float(U[k]), float(y[k, 0]), float(y[k, 1]))
        R[k], K[k] = est.R_hat, est.Ka_hat
    return fx, R, K


def _batch(U, y, beta, n0, adapt_ka, upto):
    """The weighted least squares with the datasheet prior over rows 0..upto-1, by lstsq on
    stacked rows sqrt(beta^(age)) [phi, y] and the prior rows sqrt(Lambda0) [I, theta0]."""
    yy, phi = regression_rows(U[: upto + 1], y[: upto + 1, 0], y[: upto + 1, 1], TS, P.L)
    wt = np.sqrt(beta ** np.arange(upto - 1, -1, -1, dtype=float))
    if adapt_ka:
        A = np.vstack([phi * wt[:, None], np.diag([np.sqrt(n0) * I_REF, np.sqrt(n0) * W_REF])])
        b = np.concatenate([yy * wt, [np.sqrt(n0) * I_REF * P.R, np.sqrt(n0) * W_REF * P.Ka]])
    else:
        A = np.vstack([phi[:, :1] * wt[:, None], [[np.sqrt(n0) * I_REF]]])
        b = np.concatenate([(yy - P.Ka * phi[:, 1]) * wt, [np.sqrt(n0) * I_REF * P.R]])
    return np.linalg.lstsq(A, b, rcond=None)[0]


@pytest.mark.parametrize("adapt_ka", [False, True])
@pytest.mark.parametrize("beta", [1.0, 0.999])
def test_recursion_equals_batch_least_squares(adapt_ka, beta):
    """R constant (hot winding, 0.4 Ohm against the datasheet's 0.25): the recursion's estimate
    after every row equals the batch weighted least squares of the same rows and prior."""
    U, F = _inputs(3000)
    y = _simulate(U, F, np.full(3000, 0.4))
    est = ElectricalAdaptFxEstimator(P, TS, beta=beta, adapt_ka=adapt_ka, prior_samples=3.0)
    _, R, K = _run(est, U, y)
    for upto in (50, 1000, 2999):
        theta = _batch(U, y, beta, 3.0, adapt_ka, upto)
        assert R[upto] == pytest.approx(theta[0], rel=1e-9)
        if adapt_ka:
            assert K[upto] == pytest.approx(theta[1], rel=1e-9)
        else:
            assert K[upto] == P.Ka
    assert est.rows_ == 2999


def test_planted_ramp_followed_with_the_memory_lag_and_recovered():
    """R ramps from 0.25 to 0.5 Ohm over 10 s, then stays. Exponential forgetting with memory
    tau = Ts / (1 - beta) follows a ramp of rate rho with the lag rho tau (the weighted mean age
    of its rows; the regressor's magnitude varies, so within 10 %: measured 0.0123 Ohm against
    0.0125); 5 memories after the ramp the estimate is the truth within 1e-3 (the rows of the
    ramp still weigh where the current was low, and the trapezoidal rule: measured 6e-4); the
    model in use follows within the rebuild tolerance; the force error is a tenth of the
    frozen model's."""
    N = 20000
    t = np.arange(N) * TS
    R = 0.25 * (1.0 + np.clip((t - 5.0) / 10.0, 0.0, 1.0))
    U, F = _inputs(N)
    y = _simulate(U, F, R)
    tau = 0.5
    # a weak prior (its pull is the batch test's): what remains is the recursion's own error
    est = ElectricalAdaptFxEstimator(P, TS, beta=1.0 - TS / tau, rebuild_tol=1e-3, prior_samples=1e-3)
    fx, Rh, _ = _run(est, U, y)
    rho = 0.025  # Ohm/s
    during = (t > 5.0 + 5 * tau) & (t < 15.0)
    lag = R[during] - Rh[during]
    assert np.median(lag) == pytest.approx(rho * tau, rel=0.1)
    after = t > 15.0 + 5 * tau
    np.testing.assert_allclose(Rh[after], R[after], rtol=1e-3)
    assert abs(est.R_model - R[-1]) <= 1.01e-3 * R[-1]
    # the force: the frozen datasheet model against the adapted one, after the ramp
    frozen = PIObserver.from_params(P, TS)
    f0 = np.array([frozen.update(float(U[k]), (float(y[k, 0]), float(y[k, 1]))) for k in range(N)])
    err_adapt = np.sqrt(np.mean((fx[1:] - F[:-1])[after[1:]] ** 2))
    err_frozen = np.sqrt(np.mean((f0[1:] - F[:-1])[after[1:]] ** 2))
    assert err_adapt < 0.1 * err_frozen


def test_rebuilt_model_is_the_edwm_with_the_estimated_R():
    """Each rebuild gives the observer the ZOH EDWM with R = R_model and the gains of
    ``PIObserver.from_params`` for it (scipy's expm and the Python design, independent of the
    kernel's Taylor series and closed-form design)."""
    U, F = _inputs(4000)
    y = _simulate(U, F, np.full(4000, 0.35))
    poles = (-40.0, -40.0, -160.0)
    est = ElectricalAdaptFxEstimator(P, TS, beta=0.999, poles=poles, kp_scale=0.7)
    _run(est, U, y)
    assert est.models_accepted_ > 0 and est.models_rejected_ == 0
    ref = PIObserver.from_params(P.with_R(est.R_model), TS, poles=poles, kp_scale=0.7)
    obs = est.observer
    np.testing.assert_allclose(obs.Ad, ref.Ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(obs.Bd, ref.Bd, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(obs.Dd, ref.Dd, rtol=1e-12, atol=1e-15)
    for name in ("Kg", "Ki", "Kp"):
        np.testing.assert_allclose(getattr(obs.gains, name), getattr(ref.gains, name), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        np.sort_complex(est.eigenvalues()), np.sort_complex(np.linalg.eigvals(ref.Ad)), rtol=1e-12
    )


@pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not available")
def test_compiled_equals_interpreted():
    U, F = _inputs(3000)
    y = _simulate(U, F, np.linspace(0.25, 0.4, 3000))
    fast = ElectricalAdaptFxEstimator(P, TS, beta=0.999, adapt_ka=True)
    slow = ElectricalAdaptFxEstimator(P, TS, beta=0.999, adapt_ka=True)
    slow._kstep = _jit.interpreted().electrical_sample
    a = _run(fast, U, y)
    b = _run(slow, U, y)
    assert fast._kstep is not _jit.interpreted().electrical_sample
    for x, z in zip(a, b):
        np.testing.assert_allclose(x, z, rtol=1e-12, atol=1e-9)
    assert fast.models_accepted_ == slow.models_accepted_ > 0


def test_nan_samples_skip_a_row_and_keep_the_estimate():
    U, F = _inputs(600)
    y = _simulate(U, F, np.full(600, 0.3))
    est = make_estimator("pio_adapt", TS, params=P, nonfinite="skip", beta=0.999)
    for k in range(600):
        i = float("nan") if k in (200, 201) else float(y[k, 0])
        assert np.isfinite(est.update(float(U[k]), i, float(y[k, 1])))
    # rows: 599 pairs, less the two pairs with a NaN sample and the pair broken after them
    assert est.rows_ == 599 - 3


@pytest.mark.parametrize(
    "kw, word",
    [
        ({"beta": 0.0}, "beta"),
        ({"beta": 1.5}, "beta"),
        ({"prior_samples": 0.0}, "prior_samples"),
        ({"rebuild_tol": -1.0}, "rebuild_tol"),
        ({"update_every": 0}, "update_every"),
        ({"adapt_ka": "yes"}, "adapt_ka"),
        ({"beta": float("nan")}, "beta"),
    ],
)
def test_bad_hyperparameters_are_named(kw, word):
    with pytest.raises(ValueError, match=word):
        ElectricalAdaptFxEstimator(P, TS, **kw)


def test_factory_needs_params_and_refuses_unknown_keywords():
    with pytest.raises(ValueError, match="params"):
        make_estimator("pio_adapt", TS)
    with pytest.raises(ValueError, match="window"):
        make_estimator("pio_adapt", TS, params=P, window=100)
