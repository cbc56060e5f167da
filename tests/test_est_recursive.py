"""Recursive subspace identification: recursion == batch formula, exact recovery, tracking."""

import numpy as np
import pytest
from est_helpers import TS, assert_recovers_edwm, batch_weights, edwm_io, rel_err

from estimators.edwm import EDWMParams, discretize
from estimators.errors import NotReadyError
from estimators.recursive import RecursiveN4SID
from estimators.subspace_core import (
    batch_compression,
    block_row_weights,
    compression_from_moments,
    hankel_columns,
)

I_ROWS = 6
N_RANDOM = 3000


def _random_data(N, seed):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((N, 2)), rng.standard_normal((N, 2))


CASES = [
    ("rn4sid", 1.0, None),
    ("ff", 0.99, None),
    ("ff", 0.95, None),
    ("csir", 1.0, 300),
    ("cffsir", 0.99, 300),
    ("cffsir", 0.9, 100),
]


@pytest.mark.parametrize("refresh_every", [10**9, 500], ids=["pure-recursion", "refreshed"])
@pytest.mark.parametrize("variant,beta,window", CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_recursion_equals_batch(variant, beta, window, refresh_every):
    u, y = _random_data(N_RANDOM, seed=11)
    rec = RecursiveN4SID(
        2, 2, 2, I_ROWS, variant, beta=beta, window=window, refresh_every=refresh_every, update_every=10**9
    )
    for t in range(N_RANDOM):
        rec.update(u[t], y[t])
    ncol = N_RANDOM - I_ROWS + 1
    assert rec.n_columns_ == ncol
    w = batch_weights(beta, window, ncol)
    ref = batch_compression(u, y, I_ROWS, w, row_beta=rec.row_beta)
    assert rel_err(rec.P, ref.P) < 1e-9
    assert rel_err(rec.G, ref.G) < 1e-9
    assert rel_err(rec.Xi, ref.Xi) < 1e-9
    assert rel_err(rec.H, ref.H) < 1e-9
    np.testing.assert_array_equal(rec._S, rec._S.T)  # exactly symmetric by construction


def test_cffsir_row_weighting_is_T_l_Xi_T_l():
    """Block-row weighting leaves U's row space alone: Xi_w = T_l Xi T_l (docs/method.md 5)."""
    u, y = _random_data(800, seed=2)
    beta = 0.9
    plain = batch_compression(u, y, I_ROWS, None)
    weighted = batch_compression(u, y, I_ROWS, None, row_beta=beta)
    tl = block_row_weights(beta, I_ROWS, 2)
    np.testing.assert_allclose(
        weighted.Xi, tl[:, None] * plain.Xi * tl[None, :], rtol=1e-9, atol=1e-9 * np.abs(weighted.Xi).max()
    )


def test_aff_recursion_equals_batch_with_its_own_weights():
    u, y, _ = edwm_io(2500, seed=3)
    rng = np.random.default_rng(4)
    y = y + rng.standard_normal(y.shape) * np.array([1.0, 0.2])  # residual -> varying beta
    rec = RecursiveN4SID(
        2, 2, 2, I_ROWS, "aff", beta=0.995, window=300, update_every=5, refresh_every=10**9, feedthrough=False
    )
    betas = []
    for t in range(len(u)):
        rec.update(u[t], y[t])
        betas.append(rec.beta_)
    betas = np.array(betas[I_ROWS - 1 :])
    assert np.all((betas >= rec.beta_min) & (betas <= 0.995))
    assert betas.min() < 0.995  # it did adapt
    # batch weights: products of the betas applied after each column, last `window` columns
    ncol = len(betas)
    logc = np.concatenate([np.cumsum(np.log(betas[::-1]))[::-1][1:], [0.0]])
    w = np.exp(logc)
    w[: ncol - 300] = 0.0
    np.testing.assert_allclose(rec.column_weights(), w[-300:], rtol=1e-10)
    ref = batch_compression(u, y, I_ROWS, w, row_beta=0.995)
    assert rel_err(rec.P, ref.P) < 1e-9
    assert rel_err(rec.Xi, ref.Xi) < 1e-9


def test_paper_correction_term_equals_rank_one_form():
    """The C-SIR correction dXi = y1 y1^T - G (P - P2) G^T - y1 u1^T P2 G^T - (G - y1 u1^T) P2 u1
    y1^T equals eps eps^T / (1 - u1^T P u1) with eps = y1 - G P u1 (docs/method.md 5)."""
    rng = np.random.default_rng(7)
    Uh = rng.standard_normal((8, 60))
    Yh = rng.standard_normal((5, 60))
    P = np.linalg.inv(Uh @ Uh.T)
    G = Yh @ Uh.T
    Xi = Yh @ Yh.T - G @ P @ G.T
    u1, y1 = Uh[:, 0], Yh[:, 0]
    P2 = P + np.outer(P @ u1, P @ u1) / (1 - u1 @ P @ u1)
    dXi = (
        np.outer(y1, y1)
        - G @ (P - P2) @ G.T
        - np.outer(y1, u1) @ P2 @ G.T
        - (G - np.outer(y1, u1)) @ P2 @ np.outer(u1, y1)
    )
    eps = y1 - G @ P @ u1
    d = 1 - u1 @ P @ u1
    np.testing.assert_allclose(dXi, np.outer(eps, eps) / d, rtol=1e-10, atol=1e-10)
    # and the downdated quantities are the batch ones without the first column
    U2, Y2 = Uh[:, 1:], Yh[:, 1:]
    np.testing.assert_allclose(P2, np.linalg.inv(U2 @ U2.T), rtol=1e-10)
    np.testing.assert_allclose(Xi - dXi, Y2 @ Y2.T - Y2 @ U2.T @ P2 @ U2 @ Y2.T, atol=1e-9)


LTI = [
    ("rn4sid", 1.0, None),
    ("ff", 0.999, None),
    ("ff", 0.95, None),
    ("csir", 1.0, 200),
    ("cffsir", 0.995, 200),
    ("cffsir", 0.95, 200),
    ("aff", 0.995, 200),
]


@pytest.mark.parametrize("variant,beta,window", LTI, ids=[f"{c[0]}-{c[1]}" for c in LTI])
def test_recursive_variants_recover_lti_edwm(variant, beta, window):
    u, y, d = edwm_io(1500, seed=5)
    rec = RecursiveN4SID(2, 2, 2, 10, variant, beta=beta, window=window, update_every=50, feedthrough=False)
    for t in range(len(u)):
        rec.update(u[t], y[t])
    model = rec.model()
    assert_recovers_edwm(model, d)


def _jump_data(N1, N2, seed):
    p1 = EDWMParams()
    p2 = EDWMParams(R=0.5, b=0.2)
    rng = np.random.default_rng(seed)
    N = N1 + N2
    U = 100.0 + 20.0 * np.sign(rng.standard_normal(N))
    F = 600.0 + 200.0 * rng.standard_normal(N)
    x = np.zeros(2)
    y = np.empty((N, 2))
    d1, d2 = discretize(p1, TS), discretize(p2, TS)
    for t in range(N):
        d = d1 if t < N1 else d2
        y[t] = x
        x = d.Ad @ x + d.Bd[:, 0] * U[t] + d.Dd[:, 0] * F[t]
    return np.column_stack([U, F]), y, np.linalg.eigvals(d2.Ad)


def test_tracking_after_parameter_jump_orderings():
    """Theory: once the window holds only post-jump columns (p + i - 1 samples after the jump),
    C-SIR and CFF-SIR identify the new system exactly; plain RN4SID still mixes both systems."""
    N1, p, i = 1500, 200, 10
    u, y, ev2 = _jump_data(N1, 1200, seed=6)
    ev2 = np.sort_complex(ev2)
    ids = {"rn4sid": (1.0, None), "csir": (1.0, p), "cffsir": (0.99, p)}
    recs = {k: RecursiveN4SID(2, 2, 2, i, k, beta=b, window=w, feedthrough=False) for k, (b, w) in ids.items()}
    err = {k: [] for k in recs}
    for t in range(len(u)):
        for k, r in recs.items():
            r.update(u[t], y[t])
            err[k].append(np.abs(np.sort_complex(r.eigenvalues()) - ev2).max() if r.has_model() else np.inf)
    # the first column entirely after the jump starts at N1; it is complete at N1 + i - 1, and
    # the window is all-new once p such columns are in
    t_clean = N1 + i - 1 + p - 1
    for k in ("csir", "cffsir"):
        assert err[k][t_clean] < 1e-7, k
        assert err[k][t_clean - 5] > 1e-6, k  # before that, old columns remain in the window
    assert err["rn4sid"][t_clean] > 1e-3
    assert err["rn4sid"][-1] > 1e-4  # never forgets


def test_aff_lowers_beta_after_jump_and_stays_in_bounds():
    u, y, _ = _jump_data(1500, 1500, seed=8)
    rec = RecursiveN4SID(2, 2, 2, 10, "aff", beta=0.998, window=400, beta_min=0.95, update_every=5, feedthrough=False)
    betas = []
    for t in range(len(u)):
        rec.update(u[t], y[t])
        betas.append(rec.beta_)
    betas = np.array(betas)
    assert np.all((betas >= 0.95) & (betas <= 0.998))
    assert np.all(betas[800:1500] == 0.998)  # no change, nominal factor
    assert betas[1500:1600].min() < 0.97  # reacted to the jump


def test_nonfinite_raise_and_skip():
    u, y = _random_data(400, seed=9)
    rec = RecursiveN4SID(2, 2, 2, 5, "rn4sid")
    for t in range(50):
        rec.update(u[t], y[t])
    with pytest.raises(ValueError, match="non-finite sample at sample 50"):
        rec.update([np.nan, 0.0], y[50])
    # skip: columns containing the bad sample are never formed
    rec = RecursiveN4SID(2, 2, 2, 5, "rn4sid", nonfinite="skip", refresh_every=10**9)
    k = 200
    ub = u.copy()
    ub[k, 0] = np.inf
    for t in range(400):
        rec.update(ub[t], y[t])
    assert rec.n_skipped_ == 1
    cols_u = np.vstack([hankel_columns(u[:k], 5), hankel_columns(u[k + 1 :], 5)])
    cols_y = np.vstack([hankel_columns(y[:k], 5), hankel_columns(y[k + 1 :], 5)])
    Phi = np.hstack([cols_u, cols_y])
    ref = compression_from_moments(Phi.T @ Phi, 10)
    assert rec.n_columns_ == Phi.shape[0]
    assert rel_err(rec.Xi, ref.Xi) < 1e-9
    assert np.all(np.isfinite(rec._S))


def test_excitation_loss_detected_then_recovered():
    u, y, d = edwm_io(2600, seed=10)
    u = u.copy()
    u[800:1800] = [100.0, 600.0]  # constant inputs for longer than the window
    yy = np.empty_like(y)
    x = np.zeros(2)
    B = np.hstack([d.Bd, d.Dd])
    for t in range(len(u)):
        yy[t] = x
        x = d.Ad @ x + B @ u[t]
    rec = RecursiveN4SID(2, 2, 2, 10, "csir", window=300, update_every=10, feedthrough=False)
    ok = []
    for t in range(len(u)):
        rec.update(u[t], yy[t])
        ok.append(rec.excitation_ok_)
        assert np.all(np.isfinite(rec._S))
    assert rec.excitation_losses_ >= 1
    assert not all(ok[800:1800])
    assert ok[-1]
    np.testing.assert_allclose(np.sort_complex(rec.eigenvalues()), np.sort_complex(np.linalg.eigvals(d.Ad)), atol=1e-8)


def test_not_ready_before_data():
    rec = RecursiveN4SID(2, 2, 2, 10, "csir", window=100)
    with pytest.raises(NotReadyError, match="no model yet: 0 Hankel columns seen"):
        rec.model()
    with pytest.raises(NotReadyError, match="recursion is not running"):
        rec.Xi  # noqa: B018


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(variant="ff", beta=0.0), r"beta must be in \(0, 1\], got 0.0"),
        (dict(variant="ff", beta=1.2), r"beta must be in \(0, 1\], got 1.2"),
        (dict(variant="rn4sid", beta=0.9), "beta must be 1 for variant 'rn4sid'"),
        (
            dict(variant="csir", window=20),
            r"window=20 is too small for block_rows=10: need at "
            r"least m\*block_rows \+ n = 22",
        ),
        (dict(variant="cffsir"), "window is required for variant 'cffsir'"),
        (dict(variant="ff", window=100), "window is only used by variants"),
        (dict(variant="nope"), "variant must be one of"),
        (dict(variant="ff", colour=1), r"unknown option\(s\) \['colour'\]"),
        (dict(variant="cffsir", window=100, beta_min=0.9), "only used by variant 'aff'"),
        (dict(variant="aff", window=100, beta=0.99, beta_min=0.995), "must not exceed beta"),
        (dict(variant="ff", update_every=0), "update_every must be an integer >= 1"),
        (
            dict(variant="aff", window=100, beta=0.99, aff_threshold="x"),
            "aff_threshold must be a finite number, got 'x'",
        ),
        (dict(variant="ff", rcond_tol=None), "rcond_tol must be a finite number, got None"),
        (dict(variant="ff", dt=0.0), r"dt must be finite and > 0 \[s\], got 0.0"),
    ],
)
def test_constructor_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RecursiveN4SID(2, 2, 2, 10, **kwargs)


def test_order_and_shape_errors():
    with pytest.raises(ValueError, match=r"n=21 is too large"):
        RecursiveN4SID(21, 2, 2, 10, "rn4sid")
    rec = RecursiveN4SID(2, 2, 2, 10, "rn4sid")
    with pytest.raises(ValueError, match=r"u_t must have shape \(2,\), got a list of length 3"):
        rec.update([1.0, 2.0, 3.0], [1.0, 2.0])


@pytest.mark.slow
def test_long_run_stays_finite_symmetric_and_exact():
    """1e6 samples of C-SIR (sliding window without forgetting: the drift-prone case)."""
    N, p, i = 1_000_000, 300, 6
    rng = np.random.default_rng(12)
    rec = RecursiveN4SID(2, 2, 2, i, "csir", window=p, update_every=10**9)
    u = rng.standard_normal((N, 2))
    y = rng.standard_normal((N, 2))
    for t in range(N):
        rec.update(u[t], y[t])
    S = rec._S
    assert np.all(np.isfinite(S))
    np.testing.assert_array_equal(S, S.T)
    tail = p + i - 1
    ref = batch_compression(u[-tail:], y[-tail:], i)
    assert rel_err(rec.P, ref.P) < 1e-9
    assert rel_err(rec.Xi, ref.Xi) < 1e-9
