"""Bias-compensated structured extraction (``noise_var``): against the theory of least squares
with noisy regressors (errors in variables), recursion == batch formula, compiled ==
interpreted, the total column weight the compensation needs."""

import numpy as np
import pytest
from est_helpers import batch_weights, rel_err

from estimators import _jit
from estimators import _rec_state as K
from estimators.pipeline import identify
from estimators.recursive import RecursiveN4SID
from estimators.structured import structured_ls

A_TRUE = np.array([[0.9, 0.05], [-0.1, 0.8]])
B_TRUE = np.array([[1.0, 0.0], [0.3, 0.5]])
THETA = np.hstack([A_TRUE, B_TRUE])
#: white measurement noise: inputs (2), then outputs (2)
SIGMA = np.array([0.3, 0.2, 0.4, 0.25])


def _system(N, seed):
    """Noise-free u (white, unit variance), x of x+ = A x + B u, and the noisy measurements."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((N, 2))
    x = np.zeros((N, 2))
    for t in range(N - 1):
        x[t + 1] = A_TRUE @ x[t] + B_TRUE @ u[t]
    v = rng.standard_normal((N, 4)) * SIGMA
    return u, x, u + v[:, :2], x + v[:, 2:]


def _identify_structured(um, ym, N, **options):
    """identify("csir") with the structured extraction over one window of all ``N`` samples
    (block rows 2, sample time 1e-3 s); ``options`` add noise_std and update_every."""
    return identify(
        "csir", um[:, 0], um[:, 1], ym[:, 0], ym[:, 1], 1e-3, window=N, block_rows=2, extraction="structured", **options
    )


def _theory_ls_limit():
    """Theory: plain least squares converges to ``(R + S)^-1 R Theta^T`` with ``R`` the
    covariance of the noise-free regressor ``[x; u]`` (stationary: ``P = A P A^T + B B^T``)
    and ``S`` the regressor noise, ``diag(sigma_y^2, sigma_u^2)``."""
    P = np.eye(2)
    for _ in range(2000):
        P = A_TRUE @ P @ A_TRUE.T + B_TRUE @ B_TRUE.T
    R = np.zeros((4, 4))
    R[:2, :2], R[2:, 2:] = P, np.eye(2)  # x[t] is independent of u[t]
    S = np.diag(np.concatenate([SIGMA[2:], SIGMA[:2]]) ** 2)
    return np.linalg.solve(R + S, R @ THETA.T).T


def test_least_squares_bias_is_the_theorys_and_the_compensated_estimate_converges():
    limit = _theory_ls_limit()
    assert np.abs(limit - THETA).max() > 0.05  # the bias is not small at this noise level
    errs = []
    for N in (4000, 40000, 400000):
        u, _, um, ym = _system(N, seed=N)
        plain = structured_ls(um, ym, 2)
        comp = structured_ls(um, ym, 2, noise_var=SIGMA**2)
        got_plain = np.hstack([plain.A, plain.B])
        got = np.hstack([comp.A, comp.B])
        errs.append(np.abs(got - THETA).max())
        if N == 400000:
            # plain LS sits at the theory's biased value, not at the truth
            assert np.abs(got_plain - limit).max() < 0.01
            assert np.abs(got_plain - THETA).max() > 5 * np.abs(got - THETA).max()
    # the compensated estimate's error falls with N (about 1/sqrt(N): 10x data, ~3x smaller)
    assert errs[2] < 0.01 and errs[2] < errs[0] / 3.0, errs


def test_without_noise_the_compensation_with_zero_variances_is_least_squares():
    u, x, _, _ = _system(3000, seed=2)
    a = structured_ls(u, x, 3)
    b = structured_ls(u, x, 3, noise_var=np.zeros(4))
    np.testing.assert_array_equal(np.hstack([a.A, a.B]), np.hstack([b.A, b.B]))
    np.testing.assert_allclose(np.hstack([a.A, a.B]), THETA, atol=1e-9)


CASES = [
    ("rn4sid", 1.0, None, 2),
    ("ff", 0.999, None, 2),
    ("csir", 1.0, 700, 2),
    ("cffsir", 0.999, 700, 2),
    ("cffsir", 0.995, 500, 3),
]


@pytest.mark.parametrize("refresh_every", [10**9, 400], ids=["pure-recursion", "refreshed"])
@pytest.mark.parametrize("variant,beta,window,i", CASES, ids=[f"{c[0]}-{c[1]}-i{c[3]}" for c in CASES])
def test_recursion_equals_batch_and_keeps_the_total_weight(variant, beta, window, i, refresh_every):
    N = 2500
    _, _, um, ym = _system(N, seed=7)
    rec = RecursiveN4SID(
        2,
        2,
        2,
        i,
        variant,
        beta=beta,
        window=window,
        feedthrough=False,
        extraction="structured",
        noise_var=SIGMA**2,
        update_every=9,
        refresh_every=refresh_every,
    )
    for t in range(N):
        rec.update(um[t], ym[t])
    rec._extract()
    w = batch_weights(beta, window, N - i + 1)
    # the total column weight W the recursion keeps (sum of the represented columns' weights)
    assert rec._fst[K.F_WSUM] == pytest.approx(w.sum(), rel=1e-9)
    ref = structured_ls(um, ym, i, w, row_beta=rec.row_beta, noise_var=SIGMA**2)
    got = rec.model()
    assert rel_err(np.hstack([got.A, got.B]), np.hstack([ref.A, ref.B])) < 1e-9


def test_aff_keeps_the_total_weight_of_its_adapted_factors():
    N = 2500
    _, _, um, ym = _system(N, seed=8)
    ym[1500:] += 2.0 * np.sin(np.arange(N - 1500) * 0.3)[:, None]  # beta_t reacts
    rec = RecursiveN4SID(
        2,
        2,
        2,
        3,
        "aff",
        beta=0.995,
        window=300,
        feedthrough=False,
        extraction="structured",
        noise_var=SIGMA**2,
        update_every=5,
        refresh_every=10**9,
    )
    for t in range(N):
        rec.update(um[t], ym[t])
    assert rec._fst[K.F_WSUM] == pytest.approx(rec.column_weights().sum(), rel=1e-9)


@pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not installed or FXBENCH_NO_NUMBA set")
def test_compiled_and_interpreted_compensation_agree():
    _, _, um, ym = _system(2000, seed=9)
    kw = dict(beta=0.999, window=500, feedthrough=False, extraction="structured", noise_var=SIGMA**2, update_every=5)
    fast = RecursiveN4SID(2, 2, 2, 2, "cffsir", **kw)
    slow = RecursiveN4SID(2, 2, 2, 2, "cffsir", **kw)
    slow._kern = _jit.interpreted()
    for t in range(len(um)):
        a, b = fast.update(um[t], ym[t]), slow.update(um[t], ym[t])
        assert a == b
        if a:
            np.testing.assert_allclose(fast.model().A, slow.model().A, rtol=1e-10, atol=1e-13)
            np.testing.assert_allclose(fast.model().B, slow.model().B, rtol=1e-10, atol=1e-13)
    assert fast.compiled and not slow.compiled


def test_bad_noise_options_are_refused_naming_them():
    with pytest.raises(ValueError, match="noise_var .* needs extraction='structured'"):
        RecursiveN4SID(2, 2, 2, 2, "csir", window=100, feedthrough=False, noise_var=[1, 1, 1, 1])
    with pytest.raises(ValueError, match="noise_var must be 4 finite variances"):
        RecursiveN4SID(
            2, 2, 2, 2, "csir", window=100, feedthrough=False, extraction="structured", noise_var=[1, 1, -1, 1]
        )
    u, x, _, _ = _system(500, seed=3)
    args = (u[:, 0], u[:, 1], x[:, 0], x[:, 1], 1e-3)
    with pytest.raises(ValueError, match="cannot be combined with a prefilter"):
        identify("csir", *args, noise_std=[0.1] * 4, prefilter=10.0)
    with pytest.raises(ValueError, match="not of 'riv'"):
        identify("riv", *args, noise_std=[0.1] * 4)
    with pytest.raises(ValueError, match=r"noise_std must be 4 finite standard deviations"):
        identify("csir", *args, noise_std=[0.1] * 3)


def test_the_pipeline_compensates_in_physical_units():
    """identify with noise_std (physical units) equals the batch compensated fit of the same
    data (the pipeline scales the signals; the model does not depend on the scales)."""
    N = 6000
    u, _, um, ym = _system(N, seed=11)
    res = _identify_structured(um, ym, N, noise_std=SIGMA, update_every=1)
    ref = structured_ls(um, ym, 2, noise_var=SIGMA**2)
    got = res.model
    assert rel_err(np.hstack([got.A, got.B]), np.hstack([ref.A, ref.B])) < 1e-8


def test_noise_estimated_from_data_converges_and_so_does_the_model():
    """eiv_noise_std on a simulated system with white noise on U, i, w (the force exact): the
    estimated standard deviations approach the true ones with N, and identify with
    noise_std="from_data" approaches the true model while plain least squares stays biased."""
    from estimators.noise import eiv_noise_std

    sigma = np.array([0.3, 0.0, 0.4, 0.25])  # U, F, i, w
    errs = []
    for N in (20000, 200000):
        rng = np.random.default_rng(N + 1)
        u = rng.standard_normal((N, 2))
        x = np.zeros((N, 2))
        for t in range(N - 1):
            x[t + 1] = A_TRUE @ x[t] + B_TRUE @ u[t]
        um = u + rng.standard_normal((N, 2)) * sigma[:2]
        ym = x + rng.standard_normal((N, 2)) * sigma[2:]
        est = eiv_noise_std(um[:, 0], um[:, 1], ym[:, 0], ym[:, 1])
        errs.append(np.abs(est - sigma).max())
        if N == 200000:
            assert est[1] == 0.0
            np.testing.assert_allclose(est, sigma, atol=0.02)
            comp = _identify_structured(um, ym, N, noise_std="from_data", update_every=1000)
            plain = _identify_structured(um, ym, N, update_every=1000)
            e_comp = np.abs(np.hstack([comp.model.A, comp.model.B]) - THETA).max()
            e_plain = np.abs(np.hstack([plain.model.A, plain.model.B]) - THETA).max()
            assert e_comp < 0.01 and e_plain > 5 * e_comp, (e_comp, e_plain)
    assert errs[1] < errs[0]


def test_noise_estimate_of_noise_free_data_is_zero_and_bad_input_is_named():
    from estimators.noise import eiv_noise_std

    u, x, _, _ = _system(3000, seed=5)
    est = eiv_noise_std(u[:, 0], u[:, 1], x[:, 0], x[:, 1])
    assert np.all(est < 1e-6)
    with pytest.raises(ValueError, match="same length"):
        eiv_noise_std(u[:10, 0], u[:, 1], x[:, 0], x[:, 1])
    with pytest.raises(ValueError, match="noise_std must be 4 standard deviations or 'from_data'"):
        identify("csir", u[:, 0], u[:, 1], x[:, 0], x[:, 1], 1e-3, noise_std="guess", extraction="structured")


def test_excitation_aware_updating_keeps_the_last_model_while_the_window_is_not_informative():
    """info_cond_max: when the two inputs become nearly collinear (the second the first plus
    1e-4 of its own), the window's normal matrix is ill-conditioned (about 1e8: the paper's
    recursion still runs, its own limit is 1e12); with the option the identifier keeps the
    model of the last informative window, without it B follows the noise."""
    rng = np.random.default_rng(21)
    N1, N2 = 1500, 1500
    u = rng.standard_normal((N1 + N2, 2))
    u[N1:, 1] = u[N1:, 0] + 1e-4 * rng.standard_normal(N2)
    x = np.zeros((N1 + N2, 2))
    for t in range(N1 + N2 - 1):
        x[t + 1] = A_TRUE @ x[t] + B_TRUE @ u[t]
    y = x + rng.standard_normal(x.shape) * 1e-3
    kw = dict(window=400, feedthrough=False, extraction="structured", update_every=10)
    held = RecursiveN4SID(2, 2, 2, 2, "csir", info_cond_max=1e4, **kw)
    free = RecursiveN4SID(2, 2, 2, 2, "csir", **kw)
    for t in range(N1 + N2):
        held.update(u[t], y[t])
        free.update(u[t], y[t])
        if t == N1 + 500:
            stuck = np.hstack([held.model().A, held.model().B])
    assert free.excitation_ok_ and free.extraction_failures_ == 0  # the paper's limits pass
    got = np.hstack([held.model().A, held.model().B])
    # the last update was while the window still held informative columns: none since the
    # window is all collinear (the last N2 - 400 samples)
    np.testing.assert_array_equal(got, stuck)
    assert np.abs(got - THETA).max() < 0.01
    assert held.extraction_failures_ > 0 and "info_cond_max" in held.last_error_
    err_free = np.abs(free.model().B - B_TRUE).max()
    assert err_free > 10 * np.abs(got[:, 2:] - B_TRUE).max(), err_free
    with pytest.raises(ValueError, match="info_cond_max must be > 1"):
        RecursiveN4SID(2, 2, 2, 2, "csir", info_cond_max=0.5, **kw)
    with pytest.raises(ValueError, match="info_cond_max .* needs extraction='structured'"):
        RecursiveN4SID(2, 2, 2, 2, "csir", window=400, feedthrough=False, info_cond_max=1e4)
