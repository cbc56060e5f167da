"""Bias-compensated least squares (``RecursiveLeastSquares(noise_var=...)``, docs/method.md
section 5b).

Against theory: on a first-order ARX with white output noise of known variance, plain least
squares tends to ``a var_x / (var_x + sigma^2)`` while the compensated estimate tends to ``a``,
its error falling with N; the compensated recursion equals the batch formula
``(R - W D) Theta^T = C^T`` computed here with numpy. The row split of the regression baselines
that uses it: tests/test_est_row_split.py."""

import numpy as np
import pytest
from scipy.signal import lfilter

from estimators import _jit
from estimators.errors import NotReadyError
from estimators.least_squares import RecursiveIV, RecursiveLeastSquares, batch_ls

#: first-order ARX y+ = a y + b u, u white with unit variance, output noise std SIGMA
A1, B1, SIGMA = 0.8, 0.5, 0.5


def _arx(N: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(N)
    x = lfilter([0.0, B1], [1.0, -A1], u)  # x[t+1] = a x[t] + b u[t], x[0] = 0
    return u, x + SIGMA * rng.standard_normal(N)


def _final(rls: RecursiveLeastSquares, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    for t in range(len(u)):
        rls.update([u[t]], [y[t]])
    m = rls.model()
    return np.hstack([m.A, m.B]).ravel()


def test_plain_ls_is_biased_by_the_known_amount_and_the_compensated_estimate_converges():
    var_x = B1**2 / (1.0 - A1**2)  # stationary variance of the noise-free output
    a_ls = A1 * var_x / (var_x + SIGMA**2)  # (R + Sigma)^-1 R theta, R = diag(var_x, 1)
    errs: dict[int, list[float]] = {1000: [], 20000: []}
    for N in errs:
        for seed in range(4):
            u, y = _arx(N, seed)
            bc = _final(RecursiveLeastSquares(1, 1, noise_var=[0.0, SIGMA**2], update_every=N - 1), u, y)
            errs[N].append(bc[0] - A1)
            if N == 20000:
                ls = _final(RecursiveLeastSquares(1, 1, update_every=N - 1), u, y)
                assert abs(ls[0] - a_ls) < 0.01 and abs(ls[0] - A1) > 0.19, ls  # the known bias
                assert abs(ls[1] - B1) < 0.01 and abs(bc[1] - B1) < 0.01  # u exact: b unbiased
    rms = {N: float(np.sqrt(np.mean(np.square(e)))) for N, e in errs.items()}
    assert max(abs(e) for e in errs[20000]) < 0.01, errs
    assert rms[20000] < 0.4 * rms[1000], rms  # about 1/sqrt(N): 0.22 expected


def _batch_bcls(phi: np.ndarray, target: np.ndarray, beta: float, delta: float, d_phi: np.ndarray) -> np.ndarray:
    """``Theta^T`` of ``(beta^K / delta I + sum_k w_k phi phi^T - W D) Theta^T = sum_k w_k phi y^T``."""
    K = phi.shape[0]
    w = np.array([beta ** (K - 1 - k) for k in range(K)])
    R = beta**K / delta * np.eye(phi.shape[1]) + np.einsum("k,ka,kb->ab", w, phi, phi)
    C = np.einsum("k,ka,kb->ab", w, phi, target)
    return np.linalg.solve(R - w.sum() * np.diag(d_phi), C)


@pytest.mark.parametrize("beta", [1.0, 0.999])
def test_the_compensated_recursion_equals_the_batch_formula(beta):
    rng = np.random.default_rng(7)
    N = 3000
    A = np.array([[0.9, 0.05], [-0.1, 0.95]])
    B = np.array([[0.3, 0.0], [0.02, -0.2]])
    u = rng.standard_normal((N, 2))
    x = np.zeros((N, 2))
    for t in range(N - 1):
        x[t + 1] = A @ x[t] + B @ u[t]
    y = x + rng.standard_normal((N, 2)) * [0.2, 0.1]
    u_m = u + rng.standard_normal((N, 2)) * [0.1, 0.0]
    nv = np.array([0.01, 0.0, 0.04, 0.01])  # inputs, then outputs (as RecursiveN4SID)
    rls = RecursiveLeastSquares(2, 2, beta=beta, noise_var=nv, update_every=500)
    seen = 0
    for t in range(N):
        if rls.update(u_m[t], y[t]):
            seen += 1
            phi = np.hstack([y[:t], u_m[:t]])  # rows k = 0 .. t-1: phi[k] -> y[k+1]
            want = _batch_bcls(phi, y[1 : t + 1], beta, 1e9, np.array([0.04, 0.01, 0.01, 0.0])).T
            got = np.hstack([rls.model().A, rls.model().B])
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    assert seen >= 5
    W = sum(beta**k for k in range(N - 1))
    assert rls.total_weight_ == pytest.approx(W, rel=1e-12)


def test_an_extraction_the_noise_moments_overwhelm_keeps_the_previous_model():
    u, y = _arx(400, seed=1)
    rls = RecursiveLeastSquares(1, 1, noise_var=[0.0, 100.0], update_every=10)
    for t in range(len(u)):
        assert not rls.update([u[t]], [y[t]])
    assert not rls.has_model() and rls.extraction_failures_ > 30
    assert "not positive definite" in (rls.last_error_ or "")
    with pytest.raises(NotReadyError):
        rls.model()


def test_batch_ls_with_noise_var_is_the_compensated_formula():
    u, y = _arx(2000, seed=2)
    rls = RecursiveLeastSquares(1, 1, beta=0.998, noise_var=[0.0, SIGMA**2], update_every=1999)
    got = _final(rls, u, y)
    np.testing.assert_allclose(batch_ls(u, y, beta=0.998, noise_var=[0.0, SIGMA**2]).ravel(), got, rtol=1e-9)


def test_bad_compensation_options_are_refused_naming_them():
    with pytest.raises(ValueError, match="instruments are its remedy"):
        RecursiveIV(2, 2, noise_var=[0.1] * 4)
    with pytest.raises(ValueError, match="noise_var .* needs forgetting='exponential'"):
        RecursiveLeastSquares(2, 2, forgetting="directional", noise_var=[0.1] * 4)
    with pytest.raises(ValueError, match="noise_var must be 4 finite variances"):
        RecursiveLeastSquares(2, 2, noise_var=[0.1, -1.0, 0.1, 0.1])
    with pytest.raises(ValueError, match="noise_var must be 4 finite variances"):
        RecursiveLeastSquares(2, 2, noise_var=[0.1] * 3)


@pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not installed or FXBENCH_NO_NUMBA set")
def test_compiled_and_interpreted_compensation_agree():
    u, y = _arx(3000, seed=4)
    fast = RecursiveLeastSquares(1, 1, beta=0.999, noise_var=[0.0, SIGMA**2], update_every=7)
    slow = RecursiveLeastSquares(1, 1, beta=0.999, noise_var=[0.0, SIGMA**2], update_every=7)
    slow._kern = _jit.interpreted()
    models = 0
    for t in range(len(u)):
        a, b = fast.update([u[t]], [y[t]]), slow.update([u[t]], [y[t]])
        assert a == b
        if a:
            models += 1
            np.testing.assert_allclose(fast.model().A, slow.model().A, rtol=1e-12)
            np.testing.assert_allclose(fast.model().B, slow.model().B, rtol=1e-12)
    assert models > 100 and fast.compiled and not slow.compiled
