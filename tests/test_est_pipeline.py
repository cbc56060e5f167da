"""The per-wheel estimators the testbench runs: factory, identification, modes 1-3."""

import numpy as np
import pytest
from est_helpers import TS, edwm_io, simulate_edwm_scalar

from estimators.edwm import EDWMParams, continuous_matrices, discretize
from estimators.errors import NotReadyError
from estimators.pipeline import identify, make_estimator
from estimators.registry import IDENTIFIED_METHODS, METHODS, SUBSPACE_METHODS
from estimators.zoh import zoh_integral

P = EDWMParams()


@pytest.fixture(scope="module")
def identified():
    u, y, _ = edwm_io(2000, seed=21)
    return {m: identify(m, u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS) for m in IDENTIFIED_METHODS}


def _validation(N=2500, seed=22):
    rng = np.random.default_rng(seed)
    t = np.arange(N) * TS
    U = 120.0 + 30.0 * np.sin(2 * np.pi * 2 * t) + 10.0 * np.sign(rng.standard_normal(N))
    F = 400.0 + np.where(t > 1.0, 500.0, 0.0)
    return U, F, simulate_edwm_scalar(P, TS, U, F)


@pytest.mark.parametrize("method", IDENTIFIED_METHODS)
def test_identify_gives_physical_model(identified, method):
    d = discretize(P, TS)
    res = identified[method]
    np.testing.assert_allclose(res.model.A, d.Ad, atol=1e-8)
    np.testing.assert_allclose(res.model.B, np.hstack([d.Bd, d.Dd]), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(res.model.C, np.eye(2))
    track = res.eigenvalue_track
    assert track.shape == (2000, 2) and np.isnan(track[0]).all() and np.isfinite(track[-1]).all()


@pytest.mark.parametrize("method", METHODS)
def test_every_method_recovers_a_force_step_noise_free(identified, method):
    U, F, y = _validation()
    est = make_estimator(method, TS, params=P, identification=identified.get(method))
    fx = np.array([est.update(U[k], y[k, 0], y[k, 1]) for k in range(len(U))])
    assert np.all(np.isfinite(fx))
    # constant force after the step: integral action (observers) and the random-walk state
    # (Kalman) remove the error; exact or exactly identified models
    # pio_adapt: its model's R comes from the trapezoidal regression of the electrical
    # equation, within 1e-3 relative of the truth on this rough input (a new voltage level
    # every sample, started from rest); measured 7e-4, giving 0.08 N
    tol = {"kalman": 1.0, "pio_adapt": 0.2}.get(method, 1e-3)
    assert np.abs(fx[-300:] - F[-300:]).max() < tol
    ev = est.eigenvalues()
    np.testing.assert_allclose(
        np.sort_complex(ev),
        np.sort_complex(np.linalg.eigvals(discretize(P, TS).Ad)),
        atol=1e-3 if method == "pio_adapt" else 1e-7,
    )


@pytest.mark.parametrize("method", IDENTIFIED_METHODS)
def test_online_mode_on_lti_data_keeps_the_model(identified, method):
    """Mode 3 on data of the identified (time-invariant) system: the identifier keeps
    producing models, the observer takes some of them, and every model it runs with stays the
    offline one (measured: <= 2.1e-6 relative, the online force input being the estimate)."""
    U, F, y = _validation(seed=23)
    off = identified[method].model
    est = make_estimator(method, TS, identification=identified[method], online=True)
    fx = np.empty(len(U))
    worst = 0.0
    for k in range(len(U)):
        fx[k] = est.update(U[k], y[k, 0], y[k, 1])
        obs = est.observer
        for got, want in ((obs.Ad, off.A), (obs.Bd, off.B[:, 0]), (obs.Dd, off.B[:, 1])):
            worst = max(worst, np.abs(got - want).max() / np.abs(want).max())
    assert worst < 1e-5
    # a candidate every update_every = 10 samples once the acceptance buffer is full
    assert est.models_accepted_ + est.models_rejected_ >= 200
    assert est.models_accepted_ >= 40
    assert np.abs(fx[-300:] - F[-300:]).max() < 1e-2


def test_online_mode_follows_resistance_drift_without_diverging(identified):
    N = 4000
    rng = np.random.default_rng(24)
    t = np.arange(N) * TS
    U = 120.0 + 30.0 * np.sin(2 * np.pi * 2 * t) + 10.0 * np.sign(rng.standard_normal(N))
    F = 500.0 + 200.0 * np.sin(2 * np.pi * t)
    R = 0.25 + 0.15 * np.clip(t - 0.5, 0.0, 2.0) / 2.0
    x = np.zeros(2)
    y = np.empty((N, 2))
    for k in range(N):
        d = discretize(P.with_R(R[k]), TS)
        y[k] = x
        x = d.Ad @ x + d.Bd[:, 0] * U[k] + d.Dd[:, 0] * F[k]
    true_ev = np.sort(np.linalg.eigvals(discretize(P.with_R(R[-1]), TS).Ad).real)
    for method in IDENTIFIED_METHODS:
        errs = {}
        for online in (False, True):
            est = make_estimator(method, TS, identification=identified[method], online=online)
            fx = np.array([est.update(U[k], y[k, 0], y[k, 1]) for k in range(N)])
            assert np.all(np.isfinite(fx)), method
            assert np.max(np.abs(np.abs(est.eigenvalues()))) < 1.0, method
            errs[online] = np.mean(np.abs(fx[-1000:] - F[-1000:]))
        # mode 3 re-identifies the electrical equation (the drifting R) and keeps the offline
        # mechanical one: the force error falls (mode 2: 34 N)
        assert errs[True] < 0.5 * errs[False], (method, errs)
        if method in SUBSPACE_METHODS:  # windowed: they follow the drift to the end
            assert errs[True] < 5.0, (method, errs)
            np.testing.assert_allclose(np.sort(est.eigenvalues().real), true_ev, atol=2e-3)


def test_zoh_integral_matches_closed_form():
    c = continuous_matrices(P)
    d = discretize(P, TS)
    G = zoh_integral(d.Ad, TS)
    np.testing.assert_allclose(G, np.linalg.solve(c.A, d.Ad - np.eye(2)), rtol=1e-9)


def test_factory_errors(identified):
    with pytest.raises(ValueError, match=r"unknown method 'foo'; valid methods: \['cffsir'"):
        make_estimator("foo", TS, params=P)
    with pytest.raises(
        ValueError,
        match=r"unknown hyperparameter\(s\) \['window'\] for method "
        r"'pio_model'; valid: \['kp_scale', 'nonfinite', 'poles'\]",
    ):
        make_estimator("pio_model", TS, params=P, window=3)
    with pytest.raises(ValueError, match="'pi_classic' needs params=EDWMParams"):
        make_estimator("pi_classic", TS)
    with pytest.raises(ValueError, match="'csir' needs identification=identify"):
        make_estimator("csir", TS, params=P)
    with pytest.raises(ValueError, match="made with method 'csir', not 'cffsir'"):
        make_estimator("cffsir", TS, identification=identified["csir"])
    with pytest.raises(ValueError, match="kalman model must be 'nominal' or 'identified'"):
        make_estimator("kalman", TS, params=P, model="other")


def test_identify_errors():
    u, y, _ = edwm_io(300, seed=1)
    with pytest.raises(ValueError, match="equal length, got U=300, Fx=299"):
        identify("cffsir", u[:, 0], u[:, 1][:-1], y[:, 0], y[:, 1], TS)
    bad = y[:, 1].copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match="'w' contains NaN/Inf"):
        identify("cffsir", u[:, 0], u[:, 1], y[:, 0], bad, TS)
    with pytest.raises(ValueError, match="unknown identification method 'ff'"):
        identify("ff", u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS)
    const = np.full(300, 100.0)
    with pytest.raises(NotReadyError, match="insufficient excitation"):
        identify("csir", const, u[:, 1], y[:, 0], y[:, 1], TS, window=200)


def _smooth_force_data(N=3000, seed=30):
    """EDWM with a continuously varying force, integrated finely within each sample."""
    rng = np.random.default_rng(seed)
    c = continuous_matrices(P)
    sub = 20
    h = TS / sub
    U = 100.0 + 20.0 * np.sign(rng.standard_normal(N))
    freqs = rng.uniform(5.0, 60.0, 6)
    phases = rng.uniform(0, 2 * np.pi, 6)

    def force(t):
        return 600.0 + 80.0 * np.sum(np.sin(2 * np.pi * freqs * t + phases))

    from scipy.linalg import expm

    Ah = expm(c.A * h)
    Gh = np.linalg.solve(c.A, Ah - np.eye(2))
    x = np.zeros(2)
    y = np.empty((N, 2))
    F = np.empty(N)
    for k in range(N):
        y[k] = x
        F[k] = force(k * TS)
        for s in range(sub):  # force held over h = Ts/20, close to continuous
            x = Ah @ x + Gh @ (c.B[:, 0] * U[k] + c.D[:, 0] * force((k + (s + 0.5) / sub) * TS))
    return U, F, y


def test_midpoint_alignment_reduces_force_column_bias():
    U, F, y = _smooth_force_data()
    Dd = discretize(P, TS).Dd[:, 0]
    errs = {}
    for al in ("zoh", "midpoint"):
        res = identify("csir", U, F, y[:, 0], y[:, 1], TS, block_rows=3, window=1000, fx_alignment=al)
        errs[al] = np.abs(res.model.B[:, 1] - Dd).max() / np.abs(Dd).max()
    # a force varying within the sample breaks the ZOH assumption; the interval average
    # is its second-order correct replacement
    assert errs["midpoint"] < 0.5 * errs["zoh"]
    with pytest.raises(ValueError, match="fx_alignment must be 'zoh' or 'midpoint'"):
        identify("csir", U, F, y[:, 0], y[:, 1], TS, fx_alignment="foh")


def test_nominal_force_column(identified):
    est = make_estimator("csir", TS, params=P, identification=identified["csir"], force_column="nominal", online=False)
    np.testing.assert_allclose(est.observer.Dd, discretize(P, TS).Dd[:, 0], rtol=1e-7)
    with pytest.raises(ValueError, match="force_column='nominal' needs params"):
        make_estimator("csir", TS, identification=identified["csir"], force_column="nominal")


def test_online_identifier_scales_validated():
    from estimators.pipeline import make_identifier

    with pytest.raises(ValueError, match=r"scales must be 4 finite values > 0 \(U, Fx, i, w\)"):
        make_identifier("cffsir", TS, scales=(1.0, 0.0, 1.0, 1.0))
    ident = make_identifier("cffsir", TS)
    assert ident.eigenvalues() is None and not ident.has_model()


def test_online_model_with_nan_is_refused_not_raised(identified, monkeypatch):
    from estimators.statespace import StateSpaceModel

    est = make_estimator("csir", TS, identification=identified["csir"])
    nan_model = StateSpaceModel(np.full((2, 2), np.nan), np.zeros((2, 2)), np.eye(2), np.zeros((2, 2)), TS)
    monkeypatch.setattr(est.identifier, "model_physical", lambda: nan_model)
    Ad_before = est.observer.Ad.copy()
    est._take_model()
    assert est.models_rejected_ == 1 and est.last_rejection_ == "model contains NaN/Inf"
    np.testing.assert_array_equal(est.observer.Ad, Ad_before)
    with pytest.raises(ValueError, match="accept_samples must be an integer >= 1, got True"):
        make_estimator("csir", TS, identification=identified["csir"], accept_samples=True)


def test_segments_break_the_record_into_runs():
    """identify(segments=...) equals feeding the runs with a break between them: no Hankel
    column, prefilter state or midpoint average spans the start of a run."""
    from estimators.pipeline import make_identifier

    u1, y1, _ = edwm_io(800, seed=40)
    u2, y2, _ = edwm_io(700, seed=41)
    u, y = np.vstack([u1, u2]), np.vstack([y1, y2])
    seg = np.r_[np.zeros(800), np.ones(700)]
    kw = dict(block_rows=3, window=2000, prefilter=50.0)
    res = identify(
        "csir",
        u[:, 0],
        u[:, 1],
        y[:, 0],
        y[:, 1],
        TS,
        segments=seg,
        fx_alignment="midpoint",
        scales=(1.0, 1.0, 1.0, 1.0),
        **kw,
    )
    ident = make_identifier("csir", TS, scales=(1.0, 1.0, 1.0, 1.0), **kw)
    for k, (uu, yy) in enumerate(((u1, y1), (u2, y2))):
        if k:
            ident.break_sequence()
        F = np.r_[0.5 * (uu[:-1, 1] + uu[1:, 1]), uu[-1, 1]]
        for t in range(len(uu)):
            ident.update(uu[t, 0], F[t], yy[t, 0], yy[t, 1])
    np.testing.assert_array_equal(res.model.A, ident.model_physical().A)
    np.testing.assert_array_equal(res.model.B, ident.model_physical().B)
    assert res.identifier.rec.n_columns_ == 1500 - 2 * 2
    with pytest.raises(ValueError, match="one label per sample"):
        identify("csir", u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS, segments=seg[:-1])


def test_online_models_keep_the_offline_mechanical_equation(identified):
    """Mode 3 takes the electrical equation of an online model and keeps the continuous
    mechanical equation (and force vector) of the offline identification."""
    from estimators.zoh import continuous_equivalent

    N = 3000
    rng = np.random.default_rng(42)
    U = 120.0 + 10.0 * np.sign(rng.standard_normal(N))
    F = 500.0 + 200.0 * np.sin(2 * np.pi * np.arange(N) * TS)
    R = 0.25 * 1.3  # the winding is hotter than during identification
    y = simulate_edwm_scalar(P.with_R(R), TS, U, F)
    est = make_estimator("csir", TS, identification=identified["csir"])
    for k in range(N):
        est.update(U[k], y[k, 0], y[k, 1])
    assert est.models_accepted_ > 0
    obs = est.observer
    Ac, Bc = continuous_equivalent(obs.Ad, np.column_stack([obs.Bd, obs.Dd]), TS)
    c = continuous_matrices(P)
    np.testing.assert_allclose(Ac[1], c.A[1], rtol=1e-7)  # mechanical row: offline (exact)
    np.testing.assert_allclose(Bc[:, 1], c.D[:, 0], rtol=1e-7, atol=1e-9)  # force vector
    # the electrical row moved toward the hotter winding: -R/L
    assert abs(Ac[0, 0] - (-R / P.L)) < 0.3 * abs(c.A[0, 0] - (-R / P.L))


def test_regression_identifiers_options():
    from estimators.pipeline import make_identifier

    with pytest.raises(
        ValueError, match="block_rows and window are hyperparameters of the subspace identifiers, not of 'rls'"
    ):
        make_identifier("rls", TS, block_rows=3)
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['iv_lag'\] for 'rls'"):
        make_identifier("rls", TS, iv_lag=2)
    with pytest.raises(ValueError, match="prefilter cutoff must be in"):
        make_identifier("riv", TS, prefilter=600.0)
    assert make_identifier("riv", TS, iv_lag=3).rec.iv_lag == 3


def test_online_prefilter_starts_from_the_first_sample_in_operation():
    """After break_sequence(at_rest=False) (what an online estimator does: its data may start at
    speed) the prefilter starts in the steady state of the next sample, so constant data pass
    unchanged from the first sample; after a break at rest they rise from zero."""
    from estimators.pipeline import make_identifier

    seen = []
    sample = (150.0, 400.0, 60.0, 50.0)
    for at_rest in (False, True):
        ident = make_identifier("csir", TS, prefilter=10.0)  # no scales: the identifier gets
        ident.break_sequence(at_rest=at_rest)  # the filtered samples themselves
        for _ in range(3):
            ident.update(*sample)
            seen.append(ident._last_input())
    seen = np.array(seen)
    np.testing.assert_allclose(seen[:3], np.tile(sample, (3, 1)), rtol=1e-14)
    assert np.all(seen[3] < 0.01 * np.array(sample))  # from rest: the filter's step response
    est = make_estimator(
        "csir",
        TS,
        identification=identify("csir", *edwm_io(1500, seed=45)[0].T, *edwm_io(1500, seed=45)[1].T, TS, prefilter=10.0),
    )
    assert est.identifier._prefilter_from_next  # the online identifier starts in operation


def test_the_pipeline_is_the_documented_api_of_its_modules():
    """estimators.pipeline re-exports the API docs/architecture.md names, the same objects as
    the modules that hold them."""
    import estimators.factory
    import estimators.identification
    import estimators.interface
    import estimators.pipeline as pipeline

    assert sorted(pipeline.__all__) == sorted(
        ["FxEstimator", "IdentificationResult", "identify", "make_identifier", "make_estimator"]
    )
    assert pipeline.make_estimator is estimators.factory.make_estimator
    assert pipeline.identify is estimators.identification.identify
    assert pipeline.make_identifier is estimators.identification.make_identifier
    assert pipeline.IdentificationResult is estimators.identification.IdentificationResult
    assert pipeline.FxEstimator is estimators.interface.FxEstimator
