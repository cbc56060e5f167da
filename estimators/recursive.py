"""Recursive subspace identification, one sample at a time.

Variants
--------
The paper's recursions (Wang, Chen, Lu 2025; the equations as implemented are in
``docs/method.md`` section 5):

``"rn4sid"``
    Plain recursive N4SID: every column ever seen stays, weight 1.
``"ff"``
    Forgetting factor ``beta``: column weights ``beta^age``.
``"csir"``
    C-SIR: exact sliding window of the last ``window`` columns, weight 1.
``"cffsir"``
    CFF-SIR (the paper's method): window plus forgetting ``beta^age`` plus block-row weighting
    ``T = diag(beta^(i-1) I, ..., I)`` inside each column.
``"aff"``
    Adaptive forgetting on top of CFF-SIR (the paper's outlook): ``beta_t`` in
    ``[beta_min, beta]`` from the normalised residual of each new column outside the
    identified model (see :class:`RecursiveN4SID`).

Model extraction (option ``extraction``): ``"subspace"`` (default here), the paper's SVD
extraction of :func:`estimators.subspace_core.extract_model`; ``"structured"``, the least-squares
fit with known ``C = I`` of :mod:`estimators.structured` from the weighted Hankel moments ``M``,
which the identifier then keeps as well (for the states measured, ``y = x``: the EDWM).

The recursion
-------------
The paper's ``P = (U W U^T)^-1``, ``G = Y W U^T`` and ``Xi = Y W Y^T - G P G^T`` are kept with
``H = G P`` in one symmetric swept matrix ``S = [[-P, H^T], [H, Xi]]``: a new column is one
rank-one update with a diagonal scaling (the forgetting), the column leaving the window one
rank-one downdate. The equations, and how they reproduce the paper's, are in
:mod:`estimators._rec_update` (``docs/method.md`` section 5).

Numerical care
--------------
* ``S`` stays *exactly* symmetric in floating point: only symmetric rank-one terms
  ``c v v^T`` and symmetric diagonal scalings are applied.
* Drift control: every ``refresh_every`` columns ``S`` is recomputed from the data it
  represents (the stored window, or the weighted moment matrix ``M = sum w phi phi^T`` kept for
  the variants without window) with a Cholesky factorisation. Rounding errors of the
  recursion therefore cannot accumulate beyond ``refresh_every`` steps (tested over 1e6
  samples).
* Excitation: a downdate with ``d <= downdate_tol`` (the remaining window would be singular)
  or a condition estimate ``trace(P) trace(U W U^T) > 1/rcond_tol`` means the input is no longer
  exciting. The recursion then stops, the last model is kept (``excitation_ok_`` False,
  ``excitation_losses_`` counts the events) and it restarts from the data once
  ``U W U^T`` is well conditioned again (checked every ``check_every`` columns).

Implementations
---------------
The per-sample work and the model extractions are the kernels of :mod:`estimators._rec_update`,
:mod:`estimators._rec_extract` and :mod:`estimators._structured_kernels` (state layout:
:mod:`estimators._rec_state`), written once and run compiled by numba (lazily on the first
``update``, cached on disk) or, when numba is absent or ``FXBENCH_NO_NUMBA=1`` is set,
interpreted (:mod:`estimators._jit`).
The identifier's state is two arrays the kernels update in place; this class holds the
configuration, the exact restarts (:func:`estimators.subspace_core.compression_from_moments`)
and the full-``eigh`` extraction.

Non-finite samples
------------------
Policy ``nonfinite="raise"`` (default): a NaN/Inf in ``u_t`` or ``y_t`` raises ``ValueError``.
``nonfinite="skip"``: the sample is dropped, and because every Hankel column spans ``i``
consecutive samples, no column containing it is formed (the sample buffer restarts). NaN never
enters ``S``.

Example
-------
A first-order system ``x+ = 0.8 x + u``, ``y = x``, identified by C-SIR over a window of 50
columns:

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> rec = RecursiveN4SID(1, 1, 1, 4, "csir", window=50)
>>> x = 0.0
>>> for u in rng.standard_normal(200):
...     _ = rec.update([u], [x])
...     x = 0.8 * x + u
>>> np.round(rec.eigenvalues().real, 9).tolist()
[0.8]
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import LinAlgError

from . import _rec_state as layout
from .errors import InsufficientExcitationError, NotReadyError
from .recursive_extraction import ModelExtraction
from .recursive_options import EXTRACTIONS, OPTION_DEFAULTS, VARIANTS
from .statespace import StateSpaceModel
from .subspace_core import Compression, block_row_weights, compression_from_moments
from .validation import as_real_vector, check_memory

__all__ = ["RecursiveN4SID", "VARIANTS", "EXTRACTIONS"]

#: the option defaults (the name the pipeline and the campaign read)
_OPTION_DEFAULTS = OPTION_DEFAULTS


class _IntState:
    """Attribute stored in the shared int64 state array ``_ist`` (read by the kernels)."""

    __slots__ = ("idx", "as_bool")

    def __init__(self, idx: int, as_bool: bool = False) -> None:
        self.idx = idx
        self.as_bool = as_bool

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        v = obj._ist[self.idx]
        return bool(v) if self.as_bool else int(v)

    def __set__(self, obj, value) -> None:
        obj._ist[self.idx] = int(value)


class _FloatState:
    """Attribute stored in the shared float64 state array ``_fst`` (NaN <-> None if asked)."""

    __slots__ = ("idx", "none_is_nan")

    def __init__(self, idx: int, none_is_nan: bool = False) -> None:
        self.idx = idx
        self.none_is_nan = none_is_nan

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        v = float(obj._fst[self.idx])
        if self.none_is_nan and math.isnan(v):
            return None
        return v

    def __set__(self, obj, value) -> None:
        obj._fst[self.idx] = math.nan if value is None else float(value)


class RecursiveN4SID(ModelExtraction):
    """Recursive subspace identifier fed one sample at a time.

    Parameters
    ----------
    n : int
        Model order.
    m : int
        Number of inputs (EDWM: 2, ``[U, Fx]``).
    l : int
        Number of outputs (EDWM: 2, ``[i, w]``).
    block_rows : int
        Block rows ``i`` of the Hankel columns (each column spans ``i`` samples).
    variant : str
        One of ``"rn4sid"``, ``"ff"``, ``"csir"``, ``"cffsir"``, ``"aff"``.
    beta : float
        Forgetting factor in (0, 1]. Must be 1 for ``"rn4sid"`` and ``"csir"``. For ``"aff"`` it
        is the upper bound (and nominal value) of the adapted factor.
    window : int, optional
        Window ``p`` [columns] of ``"csir"``, ``"cffsir"``, ``"aff"`` (required there, refused
        otherwise); at least ``m*block_rows + n``.
    update_every : int
        Extract a new model every this many columns (model extraction: the leading subspace of
        the ``l i x l i`` matrix ``Xi`` and a small least-squares problem).
    **options
        ``feedthrough`` (bool, estimate D; default True), ``row_weighting`` (bool; default True
        for cffsir/aff), ``refresh_every`` (columns between exact recomputations, default 2000),
        ``check_every`` (columns between excitation checks while not running, default
        ``block_rows``), ``rcond_tol`` (1e-12), ``downdate_tol`` (1e-9), ``min_columns``
        (columns before the first start, default ``m*block_rows + n``), ``nonfinite``
        ("raise" or "skip"), ``dt`` (sample time [s] stored on models), and for ``"aff"``:
        ``beta_min``, ``aff_threshold`` (kappa, default 10), ``aff_tau_fast`` (default
        ``block_rows``), ``aff_tau_slow`` (default ``4 window``) [columns]; ``extraction``
        (``"subspace"``, default, or ``"structured"``: known ``C = I``, needs ``n == l`` and
        ``feedthrough=False``; the identifier then also keeps the moments ``M``);
        ``noise_var`` (structured extraction only: the variances of white measurement noise on
        every channel, ``m`` inputs then ``l`` outputs, in the data's units squared; their
        moments ``(i - 1) W sigma^2``, ``W`` the total column weight, are subtracted from the
        normal equations: bias-compensated least squares, ``docs/method.md`` section 4b;
        None, the default: plain least squares, the paper's recursion unchanged either way);
        ``info_cond_max`` (structured extraction only: excitation-aware updating, no new model
        while the condition number of the Jacobi-scaled normal matrix of ``x+ = A x + B u``,
        the window's information matrix, exceeds it; the last model is kept and the event
        counted in ``extraction_failures_``; None: ``1 / rcond_tol``).

    Notes
    -----
    The kernels (:mod:`estimators._rec_update` and the extractions) run compiled by numba, or interpreted when numba
    is absent or ``FXBENCH_NO_NUMBA=1``; both give the same numbers (tested). The subspace
    extraction finds the leading subspace of ``Xi`` by a few warm-started subspace iterations
    (the full ``eigh`` for the first model after a (re)start and as the fallback); those
    models carry only the ``n + 1`` leading singular values of ``Xi`` in ``singular_values``
    (the full ``eigh``: all ``l i``).

    Adaptive forgetting (``"aff"``): for each new column the a-priori residual
    ``e = y - G P u`` lies in the identified subspace ``span(T_l Gamma)`` when the system is
    unchanged and noise-free, so ``r_t = |S_perp^T e|^2`` measures novelty (``S_perp`` from the
    last extraction). With ``s_t`` a slow exponential mean of ``r`` (time constant
    ``aff_tau_slow``, a running mean over the first ``aff_tau_slow`` columns, updated only while
    ``r_t <= kappa s_t``) and ``z_t`` a fast exponential mean
    (``aff_tau_fast``) of ``r_t / s_t``,

    .. math::

        \\beta_t = \\beta_{max} - (\\beta_{max} - \\beta_{min})\\,
        \\mathrm{clip}\\left(\\frac{z_t - 1}{\\kappa - 1}, 0, 1\\right)

    i.e. the nominal ``beta`` while the residual is at its usual level, down to ``beta_min``
    when it is ``kappa`` times larger. Column weights become products of the past ``beta_t``;
    the window removal uses the exact product, so the batch twin still holds.

    Attributes
    ----------
    n_samples_ : int
        Samples accepted so far.
    n_columns_ : int
        Hankel columns formed so far.
    n_skipped_ : int
        Samples dropped by ``nonfinite="skip"``.
    excitation_ok_ : bool
        Whether the recursion is currently running on well-conditioned data.
    excitation_losses_ : int
        How many times excitation was lost.
    beta_ : float
        Forgetting factor applied to the last column.
    extraction_failures_ : int
        Model extractions that failed (the previous model is kept; see ``last_error_``).
    last_error_ : str or None
        Why the last model extraction failed or excitation was lost, if it did.
    subspace_iterations_ : int
        Subspace iterations the last model extraction needed (-1: the full ``eigh``, for the
        first model after a (re)start and as the fallback; 0 with the structured extraction,
        which needs none).
    """

    # scalar state of the kernels (see estimators._rec_state)
    _pos = _IntState(layout.I_POS)
    _run = _IntState(layout.I_RUN)
    _ring_pos = _IntState(layout.I_RING_POS)
    _ring_count = _IntState(layout.I_RING_COUNT)
    _running = _IntState(layout.I_RUNNING, as_bool=True)
    _since_refresh = _IntState(layout.I_SINCE_REFRESH)
    _since_extract = _IntState(layout.I_SINCE_EXTRACT)
    _aff_count = _IntState(layout.I_AFF_COUNT)
    n_samples_ = _IntState(layout.I_N_SAMPLES)
    n_columns_ = _IntState(layout.I_N_COLUMNS)
    _logw = _FloatState(layout.F_LOGW)
    beta_ = _FloatState(layout.F_BETA_LAST)
    _aff_slow = _FloatState(layout.F_AFF_SLOW, none_is_nan=True)
    _aff_fast = _FloatState(layout.F_AFF_FAST)

    def _configured(self) -> None:
        """The state arrays, once the constructor
        (:class:`~estimators.recursive_options.RecursiveConfig`) has checked the arguments;
        refused when they would not fit in memory."""
        i, window = self.block_rows, self.window
        d = self.mi + self.li
        check_memory(
            8
            * (
                d * d * (1 if window is not None and self.extraction == "subspace" else 2)
                + (window or 0) * (d + 1)
                + 2 * self.li**2
            ),
            f"block_rows={i}" + (f", window={window}" if window is not None else ""),
            "the identifier's moment matrices and column window",
        )
        self._tm = block_row_weights(self.row_beta, i, self.m)
        self._tl = block_row_weights(self.row_beta, i, self.l)
        self._reset_state()

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        structured = self.extraction == "structured"
        # M is kept without a window (for the exact refresh) and, with a window, for the
        # structured extraction (which reads the moments themselves)
        keep_m = self.window is None or structured
        self._ia, self._fa = layout.new_state(self.n, self.m, self.l, self.block_rows, self.window, keep_m)
        ist, fst = self._ia, self._fa
        ist[layout.I_REFRESH_EVERY] = self.refresh_every
        ist[layout.I_UPDATE_EVERY] = self.update_every
        ist[layout.I_AFF] = self.variant == "aff"
        ist[layout.I_HAS_M] = keep_m
        ist[layout.I_STRUCT] = structured
        ist[layout.I_FEEDTHROUGH] = self.feedthrough
        fst[layout.F_BETA] = self.beta
        fst[layout.F_DOWNDATE_TOL] = self.downdate_tol
        fst[layout.F_ROW_BETA] = -1.0 if self.row_beta is None else self.row_beta
        fst[layout.F_RCOND_TOL] = self.rcond_tol
        fst[layout.F_INFO_RCOND] = 0.0 if self.info_cond_max is None else 1.0 / self.info_cond_max
        if self.noise_var is not None:
            fst[layout.F_NOISE] = 1.0
            layout.noise_var(fst, self.m, self.l)[:] = self.noise_var
        if self.variant == "aff":
            fst[layout.F_BETA_MIN] = self.beta_min
            fst[layout.F_KAPPA] = self.aff_threshold
            fst[layout.F_TAU_FAST] = self.aff_tau_fast
            fst[layout.F_TAU_SLOW] = self.aff_tau_slow
        self._bind_views()
        self._wts[: self.mi] = self._tm
        self._wts[self.mi :] = self._tl
        self._running = False
        self._tried_start = False
        self._since_refresh = 0
        self._since_check = 0
        self._since_extract = 0
        self._model = None
        self._aff_slow = None
        self._aff_fast = 1.0
        self.beta_ = self.beta
        self.n_skipped_ = 0
        self.excitation_ok_ = False
        self.excitation_losses_ = 0
        self.extraction_failures_ = 0
        self.last_error_: str | None = None
        self.subspace_iterations_ = 0
        # the kernels, looked up (compiled, once per process) on the first update
        self._kern = None

    def _bind_views(self) -> None:
        """Names for the views of the state arrays (the kernels' :class:`~._rec_state.RecState`)."""
        st = layout.views(self._fa, self._ia)
        self._ist, self._fst = st.ist, st.fst
        self._buf, self._wts, self._S, self._Q = st.buf, st.wts, st.S, st.Q
        self._ub = self._buf[:, : self.m]
        self._yb = self._buf[:, self.m :]
        self._M = st.M if self._ist[layout.I_HAS_M] else None
        if self.window is not None:
            self._ring, self._ring_logw = st.ring, st.ring_logw
        self._phi = st.work[0]

    _VIEWS = ("_ist", "_fst", "_buf", "_wts", "_S", "_Q", "_ub", "_yb", "_M", "_ring", "_ring_logw", "_phi")

    def __getstate__(self) -> dict:
        # the kernels are per process (looked up again after unpickling / copying); the views
        # are rebuilt so that they alias the copied state arrays
        state = self.__dict__.copy()
        for key in ("_kern",) + self._VIEWS:
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()
        self._kern = None

    def reset(self) -> None:
        """Forget all data (hyperparameters are kept)."""
        self._reset_state()

    def break_sequence(self) -> None:
        """Mark a break in the data (e.g. a new run from standstill): the next Hankel column
        starts with the next sample, so no column spans the break. The compressed data and the
        model are kept."""
        self._run = 0

    # ----------------------------------------------------------------- update
    def update(self, u_t: np.ndarray, y_t: np.ndarray) -> bool:
        """Feed one sample ``u_t`` (m,) and ``y_t`` (l,).

        Returns
        -------
        bool
            True if a new model was extracted at this sample.
        """
        kern = self._kernels()
        if kern.compiled:
            # fast path: float64 1-D arrays of the right lengths go straight to the kernel
            # (it checks the lengths; anything else is converted and validated first)
            try:
                code = kern.step(u_t, y_t, self._fa, self._ia)
            except TypeError:  # not float64 1-D arrays
                code = layout.BAD_INPUT
        else:
            code = layout.BAD_INPUT
        if code == layout.BAD_INPUT:
            u_t, y_t = self._as_sample(u_t, y_t)
            code = kern.step(u_t, y_t, self._fa, self._ia)
        return self._after_step(code, u_t, y_t)

    def _after_step(self, code: int, u_t: np.ndarray, y_t: np.ndarray) -> bool:
        """The caller's part of :func:`estimators._rec_update.step`'s code for sample ``u_t``,
        ``y_t``: the NaN policy (the kernel changed nothing), then :meth:`_after_column`."""
        if code == layout.NONFINITE:
            if self.nonfinite == "raise":
                raise ValueError(
                    f"non-finite sample at sample {self.n_samples_}: u_t={np.ravel(u_t).tolist()}"
                    f", y_t={np.ravel(y_t).tolist()} (policy nonfinite='raise'; use "
                    "nonfinite='skip' to drop such samples)"
                )
            self.n_skipped_ += 1
            self._run = 0
            return False
        return self._after_column(code)

    def _after_column(self, code: int) -> bool:
        """The caller's part of a kernel's code: extraction, excitation loss, (re)start."""
        if code == layout.ADDED or code == layout.FILLING:
            return False
        if code == layout.EXTRACT:
            return self._extract()
        if self._ist[layout.I_LOST]:
            self._ist[layout.I_LOST] = 0
            self._lose_excitation(self._downdate_msg(self._fst[layout.F_LAST_D]))
        return self._slow_path()

    def _as_sample(self, u_t: object, y_t: object) -> tuple[np.ndarray, np.ndarray]:
        """``u_t``, ``y_t`` as writeable float arrays of shapes (m,), (l,) (ValueError otherwise)."""
        u, y = u_t, y_t
        if not (isinstance(u, np.ndarray) and u.dtype == np.float64 and u.shape == (self.m,) and u.flags.writeable):
            u = as_real_vector(u_t, "u_t", self.m)
        if not (isinstance(y, np.ndarray) and y.dtype == np.float64 and y.shape == (self.l,) and y.flags.writeable):
            y = as_real_vector(y_t, "y_t", self.l)
        return u, y

    def update_column(self, u_col: np.ndarray, y_col: np.ndarray) -> bool:
        """Feed one Hankel column directly: ``u_col`` (m i,), ``y_col`` (l i,).

        For data already arranged in columns (and for tests); the block-row weighting (if any)
        is applied here.
        """
        uc = np.asarray(u_col, dtype=float).reshape(-1)
        yc = np.asarray(y_col, dtype=float).reshape(-1)
        if uc.shape[0] != self.mi or yc.shape[0] != self.li:
            raise ValueError(
                f"u_col must have shape ({self.mi},) and y_col ({self.li},), got "
                f"{np.shape(u_col)} and {np.shape(y_col)}"
            )
        if not (np.isfinite(uc).all() and np.isfinite(yc).all()):
            raise ValueError("u_col / y_col contain NaN or Inf")
        np.multiply(uc, self._tm, out=self._phi[: self.mi])
        np.multiply(yc, self._tl, out=self._phi[self.mi :])
        return self._after_column(self._kernels().column(self._fa, self._ia))

    def _slow_path(self) -> bool:
        """After a column the kernel left to Python: the exact refresh when due, and the
        (re)start attempts while the recursion is not running."""
        if self._running:  # refresh due
            self._restart(refresh=True)
            if self._running:
                return self._since_extract >= self.update_every and self._extract()
        self._since_check += 1
        if self._count() >= self.min_columns and (self._since_check >= self.check_every or not self._tried_start):
            self._tried_start = True
            self._since_check = 0
            self._restart(refresh=False)
            if self._running:
                return self._extract()
        return False

    def _count(self) -> int:
        return self._ring_count if self.window is not None else self.n_columns_

    def _downdate_msg(self, d: float) -> str:
        return f"downdate denominator 1 - u1^T P u1 = {d:.3g} <= {self.downdate_tol:.3g}"

    def _lose_excitation(self, why: str) -> None:
        self._running = False
        self.excitation_ok_ = False
        self.excitation_losses_ += 1
        self.last_error_ = f"insufficient excitation: {why}"
        self._since_check = 0

    # --------------------------------------------------------- exact restart
    def _window_moments(self) -> np.ndarray:
        cnt = self._ring_count
        if cnt < self.window:
            rows = self._ring[:cnt]
            lw = self._ring_logw[:cnt]
        else:
            rows = self._ring
            lw = self._ring_logw
        w = np.exp(self._logw - lw)
        self._fst[layout.F_WSUM] = float(np.sum(w))  # resynchronised with M (_moments)
        M = (rows * w[:, None]).T @ rows
        # the product of two different operands is not symmetric to the last bit on every
        # BLAS kernel; the moments are, as the recursion keeps them: the upper triangle mirrored
        low = np.tril_indices_from(M, -1)
        M[low] = M.T[low]
        return M

    def _moments(self) -> np.ndarray:
        if self.window is None:
            assert self._M is not None  # kept whenever there is no window (_reset_state)
            return self._M
        M = self._window_moments()
        if self._M is not None:  # the recursively kept window moments: resynchronised
            self._M[:] = M
        return M

    def _restart(self, refresh: bool) -> None:
        """(Re)compute S exactly from the represented data (drift control / (re)start)."""
        self._since_refresh = 0
        # renormalise the cumulative log weight so it cannot grow without bound
        if self.window is not None:
            self._ring_logw -= self._logw
        self._logw = 0.0
        try:
            comp = compression_from_moments(self._moments(), self.mi, self.rcond_tol)
        except (InsufficientExcitationError, LinAlgError) as exc:
            if self._running:
                self._lose_excitation(str(exc))
            else:
                self.last_error_ = str(exc)
            return
        self._set_swept(comp)
        if not self._running:
            self._running = True
            self.excitation_ok_ = True
            self._since_extract = 0

    def _set_swept(self, comp: Compression) -> None:
        mi = self.mi
        S = self._S
        S[:mi, :mi] = -comp.P
        S[mi:, :mi] = comp.H
        S[:mi, mi:] = comp.H.T
        S[mi:, mi:] = comp.Xi

    # ---------------------------------------------------------- model access
    def model(self) -> StateSpaceModel:
        """The current identified model ``(A, B, C, D)``.

        Raises
        ------
        NotReadyError
            Before the first successful model extraction.
        """
        if self._model is None:
            why = f" ({self.last_error_})" if self.last_error_ else ""
            raise NotReadyError(
                f"no model yet: {self.n_columns_} Hankel columns seen, need at least "
                f"{self.min_columns} exciting columns{why}"
            )
        return self._model

    def has_model(self) -> bool:
        """Whether :meth:`model` would return a model."""
        return self._model is not None

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the current ``A`` (complex, shape (n,))."""
        return self.model().eigenvalues()

    def _require_running(self) -> None:
        if not self._running:
            raise NotReadyError("the recursion is not running (not enough exciting data yet, or excitation was lost)")

    @property
    def P(self) -> np.ndarray:
        """``(U W U^T)^-1`` of the represented data, shape (m i, m i) (a copy)."""
        self._require_running()
        return -self._S[: self.mi, : self.mi]

    @property
    def Xi(self) -> np.ndarray:
        """Data compression matrix ``Xi``, shape (l i, l i) (a copy)."""
        self._require_running()
        return self._S[self.mi :, self.mi :].copy()

    @property
    def H(self) -> np.ndarray:
        """``G P``, shape (l i, m i) (a copy)."""
        self._require_running()
        return self._S[self.mi :, : self.mi].copy()

    @property
    def G(self) -> np.ndarray:
        """``Y W U^T`` of the represented data, shape (l i, m i) (a copy)."""
        return self._moments()[self.mi :, : self.mi].copy()

    def column_weights(self) -> np.ndarray:
        """Current weights of the stored window columns, oldest first (windowed variants)."""
        if self.window is None:
            raise ValueError(f"variant {self.variant!r} keeps no window")
        cnt = self._ring_count
        if cnt < self.window:
            lw = self._ring_logw[:cnt]
        else:
            lw = np.roll(self._ring_logw, -self._ring_pos)
        return np.exp(self._logw - lw)
