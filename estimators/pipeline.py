"""Per-wheel Fx estimators as the testbench runs them (one object per wheel and method).

Every estimator has the loop interface of ``docs/architecture.md``::

    est.update(U, i, w) -> Fx_hat [N]      # measured voltage [V], current [A], speed [rad/s]
    est.eigenvalues() -> complex ndarray or None   # discrete eigenvalues of the model in use

Method ids and what they build (:func:`make_estimator`):

``pio_model``
    Mode 1, model-based: nominal physical parameters, exact ZOH model, improved PIO.
``pio_adapt``
    The nominal model with its electrical equation adapted online: the winding resistance
    (optionally the back-EMF constant) by forgetting least squares from the measured ``U, i,
    w``, the mechanical equation kept; improved PIO (:mod:`estimators.electrical_adapt`).
``pi_classic``
    Baseline: the same nominal model with the classic PI observer (``Kp = 0``).
``kalman``
    Baseline: Kalman filter with Fx as random-walk state on the nominal model (or on the
    identified model with ``model="identified"``).
``csir``, ``cffsir``, ``aff``
    Modes 2 and 3: the discrete EDWM identified from dynamometer data with measured Fx
    (inputs ``[U, Fx]``, outputs ``[i, w]``) by the recursive subspace identifier of that
    variant (by default with the structured extraction, known ``C = I``; the paper's SVD
    extraction with ``extraction="subspace"``), in physical coordinates (``C = I``), running
    the improved PIO. With ``online=True`` (mode 3, default) the identifier keeps running on
    the validation data with ``[U, Fx^]`` as its input and the observer takes every accepted
    new model.
``rls``, ``riv``
    The same with recursive least squares (forgetting) or recursive instrumental variables on
    the EDWM regression ``[i, w][t+1] = A [i, w][t] + B [U, Fx][t]``
    (:mod:`estimators.least_squares`): the identified baselines a practitioner would pick.

See ``docs/method.md`` for the equations.

Example
-------
>>> from estimators.edwm import EDWMParams
>>> est = make_estimator("pio_model", Ts=1e-3, params=EDWMParams())
>>> round(est.update(0.0, 0.0, 0.0), 6)
0.0
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from . import _adapt_kernels as AK
from . import _online_kernels as OLK
from .edwm import EDWMParams, continuous_matrices, discretize
from .electrical_adapt import ElectricalAdaptFxEstimator
from .errors import ModelExtractionError, NotReadyError
from .kalman import FxKalmanFilter
from .least_squares import RecursiveIV, RecursiveLeastSquares
from .noise import eiv_noise_std
from .observer import DEFAULT_POLES, PIObserver, pole_coefficients
from .prefilter import CommonLowPass
from .recursive import _OPTION_DEFAULTS as _RECURSIVE_OPTIONS
from .recursive import RecursiveN4SID
from .statespace import StateSpaceModel
from .validation import (
    as_real_scalar,
    check_memory,
    check_positive_int,
    check_real,
    check_sample_time,
)

__all__ = [
    "METHODS",
    "SUBSPACE_METHODS",
    "REGRESSION_METHODS",
    "IDENTIFIED_METHODS",
    "IDENTIFIER_KEYWORDS",
    "REGRESSION_OPTIONS",
    "FxEstimator",
    "ModelBasedEstimator",
    "IdentifiedFxEstimator",
    "SubspaceFxEstimator",
    "OnlineIdentifier",
    "IdentificationResult",
    "make_identifier",
    "identify",
    "make_estimator",
    "physical_edwm",
]

METHODS = ("cffsir", "csir", "aff", "rls", "riv", "pio_model", "pio_adapt", "pi_classic", "kalman")
#: the paper's recursive subspace identifiers (recursion of the Hankel-data compression)
SUBSPACE_METHODS = ("cffsir", "csir", "aff")
#: recursive regressions on the EDWM structure (every state measured, C = I)
REGRESSION_METHODS = ("rls", "riv")
#: methods whose model is identified from dynamometer data (identify, then make_estimator)
IDENTIFIED_METHODS = SUBSPACE_METHODS + REGRESSION_METHODS

#: default hyperparameters of the identified methods (per method). The subspace methods use the
#: structured extraction (known C = I, docs/method.md section 4b; ``extraction="subspace"`` is
#: the paper's SVD extraction) with 2 block rows. No prefilter by default (exact for exact
#: data); on bench data give ``prefilter`` (the default campaign: 10 Hz, docs/findings.md)
SUBSPACE_DEFAULTS = {
    "csir": {"block_rows": 2, "window": 1000, "beta": 1.0, "update_every": 10, "extraction": "structured"},
    "cffsir": {"block_rows": 2, "window": 1000, "beta": 0.999, "update_every": 10, "extraction": "structured"},
    "aff": {"block_rows": 2, "window": 1000, "beta": 0.999, "update_every": 10, "extraction": "structured"},
    "rls": {"beta": 1.0, "update_every": 10},
    "riv": {"beta": 1.0, "update_every": 10, "iv_lag": 1},
}
#: options of the regression identifiers (RecursiveLeastSquares, RecursiveIV; iv_lag: riv
#: only; forgetting="directional": rls only) and their defaults, besides beta and update_every
REGRESSION_OPTIONS = {"delta": 1e9, "min_rows": None, "iv_lag": 1, "forgetting": "exponential"}

#: hyperparameters of the identifier (keywords of :func:`identify` and :func:`make_identifier`:
#: their own, :class:`OnlineIdentifier`'s, the :class:`RecursiveN4SID` options and those of the
#: regression identifiers, except ``dt``, which is ``Ts``, and ``nonfinite``, which a
#: hyperparameter point gives to the estimator); the other keys of a point are
#: :func:`make_estimator`'s
IDENTIFIER_KEYWORDS = frozenset(
    {"scales", "fx_alignment", "block_rows", "window", "beta", "update_every", "prefilter", "noise_std"}
    | (set(_RECURSIVE_OPTIONS) - {"dt", "nonfinite", "noise_var"})
    | set(REGRESSION_OPTIONS)
)


class FxEstimator(Protocol):
    """What the testbench loop calls, per wheel and method."""

    def update(self, U: float, i: float, w: float) -> float:  # pragma: no cover - protocol
        ...

    def eigenvalues(self) -> np.ndarray | None:  # pragma: no cover - protocol
        ...


def check_sample(U: object, i: object, w: object) -> tuple[float, float, float]:
    """``U`` [V], ``i`` [A], ``w`` [rad/s] of one sample as floats (NaN/Inf pass).

    The slow path of the estimators' ``update``, taken when an argument is not a float.

    Raises
    ------
    ValueError
        An argument is not one real number (an array, a sequence, a bool, a string, None...);
        the message names it.
    """
    return as_real_scalar(U, "U", " [V]"), as_real_scalar(i, "i", " [A]"), as_real_scalar(w, "w", " [rad/s]")


# --------------------------------------------------------------------------- model-based
class ModelBasedEstimator:
    """An observer (PI, improved PIO or Kalman) on a fixed model.

    Parameters
    ----------
    core : PIObserver or FxKalmanFilter
        The filter; its ``update(u, y)`` returns Fx^.
    method : str
        Method id (for messages and reports).
    """

    def __init__(self, core: PIObserver | FxKalmanFilter, method: str) -> None:
        self.core = core
        self.method = method
        self._step = core._update2

    def update(self, U: float, i: float, w: float) -> float:
        """One sample: voltage ``U`` [V], current ``i`` [A], wheel speed ``w`` [rad/s] -> Fx^ [N].

        Raises ``ValueError`` when an argument is not one real number (see
        :func:`check_sample`), ``DivergenceError`` when the filter's state overflows.
        """
        if not (isinstance(U, float) and isinstance(i, float) and isinstance(w, float)):
            U, i, w = check_sample(U, i, w)
        return self._step(U, i, w)

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the model in use."""
        return self.core.eigenvalues()


# ------------------------------------------------------------------------- identification
class OnlineIdentifier:
    """Recursive identifier of the discrete EDWM from ``[U, Fx]`` -> ``[i, w]`` samples.

    Signals are divided by fixed ``scales = (U [V], Fx [N], i [A], w [rad/s])`` before they enter
    the identifier (better conditioning with noise; the exact noise-free result does not depend
    on them) and the model is converted back. With ``prefilter`` the same low-pass
    (:class:`estimators.prefilter.CommonLowPass`) filters all four signals first: the model is
    unchanged by it, the fit then weighs the band below the cutoff (measurement noise and a
    sensor's few-sample lag above it no longer bias it).

    Parameters
    ----------
    variant : str
        ``"csir"``, ``"cffsir"``, ``"aff"`` (or ``"rn4sid"``, ``"ff"``): the recursive subspace
        identifier (:class:`estimators.recursive.RecursiveN4SID`); ``"rls"``, ``"riv"``: the
        recursive regressions of :mod:`estimators.least_squares`.
    Ts : float
        Sample time [s].
    block_rows, window
        Subspace variants only (defaults 10 and 500 columns; no window for rn4sid and ff).
    beta, update_every
        Forgetting factor and model schedule (all variants).
    scales : sequence of 4 float, optional
        Signal scales; None means 1 (no scaling).
    prefilter : float, optional
        Cutoff [Hz] of the common low-pass; None: no prefilter.
    noise_std : sequence of 4 float, optional
        Subspace variants with ``extraction="structured"``: standard deviations of white
        measurement noise on ``(U [V], Fx [N], i [A], w [rad/s])`` as the identifier gets them;
        the structured extraction subtracts their moments (bias-compensated least squares,
        :mod:`estimators.structured`). Refused with a prefilter (filtered noise is not white).
        None: plain least squares.
    **options
        Further :class:`RecursiveN4SID` options (``feedthrough`` defaults to False here: the EDWM
        has no direct feedthrough; ``extraction``) or, for rls and riv, ``delta``, ``min_rows``
        and (riv) ``iv_lag``.
    """

    def __init__(
        self,
        variant: str,
        Ts: float,
        *,
        block_rows: int | None = None,
        window: int | None = None,
        beta: float = 1.0,
        update_every: int = 10,
        scales: Sequence[float] | None = None,
        prefilter: float | None = None,
        noise_std: Sequence[float] | None = None,
        **options: object,
    ) -> None:
        self.Ts = check_sample_time(Ts)
        self.variant = variant
        sc = np.ones(4) if scales is None else np.asarray(scales, dtype=float).reshape(-1)
        if sc.shape != (4,) or not np.all(np.isfinite(sc)) or np.any(sc <= 0):
            raise ValueError(f"scales must be 4 finite values > 0 (U, Fx, i, w), got {scales!r}")
        if noise_std is not None:
            if variant in REGRESSION_METHODS:
                raise ValueError(
                    f"noise_std (bias compensation) is an option of the subspace "
                    f"identifiers' structured extraction, not of {variant!r}"
                )
            if prefilter is not None:
                raise ValueError(
                    "noise_std (bias compensation for white noise) cannot be "
                    "combined with a prefilter (the filtered noise is coloured)"
                )
            ns = np.asarray(noise_std, dtype=float).reshape(-1)
            if ns.shape != (4,) or not np.all(np.isfinite(ns)) or np.any(ns < 0):
                raise ValueError(
                    "noise_std must be 4 finite standard deviations >= 0 "
                    f"(U [V], Fx [N], i [A], w [rad/s]), got {noise_std!r}"
                )
            options = {**options, "noise_var": (ns / sc) ** 2}  # in the scaled data's units
        if variant in REGRESSION_METHODS:
            if block_rows is not None or window is not None:
                raise ValueError(
                    f"block_rows and window are hyperparameters of the subspace identifiers, not of {variant!r}"
                )
            valid = set(REGRESSION_OPTIONS) - ({"iv_lag"} if variant == "rls" else set())
            bad = sorted(set(options) - valid)
            if bad:
                raise ValueError(
                    f"unknown option(s) {bad} for {variant!r}; valid: "
                    f"{sorted(valid | {'beta', 'update_every', 'prefilter', 'scales'})}"
                )
            cls = RecursiveLeastSquares if variant == "rls" else RecursiveIV
            self.rec = cls(2, 2, beta=beta, update_every=update_every, dt=self.Ts, **options)
        else:
            opts = {"feedthrough": False, **options}
            if variant in ("rn4sid", "ff"):
                window = None
            elif window is None:
                window = 500
            self.rec = RecursiveN4SID(
                2,
                2,
                2,
                10 if block_rows is None else block_rows,
                variant,
                beta=beta,
                window=window,
                update_every=update_every,
                dt=self.Ts,
                **opts,
            )
        self.scales = sc
        self.prefilter = None if prefilter is None else CommonLowPass(prefilter, self.Ts, 4)
        # the kernel's state (estimators._online_kernels): inverse scales, prefilter flags,
        # scratch; the prefilter's own state array (a placeholder without prefilter)
        self._os = np.zeros(OLK.N_OS)
        self._os[OLK.O_INV_SU : OLK.O_INV_SU + 2] = 1.0 / sc[:2]
        self._os[OLK.O_INV_SY : OLK.O_INV_SY + 2] = 1.0 / sc[2:]
        self._os[OLK.O_FILTER] = self.prefilter is not None
        self._lp = self.prefilter._st if self.prefilter is not None else np.zeros(1)
        self._regression = variant in REGRESSION_METHODS
        # structured extraction and the regressions identify in physical coordinates (C = I)
        self._states_measured = variant in REGRESSION_METHODS or (
            getattr(self.rec, "extraction", "subspace") == "structured"
        )
        self._phys: StateSpaceModel | None = None
        self._eig: np.ndarray | None = None

    def update(self, U: float, Fx: float, i: float, w: float) -> bool:
        """Feed one sample; returns True when a new model was extracted."""
        if not (isinstance(U, float) and isinstance(Fx, float) and isinstance(i, float) and isinstance(w, float)):
            U, i, w = check_sample(U, i, w)
            Fx = as_real_scalar(Fx, "Fx", " [N]")
        rec, os = self.rec, self._os
        kern = rec._kernels()
        if self._regression:
            code = kern.regression_sample(U, Fx, i, w, os, self._lp, rec._ra, rec._ri)
        else:
            code = kern.subspace_sample(U, Fx, i, w, os, self._lp, rec._fa, rec._ia)
        return self._after_sample(code)

    def _after_sample(self, code: int) -> bool:
        """The identifier's part of a kernel code (NaN policy, extraction, (re)start); True
        when a new model was extracted."""
        if code <= 1 and code >= 0:  # filling, added / no row, row: nothing to do (most samples)
            return False
        if code < 0:  # the sample (for the messages of the NaN policy)
            os = self._os
            new = self.rec._after_step(code, os[OLK.O_U : OLK.O_U + 2], os[OLK.O_Y : OLK.O_Y + 2])
        else:
            new = self.rec._after_step(code, None, None)
        if new:
            self._phys = None
            self._eig = None
        return new

    @property
    def _prefilter_from_next(self) -> bool:
        """The prefilter's next sample sets its steady state (data that start in operation)."""
        return bool(self._os[OLK.O_FROM_NEXT])

    def _last_input(self) -> np.ndarray:
        """``[u, y]`` of the last sample as the identifier got it (filtered, scaled)."""
        return self._os[OLK.O_U : OLK.O_Y + 2].copy()

    def break_sequence(self, at_rest: bool = True) -> None:
        """A break in the data: no Hankel column or regression row spans it; the model is kept.

        The prefilter restarts from rest (``at_rest``: a new run from standstill, all signals
        zero before it) or, with ``at_rest=False`` (data that start in operation, e.g. an online
        estimator's first sample at speed), from the next sample as a steady state.
        """
        if self.prefilter is not None:
            self.prefilter.reset()
            self._os[OLK.O_FROM_NEXT] = not at_rest
        self.rec.break_sequence()

    def has_model(self) -> bool:
        """Whether a model has been identified."""
        return self.rec.has_model()

    def model_physical(self) -> StateSpaceModel:
        """Current model in physical units and coordinates: ``x = [i, w]``, ``C = I``,
        ``B = [B_U, B_Fx]`` (2, 2), ``D = 0``.

        Raises
        ------
        NotReadyError
            No model yet.
        ModelExtractionError
            The identified ``C`` cannot be inverted.
        """
        if self._phys is None:
            model = self.rec.model()
            su, sy = self.scales[:2], self.scales[2:]
            if self._states_measured:
                # C = I in scaled coordinates: x_phys = diag(sy) x, elementwise
                A, B = np.empty((2, 2)), np.empty((2, 2))
                if not self.rec._kernels().physical_states(model.A, model.B, self.scales, A, B):
                    raise ModelExtractionError("the identified model contains NaN/Inf")
                self._phys = StateSpaceModel._trusted(A, B, np.eye(2), np.zeros((2, 2)), self.Ts)
            else:
                unscaled = StateSpaceModel(
                    model.A,
                    model.B / su[None, :],
                    model.C * sy[:, None],
                    model.D * sy[:, None] / su[None, :],
                    self.Ts,
                    model.singular_values,
                )
                self._phys = unscaled.to_physical()
        return self._phys

    def eigenvalues(self) -> np.ndarray | None:
        """Discrete eigenvalues of the current model, or None before the first model."""
        if not self.rec.has_model():
            return None
        if self._eig is None:
            self._eig = self.rec.eigenvalues()
        return self._eig.copy()


@dataclass
class IdentificationResult:
    """Outcome of :func:`identify`: the final physical model and the identifier holding it.

    Attributes
    ----------
    method : str
    model : StateSpaceModel
        Physical-coordinate model (``C = I``, ``B = [B_U, B_Fx]``).
    identifier : OnlineIdentifier
        The identifier after the data (its window holds the last identification columns); the
        online estimators continue from a copy of it.
    eigenvalue_track : numpy.ndarray
        Discrete eigenvalues after each sample, shape (N, 2) (NaN before the first model).
    """

    method: str
    model: StateSpaceModel
    identifier: OnlineIdentifier
    eigenvalue_track: np.ndarray


def make_identifier(
    method: str, Ts: float, *, scales: Sequence[float] | None = None, **hyper: object
) -> OnlineIdentifier:
    """An :class:`OnlineIdentifier` configured for an identified method id.

    Parameters
    ----------
    method : str
        One of :data:`IDENTIFIED_METHODS`: ``"csir"``, ``"cffsir"``, ``"aff"``, ``"rls"``,
        ``"riv"``.
    Ts : float
        Sample time [s].
    scales : sequence of 4 float, optional
        Signal scales (U, Fx, i, w).
    **hyper
        ``block_rows``, ``window`` (subspace methods), ``beta``, ``update_every``,
        ``prefilter`` (defaults per method in :data:`SUBSPACE_DEFAULTS`), any
        :class:`RecursiveN4SID` option (subspace methods) or ``delta``, ``min_rows``,
        ``iv_lag`` (rls, riv).
    """
    if method not in IDENTIFIED_METHODS:
        raise ValueError(f"unknown identification method {method!r}; valid: {list(IDENTIFIED_METHODS)}")
    cfg = {**SUBSPACE_DEFAULTS[method], **hyper}
    return OnlineIdentifier(method, Ts, scales=scales, **cfg)


def _identification_signal(name: str, a: np.ndarray) -> np.ndarray:
    """One signal of :func:`identify` as a float array of shape (N,); ValueError naming it when
    it is not 1-D (was: flattened, so ``(N/2, 2)`` became N samples), complex or not finite."""
    raw = np.asarray(a)
    if raw.ndim != 1:
        raise ValueError(f"identification data {name!r} must have shape (N,), got shape {raw.shape}")
    if np.iscomplexobj(raw):
        raise ValueError(f"identification data {name!r} is complex ({raw.dtype}); expected real samples")
    arr = raw.astype(float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"identification data {name!r} contains NaN/Inf")
    return arr


def identify(
    method: str,
    U: np.ndarray,
    Fx: np.ndarray,
    i: np.ndarray,
    w: np.ndarray,
    Ts: float,
    *,
    scales: Sequence[float] | None = None,
    fx_alignment: str = "zoh",
    segments: np.ndarray | None = None,
    **hyper: object,
) -> IdentificationResult:
    """Identify the discrete EDWM offline from dynamometer data with measured Fx (mode 2).

    The recursive identifier of ``method`` (any of :data:`IDENTIFIED_METHODS`) runs over the
    whole record (so the result is what
    that variant knows at the end of the record; the eigenvalue track is returned too).

    Parameters
    ----------
    U, Fx, i, w : numpy.ndarray
        Voltage [V], measured force [N], current [A], wheel speed [rad/s], each shape (N,).
    Ts : float
        Sample time [s].
    scales : sequence of 4 float, optional
        Signal scales; default: the RMS of each signal over the record.
    fx_alignment : {"zoh", "midpoint"}
        ``"zoh"``: sample t of the force input is ``Fx[t]`` (exact when Fx is held over each
        sample, as the discrete EDWM assumes). ``"midpoint"``: ``(Fx[t] + Fx[t+1]) / 2``, the
        average over the interval the ZOH model integrates, for a force that varies
        continuously (a plant FMU); on a smooth force (5-60 Hz sines) it cut the error of the
        identified force column from 31 % to 7 % (``tests/test_est_pipeline.py``, i = 3).
        With ``noise_std``, the force's noise standard deviation is divided by sqrt(2) for
        ``"midpoint"`` (the mean of two samples of white noise).
    segments : numpy.ndarray, optional
        Run label of every sample, shape (N,): the record is several runs (each from
        standstill) and no Hankel column, regression row, prefilter state or midpoint average
        spans the start of a new run (:meth:`OnlineIdentifier.break_sequence`). None: one run.
    **hyper
        As :func:`make_identifier`; besides, ``noise_std="from_data"`` estimates the noise
        standard deviations of the bias compensation from this record
        (:func:`estimators.noise.eiv_noise_std`).

    Raises
    ------
    ValueError
        Arrays that are not 1-D, complex, of different lengths or with NaN/Inf.
    NotReadyError
        If no model could be identified (too little or not exciting data); the message says why.
    ModelExtractionError
        If the final model's ``C`` cannot be inverted (no physical coordinates).
    """
    arrays = [_identification_signal(name, a) for name, a in (("U", U), ("Fx", Fx), ("i", i), ("w", w))]
    N = arrays[0].shape[0]
    if any(a.shape[0] != N for a in arrays):
        raise ValueError(
            "identification arrays must have equal length, got "
            + ", ".join(f"{n}={a.shape[0]}" for n, a in zip(("U", "Fx", "i", "w"), arrays))
        )
    if segments is None:
        starts = np.zeros(N, dtype=bool)
    else:
        seg = np.asarray(segments).reshape(-1)
        if seg.shape[0] != N:
            raise ValueError(f"segments must have one label per sample ({N}), got {seg.shape[0]}")
        starts = np.concatenate([[False], seg[1:] != seg[:-1]])
    if fx_alignment == "midpoint":
        F = arrays[1]
        mid = np.concatenate([0.5 * (F[:-1] + F[1:]), F[-1:]])
        last = np.concatenate([starts[1:], [False]])  # last sample of a run: no next one
        mid[last] = F[last]
        arrays[1] = mid
    elif fx_alignment != "zoh":
        raise ValueError(f"fx_alignment must be 'zoh' or 'midpoint', got {fx_alignment!r}")
    if hyper.get("noise_std") is not None:
        hyper = {**hyper, "noise_std": _noise_std(hyper["noise_std"], arrays, segments, fx_alignment)}
    if scales is None:
        # RMS as peak * RMS(x / peak): no overflow of x * x for any finite data
        peaks = [float(np.max(np.abs(a))) if N else 0.0 for a in arrays]
        scales = np.array(
            [p * math.sqrt(float(np.mean((a / p) ** 2))) if p > 0 else 1.0 for a, p in zip(arrays, peaks)]
        )
    ident = make_identifier(method, Ts, scales=scales, **hyper)
    track = np.full((N, 2), np.nan + 0j)
    Ua, Fa, ia, wa = (a.tolist() for a in arrays)  # Python floats: the cheapest per sample
    breaks = set(np.flatnonzero(starts).tolist())
    ev = None  # the eigenvalues change only with a new model
    for t in range(N):
        if t in breaks:
            ident.break_sequence()
        if ident.update(Ua[t], Fa[t], ia[t], wa[t]):
            ev = ident.eigenvalues()
        if ev is not None:
            track[t] = ev
    model = ident.model_physical()
    return IdentificationResult(method, model, ident, track)


def _noise_std(
    noise_std: object, arrays: list[np.ndarray], segments: np.ndarray | None, fx_alignment: str
) -> list[float] | object:
    """The noise standard deviations the bias compensation gets: ``"from_data"`` estimated from
    the record as the identifier gets it (:func:`estimators.noise.eiv_noise_std`), a given
    force noise divided by sqrt(2) for ``"midpoint"`` (the mean of two samples); other values
    are left to :class:`OnlineIdentifier` to check."""
    if isinstance(noise_std, str):
        if noise_std != "from_data":
            raise ValueError(f"noise_std must be 4 standard deviations or 'from_data', got {noise_std!r}")
        return eiv_noise_std(*arrays, segments=segments).tolist()
    if fx_alignment == "midpoint":
        try:
            ns = np.asarray(noise_std, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(
                f"noise_std must be 4 standard deviations (U [V], Fx [N], i [A], "
                f"w [rad/s]) or 'from_data', got {noise_std!r}"
            ) from None
        if ns.shape == (4,):
            return [ns[0], ns[1] / math.sqrt(2.0), ns[2], ns[3]]
    return noise_std


def physical_edwm(model: StateSpaceModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Ad, Bd_U, Dd_Fx)`` of a physical-coordinate model (``C = I``, inputs ``[U, Fx]``)."""
    if model.n != 2 or model.m != 2 or not np.allclose(model.C, np.eye(2)):
        raise ModelExtractionError("expected a physical-coordinate EDWM model (n = 2, inputs [U, Fx], C = I)")
    return model.A, model.B[:, 0], model.B[:, 1]


def _eig_log(Ad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(lambda, V, V^-1, log lambda)`` of ``Ad`` (ValueError: no real log, nearly defective)."""
    lam, V = np.linalg.eig(Ad)
    bad = (np.abs(lam.imag) <= 1e-12 * np.abs(lam)) & (lam.real <= 0)
    if np.any(bad):
        raise ValueError(_no_log_message(lam[bad]))
    Vinv = np.linalg.inv(V)
    # Frobenius condition number (>= the 2-norm one): cheap for the small matrices here
    if not np.linalg.norm(V) * np.linalg.norm(Vinv) <= 1e8:
        raise ValueError("Ad is (nearly) defective")
    return lam, V, Vinv, np.log(lam.astype(complex))


def _no_log_message(lam: np.ndarray) -> str:
    return (
        f"Ad has eigenvalue(s) {np.array2string(lam, precision=4)} on the non-positive "
        "real axis (no real matrix logarithm)"
    )


def _real(M: np.ndarray) -> np.ndarray:
    # V diag(f(lambda)) V^-1 of a real matrix is real; its imaginary part is rounding
    return M.real if np.iscomplexobj(M) else M


def zoh_integral(Ad: np.ndarray, Ts: float) -> np.ndarray:
    """``Gamma = int_0^Ts expm(A t) dt = A^-1 (Ad - I)`` for ``Ad = expm(A Ts)``.

    Computed from the eigenvalues ``lambda`` of ``Ad``: ``Gamma = V diag(Ts (lambda - 1) /
    log(lambda)) V^-1`` (``Ts`` for ``lambda = 1``).

    Raises
    ------
    ValueError
        If ``Ad`` has an eigenvalue on the closed negative real axis (no real logarithm: such a
        discrete model is not the ZOH discretisation of any real continuous-time model) or is
        not diagonalisable.
    """
    lam, V, Vinv, loglam = _eig_log(Ad)
    return _real((V * _gamma_factor(lam, loglam, Ts)) @ Vinv)


def _gamma_factor(lam: np.ndarray, loglam: np.ndarray, Ts: float) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.abs(loglam) > 1e-12, Ts * (lam - 1.0) / loglam, Ts)


def continuous_equivalent(Ad: np.ndarray, Bd: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the continuous model whose zero-order-hold discretisation is ``(Ad, Bd)``.

    ``A = V diag(log(lambda) / Ts) V^-1`` from the eigenvalues ``lambda`` of ``Ad`` and
    ``B = Gamma^-1 Bd`` (:func:`zoh_integral`).

    Raises
    ------
    ValueError
        As :func:`zoh_integral` (no real logarithm, nearly defective ``Ad``).
    """
    lam, V, Vinv, loglam = _eig_log(Ad)
    Ac = _real((V * (loglam / Ts)) @ Vinv)
    Bc = _real((V / _gamma_factor(lam, loglam, Ts)) @ (Vinv @ Bd))
    return Ac, Bc


# ----------------------------------------------------------------------- identified methods
class IdentifiedFxEstimator:
    """Identified EDWM + improved PIO, optionally adapting online (modes 2 and 3).

    Parameters
    ----------
    identification : IdentificationResult
        The offline identification (its identifier is copied, not shared).
    Ts : float
        Sample time [s].
    online : bool
        Mode 3 (True): feed ``[U, Fx^] -> [i, w]`` to the identifier and take new models.
        Mode 2 (False): keep the offline model.
    poles, kp_scale
        Observer design (see :mod:`estimators.observer`).
    max_spectral_radius : float
        Online models with an eigenvalue of modulus >= this are rejected (the EDWM is stable).
    accept_samples : int
        Recent samples of the one-step prediction test a new online model must pass.
    force_column : {"identified", "nominal"}
        Force input column of the observer's model: the identified one (the paper), or
        ``Gamma(Ad) [0, -r/J]^T`` from the identified ``Ad`` and the nominal ``r, J`` of
        ``params`` (a hybrid for data whose force is too smooth to identify its column:
        the wheel radius and inertia are well known, the resistance is what drifts).
    params : EDWMParams, optional
        Needed by ``force_column="nominal"``.
    nonfinite : {"raise", "skip"}
        Policy of the observer for NaN/Inf samples (see :class:`estimators.observer.PIObserver`);
        non-finite samples are never fed to the online identifier.

    Attributes
    ----------
    models_accepted_, models_rejected_ : int
        Online model updates taken / refused (a refused model leaves the observer unchanged).
    last_rejection_ : str or None
        Why the last online model was refused.
    """

    def __init__(
        self,
        identification: IdentificationResult,
        Ts: float,
        *,
        online: bool = True,
        poles: Sequence[complex] = DEFAULT_POLES,
        kp_scale: float = 1.0,
        max_spectral_radius: float = 1.0,
        accept_samples: int = 200,
        force_column: str = "identified",
        params: EDWMParams | None = None,
        nonfinite: str = "raise",
    ) -> None:
        self.method = identification.method
        self.Ts = float(Ts)
        if identification.identifier.Ts != self.Ts:
            raise ValueError(f"Ts={Ts} differs from the identification sample time {identification.identifier.Ts}")
        self.online = bool(online)
        self.identifier = copy.deepcopy(identification.identifier) if online else None
        if self.identifier is not None:
            # the data estimated on are a new record, which may start in operation (at speed)
            self.identifier.break_sequence(at_rest=False)
        Ad, Bu, Dd = physical_edwm(identification.model)
        if force_column not in ("identified", "nominal"):
            raise ValueError(f"force_column must be 'identified' or 'nominal', got {force_column!r}")
        if force_column == "nominal" and not isinstance(params, EDWMParams):
            raise ValueError("force_column='nominal' needs params=EDWMParams(...) (r, J)")
        try:
            gamma = zoh_integral(Ad, self.Ts)
        except ValueError as exc:
            raise ModelExtractionError(
                f"{self.method}: the identified model is rejected: it is not the zero-order-hold "
                f"discretisation of a continuous-time EDWM ({exc}); the force column cannot be "
                "anchored in continuous time. Typical cause: data that do not determine the model "
                "(noise, an input collinear with the states); see docs/method.md, identification"
            ) from exc
        if force_column == "identified":
            # Fx column anchor (mode 3): continuous Fx input vector of the offline model
            self._Dc = np.linalg.solve(gamma, Dd)
        else:
            self._Dc = continuous_matrices(params).D[:, 0]
            Dd = gamma @ self._Dc
        # mode 3 anchor: the offline model's continuous mechanical equation (row w of A_c and
        # the voltage's entry there), which online data with Fx^ as the force cannot determine
        Ac_off, Bc_off = continuous_equivalent(Ad, Bu.reshape(2, 1), self.Ts)
        self._mech_row = Ac_off[1].copy()
        self._mech_bu = float(Bc_off[1, 0])
        self.force_column = force_column
        self.observer = PIObserver(Ad, Bu, Dd, Ts, improved=True, poles=poles, kp_scale=kp_scale, nonfinite=nonfinite)
        self.max_spectral_radius = check_real(max_spectral_radius, "max_spectral_radius")
        self.nonfinite = nonfinite
        self.models_accepted_ = 0
        self.models_rejected_ = 0
        self.last_rejection_ = None
        self.accept_samples = check_positive_int(accept_samples, "accept_samples")
        check_memory(
            48 * self.accept_samples,
            f"accept_samples={accept_samples}",
            "the online acceptance test's sample buffer (6 float64 per sample)",
        )
        self._ms = self._online_state(identification.identifier.scales, poles)
        self._kstep = None  # the per-sample kernel and its arguments, looked up on first use

    def _online_state(self, scales: np.ndarray, poles: Sequence[complex]) -> np.ndarray:
        """The mode-3 kernels' state (:mod:`estimators._adapt_kernels`): the fixed parts of the
        model update, then the buffer of recent aligned samples ``[U, Fx^, i, w, i+, w+]``."""
        ms = np.zeros(AK.N_MS + 6 * self.accept_samples)
        ms[AK.M_CAP] = self.accept_samples
        ms[AK.M_INV_SY : AK.M_INV_SY + 2] = 1.0 / scales[2:]
        ms[AK.M_RHO_MAX] = self.max_spectral_radius
        ms[AK.M_TS] = self.Ts
        ms[AK.M_MECH : AK.M_MECH + 2] = self._mech_row
        ms[AK.M_MECH_BU] = self._mech_bu
        ms[AK.M_DC : AK.M_DC + 2] = self._Dc
        obs = self.observer
        ms[AK.M_PHI1], ms[AK.M_KAPPA], ms[AK.M_P3] = pole_coefficients(poles, self.Ts)
        ms[AK.M_KP_SCALE] = obs.kp_scale if obs.improved else 0.0
        ms[AK.M_SCALES : AK.M_SCALES + 4] = scales
        return ms

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_kstep"] = None  # the kernels are per process
        return state

    def update(self, U: float, i: float, w: float) -> float:
        """One sample: ``U`` [V], ``i`` [A], ``w`` [rad/s] -> Fx^ [N] (errors as
        :meth:`ModelBasedEstimator.update`).

        Mode 3: one kernel call (:mod:`estimators._adapt_kernels`) runs the observer and feeds
        ``Fx^[t]``, computed from ``y[t]`` (which depends on Fx up to ``t-1``: the force that
        acted over the previous sample), with ``U[t-1], y[t-1]`` to the identifier and the
        acceptance buffer; a new identified model is then tested (:meth:`_take_model`).
        """
        if not (isinstance(U, float) and isinstance(i, float) and isinstance(w, float)):
            U, i, w = check_sample(U, i, w)
        if self.identifier is None:
            return self.observer._update2(U, i, w)
        step = self._kstep
        if step is None:
            step = self._bind_kernel()
        fx = step[0](U, i, w, *step[1])
        if fx != fx:  # a NaN/Inf sample or a diverging observer: no sample for the identifier
            self._ms[AK.M_HAS_PREV] = 0.0
            return self.observer._after_nan(U, i, w)
        code = self._ms[AK.M_CODE]
        if code == 0.0 or code == 1.0:  # nothing for the identifier's caller (most samples)
            return fx
        if code == AK.TAKEN:  # a model formed and tested in the kernel
            self._taken()
        elif code == AK.NOT_EXTRACTED:
            ms = self._ms
            self.identifier.rec._structured_outcome(int(ms[AK.M_EXTRACT]), None, None, float(ms[AK.M_EXINFO]))
        elif self.identifier._after_sample(int(code)):
            self._take_model()
        return fx

    def _taken(self) -> None:
        """The Python part of a model the kernel formed and tested: the identifier's model
        (built when asked for), then the outcome of the test."""
        ident = self.identifier
        ident.rec._kernel_model(self._ms, AK.M_MODEL)
        ident._phys = None
        ident._eig = None
        self._outcome(int(self._ms[AK.M_CAND]), None)

    def _bind_kernel(self) -> tuple:
        """The per-sample kernel of this identifier and its state arrays."""
        ident = self.identifier
        rec = ident.rec
        ids = (rec._ra, rec._ri) if ident._regression else (rec._fa, rec._ia)
        self._ms[AK.M_REGRESSION] = ident._regression
        self._kstep = (rec._kernels().mode3_sample, (self._ms, self.observer._s, ident._os, ident._lp) + ids)
        return self._kstep

    def _take_model(self) -> None:
        """Test the identifier's new model and give it to the observer when it passes.

        Online the force input is the observer's own estimate: the force column and the
        mechanical equation it enters are not identifiable from these data (B_Fx k with Fx^/k
        fits as well, and any error of Fx^ is absorbed by the w equation). The new model
        contributes its continuous electrical equation (the one a drifting winding resistance
        changes); the mechanical equation and the continuous Fx input vector stay those of the
        offline identification (measured Fx), and the whole is discretised again (ZOH). It is
        taken when it is finite and stable and its one-step prediction cost on the recent
        samples is not above the current model's (:func:`estimators._adapt_kernels.take_candidate`).
        """
        ident, ms = self.identifier, self._ms
        kern = ident.rec._kernels()
        try:
            if ident._states_measured:
                model = ident.model_physical()
                status = kern.take_candidate(model.A, model.B, ms, self.observer._s)
            else:  # physical coordinates in the kernel (model_physical's transformation)
                model = ident.rec.model()
                status = kern.take_subspace_candidate(model.A, model.B, model.C, ms, self.observer._s)
        except (ModelExtractionError, NotReadyError, np.linalg.LinAlgError) as exc:
            self._reject(str(exc))
            return
        self._outcome(status, model.A)

    def _outcome(self, status: int, A: np.ndarray | None) -> None:
        """Count the candidate model ``A`` (physical coordinates; None: the scaled one of the
        kernel) taken or refused (the message formed when it is read)."""
        ms = self._ms
        if status == AK.ACCEPTED:
            self.observer._adopt_coefficients(ms[AK.M_AE : AK.M_AE + 9].reshape(3, 3).copy())
            self.models_accepted_ += 1
            return
        self.models_rejected_ += 1
        # the message is formed when it is read (most candidates are refused by their cost)
        if status in (AK.COST, AK.UNSTABLE, AK.C_SINGULAR):
            self._rejection = (status, float(ms[AK.M_INFO]), float(ms[AK.M_INFO + 1]))
        elif status == AK.DESIGN_UNSTABLE:
            self._rejection = (status, ms[AK.M_AE : AK.M_AE + 9].reshape(3, 3).copy())
        else:  # eigenvalues for the message: the scaled model's are the physical model's
            A = ms[AK.M_MODEL : AK.M_MODEL + 4].reshape(2, 2) if A is None else A
            self._rejection = (status, A.copy())

    @property
    def last_rejection_(self) -> str | None:
        """Why the last online model was refused (None: none was)."""
        why = self._rejection
        if why is None or isinstance(why, str):
            return why
        status, arg = why[0], why[1]
        if status == AK.COST:
            return f"one-step prediction cost {arg:.6g} not below the current model's {why[2]:.6g}"
        if status == AK.UNSTABLE:
            return f"unstable model (spectral radius {arg:.6g})"
        if status == AK.C_SINGULAR:
            return (
                f"C is singular or ill-conditioned (cond={arg:.3g} > "
                f"{AK.C_COND_LIMIT:.3g}); cannot convert to physical coordinates"
            )
        if status == AK.DESIGN_UNSTABLE:
            rho = float(np.max(np.abs(np.linalg.eigvals(arg))))
            return f"error dynamics not stable: spectral radius {rho:.6g} >= 1"
        return _rejection_message(status, arg)

    @last_rejection_.setter
    def last_rejection_(self, why: str | None) -> None:
        self._rejection = why

    def _reject(self, why: str) -> None:
        self.models_rejected_ += 1
        self.last_rejection_ = why

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the model the observer uses now."""
        return self.observer.eigenvalues()


def _rejection_message(status: int, A: np.ndarray) -> str:
    """Why :meth:`IdentifiedFxEstimator._take_model` refused the model ``A`` (physical
    coordinates) with the kernel's status (:mod:`estimators._adapt_kernels`)."""
    if status == AK.NAN_IDENTIFIED:
        return "the identified model contains NaN/Inf"
    if status in (AK.NAN_MODEL, AK.NAN_NEW):
        return "model contains NaN/Inf"
    if status == AK.NO_LOG:
        lam = np.linalg.eigvals(A).astype(complex)
        bad = (np.abs(lam.imag) <= 1e-12 * np.abs(lam)) & (lam.real <= 0)
        return f"no continuous-time equivalent of the model ({_no_log_message(lam[bad])})"
    if status == AK.DEFECTIVE:
        return "no continuous-time equivalent of the model (Ad is (nearly) defective)"
    if status == AK.FEW_SAMPLES:
        return "not enough recent samples for the acceptance test"
    return "Dd has no wheel-speed component: Fx does not act on w and is unobservable"


# ----------------------------------------------------------------------------- factory
_OBSERVER_KEYS = {"poles", "kp_scale", "nonfinite"}
_ADAPT_KEYS = {"beta", "adapt_ka", "prior_samples", "update_every", "rebuild_tol", "poles", "kp_scale", "nonfinite"}
_KALMAN_KEYS = {"meas_std", "process_std", "fx_rate_std", "fx0", "fx0_std", "nonfinite", "model"}
_SUBSPACE_KEYS = {
    "online",
    "poles",
    "kp_scale",
    "max_spectral_radius",
    "accept_samples",
    "force_column",
    "nonfinite",
}


def make_estimator(
    method: str,
    Ts: float,
    *,
    params: EDWMParams | None = None,
    identification: IdentificationResult | None = None,
    **hyper: object,
) -> FxEstimator:
    """Build the per-wheel estimator of a method id.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`: ``cffsir``, ``csir``, ``aff``, ``rls``, ``riv``, ``pio_model``,
        ``pi_classic``, ``kalman``.
    Ts : float
        Sample time [s].
    params : EDWMParams, optional
        Nominal physical parameters (required by ``pio_model``, ``pio_adapt``, ``pi_classic`` and by ``kalman``
        unless ``model="identified"``).
    identification : IdentificationResult, optional
        From :func:`identify` with the same method (required by the identified methods;
        by ``kalman`` with ``model="identified"``).
    **hyper
        Explicit hyperparameters:

        * ``pio_model``, ``pi_classic``: ``poles`` (3 continuous poles [rad/s]), ``kp_scale``
          (``pio_model`` only), ``nonfinite``.
        * ``pio_adapt``: ``beta``, ``adapt_ka``, ``prior_samples``, ``update_every``,
          ``rebuild_tol``, ``poles``, ``kp_scale``, ``nonfinite``
          (:class:`estimators.electrical_adapt.ElectricalAdaptFxEstimator`).
        * ``kalman``: ``meas_std``, ``process_std``, ``fx_rate_std``, ``fx0``, ``fx0_std``,
          ``nonfinite``, ``model`` ("nominal" or "identified").
        * ``cffsir``, ``csir``, ``aff``, ``rls``, ``riv``: ``online`` (mode 3, default True), ``poles``,
          ``kp_scale``, ``max_spectral_radius``, ``accept_samples``, ``force_column``
          ("identified" or "nominal", the latter with ``params``), ``nonfinite``. The identifier's own
          hyperparameters (``block_rows``, ``window``, ``beta``, ...) are those given to
          :func:`identify`.

    Raises
    ------
    ValueError
        Unknown method or hyperparameter (the message lists the valid ones), a missing
        ``params``/``identification``, or an identification made with another method.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid methods: {list(METHODS)}")
    allowed = {
        "pio_model": _OBSERVER_KEYS,
        "pi_classic": _OBSERVER_KEYS - {"kp_scale"},
        "kalman": _KALMAN_KEYS,
        "pio_adapt": _ADAPT_KEYS,
    }.get(method, _SUBSPACE_KEYS)
    unknown = sorted(set(hyper) - allowed)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {unknown} for method {method!r}; valid: {sorted(allowed)}")
    if method in ("pio_model", "pi_classic"):
        if not isinstance(params, EDWMParams):
            raise ValueError(f"method {method!r} needs params=EDWMParams(...) (nominal model)")
        obs = PIObserver.from_params(params, Ts, improved=(method == "pio_model"), **hyper)
        return ModelBasedEstimator(obs, method)
    if method == "pio_adapt":
        if not isinstance(params, EDWMParams):
            raise ValueError("method 'pio_adapt' needs params=EDWMParams(...) (nominal model)")
        return ElectricalAdaptFxEstimator(params, Ts, **hyper)
    if method == "kalman":
        kw = dict(hyper)
        which = kw.pop("model", "nominal")
        if which == "nominal":
            if not isinstance(params, EDWMParams):
                raise ValueError("method 'kalman' needs params=EDWMParams(...) (or model='identified')")
            d = discretize(params, Ts)
            Ad, Bu, Dd = d.Ad, d.Bd, d.Dd
        elif which == "identified":
            if identification is None:
                raise ValueError("kalman with model='identified' needs identification=...")
            Ad, Bu, Dd = physical_edwm(identification.model)
        else:
            raise ValueError(f"kalman model must be 'nominal' or 'identified', got {which!r}")
        return ModelBasedEstimator(FxKalmanFilter(Ad, Bu, Dd, Ts, **kw), method)
    if identification is None:
        raise ValueError(
            f"method {method!r} needs identification=identify({method!r}, U, Fx, i, w, Ts, ...) "
            "from dynamometer data with measured Fx"
        )
    if identification.method != method:
        raise ValueError(f"identification was made with method {identification.method!r}, not {method!r}")
    if hyper.get("force_column") == "nominal":
        hyper = {**hyper, "params": params}
    return IdentifiedFxEstimator(identification, Ts, **hyper)


#: former name of :class:`IdentifiedFxEstimator` (when only the subspace methods were identified)
SubspaceFxEstimator = IdentifiedFxEstimator
