"""Structured extraction (known C = I): recursion == batch formula, planted models recovered,
compiled == interpreted kernels, the kept moments, breaks in the data."""

import numpy as np
import pytest
from est_helpers import TS, assert_recovers_edwm, batch_weights, edwm_io, rel_err

from estimators import _jit, _structured_kernels
from estimators.errors import ModelExtractionError
from estimators.recursive import RecursiveN4SID
from estimators.structured import structured_from_moments, structured_ls
from estimators.subspace_core import hankel_moments

N = 3000


def _noisy(N, seed):
    """EDWM data with output noise: the fit is not exact, so agreement is a real check."""
    u, y, d = edwm_io(N, seed=seed)
    rng = np.random.default_rng(seed + 100)
    return u, y + rng.standard_normal(y.shape) * np.array([0.5, 0.05]), d


def _rec(variant, i, beta=1.0, window=None, **kw):
    return RecursiveN4SID(
        2, 2, 2, i, variant, beta=beta, window=window, feedthrough=False, extraction="structured", **kw
    )


def test_batch_structured_is_least_squares_of_the_next_sample():
    """block_rows 2, no weights: ordinary least squares of y[t+1] on [y[t]; u[t]] (lstsq)."""
    u, y, _ = _noisy(1500, seed=1)
    m = structured_ls(u, y, 2)
    X = np.hstack([y[:-1], u[:-1]])
    theta = np.linalg.lstsq(X, y[1:], rcond=None)[0].T
    np.testing.assert_allclose(np.hstack([m.A, m.B]), theta, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(m.C, np.eye(2))
    np.testing.assert_array_equal(m.D, np.zeros((2, 2)))


def test_more_block_rows_sum_the_shifted_copies_of_the_regression():
    """block_rows i: the normal equations of the i - 1 row pairs are summed, i.e. least squares
    over the rows t = r .. r + ncol - 1 of every pair r."""
    u, y, _ = _noisy(900, seed=2)
    i = 4
    ncol = len(u) - i + 1
    X = np.vstack([np.hstack([y[r : r + ncol], u[r : r + ncol]]) for r in range(i - 1)])
    T = np.vstack([y[r + 1 : r + 1 + ncol] for r in range(i - 1)])
    theta = np.linalg.lstsq(X, T, rcond=None)[0].T
    m = structured_ls(u, y, i)
    np.testing.assert_allclose(np.hstack([m.A, m.B]), theta, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("i", [2, 5])
def test_planted_edwm_recovered_from_noise_free_data(i):
    u, y, d = edwm_io(1500, seed=3)
    assert_recovers_edwm(structured_ls(u, y, i), d)


CASES = [("rn4sid", 1.0, None), ("ff", 0.99, None), ("csir", 1.0, 300), ("cffsir", 0.99, 300), ("cffsir", 0.9, 100)]


@pytest.mark.parametrize("refresh_every", [10**9, 500], ids=["pure-recursion", "refreshed"])
@pytest.mark.parametrize("i", [2, 4])
@pytest.mark.parametrize("variant,beta,window", CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_recursion_equals_batch(variant, beta, window, i, refresh_every):
    u, y, _ = _noisy(N, seed=4)
    rec = _rec(variant, i, beta, window, update_every=7, refresh_every=refresh_every)
    for t in range(N):
        rec.update(u[t], y[t])
    rec._extract()  # a model from all columns
    ncol = N - i + 1
    w = batch_weights(beta, window, ncol)
    M = hankel_moments(u, y, i, w, rec.row_beta)
    assert rel_err(rec._M, M) < 1e-9  # the kept moments (window: added and removed)
    ref = structured_ls(u, y, i, w, row_beta=rec.row_beta)
    got = rec.model()
    assert rel_err(np.hstack([got.A, got.B]), np.hstack([ref.A, ref.B])) < 1e-9
    np.testing.assert_array_equal(rec._M, rec._M.T)  # symmetric terms only


def test_aff_structured_recursion_equals_batch_with_its_own_weights():
    u, y, _ = _noisy(2500, seed=5)
    y[1500:] += 2.0 * np.sin(np.arange(1000) * 0.3)[:, None]  # unmodelled: beta must react
    rec = _rec("aff", 3, 0.995, 300, update_every=5, refresh_every=10**9)
    betas = []
    for t in range(len(u)):
        rec.update(u[t], y[t])
        betas.append(rec.beta_)
    betas = np.array(betas[2:])
    assert np.all((betas >= rec.beta_min) & (betas <= 0.995)) and betas.min() < 0.995
    rec._extract()
    w = np.zeros(len(betas))
    w[-300:] = rec.column_weights()
    ref = structured_ls(u, y, 3, w, row_beta=rec.row_beta)
    assert rel_err(np.hstack([rec.model().A, rec.model().B]), np.hstack([ref.A, ref.B])) < 1e-9


def test_aff_structured_novelty_is_zero_on_the_model_and_grows_off_it():
    """sum_r |e_(r+1) - A e_r|^2 vanishes for a residual that follows the free dynamics."""
    A = np.array([[0.9, 0.1], [-0.2, 0.8]])
    i = 4
    e0 = np.array([1.0, -2.0])
    e = np.concatenate([np.linalg.matrix_power(A, k) @ e0 for k in range(i)])
    wy = 0.9 ** np.repeat(np.arange(i - 1, -1, -1), 2).astype(float)  # block-row weights
    assert _structured_kernels.shift_residual(e * wy, wy, A, i) < 1e-28
    e_bad = e.copy()
    e_bad[-1] += 0.5
    assert _structured_kernels.shift_residual(e_bad * wy, wy, A, i) == pytest.approx(0.25, rel=1e-12)


@pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not installed or FXBENCH_NO_NUMBA set")
@pytest.mark.parametrize(
    "variant,beta,window", [("csir", 1.0, 300), ("cffsir", 0.99, 300), ("aff", 0.99, 300), ("ff", 0.99, None)]
)
def test_compiled_and_interpreted_paths_agree(variant, beta, window):
    u, y, _ = _noisy(2000, seed=6)
    fast = _rec(variant, 3, beta, window, update_every=5)
    slow = _rec(variant, 3, beta, window, update_every=5)
    slow._kern = _jit.interpreted()  # what FXBENCH_NO_NUMBA=1 selects for the whole process
    for t in range(len(u)):
        a = fast.update(u[t], y[t])
        b = slow.update(u[t], y[t])
        assert a == b
        if a:
            np.testing.assert_allclose(fast.model().A, slow.model().A, rtol=1e-10, atol=1e-13)
            np.testing.assert_allclose(fast.model().B, slow.model().B, rtol=1e-10, atol=1e-13)
            assert fast.beta_ == pytest.approx(slow.beta_, rel=1e-12)
    assert fast.compiled and not slow.compiled


def test_break_sequence_keeps_columns_from_spanning_the_break():
    """Two runs fed with a break equal the batch over the columns inside each run."""
    u1, y1, _ = _noisy(700, seed=7)
    u2, y2, _ = _noisy(600, seed=8)
    i = 3
    rec = _rec("rn4sid", i, update_every=10**9)
    for t in range(len(u1)):
        rec.update(u1[t], y1[t])
    rec.break_sequence()
    for t in range(len(u2)):
        rec.update(u2[t], y2[t])
    rec._extract()
    M = hankel_moments(u1, y1, i) + hankel_moments(u2, y2, i)
    ref = structured_from_moments(M, 2, 2, i)
    assert rec.n_columns_ == len(u1) + len(u2) - 2 * (i - 1)
    assert rel_err(np.hstack([rec.model().A, rec.model().B]), np.hstack([ref.A, ref.B])) < 1e-9


def test_structured_needs_measured_states_and_refuses_collinear_data():
    with pytest.raises(ValueError, match="extraction='structured'"):
        RecursiveN4SID(3, 2, 2, 4, "csir", window=100, extraction="structured", feedthrough=False)
    with pytest.raises(ValueError, match="feedthrough"):
        RecursiveN4SID(2, 2, 2, 4, "csir", window=100, extraction="structured")
    with pytest.raises(ValueError, match="extraction must be one of"):
        RecursiveN4SID(2, 2, 2, 4, "csir", window=100, extraction="svd")
    u, y, _ = edwm_io(500, seed=9)
    u[:, 1] = 3.0 * u[:, 0]  # the force a multiple of the voltage: B is not determined
    with pytest.raises(ModelExtractionError, match="singular"):
        structured_ls(u, y, 2)


def test_structured_extraction_is_what_the_pipeline_uses():
    from estimators.pipeline import identify

    u, y, d = edwm_io(2000, seed=10)
    res = identify("csir", u[:, 0], u[:, 1], y[:, 0], y[:, 1], TS)
    assert res.identifier.rec.extraction == "structured"
    assert_recovers_edwm(res.model, d)
