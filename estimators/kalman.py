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

from typing import Any

import numpy as np

from . import _filter_kernels as _fk
from . import _jit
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
        self.nonfinite_skip = self.nonfinite == "skip"
        # state, diagnostics and coefficients in one array, the kernel's
        # (estimators._filter_kernels.kalman_step, K_* indices)
        self._s = np.zeros(_fk.K_SIZE)
        self._s[_fk.K_COEF :] = (*Ad.ravel(), *Bd, *Dd, *np.diag(self.Q), *ms**2)
        self._s[_fk.K_SKIP] = 1.0 if self.nonfinite_skip else 0.0
        self._kstep = None  # the compiled (or interpreted) step, looked up on the first sample
        self.reset()

    @classmethod
    def from_params(cls, params: EDWMParams, Ts: float, **kwargs: Any) -> FxKalmanFilter:
        """Filter on the exact ZOH discretisation of the EDWM with physical ``params``."""
        d = discretize(params, Ts)
        return cls(d.Ad, d.Bd, d.Dd, Ts, **kwargs)

    def reset(self) -> None:
        """Restart; the first measurement initialises ``i, w`` (covariance ``R``)."""
        s = self._s
        s[: _fk.K_COEF] = 0.0
        s[_fk.K_SKIP] = 1.0 if self.nonfinite_skip else 0.0
        s[_fk.K_Z + 2] = self.fx0
        # upper triangle of the covariance: p00, p01, p02, p11, p12, p22
        s[_fk.K_P : _fk.K_P + 6] = (1.0, 0.0, 0.0, 1.0, 0.0, self.fx0_std**2)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_kstep"] = None  # per process
        return state

    @property
    def n_samples_(self) -> int:
        """Samples processed."""
        return int(self._s[_fk.K_N])

    @property
    def n_skipped_(self) -> int:
        """Samples whose measurement update was skipped (NaN/Inf, policy ``"skip"``)."""
        return int(self._s[_fk.K_NSKIP])

    @property
    def _started(self) -> bool:
        return bool(self._s[_fk.K_STARTED])

    @property
    def innovation(self) -> np.ndarray:
        """Innovation ``nu = y - H z`` of the last measurement update [A, rad/s] (zeros
        before the first)."""
        s = self._s
        return s[_fk.K_NU : _fk.K_NU + 2].copy() if s[_fk.K_HAS_NU] else np.zeros(2)

    @property
    def innovation_cov(self) -> np.ndarray:
        """Its covariance ``S`` (2, 2) (``R`` before the first measurement update)."""
        s = self._s
        if not s[_fk.K_HAS_NU]:
            return self.R.copy()
        s00, s01, s11 = s[_fk.K_S : _fk.K_S + 3]
        return np.array([[s00, s01], [s01, s11]])

    @property
    def nis(self) -> float:
        """Normalised innovation squared ``nu^T S^-1 nu`` of the last update (NaN before)."""
        s = self._s
        return float(s[_fk.K_NIS]) if s[_fk.K_HAS_NU] else float("nan")

    @property
    def z(self) -> np.ndarray:
        """State estimate ``[i, w, Fx]`` (predicted for the next sample after an update)."""
        return self._s[_fk.K_Z : _fk.K_Z + 3].copy()

    @property
    def Pz(self) -> np.ndarray:
        """Covariance of :attr:`z`, shape (3, 3)."""
        p00, p01, p02, p11, p12, p22 = self._s[_fk.K_P : _fk.K_P + 6]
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
        """The update on floats (trusted entry: :meth:`update` and :mod:`estimators.interface`
        check the arguments): one call of the kernel
        :func:`estimators._filter_kernels.kalman_step` (the equations of the module docstring,
        written out for ``H = [I 0]`` and the symmetric covariance, Joseph form)."""
        step = self._kstep
        if step is None:
            step = self._kstep = _jit.kernels().kalman_step
        fx = step(u, y0, y1, self._s)
        if fx == fx:
            return fx
        k = self.n_samples_
        if self._s[_fk.K_STATUS] == _fk.ST_NONFINITE:
            raise ValueError(f"non-finite sample {k}: u_t={u}, y_t={[y0, y1]} (policy nonfinite='raise')")
        raise divergence_error("FxKalmanFilter", k, f"u_t={u}, y_t={[y0, y1]}")
