"""Recursive least squares and recursive instrumental variables for ``x[t+1] = A x[t] + B u[t]``.

The identifiers a practitioner picks when every state is measured (``y = x``, as the EDWM's
``[i, w]``): the model is the linear regression

.. math::

    y[t+1] = \\Theta \\varphi[t], \\qquad \\varphi[t] = [y[t]; u[t]], \\qquad \\Theta = [A\\; B]

**RLS** (:class:`RecursiveLeastSquares`) with forgetting factor ``beta``: after the regression
rows ``k = 0 .. K-1``,

.. math::

    \\Theta_K R_K = \\sum_k \\beta^{K-1-k} y[k+1] \\varphi[k]^T, \\qquad
    R_K = \\beta^K \\delta^{-1} I + \\sum_k \\beta^{K-1-k} \\varphi[k] \\varphi[k]^T

(prior ``Theta_0 = 0`` with weight ``delta^-1 I``, default ``delta = 1e9``: negligible for
scaled signals), computed by the classic recursion with ``P = R^-1``:
``g = P phi / (beta + phi^T P phi)``, ``Theta += (y[k+1] - Theta phi) g^T``,
``P = (P - g phi^T P) / beta`` (kept symmetric).

**Directional forgetting** (``forgetting="directional"``, least squares only): exponential
forgetting discounts the information of every direction, also of those the data no longer excite
(``P`` grows there: estimator windup). Directional forgetting changes the information matrix
along the new regressor only,

.. math::

    R_k = R_{k-1} + \\varepsilon_k \\varphi \\varphi^T, \\qquad
    \\varepsilon_k = \\beta - \\frac{1 - \\beta}{r_k}, \\quad r_k = \\varphi^T P_{k-1} \\varphi

(``beta`` when ``r_k = 0``), so that the information about the excited combination
``phi^T theta``, ``1 / (phi^T P phi)``, is forgotten exponentially with the new sample added,
``1 / r_k' = beta (1 / r_k + 1)``, while every direction orthogonal to ``phi`` keeps its
information. In ``P`` form: ``g = P phi / (1 + eps r)``, ``Theta += (y[k+1] - Theta phi) g^T``,
``P = P - eps g (P phi)^T``; its normal equations are
``R_k Theta_k^T = R_(k-1) Theta_(k-1)^T + phi (y[k+1]^T - (1 - eps) phi^T Theta_(k-1)^T)``.

**Bias-compensated least squares** (``noise_var``, least squares with exponential forgetting
only). With white measurement noise of variances ``D = diag(sigma^2)`` on the regressors
``phi = [y; u]`` the information matrix holds ``W D`` besides the noise-free moments
(``W_K = sum_k beta^(K-1-k)``, the total row weight), while the right-hand side has no noise
term (the noise of ``y[k+1]`` is independent of ``phi[k]``), so least squares tends to
``(R^o + D)^-1 R^o Theta^T`` (errors in variables). The compensated estimate solves
``(R_K - W_K D) Theta_bc^T = R_K Theta_K^T``; with the ``P = R^-1`` the recursion keeps,

.. math::

    \\Theta_{bc}^T = (I - W_K P_K D)^{-1} \\Theta_K^T

computed at each model extraction (every ``update_every`` rows), not per sample, so the
recursion itself is unchanged (the kernel :func:`estimators._regression_kernels.bcls_theta`,
through ``(I - W P D)^-1 = I + W P D^1/2 (I - W D^1/2 P D^1/2)^-1 D^1/2`` and a Cholesky solve
of the symmetric middle factor). An extraction fails (the previous model is kept,
``last_error_`` says why) while ``R - W D`` is not positive definite (that factor has no
Cholesky factor: a pivot at or below 1e-14 of its largest diagonal entry): the noise moments
exceed the data's in some direction (early in a record, when the prior still dominates ``R``).

**RIV** (:class:`RecursiveIV`): least squares is biased when the regressors carry noise
(errors in variables: ``y[t]`` is measured with noise, and that noise is also in the equation
error). Instruments correlated with the regressors but not with the noise make the estimate
consistent: ``z[t] = [y[t - d]; u[t]]`` (outputs ``d >= 1`` samples back; for white output noise
the equation error ``v[t+1] - A v[t]`` is uncorrelated with ``v[t-d]``; inputs as their own
instruments, i.e. taken as exogenous),

.. math::

    \\Theta_K Q_K = \\sum_k \\beta^{K-1-k} y[k+1] z[k]^T, \\qquad
    Q_K = \\beta^K \\delta^{-1} I + \\sum_k \\beta^{K-1-k} \\varphi[k] z[k]^T

with ``P = Q^-1`` (not symmetric), by Sherman-Morrison: ``c = beta + z^T P phi``,
``Theta += (y[k+1] - Theta phi) (z^T P) / c``, ``P = (P - P phi z^T P / c) / beta``.
Rows start once ``d`` past samples exist; a break (:meth:`break_sequence`, a new run from
standstill) drops the past samples, so no row or instrument spans it.

:func:`batch_ls` and :func:`batch_iv` are the batch formulas the recursions equal (tested to
1e-9; ``batch_ls(..., noise_var=...)`` the compensated one). Both identifiers have the
interface the pipeline's online identifier drives (``update(u, y) -> bool``, ``has_model``,
``model``, ``eigenvalues``, ``break_sequence``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import _jit
from . import _regression_kernels as RK
from .errors import NotReadyError
from .statespace import LazyModel, StateSpaceModel
from .validation import (
    as_real_vector,
    check_beta,
    check_nonfinite_policy,
    check_positive_int,
    check_real,
)

__all__ = ["RecursiveLeastSquares", "RecursiveIV", "batch_ls", "batch_iv"]


class _RecursiveRegression(_jit.KernelUser):
    """Shared bookkeeping of RLS and RIV (samples, breaks, schedule, model); the per-sample
    arithmetic is the kernel :func:`estimators._regression_kernels.reg_step` (compiled, or
    interpreted without numba) on the state arrays ``(ra, ri)``."""

    _IV = 0
    _LAG = 1
    #: the current model (built on first access when a kernel formed it)
    _model = LazyModel()

    def __init__(
        self,
        n: int,
        m: int,
        *,
        beta: float = 1.0,
        delta: float = 1e9,
        update_every: int = 1,
        min_rows: int | None = None,
        dt: float | None = None,
        nonfinite: str = "raise",
        forgetting: str = "exponential",
        noise_var: Any = None,
    ) -> None:
        if forgetting not in ("exponential", "directional"):
            raise ValueError(f"forgetting must be 'exponential' or 'directional', got {forgetting!r}")
        if forgetting == "directional" and self._IV:
            raise ValueError(
                "forgetting='directional' is an option of recursive least squares "
                "(rls), not of the instrumental variables (riv)"
            )
        self.forgetting = forgetting
        self.noise_var = self._check_noise_var(noise_var, n, m, forgetting)
        #: the regressors' noise standard deviations (``phi`` order) the kernel takes
        self._noise_sd = None if self.noise_var is None else np.sqrt(self.noise_var)
        self.n = check_positive_int(n, "n")
        self.m = check_positive_int(m, "m")
        self.beta = check_beta(beta)
        self.delta = check_real(delta, "delta")
        if not self.delta > 0:
            raise ValueError(f"delta (prior variance of the parameters) must be > 0, got {delta!r}")
        self.update_every = check_positive_int(update_every, "update_every")
        q = self.n + self.m
        self.min_rows = 2 * q if min_rows is None else check_positive_int(min_rows, "min_rows")
        self.dt = dt
        self.nonfinite = check_nonfinite_policy(nonfinite)
        self._ri, self._ra = RK.new_state(self.n, self.m, self._LAG)
        ri = self._ri
        ri[RK.R_IV] = self._IV
        ri[RK.R_DIRECTIONAL] = forgetting == "directional"
        ri[RK.R_MIN_ROWS] = self.min_rows
        ri[RK.R_UPDATE_EVERY] = self.update_every
        self._ra[RK.A_BETA] = self.beta
        self._bind_views()
        self.P[:] = np.eye(q) * self.delta
        self.n_skipped_ = 0
        #: model extractions the bias compensation refused (the previous model is kept)
        self.extraction_failures_ = 0
        #: why the last compensated extraction failed, if it did
        self.last_error_: str | None = None
        self._model = None  # the LazyModel descriptor: StateSpaceModel or None
        self._kern = None  # the kernels, looked up on the first sample

    def _check_noise_var(self, noise_var: Any, n: int, m: int, forgetting: str) -> np.ndarray | None:
        """``noise_var`` (``m`` inputs, then ``n`` outputs, as :class:`RecursiveN4SID`) as the
        variances of ``phi = [y; u]`` (outputs first), or None."""
        if noise_var is None:
            return None
        if self._IV:
            raise ValueError(
                "noise_var (bias compensation) is an option of recursive least squares (rls), not of the "
                "instrumental variables (riv): the instruments are its remedy for noisy regressors"
            )
        if forgetting != "exponential":
            raise ValueError(
                "noise_var (bias compensation) needs forgetting='exponential' (the noise moments are the "
                "total row weight times the variances; directional forgetting weighs each direction its own way)"
            )
        try:
            nv = np.asarray(noise_var, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            nv = np.full(1, np.nan)
        if nv.shape != (m + n,) or not np.all(np.isfinite(nv)) or np.any(nv < 0):
            raise ValueError(
                f"noise_var must be {m + n} finite variances >= 0 (m = {m} inputs, then n = {n} outputs), "
                f"got {noise_var!r}"
            )
        return np.concatenate([nv[m:], nv[:m]])

    @property
    def total_weight_(self) -> float:
        """``W = sum_k beta^(K-1-k)`` over the ``K`` rows processed (the weight of the noise
        moments in the information matrix)."""
        K, b = self.rows_, self.beta
        return float(K) if b == 1.0 else -math.expm1(K * math.log(b)) / (1.0 - b)

    def _compensated_theta(self) -> np.ndarray | None:
        """``Theta_bc = Theta (I - W P D)^-T`` (module docstring; the kernel
        :func:`estimators._regression_kernels.bcls_theta`), or None (``last_error_`` set) while
        ``R - W D`` is not positive definite."""
        assert self._noise_sd is not None
        theta = np.empty((self.n, self.n + self.m))
        piv = self._kernels().bcls_theta(self._ra, self._ri, self._noise_sd, self.total_weight_, theta)
        if not (piv > 0.0 and math.isfinite(float(theta.sum()))):  # a NaN/Inf entry makes the sum one
            self.extraction_failures_ += 1
            self.last_error_ = (
                "bias compensation: the information matrix minus the noise moments is not positive "
                f"definite after {self.rows_} rows (I - W D^1/2 P D^1/2 has no Cholesky factor): the "
                "noise moments exceed the data's"
            )
            return None
        return theta

    def _bind_views(self) -> None:
        st = RK.views(self._ra, self._ri)
        #: ``P`` (q, q) and ``Theta = [A B]`` (n, q): views of the state
        self.P, self.Theta = st.P, st.Theta

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("_kern", "P", "Theta"):  # per process; views rebuilt on the copy
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._kern = None
        self._bind_views()

    @property
    def rows_(self) -> int:
        """Regression rows processed."""
        return int(self._ri[RK.R_ROWS])

    @property
    def n_samples_(self) -> int:
        """Samples accepted (finite)."""
        return int(self._ri[RK.R_N_SAMPLES])

    def break_sequence(self) -> None:
        """A break in the data: no regression row (or instrument) spans it."""
        self._ri[RK.R_HAS_PREV] = 0
        self._ri[RK.R_HCOUNT] = 0

    def update(self, u_t: np.ndarray, y_t: np.ndarray) -> bool:
        """Feed sample ``t`` (``u_t`` (m,), ``y_t`` (n,)); True when a new model was formed."""
        u = as_real_vector(u_t, "u_t", self.m)
        y = as_real_vector(y_t, "y_t", self.n)
        return self._after_step(self._kernels().reg_step(u, y, self._ra, self._ri), u, y)

    def _after_step(self, code: int, u: np.ndarray, y: np.ndarray) -> bool:
        """The caller's part of a kernel code: the NaN policy, a new model object."""
        if code == RK.MODEL:
            n = self.n
            theta = self.Theta
            if self.noise_var is not None:
                comp = self._compensated_theta()
                if comp is None:
                    return False  # the previous model is kept
                theta = comp
            self._model = StateSpaceModel._trusted(
                theta[:, :n].copy(),
                theta[:, n:].copy(),
                np.eye(n),
                np.zeros((n, self.m)),
                self.dt,
            )
            return True
        if code == RK.NONFINITE:
            if self.nonfinite == "raise":
                raise ValueError(
                    f"non-finite sample at sample {self.n_samples_}: u_t={u.tolist()}, "
                    f"y_t={y.tolist()} (policy nonfinite='raise'; 'skip' drops such samples)"
                )
            self.n_skipped_ += 1
            self.break_sequence()
        return False

    def _kernel_model(self, src: np.ndarray, off: int) -> None:
        """A model a kernel formed (``[A B]`` of ``Theta`` copied to ``src[off:]``)."""
        if self.noise_var is not None:  # the kernels form least squares without compensation
            raise RuntimeError("a bias-compensated least-squares model is formed by _after_step, not by a kernel")
        LazyModel.pending(self, src, off, self.n, self.m, self.dt)

    def has_model(self) -> bool:
        """Whether :meth:`model` would return a model."""
        return self._model is not None

    def model(self) -> StateSpaceModel:
        """The current model ``(A, B, C = I, D = 0)``.

        Raises
        ------
        NotReadyError
            Before ``min_rows`` regression rows.
        """
        if self._model is None:
            raise NotReadyError(f"no model yet: {self.rows_} regression rows, need at least {self.min_rows}")
        return self._model

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the current ``A``."""
        return self.model().eigenvalues()


class RecursiveLeastSquares(_RecursiveRegression):
    """Recursive least squares with forgetting for ``y[t+1] = A y[t] + B u[t]`` (states measured).

    Parameters
    ----------
    n : int
        States = outputs (EDWM: 2, ``[i, w]``).
    m : int
        Inputs (EDWM: 2, ``[U, Fx]``).
    beta : float
        Forgetting factor in (0, 1] (1: none; effective memory about ``1 / (1 - beta)`` rows).
    delta : float
        Prior ``P_0 = delta I`` (large: a weak prior toward ``Theta = 0``).
    update_every : int
        A new model every this many rows (after ``min_rows``, default ``2 (n + m)``).
    forgetting : {"exponential", "directional"}
        How ``beta`` forgets (module docstring): every direction alike, or only along the new
        regressor.
    noise_var : sequence of m + n float, optional
        Variances of white measurement noise on the ``m`` inputs, then the ``n`` outputs (the
        data's units squared): bias-compensated least squares (module docstring), exponential
        forgetting only. None: plain least squares.

    Examples
    --------
    >>> import numpy as np
    >>> rls = RecursiveLeastSquares(1, 1)
    >>> x = 0.0
    >>> for u in np.random.default_rng(0).standard_normal(50):
    ...     _ = rls.update([u], [x]); x = 0.8 * x + 0.5 * u
    >>> np.round(rls.model().A, 6).tolist(), np.round(rls.model().B, 6).tolist()
    ([[0.8]], [[0.5]])
    """


class RecursiveIV(_RecursiveRegression):
    """Recursive instrumental variables for ``y[t+1] = A y[t] + B u[t]`` (states measured).

    Instruments ``z[t] = [y[t - iv_lag]; u[t]]``. Parameters as
    :class:`RecursiveLeastSquares`, plus ``iv_lag`` (int >= 1, samples).
    """

    _IV = 1

    def __init__(self, n: int, m: int, *, iv_lag: int = 1, **kwargs: Any) -> None:
        self.iv_lag = check_positive_int(iv_lag, "iv_lag")
        self._LAG = self.iv_lag
        super().__init__(n, m, **kwargs)


def _rows(u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    if y.ndim == 1:
        y = y[:, None]
    return np.hstack([y, u]), y


def batch_ls(
    u: np.ndarray, y: np.ndarray, beta: float = 1.0, delta: float = 1e9, noise_var: np.ndarray | None = None
) -> np.ndarray:
    """``Theta = [A B]`` of the forgetting-weighted least squares over whole arrays (the batch
    formula :class:`RecursiveLeastSquares` equals), ``u`` (N, m), ``y`` (N, n); with
    ``noise_var`` (m input, then n output variances) the bias-compensated one,
    ``(R - W D) Theta^T = C^T`` with ``W`` the sum of the row weights."""
    phi, y2 = _rows(u, y)
    X, T = phi[:-1], y2[1:]
    K = X.shape[0]
    w = beta ** np.arange(K - 1, -1, -1, dtype=float)
    R = (beta**K / delta) * np.eye(X.shape[1]) + (X * w[:, None]).T @ X
    if noise_var is not None:
        m = u.shape[1] if np.ndim(u) == 2 else 1
        nv = np.asarray(noise_var, dtype=float).reshape(-1)
        R = R - np.sum(w) * np.diag(np.concatenate([nv[m:], nv[:m]]))
    C = (T * w[:, None]).T @ X
    return np.linalg.solve(R.T, C.T).T


def batch_iv(u: np.ndarray, y: np.ndarray, beta: float = 1.0, iv_lag: int = 1, delta: float = 1e9) -> np.ndarray:
    """``Theta = [A B]`` of the instrumental-variable estimate with ``z[t] = [y[t-d]; u[t]]``
    over whole arrays (the batch formula :class:`RecursiveIV` equals)."""
    phi, y2 = _rows(u, y)
    n = y2.shape[1]
    d = int(iv_lag)
    X, T = phi[d:-1], y2[d + 1 :]
    Z = np.hstack([y2[: len(y2) - 1 - d], phi[d:-1, n:]])
    K = X.shape[0]
    w = beta ** np.arange(K - 1, -1, -1, dtype=float)
    Q = (beta**K / delta) * np.eye(X.shape[1]) + (X * w[:, None]).T @ Z
    C = (T * w[:, None]).T @ Z
    return np.linalg.solve(Q.T, C.T).T
