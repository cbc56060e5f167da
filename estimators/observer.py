r"""Proportional-integral observers that estimate the tire force Fx (``docs/method.md`` section 2).

Both observers run in discrete time on the ZOH model of the EDWM (or on an identified model in
physical coordinates, ``C = I``):

.. math::

    x[t+1] = A_d x[t] + B_d U[t] + D_d F_x[t], \qquad y[t] = x[t] = [i, \omega]^T

Observer, per sample, with output error ``e[t] = y[t] - \hat x[t]``:

.. math::

    \hat F_x[t] &= q[t] + K_p e[t] \\
    \hat x[t+1] &= A_d \hat x[t] + B_d U[t] + D_d \hat F_x[t] + K_g e[t] \\
    q[t+1] &= q[t] + K_i e[t]

The classic PI observer has ``K_p = 0`` (``Fx^ = q``, integral action only). The improved PIO
adds the proportional term on the derivative of the output error, ``dFx^/dt = Ki e + Kp de/dt``:
integrated, it is the direct term ``K_p e`` (no differentiation of a noisy ``y``).

Error dynamics (``e_x = x - \hat x``, ``e_q = F_x - q``, constant Fx):

.. math::

    \begin{bmatrix} e_x \\ e_q \end{bmatrix}[t+1] =
    \underbrace{\begin{bmatrix} A_d - L_x & D_d \\ -K_i & 1 \end{bmatrix}}_{A_e}
    \begin{bmatrix} e_x \\ e_q \end{bmatrix}[t], \qquad L_x = K_g + D_d K_p,
    \qquad F_x - \hat F_x = e_q - K_p e_x

Design rule (closed-form pole placement on the augmented pair ``([[Ad, Dd], [0, 1]], [I, 0])``):
with ``c = [0, 1/D_d,w]^T`` (so ``c^T D_d = 1``: the force is read from the wheel-speed error),
the oblique projector ``Pi = D_d c^T`` onto the force direction, and discrete poles ``p1, p2``
(the force pair, real or complex conjugate) and ``p3`` (real, the remaining, mostly current,
direction),

.. math::

    A_d - L_x = (p_1 + p_2 - 1) \Pi + p_3 (I - \Pi), \qquad
    K_i = (1 - p_1)(1 - p_2)\, c^T

gives ``eig(A_e) = {p1, p2, p3}`` exactly: ``span{[D_d; 0], [0; 1]}`` is invariant with
characteristic polynomial ``z^2 - (1 + p1 + p2 - 1) z + (p1 + p2 - 1) + (1-p1)(1-p2)``, and
``[v; 0]`` with ``c^T v = 0`` is an eigenvector for ``p3``. Reading Fx from the wheel-speed
channel only keeps the force estimate insensitive to errors of the electrical equation (for
example the winding resistance ``R`` drifting with temperature): the mechanical equation
``J dw/dt = Kt i - b w - r Fx`` does not contain ``R``. A fast ``p3`` makes the current
estimate follow the measured current.

Both observers use the same ``L_x, K_i`` (the same error poles). The improved PIO then chooses
``K_p = gamma c^T`` to minimise the summed squared force error after a unit step of Fx,
``sum_k (e_q - K_p e_x)^2`` over ``z_k = A_e^(k-1) [D_d; 1]``: with ``W`` solving the Lyapunov
equation ``W = A_e W A_e^T + z_1 z_1^T``, ``gamma = c^T W_xq / (c^T W_xx c)`` (then
``K_g = L_x - D_d K_p``). Since ``K_p = 0`` (classic) is one candidate, the improved PIO's
step-error energy is never larger; ``kp_scale`` in [0, 1] shrinks ``K_p`` to trade speed for
noise (``K_p e`` passes measurement noise straight to Fx^).

The poles are given in the s-plane [rad/s] and mapped with ``z = exp(s Ts)``.

Example
-------
>>> import numpy as np
>>> from estimators.edwm import EDWMParams
>>> obs = PIObserver.from_params(EDWMParams(), Ts=1e-3, poles=(-60.0, -80.0, -2000.0))
>>> want = np.exp(np.array([-60.0, -80.0, -2000.0]) * 1e-3)
>>> np.allclose(np.sort(obs.error_eigenvalues().real), np.sort(want), rtol=1e-9)
True
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import _filter_kernels as _fk
from . import _jit
from .edwm import ContinuousEDWM, EDWMParams, discretize
from .errors import ObserverDesignError
from .validation import (
    as_real_scalar,
    as_real_vector,
    check_nonfinite_policy,
    check_real,
    check_sample_time,
    divergence_error,
    to_float,
)

__all__ = ["PIObserver", "ObserverGains", "design_gains", "pole_coefficients", "DEFAULT_POLES"]

#: default continuous-time error poles [rad/s]: force pair, then the remaining state direction
DEFAULT_POLES = (-60.0, -60.0, -2000.0)


class ObserverGains:
    """Gains of a discrete PI observer and its error-system matrix.

    Attributes
    ----------
    Kg : numpy.ndarray
        State correction gain, shape (2, 2).
    Ki : numpy.ndarray
        Integral gain, shape (2,) [N per unit of output error, per sample].
    Kp : numpy.ndarray
        Proportional (direct) force gain, shape (2,); zero for the classic observer.
    Ae : numpy.ndarray
        Error-system matrix, shape (3, 3).
    """

    def __init__(self, Kg: np.ndarray, Ki: np.ndarray, Kp: np.ndarray, Ae: np.ndarray) -> None:
        self.Kg, self.Ki, self.Kp, self.Ae = Kg, Ki, Kp, Ae

    def error_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the error system (all inside the unit circle for a valid design)."""
        return np.linalg.eigvals(self.Ae)


def _discrete_poles(poles: Sequence[complex], Ts: float) -> tuple[complex, complex, float]:
    if len(poles) != 3:
        raise ObserverDesignError(f"poles must have 3 entries [rad/s], got {len(poles)}")
    s = [complex(p) for p in poles]
    if any(not (math.isfinite(p.real) and math.isfinite(p.imag)) for p in s):
        raise ObserverDesignError(f"poles must be finite, got {list(poles)}")
    if any(p.real >= 0 for p in s):
        raise ObserverDesignError(f"poles must have negative real parts [rad/s], got {list(poles)}")
    s1, s2, s3 = s
    if abs(s3.imag) > 0:
        raise ObserverDesignError(f"the third pole (remaining state direction) must be real, got {s3}")
    if abs(s1.imag) > 0 or abs(s2.imag) > 0:
        if abs(s1 - s2.conjugate()) > 1e-9 * abs(s1):
            raise ObserverDesignError(f"complex force poles must be a conjugate pair, got {s1} and {s2}")
    z1, z2, z3 = (np.exp(p * Ts) for p in (s1, s2, s3))
    return complex(z1), complex(z2), float(np.real(z3))


def pole_coefficients(poles: Sequence[complex], Ts: float) -> tuple[float, float, float]:
    """``(p1 + p2 - 1, (1 - p1)(1 - p2), p3)`` of the discrete error poles ``p = exp(s Ts)``:
    the numbers of the pole placement (:func:`design_gains`); ObserverDesignError for invalid
    ``poles``."""
    p1, p2, p3 = _discrete_poles(poles, Ts)
    return float(np.real(p1 + p2)) - 1.0, float(np.real((1.0 - p1) * (1.0 - p2))), p3


def design_gains(
    Ad: np.ndarray,
    Dd: np.ndarray,
    Ts: float,
    poles: Sequence[complex] = DEFAULT_POLES,
    improved: bool = True,
    kp_scale: float = 1.0,
) -> ObserverGains:
    """Observer gains by the closed-form pole placement of the module docstring.

    Parameters
    ----------
    Ad : numpy.ndarray
        Discrete state matrix in output coordinates (C = I), shape (2, 2).
    Dd : numpy.ndarray
        Discrete Fx input column, shape (2,) or (2, 1).
    Ts : float
        Sample time [s].
    poles : sequence of 3 complex
        Continuous error poles [rad/s]: the force pair (real or conjugate), then a real pole.
    improved : bool
        True: improved PIO (optimal ``Kp``); False: classic PI observer (``Kp = 0``).
    kp_scale : float
        Factor in [0, 1] on the optimal ``Kp``.

    Raises
    ------
    ObserverDesignError
        If ``Dd`` is zero (Fx unobservable), the poles are invalid, or the resulting error
        system is not stable.
    """
    Ad = np.asarray(Ad, dtype=float)
    dd = np.asarray(Dd, dtype=float).reshape(-1)
    nx = Ad.shape[0]
    if Ad.shape != (nx, nx) or dd.shape != (nx,):
        raise ObserverDesignError(f"Ad must be (n, n) and Dd (n,), got {Ad.shape} and {dd.shape}")
    if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(dd))):
        raise ObserverDesignError("Ad or Dd contains NaN/Inf")
    if not abs(dd[-1]) > 1e-300:
        raise ObserverDesignError("Dd has no wheel-speed component: Fx does not act on w and is unobservable")
    c = np.zeros(nx)
    c[-1] = 1.0 / dd[-1]  # c^T Dd = 1, c reads the wheel-speed channel only
    kp_scale = _check_kp_scale(kp_scale)
    phi1, kappa, p3 = pole_coefficients(poles, Ts)
    Pi = np.outer(dd, c)  # oblique projector onto span(Dd) along ker(c^T)
    Phi = phi1 * Pi + p3 * (np.eye(nx) - Pi)
    Lx = Ad - Phi
    Ki = kappa * c
    Ae = np.zeros((nx + 1, nx + 1))
    Ae[:nx, :nx] = Phi
    Ae[:nx, nx] = dd
    Ae[nx, :nx] = -Ki
    Ae[nx, nx] = 1.0
    rho = float(np.max(np.abs(np.linalg.eigvals(Ae))))
    if not rho < 1.0:
        raise ObserverDesignError(f"error dynamics not stable: spectral radius {rho:.6g} >= 1")
    Kp = np.zeros(nx)
    if improved and kp_scale > 0.0:
        z1 = np.concatenate([dd, [1.0]])
        W = _dlyap(Ae, np.outer(z1, z1))
        # Kp = gamma c^T; J(gamma) = W_qq - 2 gamma c^T W_xq + gamma^2 c^T W_xx c
        gamma = float(c @ W[:nx, nx]) / float(c @ W[:nx, :nx] @ c)
        Kp = kp_scale * gamma * c
    Kg = Lx - np.outer(dd, Kp)
    return ObserverGains(Kg, Ki, Kp, Ae)


def _check_kp_scale(kp_scale: object) -> float:
    """``kp_scale`` as a float in [0, 1] (ObserverDesignError otherwise)."""
    k = to_float(kp_scale)
    if k is None or not (0.0 <= k <= 1.0):
        raise ObserverDesignError(f"kp_scale must be in [0, 1], got {kp_scale!r}")
    return k


def _dlyap(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Solve ``W = A W A^T + Q`` for small A by the Kronecker form (exact, stable A)."""
    k = A.shape[0]
    lhs = np.eye(k * k) - np.kron(A, A)
    W = np.linalg.solve(lhs, Q.reshape(-1)).reshape(k, k)
    return 0.5 * (W + W.T)


class PIObserver:
    """Discrete PI observer of Fx for one electric drive wheel (classic or improved PIO).

    Parameters
    ----------
    Ad, Bd, Dd : numpy.ndarray
        Discrete model in output coordinates: ``Ad`` (2, 2), ``Bd`` (2,) for U, ``Dd`` (2,) for
        Fx. See :meth:`from_params`, :meth:`from_continuous` for the other constructors.
    Ts : float
        Sample time [s].
    improved : bool
        Improved PIO (True, default) or classic PI observer (False).
    poles : sequence of 3 complex
        Continuous error poles [rad/s] (module docstring), default :data:`DEFAULT_POLES`.
    kp_scale : float
        Shrink factor in [0, 1] on the optimal proportional gain (improved PIO only).
    C : numpy.ndarray, optional
        Output matrix if the model is not in output coordinates (square, invertible): the
        model is transformed with ``T = C`` first.
    fx0 : float
        Initial force estimate [N].
    nonfinite : {"raise", "skip"}
        Policy for NaN/Inf samples: raise ``ValueError``, or skip the correction (the
        observer predicts with the model and keeps its last force estimate; a NaN in ``U``
        holds the whole state).

    Attributes
    ----------
    x_hat : numpy.ndarray
        Current state estimate ``[i, w]`` [A, rad/s].
    fx_hat : float
        Last force estimate [N].
    innovation : numpy.ndarray
        Last output error ``e = y - x_hat`` [A, rad/s].
    gains : ObserverGains
    """

    _nx: int  # states of the model (set with the first model)

    def __init__(
        self,
        Ad: np.ndarray,
        Bd: np.ndarray,
        Dd: np.ndarray,
        Ts: float,
        *,
        improved: bool = True,
        poles: Sequence[complex] = DEFAULT_POLES,
        kp_scale: float = 1.0,
        C: np.ndarray | None = None,
        fx0: float = 0.0,
        nonfinite: str = "raise",
    ) -> None:
        check_nonfinite_policy(nonfinite)
        self.Ts = check_sample_time(Ts)
        self.improved = bool(improved)
        self.poles = tuple(poles)
        self.kp_scale = _check_kp_scale(kp_scale)
        self.nonfinite = nonfinite
        self._kstep = None  # the compiled (or interpreted) step, looked up on the first sample
        self.set_model(Ad, Bd, Dd, C=C)
        self.q = check_real(fx0, "fx0", " [N]")
        self.fx_hat = self.q
        self.n_skipped_ = 0

    # ------------------------------------------------------------ state
    # The state and (two states) the coefficients live in one array, the kernel's
    # (estimators._filter_kernels.pio_step): x^ [0:n], e [n:2n], then q, Fx^, started,
    # samples, status and the 16 coefficients; for n = 2 the kernel's P_* indices.
    @property
    def x_hat(self) -> np.ndarray:
        """Current state estimate ``[i, w]`` [A, rad/s] (a view of the state)."""
        return self._s[: self._nx]

    @x_hat.setter
    def x_hat(self, value: np.ndarray) -> None:
        self._s[: self._nx] = value

    @property
    def innovation(self) -> np.ndarray:
        """Last output error ``e = y - x_hat`` [A, rad/s] (a view of the state)."""
        return self._s[self._nx : 2 * self._nx]

    @innovation.setter
    def innovation(self, value: np.ndarray) -> None:
        self._s[self._nx : 2 * self._nx] = value

    @property
    def q(self) -> float:
        """Integral state [N]."""
        return float(self._s[2 * self._nx])

    @q.setter
    def q(self, value: float) -> None:
        self._s[2 * self._nx] = value

    @property
    def fx_hat(self) -> float:
        """Last force estimate [N]."""
        return float(self._s[2 * self._nx + 1])

    @fx_hat.setter
    def fx_hat(self, value: float) -> None:
        self._s[2 * self._nx + 1] = value

    @property
    def _started(self) -> bool:
        return bool(self._s[2 * self._nx + 2])

    @_started.setter
    def _started(self, value: bool) -> None:
        self._s[2 * self._nx + 2] = 1.0 if value else 0.0

    @property
    def n_samples_(self) -> int:
        """Samples processed."""
        return int(self._s[2 * self._nx + 3])

    @n_samples_.setter
    def n_samples_(self, value: int) -> None:
        self._s[2 * self._nx + 3] = value

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_kstep"] = None  # per process
        return state

    # ------------------------------------------------------------ builders
    @classmethod
    def from_params(cls, params: EDWMParams, Ts: float, **kwargs: Any) -> PIObserver:
        """Observer on the exact ZOH discretisation of the EDWM with physical ``params``."""
        d = discretize(params, Ts)
        return cls(d.Ad, d.Bd, d.Dd, Ts, **kwargs)

    @classmethod
    def from_continuous(cls, A: np.ndarray, B: np.ndarray, D: np.ndarray, Ts: float, **kwargs: Any) -> PIObserver:
        """Observer from continuous ``A`` (2, 2), ``B`` (2,) for U, ``D`` (2,) for Fx (ZOH)."""
        A = np.asarray(A, dtype=float)
        cont = ContinuousEDWM(
            A, np.asarray(B, float).reshape(-1, 1), np.asarray(D, float).reshape(-1, 1), np.eye(A.shape[0])
        )
        d = discretize(cont, Ts)
        return cls(d.Ad, d.Bd, d.Dd, Ts, **kwargs)

    # -------------------------------------------------------------- model
    def set_model(self, Ad: np.ndarray, Bd: np.ndarray, Dd: np.ndarray, C: np.ndarray | None = None) -> None:
        """Replace the model (and redesign the gains), keeping the current estimates.

        Raises
        ------
        ObserverDesignError
            If the gains cannot be designed for the new model (the old model is kept).
        """
        Ad = np.array(Ad, dtype=float)
        nx = Ad.shape[0]
        if Ad.shape != (nx, nx):
            raise ObserverDesignError(f"Ad must be square, got shape {Ad.shape}")
        Bd = as_real_vector(Bd, "Bd", nx)
        Dd = as_real_vector(Dd, "Dd", nx)
        if C is not None:
            C = np.asarray(C, dtype=float)
            if C.shape != (nx, nx):
                raise ObserverDesignError(f"C must be square ({nx}, {nx}), got {C.shape}")
            cond = np.linalg.cond(C)
            if not (np.isfinite(cond) and cond < 1e10):
                raise ObserverDesignError(f"C is singular (cond={cond:.3g})")
            Ci = np.linalg.inv(C)
            Ad, Bd, Dd = C @ Ad @ Ci, C @ Bd, C @ Dd
        if not np.all(np.isfinite(Bd)):
            raise ObserverDesignError("Bd contains NaN/Inf")
        if hasattr(self, "_s") and nx != self._nx:
            raise ObserverDesignError(f"the model must keep {self._nx} states, got {nx}")
        gains = design_gains(Ad, Dd, self.Ts, self.poles, self.improved, self.kp_scale)
        self.Ad, self.Bd, self.Dd, self.gains = Ad, Bd, Dd, gains
        if not hasattr(self, "_s"):
            self._nx = nx
            self._s = np.zeros(_fk.P_SIZE if nx == 2 else 2 * nx + _fk.P_COEF - 4)
        if nx == 2:
            self._s[_fk.P_COEF :] = np.concatenate([Ad.ravel(), Bd, Dd, gains.Kg.ravel(), gains.Ki, gains.Kp])

    def _adopt_coefficients(self, Ae: np.ndarray) -> None:
        """Take the model and gains a kernel wrote into the coefficients of the state (two
        states; ``Ae`` the error-system matrix of that design)."""
        c = self._s[_fk.P_COEF :]
        self.Ad, self.Bd, self.Dd = c[0:4].reshape(2, 2).copy(), c[4:6].copy(), c[6:8].copy()
        self.gains = ObserverGains(c[8:12].reshape(2, 2).copy(), c[12:14].copy(), c[14:16].copy(), Ae)

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the model ``Ad`` in use."""
        return np.linalg.eigvals(self.Ad).astype(complex)

    def error_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the observer error system."""
        return self.gains.error_eigenvalues()

    # ------------------------------------------------------------- update
    def reset(self, x0: np.ndarray | None = None, fx0: float = 0.0) -> None:
        """Restart; the first sample initialises ``x_hat`` to the measurement unless ``x0``."""
        self.q = check_real(fx0, "fx0", " [N]")
        self.fx_hat = self.q
        self.innovation = np.zeros(self.Ad.shape[0])
        if x0 is None:
            self._started = False
            self.x_hat = np.zeros(self.Ad.shape[0])
        else:
            self.x_hat = as_real_vector(x0, "x0", self.Ad.shape[0])
            if not np.isfinite(self.x_hat).all():
                raise ValueError(f"x0 must be finite, got {self.x_hat.tolist()}")
            self._started = True

    def update(self, u_t: float, y_t: np.ndarray) -> float:
        """Process one sample: voltage ``u_t`` [V], measurement ``y_t = [i, w]`` [A, rad/s].

        Returns
        -------
        float
            Force estimate ``Fx^[t]`` [N] (from measurements up to ``t``).

        Raises
        ------
        ValueError
            ``u_t`` is not one real number or ``y_t`` not ``n`` of them (the message names
            which), or a NaN/Inf sample under ``nonfinite="raise"``.
        DivergenceError
            The state overflowed float64 from finite inputs (the state before the sample is
            kept).
        """
        u = u_t if isinstance(u_t, float) else as_real_scalar(u_t, "u_t", " [V]")
        if self._nx == 2:
            if type(y_t) is tuple and len(y_t) == 2:
                y0, y1 = y_t
                if isinstance(y0, float) and isinstance(y1, float):
                    return self._update2(u, y0, y1)
            y = as_real_vector(y_t, "y_t", 2, " [A, rad/s]")
            return self._update2(u, float(y[0]), float(y[1]))
        return self._update_array(u, as_real_vector(y_t, "y_t", self._nx))

    def _update_array(self, u: float, y: np.ndarray) -> float:
        """One checked sample as an array (any state dimension, NaN/Inf policy)."""
        k = self.n_samples_
        g = self.gains
        if not (math.isfinite(u) and np.isfinite(y).all()):
            if self.nonfinite == "raise":
                raise ValueError(f"non-finite sample {k}: u_t={u}, y_t={y.tolist()} (policy nonfinite='raise')")
            if math.isfinite(u) and self._started:
                with np.errstate(over="ignore", invalid="ignore"):
                    x_new = self.Ad @ self.x_hat + self.Bd * u + self.Dd * self.fx_hat
                if not np.isfinite(x_new).all():
                    raise divergence_error("PIObserver", k, f"u_t={u}, y_t={y.tolist()}")
                self.x_hat = x_new
            self.n_samples_ = k + 1
            self.n_skipped_ += 1
            return self.fx_hat
        x_hat = self.x_hat if self._started else y
        e = y - x_hat
        with np.errstate(over="ignore", invalid="ignore"):
            fx = self.q + float(g.Kp @ e)
            x_new = self.Ad @ x_hat + self.Bd * u + self.Dd * fx + g.Kg @ e
            q_new = self.q + float(g.Ki @ e)
        if not (math.isfinite(fx) and math.isfinite(q_new) and np.isfinite(x_new).all()):
            raise divergence_error("PIObserver", k, f"u_t={u}, y_t={y.tolist()}")
        self.n_samples_ = k + 1
        self._started = True
        self.x_hat = x_new
        self.q = q_new
        self.innovation = e
        self.fx_hat = fx
        return fx

    def _update2(self, u: float, y0: float, y1: float) -> float:
        """The update for two states: one call of the kernel
        :func:`estimators._filter_kernels.pio_step` on the state array.

        Trusted entry: ``u, y0, y1`` are floats (:meth:`update` and
        :mod:`estimators.interface` check them); NaN/Inf go to :meth:`_update_array`.
        """
        step = self._kstep
        if step is None:
            step = self._kstep = _jit.kernels().pio_step
        fx = step(u, y0, y1, self._s)
        if fx == fx:
            return fx
        return self._after_nan(u, y0, y1)

    def _after_nan(self, u: float, y0: float, y1: float) -> float:
        """After a kernel step that returned NaN: the NaN/Inf policy, or DivergenceError."""
        if self._s[_fk.P_STATUS] == _fk.ST_NONFINITE:
            return self._update_array(u, np.array([y0, y1]))
        raise divergence_error("PIObserver", self.n_samples_, f"u_t={u}, y_t={[y0, y1]}")
