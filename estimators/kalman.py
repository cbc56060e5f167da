"""Kalman filter baseline: Fx as a random-walk state on the discrete EDWM.

Augmented state ``z = [i, w, Fx]`` with

.. math::

    z[t+1] = F z[t] + G U[t] + w[t], \\quad
    F = \\begin{bmatrix} A_d & D_d \\\\ 0 & 1 \\end{bmatrix}, \\quad
    G = \\begin{bmatrix} B_d \\\\ 0 \\end{bmatrix}, \\quad
    y[t] = [I\\ 0] z[t] + v[t]

``w ~ N(0, Q)``, ``Q = diag(q_i^2, q_w^2, sigma_F^2 Ts)`` (``sigma_F`` = random-walk intensity
``fx_rate_std`` [N/sqrt(s)]), ``v ~ N(0, R)``, ``R = diag(r_i^2, r_w^2)``. Each sample:
measurement update with ``y[t]`` (Joseph-form covariance, which stays symmetric positive
definite in floating point), output ``Fx^[t] = z[2]``, then the time update with ``U[t]``.
The innovation ``nu``, its covariance ``S`` and the normalised innovation squared
``NIS = nu^T S^-1 nu`` are kept for consistency checks (mean NIS = 2 for a consistent filter).
"""

from __future__ import annotations

import math

import numpy as np

from .edwm import EDWMParams, discretize
from .validation import check_nonfinite_policy, check_real, check_sample_time

__all__ = ["FxKalmanFilter"]


class FxKalmanFilter:
    """Kalman filter with Fx as a random-walk state (the usual literature baseline).

    Parameters
    ----------
    Ad, Bd, Dd : numpy.ndarray
        Discrete model in output coordinates (C = I): (2, 2), (2,), (2,).
    Ts : float
        Sample time [s].
    meas_std : tuple of 2 float
        Measurement noise standard deviations ``(i [A], w [rad/s])``.
    process_std : tuple of 2 float
        Process noise standard deviations per sample of ``(i [A], w [rad/s])`` (model error).
    fx_rate_std : float
        Random-walk intensity of Fx [N/sqrt(s)]: the Fx increment per sample has standard
        deviation ``fx_rate_std * sqrt(Ts)``.
    fx0, fx0_std : float
        Initial force estimate and its standard deviation [N].
    nonfinite : {"raise", "skip"}
        NaN/Inf samples raise ``ValueError``, or skip the measurement update (time update only).

    Attributes
    ----------
    z : numpy.ndarray
        State estimate ``[i, w, Fx]`` after the last measurement update.
    Pz : numpy.ndarray
        Its covariance (3, 3).
    innovation, innovation_cov, nis : numpy.ndarray, numpy.ndarray, float
        Diagnostics of the last measurement update.
    """

    def __init__(
        self,
        Ad: np.ndarray,
        Bd: np.ndarray,
        Dd: np.ndarray,
        Ts: float,
        *,
        meas_std: tuple[float, float] = (1.0, 0.05),
        process_std: tuple[float, float] = (0.5, 0.01),
        fx_rate_std: float = 5000.0,
        fx0: float = 0.0,
        fx0_std: float = 1000.0,
        nonfinite: str = "raise",
    ) -> None:
        self.Ts = check_sample_time(Ts)
        for name, vals in (("meas_std", meas_std), ("process_std", process_std)):
            arr = np.asarray(vals, dtype=float)
            if arr.shape != (2,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ValueError(f"{name} must be 2 finite values >= 0, got {vals!r}")
        if np.any(np.asarray(meas_std, dtype=float) <= 0):
            raise ValueError(f"meas_std must be > 0 (R must be invertible), got {meas_std!r}")
        fx_rate = check_real(fx_rate_std, "fx_rate_std", " [N/sqrt(s)]")
        if not fx_rate >= 0:
            raise ValueError(f"fx_rate_std must be finite and >= 0 [N/sqrt(s)], got {fx_rate_std!r}")
        self.nonfinite = check_nonfinite_policy(nonfinite)
        Ad = np.asarray(Ad, dtype=float)
        self.F = np.zeros((3, 3))
        self.F[:2, :2] = Ad
        self.F[:2, 2] = np.asarray(Dd, dtype=float).reshape(2)
        self.F[2, 2] = 1.0
        self.Gu = np.zeros(3)
        self.Gu[:2] = np.asarray(Bd, dtype=float).reshape(2)
        self.Hm = np.zeros((2, 3))
        self.Hm[0, 0] = self.Hm[1, 1] = 1.0
        ps = np.asarray(process_std, dtype=float)
        self.Q = np.diag([ps[0] ** 2, ps[1] ** 2, fx_rate**2 * self.Ts])
        ms = np.asarray(meas_std, dtype=float)
        self.R = np.diag(ms**2)
        self.fx0 = check_real(fx0, "fx0", " [N]")
        self.fx0_std = check_real(fx0_std, "fx0_std", " [N]")
        self._eye3 = np.eye(3)
        self.reset()

    @classmethod
    def from_params(cls, params: EDWMParams, Ts: float, **kwargs: object) -> "FxKalmanFilter":
        """Filter on the exact ZOH discretisation of the EDWM with physical ``params``."""
        d = discretize(params, Ts)
        return cls(d.Ad, d.Bd, d.Dd, Ts, **kwargs)

    def reset(self) -> None:
        """Restart; the first measurement initialises ``i, w`` (covariance ``R``)."""
        self.z = np.array([0.0, 0.0, self.fx0])
        self.Pz = np.diag([1.0, 1.0, self.fx0_std**2])
        self._started = False
        self.innovation = np.zeros(2)
        self.innovation_cov = self.R.copy()
        self.nis = float("nan")
        self.n_samples_ = 0
        self.n_skipped_ = 0

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the EDWM part ``Ad`` of the model."""
        return np.linalg.eigvals(self.F[:2, :2]).astype(complex)

    def update(self, u_t: float, y_t: np.ndarray) -> float:
        """Measurement update with ``y_t = [i, w]``, then time update with ``u_t = U`` [V].

        Returns
        -------
        float
            ``Fx^[t]`` [N] after the measurement update.
        """
        u = float(u_t)
        y = np.asarray(y_t, dtype=float).reshape(-1)
        if y.shape != (2,):
            raise ValueError(f"y_t must have shape (2,), got {np.shape(y_t)}")
        self.n_samples_ += 1
        finite = math.isfinite(u) and bool(np.isfinite(y).all())
        if not finite and self.nonfinite == "raise":
            raise ValueError(
                f"non-finite sample {self.n_samples_ - 1}: u_t={u}, y_t={y.tolist()} "
                "(policy nonfinite='raise')"
            )
        if not finite:
            self.n_skipped_ += 1
        elif not self._started:
            self.z[:2] = y
            self.Pz[:2, :2] = self.R
            self._started = True
        else:
            # H = [I 0]: S = P[:2, :2] + R, P H^T = P[:, :2]; 2x2 inverse in closed form
            Pz = self.Pz
            PHt = Pz[:, :2]
            S = PHt[:2] + self.R
            det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
            Sinv = np.array([[S[1, 1], -S[0, 1]], [-S[1, 0], S[0, 0]]]) / det
            K = PHt @ Sinv
            nu = y - self.z[:2]
            self.z = self.z + K @ nu
            IKH = self._eye3.copy()
            IKH[:, :2] -= K
            # Joseph form: (I-KH) P (I-KH)^T + K R K^T stays symmetric positive definite
            P = IKH @ Pz @ IKH.T + K @ self.R @ K.T
            self.Pz = 0.5 * (P + P.T)
            self.innovation = nu
            self.innovation_cov = S
            self.nis = float(nu @ Sinv @ nu)
        fx = float(self.z[2])
        if math.isfinite(u):
            self.z = self.F @ self.z + self.Gu * u
            P = self.F @ self.Pz @ self.F.T + self.Q
            self.Pz = 0.5 * (P + P.T)
        return fx
