"""Shared data generators for the estimator tests (seeded, noise-free unless stated)."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.edwm import EDWMParams, discretize

TS = 1e-3


def simulate_lti(A, B, C, D, u, x0=None):
    """Simulate ``x+ = A x + B u``, ``y = C x + D u``; returns y (N, l)."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, C, D))
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, float)
    y = np.empty((u.shape[0], C.shape[0]))
    for t in range(u.shape[0]):
        y[t] = C @ x + D @ u[t]
        x = A @ x + B @ u[t]
    return y


def edwm_io(N, seed=0, params=None, Ts=TS):
    """Persistently exciting ``[U, Fx]`` (random binary U, Gaussian Fx) and the EDWM outputs."""
    rng = np.random.default_rng(seed)
    p = params or EDWMParams()
    d = discretize(p, Ts)
    U = 100.0 + 20.0 * np.sign(rng.standard_normal(N))
    F = 600.0 + 200.0 * rng.standard_normal(N)
    u = np.column_stack([U, F])
    B = np.hstack([d.Bd, d.Dd])
    y = simulate_lti(d.Ad, B, np.eye(2), np.zeros((2, 2)), u)
    return u, y, d


def noisy_edwm_record(n, seed, noise):
    """``U`` [V], ``Fx`` [N] and the EDWM's ``i`` [A], ``w`` [rad/s] (:func:`edwm_io`, seeded
    ``seed``), the outputs with white noise of standard deviation ``noise`` (seeded ``seed + 1``)."""
    u, y, _ = edwm_io(n, seed=seed)
    rng = np.random.default_rng(seed + 1)
    U, F = u[:, 0].copy(), u[:, 1].copy()
    return U, F, y[:, 0] + noise * rng.standard_normal(n), y[:, 1] + noise * rng.standard_normal(n)


def random_stable_system(n, m, l, seed, radius=0.9):  # noqa: E741
    """A random real stable MIMO system (A, B, C, D)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= radius / max(abs(np.linalg.eigvals(A)))
    return A, rng.standard_normal((n, m)), rng.standard_normal((l, n)), rng.standard_normal((l, m))


def simulate_edwm_scalar(params, Ts, U, F, x0=(0.0, 0.0)):
    """EDWM outputs ``[i, w]`` (N, 2) for voltage U (N,) and force F (N,) (exact ZOH)."""
    d = discretize(params, Ts)
    return simulate_lti(d.Ad, np.hstack([d.Bd, d.Dd]), np.eye(2), np.zeros((2, 2)), np.column_stack([U, F]), x0)


def assert_recovers_edwm(model, d, count=10):
    """``model`` has the eigenvalues (atol 1e-8) and the first ``count`` Markov parameters
    (rtol 1e-7) of the discrete EDWM ``d`` with inputs ``[U, Fx]``, outputs ``[i, w]``: the
    reference ``0, B, A B, A^2 B, ...`` (``C = I``, ``D = 0``) is computed here independently."""
    np.testing.assert_allclose(
        np.sort_complex(model.eigenvalues()), np.sort_complex(np.linalg.eigvals(d.Ad)), atol=1e-8
    )
    B = np.hstack([d.Bd, d.Dd])
    true = np.zeros((count, 2, 2))
    AkB = B
    for k in range(1, count):
        true[k] = AkB
        AkB = d.Ad @ AkB
    np.testing.assert_allclose(model.markov_parameters(count), true, rtol=1e-7, atol=1e-8 * np.abs(true).max())


def batch_weights(beta, window, ncol):
    """Column weights ``beta^age`` of ``ncol`` columns (newest last), zero outside the last
    ``window`` columns (``window`` None: all kept): what a recursion with constant forgetting
    represents."""
    age = np.arange(ncol)[::-1].astype(float)
    w = beta**age
    if window is not None:
        w = np.where(age < window, w, 0.0)
    return w


def rel_err(a, b):
    """Largest absolute difference relative to the largest entry of the reference ``b``."""
    return np.abs(a - b).max() / np.abs(b).max()


def assert_nonfinite_policy(make, state):
    """The policy for a non-finite measurement (NaN, then +inf, in the current) of an online
    estimator ``make(**options)``, updated with ``update(U [V], y_t = [i A, w rad/s])``: by default
    the update raises, naming sample 1; with ``nonfinite="skip"`` it returns a finite estimate,
    keeps its attribute ``state`` finite and counts one skipped sample. Returns the raising
    estimator of the last case."""
    for bad in (np.nan, np.inf):
        strict = make()
        strict.update(100.0, [1.0, 1.0])
        with pytest.raises(ValueError, match="non-finite sample 1"):
            strict.update(100.0, [bad, 1.0])
        skip = make(nonfinite="skip")
        skip.update(100.0, [1.0, 1.0])
        fx = skip.update(100.0, [bad, 1.0])
        assert np.isfinite(fx) and np.all(np.isfinite(getattr(skip, state))) and skip.n_skipped_ == 1, bad
    return strict
