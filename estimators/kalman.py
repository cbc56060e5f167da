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
from .validation import (
    as_real_scalar,
    as_real_vector,
    check_nonfinite_policy,
    check_real,
    check_sample_time,
    divergence_error,
)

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
        if Ad.shape != (2, 2):
            raise ValueError(f"Ad must have shape (2, 2), got {Ad.shape}")
        Bd = as_real_vector(Bd, "Bd", 2)
        Dd = as_real_vector(Dd, "Dd", 2)
        if not (np.isfinite(Ad).all() and np.isfinite(Bd).all() and np.isfinite(Dd).all()):
            raise ValueError("Ad, Bd and Dd must be finite")
        self.F = np.zeros((3, 3))
        self.F[:2, :2] = Ad
        self.F[:2, 2] = Dd
        self.F[2, 2] = 1.0
        self.Gu = np.zeros(3)
        self.Gu[:2] = Bd
        self.Hm = np.zeros((2, 3))
        self.Hm[0, 0] = self.Hm[1, 1] = 1.0
        ps = np.asarray(process_std, dtype=float)
        self.Q = np.diag([ps[0] ** 2, ps[1] ** 2, fx_rate**2 * self.Ts])
        ms = np.asarray(meas_std, dtype=float)
        self.R = np.diag(ms**2)
        self.fx0 = check_real(fx0, "fx0", " [N]")
        self.fx0_std = check_real(fx0_std, "fx0_std", " [N]")
        # the update runs in scalar arithmetic on these (3x3 numpy products cost ~1 us each)
        self._fq = tuple(float(v) for v in (*Ad.ravel(), *Bd, *Dd, *np.diag(self.Q), *ms**2))
        self.reset()

    @classmethod
    def from_params(cls, params: EDWMParams, Ts: float, **kwargs: object) -> "FxKalmanFilter":
        """Filter on the exact ZOH discretisation of the EDWM with physical ``params``."""
        d = discretize(params, Ts)
        return cls(d.Ad, d.Bd, d.Dd, Ts, **kwargs)

    def reset(self) -> None:
        """Restart; the first measurement initialises ``i, w`` (covariance ``R``)."""
        self._z = [0.0, 0.0, self.fx0]
        # upper triangle of the covariance: p00, p01, p02, p11, p12, p22
        self._p = [1.0, 0.0, 0.0, 1.0, 0.0, self.fx0_std**2]
        self._started = False
        self.innovation = np.zeros(2)
        self.innovation_cov = self.R.copy()
        self.nis = float("nan")
        self.n_samples_ = 0
        self.n_skipped_ = 0

    @property
    def z(self) -> np.ndarray:
        """State estimate ``[i, w, Fx]`` (predicted for the next sample after an update)."""
        return np.array(self._z)

    @property
    def Pz(self) -> np.ndarray:
        """Covariance of :attr:`z`, shape (3, 3)."""
        p00, p01, p02, p11, p12, p22 = self._p
        return np.array([[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]])

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the EDWM part ``Ad`` of the model."""
        return np.linalg.eigvals(self.F[:2, :2]).astype(complex)

    def update(self, u_t: float, y_t: np.ndarray) -> float:
        """Measurement update with ``y_t = [i, w]``, then time update with ``u_t = U`` [V].

        Returns
        -------
        float
            ``Fx^[t]`` [N] after the measurement update.

        Raises
        ------
        ValueError
            ``u_t`` is not one real number or ``y_t`` not two (the message names which), or a
            NaN/Inf sample under ``nonfinite="raise"``.
        DivergenceError
            The state or the innovation statistics overflowed float64 from finite inputs (the
            state before the sample is kept).
        """
        u = u_t if isinstance(u_t, float) else as_real_scalar(u_t, "u_t", " [V]")
        if type(y_t) is tuple and len(y_t) == 2:
            y0, y1 = y_t
            if isinstance(y0, float) and isinstance(y1, float):
                return self._update2(u, y0, y1)
        y = as_real_vector(y_t, "y_t", 2, " [A, rad/s]")
        return self._update2(u, float(y[0]), float(y[1]))

    def _update2(self, u: float, y0: float, y1: float) -> float:
        """The update on floats (trusted entry: :meth:`update` and :mod:`estimators.pipeline`
        check the arguments). Equations of the module docstring, written out for ``H = [I 0]``
        and the symmetric covariance (Joseph form)."""
        isfinite = math.isfinite
        k = self.n_samples_
        finite_u = isfinite(u)
        finite = finite_u and isfinite(y0) and isfinite(y1)
        if not finite and self.nonfinite == "raise":
            raise ValueError(
                f"non-finite sample {k}: u_t={u}, y_t={[y0, y1]} (policy nonfinite='raise')"
            )
        z0, z1, z2 = self._z
        p00, p01, p02, p11, p12, p22 = self._p
        a00, a01, a10, a11, b0, b1, d0, d1, q0, q1, q2, r0, r1 = self._fq
        nis = self.nis
        nu = S = None
        if not finite:
            pass
        elif not self._started:
            z0, z1 = y0, y1
            p00, p01, p11 = r0, 0.0, r1
        else:
            # S = P[:2, :2] + R, K = P[:, :2] S^-1 (2x2 inverse in closed form)
            s00, s01, s11 = p00 + r0, p01, p11 + r1
            det = s00 * s11 - s01 * s01
            i00, i01, i11 = s11 / det, -s01 / det, s00 / det
            k00, k01 = p00 * i00 + p01 * i01, p00 * i01 + p01 * i11
            k10, k11 = p01 * i00 + p11 * i01, p01 * i01 + p11 * i11
            k20, k21 = p02 * i00 + p12 * i01, p02 * i01 + p12 * i11
            n0, n1 = y0 - z0, y1 - z1
            z0 += k00 * n0 + k01 * n1
            z1 += k10 * n0 + k11 * n1
            z2 += k20 * n0 + k21 * n1
            nis = n0 * (i00 * n0 + i01 * n1) + n1 * (i01 * n0 + i11 * n1)
            # Joseph form P = A P A^T + K R K^T with A = I - K H, M = A P (upper triangle)
            m00 = (1.0 - k00) * p00 - k01 * p01
            m01 = (1.0 - k00) * p01 - k01 * p11
            m02 = (1.0 - k00) * p02 - k01 * p12
            m10 = -k10 * p00 + (1.0 - k11) * p01
            m11 = -k10 * p01 + (1.0 - k11) * p11
            m12 = -k10 * p02 + (1.0 - k11) * p12
            m20 = -k20 * p00 - k21 * p01 + p02
            m21 = -k20 * p01 - k21 * p11 + p12
            m22 = -k20 * p02 - k21 * p12 + p22
            p00, p01, p02, p11, p12, p22 = (
                m00 * (1.0 - k00) - m01 * k01 + r0 * k00 * k00 + r1 * k01 * k01,
                -m00 * k10 + m01 * (1.0 - k11) + r0 * k00 * k10 + r1 * k01 * k11,
                -m00 * k20 - m01 * k21 + m02 + r0 * k00 * k20 + r1 * k01 * k21,
                -m10 * k10 + m11 * (1.0 - k11) + r0 * k10 * k10 + r1 * k11 * k11,
                -m10 * k20 - m11 * k21 + m12 + r0 * k10 * k20 + r1 * k11 * k21,
                -m20 * k20 - m21 * k21 + m22 + r0 * k20 * k20 + r1 * k21 * k21,
            )
            nu, S = (n0, n1), (s00, s01, s11)
        fx = z2
        if finite_u:
            # time update z = F z + G u, P = F P F^T + Q with F = [[Ad, Dd], [0, 1]]
            z0, z1 = a00 * z0 + a01 * z1 + d0 * z2 + b0 * u, a10 * z0 + a11 * z1 + d1 * z2 + b1 * u
            t00 = a00 * p00 + a01 * p01 + d0 * p02
            t01 = a00 * p01 + a01 * p11 + d0 * p12
            t02 = a00 * p02 + a01 * p12 + d0 * p22
            t10 = a10 * p00 + a11 * p01 + d1 * p02
            t11 = a10 * p01 + a11 * p11 + d1 * p12
            t12 = a10 * p02 + a11 * p12 + d1 * p22
            p00, p01, p02, p11, p12, p22 = (
                t00 * a00 + t01 * a01 + t02 * d0 + q0,
                t00 * a10 + t01 * a11 + t02 * d1,
                t02,
                t10 * a10 + t11 * a11 + t12 * d1 + q1,
                t12,
                p22 + q2,
            )
        if finite_u and not (
            isfinite(z0) and isfinite(z1) and isfinite(z2) and isfinite(p00) and isfinite(p11)
            and isfinite(p22) and (nu is None or isfinite(nis))
        ):
            raise divergence_error("FxKalmanFilter", k, f"u_t={u}, y_t={[y0, y1]}")
        self.n_samples_ = k + 1
        if not finite:
            self.n_skipped_ += 1
        elif not self._started:
            self._started = True
        self._z = [z0, z1, z2]
        self._p = [p00, p01, p02, p11, p12, p22]
        if nu is not None:
            self.innovation = np.array(nu)
            s00, s01, s11 = S
            self.innovation_cov = np.array([[s00, s01], [s01, s11]])
            self.nis = nis
        return fx
