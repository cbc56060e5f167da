"""Directional forgetting of recursive least squares (forgetting="directional"): against the
theory (unexcited directions keep their information, the excited combination forgets
exponentially), the information-form recursion computed independently, compiled ==
interpreted."""

import numpy as np
import pytest

from estimators import _jit
from estimators.least_squares import RecursiveIV, RecursiveLeastSquares
from estimators.pipeline import identify

A = np.array([[0.9, 0.05], [-0.1, 0.8]])
B = np.array([[1.0, 0.0], [0.3, 0.5]])


def _data(N, seed, second_input=True, noise=0.01):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((N, 2))
    if not second_input:
        u[:, 1] = 0.0
    x = np.zeros((N, 2))
    for t in range(N - 1):
        x[t + 1] = A @ x[t] + B @ u[t]
    return u, x + noise * rng.standard_normal(x.shape)


def test_an_unexcited_direction_keeps_its_information_and_exponential_forgetting_winds_up():
    """The second input is always 0: the direction e_4 of phi = [y; u] is never excited. With
    directional forgetting its information (P[3, 3] = delta, no coupling) is unchanged; with
    exponential forgetting it is discounted every row, P[3, 3] = delta / beta^K (windup)."""
    u, y = _data(3000, seed=1, second_input=False)
    beta, delta = 0.99, 1e3
    d = RecursiveLeastSquares(2, 2, beta=beta, delta=delta, forgetting="directional")
    e = RecursiveLeastSquares(2, 2, beta=beta, delta=delta)
    for t in range(len(u)):
        d.update(u[t], y[t])
        e.update(u[t], y[t])
    K = e.rows_
    assert d.P[3, 3] == delta and np.all(d.P[3, :3] == 0.0)
    assert e.P[3, 3] == pytest.approx(delta / beta**K, rel=1e-9)
    # the excited part is estimated as well by both: A and the first input's column
    for r in (d, e):
        np.testing.assert_allclose(r.model().A, A, atol=0.01)
        np.testing.assert_allclose(r.model().B[:, 0], B[:, 0], atol=0.01)


def test_the_excited_combination_forgets_exponentially_with_the_new_sample_added():
    """Information about phi^T theta, 1 / (phi^T P phi): after the row of phi it is
    beta (1 / r + 1), r = phi^T P phi before the row (module docstring)."""
    u, y = _data(400, seed=2)
    beta = 0.95
    d = RecursiveLeastSquares(2, 2, beta=beta, delta=10.0, forgetting="directional")
    d.update(u[0], y[0])
    for t in range(1, len(u)):
        phi = np.concatenate([y[t - 1], u[t - 1]])
        r = phi @ d.P @ phi
        d.update(u[t], y[t])
        assert 1.0 / (phi @ d.P @ phi) == pytest.approx(beta * (1.0 / r + 1.0), rel=1e-8)


def _information_form(u, y, beta, delta):
    """Independent computation: R_k = R + eps phi phi^T and the normal equations
    R_k Theta_k^T = R Theta^T + phi (y^T - (1 - eps) phi^T Theta^T), solved with numpy."""
    R = np.eye(4) / delta
    Th = np.zeros((2, 4))
    for t in range(1, len(u)):
        phi = np.concatenate([y[t - 1], u[t - 1]])
        r = phi @ np.linalg.solve(R, phi)
        eps = beta - (1.0 - beta) / r
        rhs = R @ Th.T + np.outer(phi, y[t] - (1.0 - eps) * (Th @ phi))
        R = R + eps * np.outer(phi, phi)
        Th = np.linalg.solve(R, rhs).T
    return R, Th


@pytest.mark.parametrize("beta", [0.99, 0.999])
def test_the_recursion_equals_the_information_form(beta):
    u, y = _data(1500, seed=3)
    d = RecursiveLeastSquares(2, 2, beta=beta, delta=100.0, forgetting="directional")
    for t in range(len(u)):
        d.update(u[t], y[t])
    R, Th = _information_form(u, y, beta, 100.0)
    np.testing.assert_allclose(d.Theta, Th, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.linalg.inv(R), d.P, rtol=1e-7, atol=1e-12)


def test_without_forgetting_directional_is_ordinary_least_squares():
    u, y = _data(800, seed=4)
    d = RecursiveLeastSquares(2, 2, beta=1.0, forgetting="directional")
    e = RecursiveLeastSquares(2, 2, beta=1.0)
    for t in range(len(u)):
        d.update(u[t], y[t])
        e.update(u[t], y[t])
    np.testing.assert_allclose(d.Theta, e.Theta, rtol=1e-10, atol=1e-12)


@pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not installed or FXBENCH_NO_NUMBA set")
def test_compiled_and_interpreted_agree():
    u, y = _data(1000, seed=5)
    fast = RecursiveLeastSquares(2, 2, beta=0.99, forgetting="directional", update_every=7)
    slow = RecursiveLeastSquares(2, 2, beta=0.99, forgetting="directional", update_every=7)
    slow._kern = _jit.interpreted()
    for t in range(len(u)):
        assert fast.update(u[t], y[t]) == slow.update(u[t], y[t])
    np.testing.assert_allclose(fast.Theta, slow.Theta, rtol=1e-12, atol=1e-14)
    assert fast.compiled and not slow.compiled


def test_bad_forgetting_is_refused_and_the_pipeline_passes_it():
    with pytest.raises(ValueError, match="forgetting must be 'exponential' or 'directional'"):
        RecursiveLeastSquares(2, 2, forgetting="sideways")
    with pytest.raises(ValueError, match="not of the instrumental variables"):
        RecursiveIV(2, 2, forgetting="directional")
    u, y = _data(2000, seed=6)
    res = identify("rls", u[:, 0], u[:, 1], y[:, 0], y[:, 1], 1e-3, beta=0.995, forgetting="directional")
    np.testing.assert_allclose(res.model.A, A, atol=0.01)
