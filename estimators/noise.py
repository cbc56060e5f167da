"""Measurement-noise covariance of the EDWM's outputs, from identification data.

With measured outputs ``y[t] = x[t] + v[t]`` (``v`` white, covariance ``R``) of the model
``x[t+1] = A x[t] + B U[t] + D Fx[t] + w[t]`` (``w`` white process noise, independent of ``v``),
the one-step residuals of the model on the measurements,

.. math::

    r[t] = y[t+1] - A y[t] - B U[t] - D F[t] = w[t] + v[t+1] - A v[t],

are a moving average of order one: their lag-one covariance holds the measurement noise only,

.. math::

    C_1 = E\\left[r[t+1]\\, r[t]^T\\right] = -A R, \\qquad R = -A^{-1} C_1,

whatever the process noise (it only adds to the lag-zero covariance). This is the simplest case
of the autocovariance least-squares idea (Odelson, Rajamani, Rawlings 2006). The diagonal of
``R`` gives the per-channel standard deviations the Kalman filter is set up with
(``docs/method.md``). Residuals never span a break between runs (``segments``). Model error that
is correlated from one sample to the next biases the estimate; an estimate at or below zero
(noise-free data, or such a bias) is replaced by a floor of ``floor`` times the residual's RMS
of that channel.
"""

from __future__ import annotations

import numpy as np

__all__ = ["residual_noise_std"]


def residual_noise_std(
    A: np.ndarray,
    B: np.ndarray,
    D: np.ndarray,
    y: np.ndarray,
    U: np.ndarray,
    F: np.ndarray,
    segments: np.ndarray | None = None,
    floor: float = 1e-3,
) -> np.ndarray:
    """Per-channel measurement-noise standard deviations (module docstring).

    Parameters
    ----------
    A, B, D : numpy.ndarray
        Discrete model in output coordinates (C = I): (n, n), (n,), (n,).
    y : numpy.ndarray
        Measured outputs, shape (N, n) (``[i [A], w [rad/s]]`` for the EDWM).
    U, F : numpy.ndarray
        Inputs, shape (N,): voltage [V] and the measured force [N].
    segments : numpy.ndarray, optional
        Run label per sample, shape (N,).
    floor : float
        Lower bound as a fraction of each channel's residual RMS (> 0).

    Returns
    -------
    numpy.ndarray
        Shape (n,), in the unit of each output channel.

    Raises
    ------
    ValueError
        Mismatched shapes, non-finite data, a singular ``A`` or fewer than 10 residual pairs.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    y = np.asarray(y, dtype=float)
    U = np.asarray(U, dtype=float).reshape(-1)
    F = np.asarray(F, dtype=float).reshape(-1)
    B = np.asarray(B, dtype=float).reshape(-1)
    D = np.asarray(D, dtype=float).reshape(-1)
    if A.shape != (n, n) or B.shape != (n,) or D.shape != (n,):
        raise ValueError(f"A must be (n, n), B and D (n,); got {A.shape}, {B.shape}, {D.shape}")
    N = U.size
    if y.shape != (N, n) or F.shape != (N,):
        raise ValueError(f"y must be (N, {n}) and U, F (N,), got {y.shape}, {U.shape}, {F.shape}")
    if not (np.isfinite(y).all() and np.isfinite(U).all() and np.isfinite(F).all() and np.isfinite(A).all()):
        raise ValueError("A, y, U and F must be finite")
    if not floor > 0:
        raise ValueError(f"floor must be > 0, got {floor!r}")
    r = y[1:] - y[:-1] @ A.T - np.outer(U[:-1], B) - np.outer(F[:-1], D)
    same = np.ones(N - 1, dtype=bool)
    if segments is not None:
        seg = np.asarray(segments)
        if seg.shape != (N,):
            raise ValueError(f"segments must have shape ({N},), got {seg.shape}")
        same = seg[1:] == seg[:-1]
    pair = same[1:] & same[:-1]  # r[t] and r[t+1] both within one run
    if pair.sum() < 10:
        raise ValueError(f"need at least 10 pairs of consecutive residuals, got {int(pair.sum())}")
    r0, r1 = r[:-1][pair], r[1:][pair]
    r0 = r0 - r0.mean(axis=0)
    r1 = r1 - r1.mean(axis=0)
    C1 = r1.T @ r0 / r0.shape[0]
    try:
        R = -np.linalg.solve(A, C1)
    except np.linalg.LinAlgError:
        raise ValueError("A is singular: the measurement noise cannot be separated") from None
    rms = np.sqrt(np.mean(r[same] ** 2, axis=0))
    var = np.maximum(np.diag(R), (floor * rms) ** 2)
    return np.sqrt(var)
