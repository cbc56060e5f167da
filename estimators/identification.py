"""Offline identification of the discrete EDWM from dynamometer data with measured Fx (mode 2).

:func:`identify` runs a method's recursive identifier (:func:`make_identifier`, an
:class:`estimators.online_identifier.OnlineIdentifier`) over a record and returns an
:class:`IdentificationResult`: the final model in physical coordinates and the identifier that
the online estimators continue from.
"""

from __future__ import annotations

import cmath
import hashlib
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ModelExtractionError, NotReadyError
from .identifier_feed import feed_identifier
from .noise import eiv_noise_std
from .online_identifier import OnlineIdentifier
from .registry import IDENTIFIED_METHODS, SUBSPACE_DEFAULTS
from .statespace import StateSpaceModel

__all__ = ["IdentificationResult", "make_identifier", "identify", "physical_edwm", "split_rows"]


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
    electrical_identifier : OnlineIdentifier or None
        With ``electrical_row="compensated"`` (:func:`identify`): the second identifier, whose
        current equation (first row of ``A`` and ``B``) the model carries; None otherwise.
    """

    method: str
    model: StateSpaceModel
    identifier: OnlineIdentifier
    eigenvalue_track: np.ndarray
    electrical_identifier: OnlineIdentifier | None = None


def make_identifier(
    method: str, Ts: float, *, scales: Sequence[float] | np.ndarray | None = None, **hyper: Any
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
    scales: Sequence[float] | np.ndarray | None = None,
    fx_alignment: str = "zoh",
    segments: np.ndarray | None = None,
    **hyper: Any,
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
        (:func:`estimators.noise.eiv_noise_std`), and ``electrical_row="compensated"`` (every
        identified method with a ``prefilter``; mode 2 only) takes the model's current equation
        (the first row of ``A`` and ``B``) from a second identifier of the same method and
        memory run alongside on the raw record with the bias compensation
        (``noise_std="from_data"``, no prefilter; riv: its instruments, no ``noise_std``), and
        the wheel-speed equation from the prefiltered one (:func:`split_rows`;
        ``docs/method.md`` section 5d). Default None: both rows from the one identifier.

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
    hyper = dict(hyper)
    electrical_row = hyper.pop("electrical_row", None)
    if electrical_row is not None:
        hyper_el = _electrical_hyper(method, electrical_row, hyper)
        if method != "riv":  # riv: its instruments handle the noise of the raw data
            hyper_el["noise_std"] = _noise_std("from_data", arrays, segments, fx_alignment)
    if hyper.get("noise_std") is not None:
        hyper = {**hyper, "noise_std": _noise_std(hyper["noise_std"], arrays, segments, fx_alignment)}
    if scales is None:
        # RMS as peak * RMS(x / peak): no overflow of x * x for any finite data
        peaks = [float(np.max(np.abs(a))) if N else 0.0 for a in arrays]
        scales = np.array(
            [p * math.sqrt(float(np.mean((a / p) ** 2))) if p > 0 else 1.0 for a, p in zip(arrays, peaks)]
        )
    ident = make_identifier(method, Ts, scales=scales, **hyper)
    if electrical_row is not None:
        el = make_identifier(method, Ts, scales=scales, **hyper_el)
        track = _split_track(ident, el, arrays, starts)
        if not el.has_model():
            raise NotReadyError(
                "electrical_row='compensated': the raw-data identifier of the current equation "
                f"found no model ({getattr(el.rec, 'last_error_', None) or 'too little exciting data'})"
            )
        model = split_rows(el.model_physical(), ident.model_physical())
        return IdentificationResult(method, model, ident, track, el)
    track = feed_identifier(ident, arrays[0], arrays[1], arrays[2], arrays[3], starts)  # compiled runs
    model = ident.model_physical()
    return IdentificationResult(method, model, ident, track)


def split_rows(electrical: StateSpaceModel, mechanical: StateSpaceModel) -> StateSpaceModel:
    """The physical EDWM model with the current equation (first row of ``A`` and ``B``) of
    ``electrical`` and the wheel-speed equation (second row) of ``mechanical``.

    Both are physical-coordinate models (``C = I``, ``B = [B_U, B_Fx]``) with the same sample
    time. With ``C = I`` each row of ``x[t+1] = A x[t] + B u[t]`` is its own regression on the
    same regressors, so the rows of two fits of the same system combine into one model.
    """
    A = np.vstack([electrical.A[0], mechanical.A[1]])
    B = np.vstack([electrical.B[0], mechanical.B[1]])
    return StateSpaceModel(A, B, np.eye(2), np.zeros((2, 2)), mechanical.dt)


def _electrical_hyper(method: str, electrical_row: object, hyper: dict[str, Any]) -> dict[str, Any]:
    """The second identifier's keywords of ``electrical_row="compensated"``: the same method and
    memory on the raw record (no prefilter), bias-compensated (subspace methods, rls: the
    caller adds ``noise_std``) or, for riv, as it is (its instruments are its compensation).

    Raises
    ------
    ValueError
        Where the split is not defined (the message names the option)."""
    if electrical_row != "compensated":
        raise ValueError(f"electrical_row must be None or 'compensated', got {electrical_row!r}")
    if method not in SUBSPACE_DEFAULTS:
        raise ValueError(
            f"electrical_row='compensated' is an option of the identified methods {sorted(SUBSPACE_DEFAULTS)}, "
            f"not of {method!r}"
        )
    if method == "rls" and hyper.get("forgetting", "exponential") != "exponential":
        raise ValueError(
            "electrical_row='compensated' for rls needs forgetting='exponential' (the bias-compensated "
            "least squares of the current equation removes the noise moments of the total row weight)"
        )
    if method not in ("rls", "riv") and (
        hyper.get("extraction", SUBSPACE_DEFAULTS[method].get("extraction")) != "structured"
    ):
        raise ValueError(
            "electrical_row='compensated' needs extraction='structured' (known C = I: the model's rows are the "
            "current and the wheel-speed equations)"
        )
    if hyper.get("prefilter") is None:
        alone = (
            "riv alone is already its raw-data fit"
            if method == "riv"
            else "without one, use noise_std='from_data' for both rows"
        )
        raise ValueError(f"electrical_row='compensated' needs a prefilter (the wheel-speed equation's data); {alone}")
    if hyper.get("noise_std") is not None:
        raise ValueError("electrical_row='compensated' sets the current equation's noise_std itself; give no noise_std")
    return {k: v for k, v in hyper.items() if k != "prefilter"}


def _split_track(
    ident: OnlineIdentifier, el: OnlineIdentifier, arrays: list[np.ndarray], starts: np.ndarray
) -> np.ndarray:
    """Both identifiers over the record (each fed by :func:`feed_identifier`; they share no
    state, so one after the other is one sample of each at a time); the eigenvalues of the
    row-split model (:func:`split_rows`) after each sample, NaN until both have a model.

    The rows are combined in the identifiers' common scaled coordinates (the structured
    extraction's ``C = I`` there; the physical model is a diagonal similarity of it, with the
    same eigenvalues)."""
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {"w": [], "i": []}
    U, F, i, w = arrays
    feed_identifier(ident, U, F, i, w, starts, on_models=lambda ts, A: parts["w"].append((ts.copy(), A[:, 1].copy())))
    feed_identifier(el, U, F, i, w, starts, on_models=lambda ts, A: parts["i"].append((ts.copy(), A[:, 0].copy())))
    N = len(arrays[0])
    track = np.full((N, 2), np.nan + 0j)
    if not parts["w"] or not parts["i"]:
        return track
    # each identifier's models in sample order (one a sample at most); the split model changes
    # at every sample where either brings one, once both have a model
    tw, rw = (np.concatenate(x) for x in zip(*parts["w"]))
    ti, ri = (np.concatenate(x) for x in zip(*parts["i"]))
    t = np.union1d(tw, ti)
    t = t[t >= max(tw[0], ti[0])]
    (a, b), (c, d) = ri[np.searchsorted(ti, t, "right") - 1].T, rw[np.searchsorted(tw, t, "right") - 1].T
    half, det = 0.5 * (a + d), a * d - b * c
    root = np.array([cmath.sqrt(x) for x in (half * half - det).tolist()], dtype=complex)
    ev = np.stack([half + root, half - root], axis=1)
    track[t[0] :] = np.repeat(ev, np.diff(np.append(t, N)), axis=0)
    return track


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
        return _eiv_noise_std_of(arrays, segments)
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


#: the noise estimates of the last records seen (content hash -> stds): the fits of one record
#: with different memories (the tuner's, the tracking runs' sweeps) estimate it once
_EIV_MEMO: dict[bytes, list[float]] = {}
_EIV_MEMO_SIZE = 8
_EIV_LOCK = threading.Lock()


def _eiv_noise_std_of(arrays: list[np.ndarray], segments: np.ndarray | None) -> list[float]:
    """:func:`estimators.noise.eiv_noise_std` of the record ``arrays`` (U, F, i, w) and its
    ``segments``, computed once per content (the same floats: the same call on the same data)."""
    U, F, i, w = arrays
    h = hashlib.blake2b(digest_size=20)
    for a in [*arrays, segments]:
        if a is None:
            h.update(b"none")
            continue
        arr = np.ascontiguousarray(a)
        if arr.dtype.hasobject:  # labels without a byte image: not remembered
            return eiv_noise_std(U, F, i, w, segments=segments).tolist()
        h.update(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())
    key = h.digest()
    with _EIV_LOCK:  # cells may run in threads of one process (a Dask worker)
        hit = _EIV_MEMO.get(key)
    if hit is None:
        hit = eiv_noise_std(U, F, i, w, segments=segments).tolist()
        with _EIV_LOCK:
            while len(_EIV_MEMO) >= _EIV_MEMO_SIZE:
                _EIV_MEMO.pop(next(iter(_EIV_MEMO)))  # the oldest
            _EIV_MEMO[key] = hit
    return list(hit)


def physical_edwm(model: StateSpaceModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Ad, Bd_U, Dd_Fx)`` of a physical-coordinate model (``C = I``, inputs ``[U, Fx]``)."""
    if model.n != 2 or model.m != 2 or not np.allclose(model.C, np.eye(2)):
        raise ModelExtractionError("expected a physical-coordinate EDWM model (n = 2, inputs [U, Fx], C = I)")
    return model.A, model.B[:, 0], model.B[:, 1]
