"""PI observers on the exact EDWM: pole placement, step/ramp/sine error theory, speed."""

import numpy as np
import pytest
from est_helpers import TS, assert_nonfinite_policy, simulate_edwm_scalar

from estimators.edwm import EDWMParams, continuous_matrices, discretize
from estimators.errors import ObserverDesignError
from estimators.observer import DEFAULT_POLES, PIObserver, design_gains

P = EDWMParams()


def _run(obs, U, y):
    return np.array([obs.update(U[t], y[t]) for t in range(len(U))])


def _voltage(N, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(N) * TS
    return 120.0 + 20.0 * np.sin(2 * np.pi * 3 * t) + 5.0 * rng.standard_normal(N)


@pytest.mark.parametrize("improved", [False, True], ids=["classic", "improved"])
@pytest.mark.parametrize(
    "poles", [DEFAULT_POLES, (-40 + 30j, -40 - 30j, -500.0), (-20.0, -90.0, -300.0)], ids=["default", "complex", "real"]
)
def test_error_eigenvalues_are_the_requested_poles(improved, poles):
    d = discretize(P, TS)
    g = design_gains(d.Ad, d.Dd, TS, poles, improved=improved)
    want = np.exp(np.array(poles, dtype=complex) * TS)
    np.testing.assert_allclose(
        np.sort_complex(g.error_eigenvalues()), np.sort_complex(want), atol=1e-6
    )  # repeated poles: eigenvalues are sqrt(eps)-sensitive
    # the closed-loop error matrix is the one the gains produce
    Ae = np.zeros((3, 3))
    Ae[:2, :2] = d.Ad - g.Kg - np.outer(d.Dd[:, 0], g.Kp)
    Ae[:2, 2] = d.Dd[:, 0]
    Ae[2, :2] = -g.Ki
    Ae[2, 2] = 1.0
    np.testing.assert_allclose(Ae, g.Ae, atol=1e-12)


@pytest.mark.parametrize("improved", [False, True], ids=["classic", "improved"])
def test_step_force_error_converges_to_zero(improved):
    N = 800
    U = _voltage(N)
    F = np.where(np.arange(N) >= 200, 900.0, 300.0)
    y = simulate_edwm_scalar(P, TS, U, F)
    obs = PIObserver.from_params(P, TS, improved=improved, fx0=300.0)
    est = _run(obs, U, y)
    err = F - est
    assert np.abs(err[:200]).max() < 1e-8  # started exactly: no error before the step
    assert abs(err[200]) == pytest.approx(600.0)  # Fx[t] only shows in y[t+1]
    assert np.abs(err[-100:]).max() < 1e-6 * 600.0


def _theory_steady_error(g, zeta, drive):
    """Force error of the error system driven by ``drive`` (increments of Fx) at z = zeta."""
    c = np.concatenate([-g.Kp, [1.0]])
    e3 = np.array([0.0, 0.0, 1.0])
    return c @ np.linalg.solve(zeta * np.eye(3) - g.Ae, e3) * drive


@pytest.mark.parametrize("improved", [False, True], ids=["classic", "improved"])
def test_ramp_force_gives_theoretical_constant_error(improved):
    N = 2000
    a = 0.8  # N per sample (800 N/s)
    U = _voltage(N, seed=1)
    F = 200.0 + a * np.arange(N)
    y = simulate_edwm_scalar(P, TS, U, F)
    obs = PIObserver.from_params(P, TS, improved=improved, fx0=200.0)
    err = F - _run(obs, U, y)
    expected = _theory_steady_error(obs.gains, 1.0, a)  # z_ss = (I - Ae)^-1 e3 a
    np.testing.assert_allclose(err[-200:], expected, rtol=1e-6)


@pytest.mark.parametrize("improved", [False, True], ids=["classic", "improved"])
def test_sine_force_error_amplitude_matches_frequency_response(improved):
    N = 3000
    f = 4.0  # Hz
    Om = 2 * np.pi * f * TS  # rad/sample
    U = _voltage(N, seed=2)
    k = np.arange(N)
    F = 500.0 + 300.0 * np.sin(Om * k)
    y = simulate_edwm_scalar(P, TS, U, F)
    obs = PIObserver.from_params(P, TS, improved=improved, fx0=500.0)
    err = F - _run(obs, U, y)
    zeta = np.exp(1j * Om)
    H = _theory_steady_error(obs.gains, zeta, zeta - 1.0)  # drive: Fx[t+1] - Fx[t]
    pred = np.imag(300.0 * H * np.exp(1j * Om * k))
    np.testing.assert_allclose(err[-500:], pred[-500:], atol=1e-6 * 300.0)
    assert 0.0 < abs(H) < 1.0


def test_improved_pio_tracks_fast_change_faster_than_classic():
    N = 600
    U = _voltage(N, seed=3)
    F = np.where(np.arange(N) >= 100, 1500.0, 200.0)
    y = simulate_edwm_scalar(P, TS, U, F)
    errs = {}
    for imp in (False, True):
        obs = PIObserver.from_params(P, TS, improved=imp, fx0=200.0)
        errs[imp] = F - _run(obs, U, y)

    def first_below(e, frac):  # samples after the change until |error| < frac * step
        return int(np.argmax(np.abs(e[101:]) < frac * 1300.0))

    assert first_below(errs[True], 0.5) < 0.5 * first_below(errs[False], 0.5)
    assert first_below(errs[True], 0.1) < 0.5 * first_below(errs[False], 0.1)
    # Kp minimises the step-error energy for the same poles: it cannot be larger
    assert np.sum(errs[True][101:] ** 2) < 0.5 * np.sum(errs[False][101:] ** 2)


def test_builders_agree_and_set_model_keeps_state():
    c = continuous_matrices(P)
    o1 = PIObserver.from_params(P, TS)
    o2 = PIObserver.from_continuous(c.A, c.B, c.D, TS)
    np.testing.assert_allclose(o1.Ad, o2.Ad, rtol=1e-14)
    np.testing.assert_allclose(o1.gains.Kp, o2.gains.Kp, rtol=1e-10)
    o1.update(100.0, [10.0, 5.0])
    x_before = o1.x_hat.copy()
    o1.set_model(*discretize(P.with_R(0.4), TS)[:3])
    np.testing.assert_array_equal(o1.x_hat, x_before)


def test_design_errors():
    d = discretize(P, TS)
    with pytest.raises(ObserverDesignError, match="no wheel-speed component"):
        design_gains(d.Ad, np.array([1e-4, 0.0]), TS)
    with pytest.raises(ObserverDesignError, match="negative real parts"):
        design_gains(d.Ad, d.Dd, TS, poles=(-10.0, 5.0, -100.0))
    with pytest.raises(ObserverDesignError, match="third pole .* must be real"):
        design_gains(d.Ad, d.Dd, TS, poles=(-10.0, -20.0, -100 + 3j))
    with pytest.raises(ObserverDesignError, match="conjugate pair"):
        design_gains(d.Ad, d.Dd, TS, poles=(-10 + 1j, -20 - 1j, -100.0))
    with pytest.raises(ObserverDesignError, match="kp_scale must be in"):
        design_gains(d.Ad, d.Dd, TS, kp_scale=2.0)
    with pytest.raises(ObserverDesignError, match=r"kp_scale must be in \[0, 1\], got 'half'"):
        PIObserver.from_params(P, TS, kp_scale="half")


def test_nonfinite_policy():
    obs = assert_nonfinite_policy(lambda **options: PIObserver.from_params(P, TS, **options), "x_hat")
    with pytest.raises(ValueError, match=r"y_t must have shape \(2,\)"):
        obs.update(1.0, [1.0, 2.0, 3.0])


@pytest.mark.parametrize(
    "Ts, match",
    [
        (None, "Ts must be a sample time in seconds, got None"),
        (0.0, r"Ts must be finite and > 0 \[s\], got 0.0"),
        (float("inf"), r"Ts must be finite and > 0 \[s\]"),
    ],
)
def test_observer_and_kalman_reject_bad_sample_time(Ts, match):
    from estimators.kalman import FxKalmanFilter

    d = discretize(P, TS)
    for cls in (PIObserver, FxKalmanFilter):
        with pytest.raises(ValueError, match=match):
            cls(d.Ad, d.Bd, d.Dd, Ts)
