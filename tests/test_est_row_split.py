"""Row-split extraction (``electrical_row="compensated"``): the current equation from the
bias-compensated raw-data fit, the wheel-speed equation from the prefiltered fit.

Against theory: the improved PIO's force estimate does not depend on the model's current
equation at all (its design rule reads Fx from the wheel-speed error, docs/method.md section 2),
so the split changes no force estimate; on a simulated EDWM with white measurement noise the
split's current equation converges to the true one while the prefiltered fit's stays biased;
the split model is exactly the two fits' rows; noise-free LTI data give the true model. The
same for the regression baselines: rls (current equation from bias-compensated least squares,
tests/test_est_bcls.py) and riv (current equation from raw-data RIV)."""

import numpy as np
import pytest

from estimators.edwm import EDWMParams, discretize
from estimators.hyperparameters import check_hyperparameters
from estimators.identification import identify, physical_edwm, split_rows
from estimators.identified import IdentifiedFxEstimator
from estimators.observer import PIObserver
from estimators.statespace import StateSpaceModel

TS = 1e-3
PLANT = discretize(EDWMParams(), TS)
A_TRUE = np.asarray(PLANT.Ad, dtype=float)
B_TRUE = np.column_stack([np.ravel(PLANT.Bd), np.ravel(PLANT.Dd)])
EIG_TRUE = np.sort(np.linalg.eigvals(A_TRUE).real)
#: white measurement noise std: U [V], Fx [N], i [A], w [rad/s]
NOISE = (3.0, 0.0, 4.0, 1.0)


def _edwm_data(N: int, seed: int, noise: tuple[float, ...] = NOISE):
    """The exact discrete EDWM driven by held random voltage and force levels (5 ms and 10 ms),
    from rest; returns the measured ``U, Fx, i, w`` (white noise of std ``noise`` added)."""
    rng = np.random.default_rng(seed)
    U = np.repeat(50.0 + 20.0 * rng.choice([-1.0, 1.0], N // 5 + 1), 5)[:N]
    F = np.repeat(150.0 + 80.0 * rng.choice([-1.0, 1.0], N // 10 + 1), 10)[:N]
    x = np.zeros((N, 2))
    for t in range(N - 1):
        x[t + 1] = A_TRUE @ x[t] + B_TRUE @ np.array([U[t], F[t]])
    v = rng.standard_normal((N, 4)) * np.asarray(noise)
    return U + v[:, 0], F + v[:, 1], x[:, 0] + v[:, 2], x[:, 1] + v[:, 3]


def _fit(data, **kw):
    U, F, i, w = data
    base = {"window": len(U), "block_rows": 2, "update_every": 50, "extraction": "structured"}
    return identify("csir", U, F, i, w, TS, **{**base, **kw})


def test_split_rows_takes_the_first_row_of_one_model_and_the_second_of_the_other():
    el = StateSpaceModel(
        np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([[5.0, 6.0], [7.0, 8.0]]), np.eye(2), np.zeros((2, 2)), TS
    )
    me = StateSpaceModel(-el.A, -el.B, np.eye(2), np.zeros((2, 2)), TS)
    got = split_rows(el, me)
    np.testing.assert_array_equal(got.A, [[1.0, 2.0], [-3.0, -4.0]])
    np.testing.assert_array_equal(got.B, [[5.0, 6.0], [-7.0, -8.0]])
    np.testing.assert_array_equal(got.C, np.eye(2))


@pytest.mark.parametrize("kp_scale", [0.0, 0.3, 1.0])
def test_the_improved_pio_force_estimate_does_not_depend_on_the_current_equation(kp_scale):
    # theory (design rule of estimators.observer): A - L_x has the wheel-speed row
    # [0, p1 + p2 - 1], K_i and K_p read only the wheel-speed error, and the (e_w, e_q) error
    # pair is closed, so Fx^ is the same for any first row of A, B_U and D
    rng = np.random.default_rng(4)
    other_A = A_TRUE.copy()
    other_A[0] = [0.95, -0.2]
    other_B = B_TRUE.copy()
    other_B[0] = [0.01, 5e-4]
    poles = (-80.0, -80.0, -1500.0)
    a = PIObserver(A_TRUE, B_TRUE[:, 0], B_TRUE[:, 1], TS, poles=poles, kp_scale=kp_scale)
    b = PIObserver(other_A, other_B[:, 0], other_B[:, 1], TS, poles=poles, kp_scale=kp_scale)
    U = 50.0 + 5.0 * rng.standard_normal(3000)
    i = 100.0 + 3.0 * rng.standard_normal(3000)
    w = 40.0 + 0.5 * rng.standard_normal(3000)
    fa = np.array([a.update(u, np.array([c, s])) for u, c, s in zip(U, i, w)])
    fb = np.array([b.update(u, np.array([c, s])) for u, c, s in zip(U, i, w)])
    assert np.ptp(fa) > 10.0  # the estimate moves: the comparison is not of constants
    np.testing.assert_allclose(fb, fa, rtol=1e-9, atol=1e-9 * np.abs(fa).max())
    # the wheel-speed row does matter
    c = A_TRUE.copy()
    c[1, 0] *= 1.01
    cobs = PIObserver(c, B_TRUE[:, 0], B_TRUE[:, 1], TS, poles=poles, kp_scale=kp_scale)
    fc = np.array([cobs.update(u, np.array([x, s])) for u, x, s in zip(U, i, w)])
    assert np.abs(fc - fa).max() > 1e-3


@pytest.mark.parametrize("method", ["csir", "rls"])
def test_the_split_model_is_the_prefiltered_fits_speed_row_and_the_compensated_fits_current_row(method):
    fit = {"csir": _fit, "rls": _rls_fit}[method]
    data = _edwm_data(8000, seed=1)
    split = fit(data, prefilter=10.0, electrical_row="compensated")
    plain = fit(data, prefilter=10.0)
    comp = fit(data, noise_std="from_data")
    np.testing.assert_array_equal(split.model.A[1], plain.model.A[1])
    np.testing.assert_array_equal(split.model.B[1], plain.model.B[1])
    np.testing.assert_array_equal(split.model.A[0], comp.model.A[0])
    np.testing.assert_array_equal(split.model.B[0], comp.model.B[0])
    # the track ends at the split model's eigenvalues; the identifier continued is the plain one
    np.testing.assert_allclose(
        np.sort(split.eigenvalue_track[-1].real), np.sort(np.linalg.eigvals(split.model.A).real), rtol=1e-12
    )
    assert split.identifier.prefilter is not None and split.electrical_identifier.prefilter is None
    if method == "rls":  # bias-compensated least squares for the current row only
        assert split.electrical_identifier.rec.noise_var is not None and split.identifier.rec.noise_var is None


def test_noise_free_lti_data_give_the_true_model_with_the_split():
    split = _fit(_edwm_data(6000, seed=2, noise=(0.0, 0.0, 0.0, 0.0)), prefilter=10.0, electrical_row="compensated")
    np.testing.assert_allclose(split.model.A, A_TRUE, rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        split.model.B / np.abs(B_TRUE).max(axis=0), B_TRUE / np.abs(B_TRUE).max(axis=0), atol=1e-6
    )


@pytest.mark.parametrize("method", ["csir", "rls"])
def test_with_noise_the_split_current_equation_converges_and_the_prefiltered_one_stays_biased(method):
    fit = {"csir": _fit, "rls": _rls_fit}[method]
    errs, plain_errs = [], []
    for N in (4000, 40000):
        data = _edwm_data(N, seed=N)
        split = fit(data, prefilter=10.0, electrical_row="compensated")
        plain = fit(data, prefilter=10.0)
        errs.append(np.abs(np.sort(np.linalg.eigvals(split.model.A).real) - EIG_TRUE).max())
        plain_errs.append(np.abs(np.sort(np.linalg.eigvals(plain.model.A).real) - EIG_TRUE).max())
    # the prefiltered fit's electrical eigenvalue is biased (the filtered noise is coloured:
    # errors in variables that no compensation for white noise applies to), more data do not
    # remove it; the split's error falls with N (about 1/sqrt(N))
    assert min(plain_errs) > 0.01, plain_errs
    assert errs[1] < 1e-3 and errs[1] < 0.6 * errs[0], errs
    assert max(plain_errs) > 20 * errs[1]


def test_the_split_is_refused_where_it_does_not_apply():
    data = _edwm_data(1000, seed=3)
    U, F, i, w = data
    with pytest.raises(ValueError, match="needs a prefilter"):
        _fit(data, electrical_row="compensated")
    with pytest.raises(ValueError, match="electrical_row must be None or 'compensated'"):
        _fit(data, prefilter=10.0, electrical_row="raw")
    with pytest.raises(ValueError, match="give no noise_std"):
        _fit(data, prefilter=10.0, electrical_row="compensated", noise_std="from_data")
    with pytest.raises(ValueError, match="needs extraction='structured'"):
        _fit(data, prefilter=10.0, electrical_row="compensated", extraction="subspace")
    with pytest.raises(ValueError, match="option of the identified methods .* not of 'kalman'"):
        identify("kalman", U, F, i, w, TS, prefilter=10.0, electrical_row="compensated")
    res = _fit(data, prefilter=10.0, electrical_row="compensated")
    with pytest.raises(ValueError, match="online=True"):
        IdentifiedFxEstimator(res, TS, online=True)
    est = IdentifiedFxEstimator(res, TS, online=False)
    np.testing.assert_array_equal(physical_edwm(res.model)[0], res.model.A)
    assert np.isfinite(est.update(50.0, 100.0, 40.0))


def test_check_hyperparameters_knows_the_option():
    p = EDWMParams()
    split = {"window": 500, "prefilter": 10.0, "electrical_row": "compensated"}
    check_hyperparameters("csir", TS, p, split, {"online": False})
    # mode 3 (the estimator's default) is refused for a split model before any data is read
    with pytest.raises(ValueError, match="online=True .* electrical_row='compensated'"):
        check_hyperparameters("csir", TS, p, split, {})
    with pytest.raises(ValueError, match="electrical_row must be one of"):
        check_hyperparameters("csir", TS, p, {"window": 500, "electrical_row": "raw"}, {})


def test_the_track_is_the_split_models_eigenvalues_after_every_sample():
    # independent computation: both identifiers stepped here, the physical models combined by
    # split_rows and their eigenvalues taken by numpy at every sample
    from estimators.identification import make_identifier
    from estimators.noise import eiv_noise_std

    U, F, i, w = _edwm_data(3000, seed=6)
    kw = {"window": 1500, "block_rows": 2, "update_every": 10, "extraction": "structured"}
    res = identify("csir", U, F, i, w, TS, prefilter=10.0, electrical_row="compensated", **kw)
    scales = res.identifier.scales
    plain = make_identifier("csir", TS, scales=scales, prefilter=10.0, **kw)
    comp = make_identifier("csir", TS, scales=scales, noise_std=eiv_noise_std(U, F, i, w).tolist(), **kw)
    want = np.full((len(U), 2), np.nan)
    ev = None
    for t in range(len(U)):
        a = plain.update(U[t], F[t], i[t], w[t])
        b = comp.update(U[t], F[t], i[t], w[t])
        if (a or b) and plain.has_model() and comp.has_model():
            ev = np.sort(np.linalg.eigvals(split_rows(comp.model_physical(), plain.model_physical()).A).real)
        if ev is not None:
            want[t] = ev
    got = np.sort(res.eigenvalue_track.real, axis=1)
    assert np.isfinite(want).sum() > 1000
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
    ok = np.isfinite(want)
    np.testing.assert_allclose(got[ok], want[ok], rtol=0, atol=1e-12)


def _rls_fit(data, **kw):
    U, F, i, w = data
    return identify("rls", U, F, i, w, TS, update_every=50, **kw)


def test_the_riv_split_takes_the_current_row_from_raw_riv_and_the_speed_row_from_prefiltered_riv():
    U, F, i, w = _edwm_data(8000, seed=5)
    kw = {"update_every": 50, "iv_lag": 1}
    split = identify("riv", U, F, i, w, TS, prefilter=10.0, electrical_row="compensated", **kw)
    plain = identify("riv", U, F, i, w, TS, prefilter=10.0, **kw)
    raw = identify("riv", U, F, i, w, TS, **kw)
    np.testing.assert_array_equal(split.model.A, np.vstack([raw.model.A[0], plain.model.A[1]]))
    np.testing.assert_array_equal(split.model.B, np.vstack([raw.model.B[0], plain.model.B[1]]))
    assert split.electrical_identifier.prefilter is None


@pytest.mark.parametrize("kp_scale", [0.0, 1.0])
def test_the_rls_force_estimate_is_that_of_the_prefiltered_fit(kp_scale):
    # the improved PIO reads Fx from the wheel-speed equation only (docs/method.md section 2),
    # so the split changes rls's Fx^ by rounding only although its current equation changed
    data = _edwm_data(8000, seed=3)
    split = _rls_fit(data, prefilter=10.0, electrical_row="compensated")
    plain = _rls_fit(data, prefilter=10.0)
    assert np.abs(split.model.A[0] - plain.model.A[0]).max() > 1e-3  # the current rows differ
    U, _, i, w = _edwm_data(3000, seed=9)
    kw = {"poles": (-80.0, -80.0, -1500.0), "kp_scale": kp_scale}
    a = IdentifiedFxEstimator(split, TS, online=False, **kw)
    b = IdentifiedFxEstimator(plain, TS, online=False, **kw)
    fa = np.array([a.update(float(x), float(c), float(s)) for x, c, s in zip(U, i, w)])
    fb = np.array([b.update(float(x), float(c), float(s)) for x, c, s in zip(U, i, w)])
    assert np.ptp(fb) > 10.0
    np.testing.assert_allclose(fa, fb, rtol=1e-9, atol=1e-9 * np.abs(fb).max())


def test_the_regression_split_and_compensation_are_refused_where_they_do_not_apply():
    data = _edwm_data(1000, seed=3)
    U, F, i, w = data
    with pytest.raises(ValueError, match="not of 'riv'"):
        identify("riv", U, F, i, w, TS, noise_std=[0.1] * 4)
    with pytest.raises(ValueError, match="for rls needs forgetting='exponential'"):
        _rls_fit(data, prefilter=10.0, electrical_row="compensated", forgetting="directional")
    with pytest.raises(ValueError, match="needs a prefilter .* use noise_std='from_data'"):
        _rls_fit(data, electrical_row="compensated")
    with pytest.raises(ValueError, match="needs a prefilter .* riv alone is already its raw-data fit"):
        identify("riv", U, F, i, w, TS, electrical_row="compensated")
    with pytest.raises(ValueError, match="give no noise_std"):
        _rls_fit(data, prefilter=10.0, electrical_row="compensated", noise_std="from_data")
    with pytest.raises(ValueError, match="cannot be combined with a prefilter"):
        _rls_fit(data, prefilter=10.0, noise_std="from_data")
    with pytest.raises(ValueError, match="for rls needs forgetting='exponential'"):
        check_hyperparameters(
            "rls",
            TS,
            EDWMParams(),
            {"prefilter": 10.0, "electrical_row": "compensated", "forgetting": "directional"},
            {},
        )
    res = _rls_fit(data, prefilter=10.0, electrical_row="compensated")
    with pytest.raises(ValueError, match="online=True"):
        IdentifiedFxEstimator(res, TS, online=True)
    comp = _rls_fit(data, noise_std="from_data")
    with pytest.raises(ValueError, match="online=True .* rls with noise_std"):
        IdentifiedFxEstimator(comp, TS, online=True)
    assert np.isfinite(IdentifiedFxEstimator(comp, TS, online=False).update(50.0, 100.0, 40.0))
