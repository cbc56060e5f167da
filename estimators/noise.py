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

__all__ = ["residual_noise_std", "eiv_noise_std"]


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


def eiv_noise_std(
    U: np.ndarray,
    F: np.ndarray,
    i: np.ndarray,
    w: np.ndarray,
    segments: np.ndarray | None = None,
    iterations: int = 50,
    rtol: float = 1e-6,
) -> np.ndarray:
    """White measurement-noise standard deviations ``(U [V], Fx [N], i [A], w [rad/s])`` of EDWM
    data, estimated together with the bias-compensated model (bias-eliminating least squares).

    With ``x[t] = [i, w, U, F][t]`` measured with white noise of covariance
    ``Sigma = diag(s_i, s_w, s_U, s_F)`` and the model ``y[t+1] = A y[t] + B [U, F][t]``, the
    model's residuals ``r[t] = v_y[t+1] - A v_y[t] - B v_u[t]`` have the lag-one covariance
    ``C_1 = -A Sigma_y`` (module docstring: ``Sigma_y = -A^-1 C_1``) and the lag-zero covariance
    ``C_0 = Sigma_y + A Sigma_y A^T + B Sigma_u B^T``. Starting from least squares
    (``Sigma = 0``), each iteration fits the compensated model
    ``(X^T X - N Sigma) Theta^T = X^T Y`` (:mod:`estimators.structured`), then ``Sigma_y`` from
    ``C_1`` and the voltage's ``s_U`` from the three entries of
    ``C_0 - Sigma_y - A Sigma_y A^T = B Sigma_u B^T`` (least squares), each floored at 0, and
    averages the new and the old ``Sigma``, until it changes by less than ``rtol`` (relative).

    The force's noise is not determined by these equations (Fx enters only the speed equation,
    through a small column), so ``s_F`` is returned as 0: the force is taken as exact.
    Residuals and regression rows never span a break between runs (``segments``).

    Parameters
    ----------
    U, F, i, w : numpy.ndarray
        Voltage [V], the force as the identifier gets it [N], current [A], wheel speed [rad/s],
        each shape (N,).
    segments : numpy.ndarray, optional
        Run label per sample, shape (N,).
    iterations : int
        At most this many iterations.

    Returns
    -------
    numpy.ndarray
        Shape (4,): ``(s_U, 0, s_i, s_w)`` as standard deviations, in the signals' units.

    Raises
    ------
    ValueError
        Mismatched shapes, non-finite data, fewer than 10 rows, or normal equations that become
        singular (a noise estimate as large as the signal).
    """
    sig = [np.asarray(a, dtype=float).reshape(-1) for a in (U, F, i, w)]
    N = sig[0].size
    if any(a.size != N for a in sig):
        raise ValueError("U, F, i and w must have the same length, got " + ", ".join(str(a.size) for a in sig))
    if not all(np.isfinite(a).all() for a in sig):
        raise ValueError("U, F, i and w must be finite")
    seg = np.zeros(N, dtype=int) if segments is None else np.asarray(segments).reshape(-1)
    if seg.shape != (N,):
        raise ValueError(f"segments must have shape ({N},), got {seg.shape}")
    Ua, Fa, ia, wa = sig
    same = seg[1:] == seg[:-1]  # row t: x[t] -> y[t+1] within one run
    X = np.column_stack([ia[:-1], wa[:-1], Ua[:-1], Fa[:-1]])[same]
    Y = np.column_stack([ia[1:], wa[1:]])[same]
    rows = np.flatnonzero(same)
    pair = rows[1:] == rows[:-1] + 1  # consecutive rows: residual pairs r[t], r[t+1]
    n = X.shape[0]
    if n < 10 or pair.sum() < 10:
        raise ValueError(f"need at least 10 pairs of consecutive regression rows, got {int(pair.sum())}")
    XX, XY = X.T @ X, X.T @ Y
    var = np.zeros(4)  # [i, w, U, F] (regressor order)
    for _ in range(int(iterations)):
        try:
            theta = np.linalg.solve(XX - n * np.diag(var), XY).T
            A, B = theta[:, :2], theta[:, 2:]
            r = Y - X @ theta.T
            C1 = r[1:][pair].T @ r[:-1][pair] / pair.sum()
            C0 = r.T @ r / n
            sy = np.maximum(np.diag(-np.linalg.solve(A, C1)), 0.0)
        except np.linalg.LinAlgError:
            raise ValueError(
                "the compensated normal equations became singular: the noise estimate is as large as the signal"
            ) from None
        Sy = np.diag(sy)
        rhs = C0 - Sy - A @ Sy @ A.T
        g = np.array([B[0, 0] ** 2, B[0, 0] * B[1, 0], B[1, 0] ** 2])
        su = max(float(g @ np.array([rhs[0, 0], rhs[0, 1], rhs[1, 1]]) / (g @ g)), 0.0) if g @ g > 0 else 0.0
        new = np.array([sy[0], sy[1], su, 0.0])
        done = np.all(np.abs(new - var) <= rtol * np.maximum(np.abs(new), 1e-300))
        var = 0.5 * (var + new)
        if done:
            break
    return np.sqrt(np.array([var[2], 0.0, var[0], var[1]]))
