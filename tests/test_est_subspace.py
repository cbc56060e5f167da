"""Batch N4SID against theory: planted systems recovered exactly from noise-free data."""

import numpy as np
import pytest
from est_helpers import edwm_io, random_stable_system, simulate_lti

from estimators.errors import InsufficientExcitationError, ModelExtractionError
from estimators.statespace import StateSpaceModel
from estimators.subspace import n4sid
from estimators.subspace_core import batch_compression, hankel_columns


def _markov_true(A, B, C, D, k):
    return StateSpaceModel(A, B, C, D).markov_parameters(k)


def test_n4sid_recovers_edwm_eigenvalues_markov_and_physical_matrices():
    u, y, d = edwm_io(1500, seed=1)
    model = n4sid(u, y, n=2, block_rows=10, feedthrough=False)
    true_ev = np.linalg.eigvals(d.Ad)
    np.testing.assert_allclose(np.sort_complex(model.eigenvalues()), np.sort_complex(true_ev), rtol=0, atol=1e-8)
    B = np.hstack([d.Bd, d.Dd])
    mk = model.markov_parameters(12)
    mk_true = _markov_true(d.Ad, B, np.eye(2), np.zeros((2, 2)), 12)
    np.testing.assert_allclose(mk, mk_true, rtol=1e-8, atol=1e-8 * np.abs(mk_true).max())
    # with C = I the physical coordinates are unique: the matrices themselves are recovered
    phys = model.to_physical()
    np.testing.assert_allclose(phys.A, d.Ad, atol=1e-9)
    np.testing.assert_allclose(phys.B, B, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(phys.C, np.eye(2))


@pytest.mark.parametrize("seed", [3, 4])
def test_n4sid_random_mimo_with_feedthrough(seed):
    A, B, C, D = random_stable_system(3, 2, 2, seed)
    rng = np.random.default_rng(seed + 10)
    u = rng.standard_normal((800, 2))
    y = simulate_lti(A, B, C, D, u)
    model = n4sid(u, y, n=3, block_rows=6)
    np.testing.assert_allclose(np.sort_complex(model.eigenvalues()), np.sort_complex(np.linalg.eigvals(A)), atol=1e-9)
    np.testing.assert_allclose(model.markov_parameters(8), _markov_true(A, B, C, D, 8), atol=1e-9)
    # the singular values show the order: a gap after the third
    sv = model.singular_values
    assert sv[3] < 1e-10 * sv[2]


@pytest.mark.parametrize("beta", [1.0, 0.99, 0.9])
def test_n4sid_weighted_and_row_weighted_exact(beta):
    u, y, d = edwm_io(1200, seed=2)
    ncol = 1200 - 10 + 1
    w = beta ** np.arange(ncol)[::-1]
    model = n4sid(u, y, 2, 10, weights=w, row_beta=beta, feedthrough=False)
    np.testing.assert_allclose(
        np.sort_complex(model.eigenvalues()), np.sort_complex(np.linalg.eigvals(d.Ad)), atol=1e-8
    )


def test_batch_compression_is_the_projection_formula():
    rng = np.random.default_rng(5)
    u = rng.standard_normal((300, 2))
    y = rng.standard_normal((300, 2))
    w = rng.uniform(0.1, 1.0, 300 - 5 + 1)
    c = batch_compression(u, y, 5, w)
    Uh = hankel_columns(u, 5).T
    Yh = hankel_columns(y, 5).T
    W = np.diag(w)
    Pi = W - W @ Uh.T @ np.linalg.inv(Uh @ W @ Uh.T) @ Uh @ W
    np.testing.assert_allclose(c.Xi, Yh @ Pi @ Yh.T, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(c.P, np.linalg.inv(Uh @ W @ Uh.T), rtol=1e-10)
    np.testing.assert_allclose(c.G, Yh @ W @ Uh.T, rtol=1e-12)


def test_hankel_columns_layout():
    x = np.arange(12.0).reshape(6, 2)
    H = hankel_columns(x, 3)
    np.testing.assert_array_equal(H[0], [0, 1, 2, 3, 4, 5])
    np.testing.assert_array_equal(H[-1], [6, 7, 8, 9, 10, 11])
    assert H.shape == (4, 6)


def test_n4sid_bad_inputs():
    u, y, _ = edwm_io(400, seed=0)
    with pytest.raises(ValueError, match="same number of samples"):
        n4sid(u[:-1], y, 2, 10)
    with pytest.raises(ValueError, match=r"u must have shape \(N, channels\)"):
        n4sid(u[:, :, None], y, 2, 10)
    bad = y.copy()
    bad[17, 1] = np.nan
    with pytest.raises(ValueError, match="y contains NaN/Inf .*first at sample 17"):
        n4sid(u, bad, 2, 10)
    with pytest.raises(ValueError, match=r"n=21 is too large .* need n <= l\*\(block_rows-1\) = 18"):
        n4sid(u, y, 21, 10)
    with pytest.raises(ValueError, match="block_rows must be an integer >= 2"):
        n4sid(u, y, 2, 1)
    with pytest.raises(ValueError, match="too few samples"):
        n4sid(u[:25], y[:25], 2, 10)
    with pytest.raises(ValueError, match=r"weights must have shape \(391,\)"):
        n4sid(u, y, 2, 10, weights=np.ones(5))
    with pytest.raises(ValueError, match="row_beta must be in"):
        n4sid(u, y, 2, 10, row_beta=1.5)


def test_n4sid_insufficient_excitation_detected():
    u, y, _ = edwm_io(400, seed=0)
    const = np.column_stack([np.full(400, 100.0), u[:, 1]])  # constant voltage
    with pytest.raises(InsufficientExcitationError, match="insufficient excitation: U U\\^T"):
        n4sid(const, y, 2, 10)


def test_n4sid_rank_deficient_xi_reported():
    rng = np.random.default_rng(0)
    u = rng.standard_normal((300, 2))
    y = u @ np.array([[1.0, 0.5], [0.0, 2.0]])  # static map: no state at all
    with pytest.raises(ModelExtractionError, match="fewer than n=2 significant singular values"):
        n4sid(u, y, 2, 5)


def test_statespace_physical_coordinates_and_simulation():
    A, B, C, D = random_stable_system(2, 2, 2, seed=8)
    model = StateSpaceModel(A, B, C, D, dt=1e-3)
    phys = model.to_physical()
    np.testing.assert_allclose(phys.C, np.eye(2))
    np.testing.assert_allclose(phys.markov_parameters(6), model.markov_parameters(6), atol=1e-12)
    rng = np.random.default_rng(0)
    u = rng.standard_normal((50, 2))
    np.testing.assert_allclose(phys.simulate(u), model.simulate(u), atol=1e-12)
    with pytest.raises(ModelExtractionError, match="physical coordinates need n == l"):
        StateSpaceModel(np.eye(3) * 0.5, np.ones((3, 2)), np.ones((2, 3)), np.zeros((2, 2))).to_physical()
    with pytest.raises(ModelExtractionError, match="C is singular or ill-conditioned"):
        StateSpaceModel(A, B, np.ones((2, 2)), D).to_physical()
