"""Kernels of the fixed-model filters (estimators._filter_kernels): compiled == interpreted bit
for bit, and both equal the filters' matrix equations written independently with numpy."""

import numpy as np
import pytest
from est_helpers import TS, simulate_edwm_scalar

from estimators import _jit
from estimators.edwm import EDWMParams
from estimators.kalman import FxKalmanFilter
from estimators.observer import PIObserver

P = EDWMParams()


def _data(N=1500, seed=3, nan_at=(400, 401, 1100)):
    """The EDWM's response to a random binary voltage and a Gaussian force, measured with noise
    and with NaN currents at ``nan_at``: float lists U, i, w."""
    rng = np.random.default_rng(seed)
    U = 100.0 + 20.0 * np.sign(rng.standard_normal(N))
    F = 500.0 + 100.0 * rng.standard_normal(N)
    y = simulate_edwm_scalar(P, TS, U, F)
    y += 0.05 * rng.standard_normal(y.shape)
    y[list(nan_at), 0] = np.nan
    return U.tolist(), y[:, 0].tolist(), y[:, 1].tolist()


def _pair(make):
    fast, slow = make(), make()
    slow._kstep = getattr(_jit.interpreted(), "kalman_step" if isinstance(slow, FxKalmanFilter) else "pio_step")
    return fast, slow


@pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not installed or FXBENCH_NO_NUMBA set")
@pytest.mark.parametrize("kind", ["pio", "classic", "kalman"])
def test_compiled_and_interpreted_steps_agree_bit_for_bit(kind):
    def make():
        if kind == "kalman":
            return FxKalmanFilter.from_params(P, TS, nonfinite="skip")
        return PIObserver.from_params(P, TS, improved=kind == "pio", nonfinite="skip")

    fast, slow = _pair(make)
    U, i, w = _data()
    a = [fast._update2(U[k], i[k], w[k]) for k in range(len(U))]
    b = [slow._update2(U[k], i[k], w[k]) for k in range(len(U))]
    assert _jit.kernels().compiled
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(fast._s, slow._s)
    assert fast.n_skipped_ == slow.n_skipped_ == 3


def test_observer_step_is_the_observer_equations():
    """Fx^ = q + Kp e, x^+ = Ad x^ + Bd U + Dd Fx^ + Kg e, q+ = q + Ki e (matrix form)."""
    obs = PIObserver.from_params(P, TS, kp_scale=0.5)
    g = obs.gains
    U, i, w = _data(nan_at=())
    x, q = np.array([i[0], w[0]]), 0.0
    worst = 0.0
    for k in range(len(U)):
        y = np.array([i[k], w[k]])
        e = y - x
        fx = q + g.Kp @ e
        x = obs.Ad @ x + obs.Bd * U[k] + obs.Dd * fx + g.Kg @ e
        q = q + g.Ki @ e
        got = obs.update(U[k], (i[k], w[k]))
        worst = max(worst, abs(got - fx) / max(abs(fx), 1.0))
    assert worst < 1e-10
    np.testing.assert_allclose(obs.x_hat, x, rtol=1e-12)
    assert obs.q == pytest.approx(q, rel=1e-10)


def test_kalman_step_is_the_kalman_equations():
    """K = P H^T (H P H^T + R)^-1, z += K nu, P = (I - K H) P (I - K H)^T + K R K^T, then
    z = F z + G U, P = F P F^T + Q (matrix form, first sample initialising i, w)."""
    kf = FxKalmanFilter.from_params(P, TS, fx_rate_std=600.0)
    F, G, H, Q, R = kf.F, kf.Gu, kf.Hm, kf.Q, kf.R
    U, i, w = _data(nan_at=())
    z = np.array([i[0], w[0], kf.fx0])
    Pm = np.diag([R[0, 0], R[1, 1], kf.fx0_std**2])
    worst = 0.0
    for k in range(len(U)):
        if k > 0:
            nu = np.array([i[k], w[k]]) - H @ z
            S = H @ Pm @ H.T + R
            K = Pm @ H.T @ np.linalg.inv(S)
            z = z + K @ nu
            A = np.eye(3) - K @ H
            Pm = A @ Pm @ A.T + K @ R @ K.T
        fx = z[2]
        z = F @ z + G * U[k]
        Pm = F @ Pm @ F.T + Q
        got = kf.update(U[k], (i[k], w[k]))
        worst = max(worst, abs(got - fx) / max(abs(fx), 1.0))
    assert worst < 1e-9
    np.testing.assert_allclose(kf.z, z, rtol=1e-9)
    np.testing.assert_allclose(kf.Pz, Pm, rtol=1e-8)
