"""An estimator run over a whole record at once: the samples an estimator's ``update`` would be
fed one by one, its estimates returned as an array.

For the estimators on a fixed model (the PI observers and the Kalman filter of
:class:`~estimators.interface.ModelBasedEstimator`, and the improved PIO of an identified model
in mode 2, :class:`~estimators.identified.IdentifiedFxEstimator` without an online identifier)
the filter's step kernel runs in a compiled loop over the arrays
(:mod:`estimators._batch_kernels`): the same operations in the same order as one ``update``
per sample, so the estimates and the state after the run are bit for bit the same, without the
Python call of every sample. A sample the kernel leaves to the caller (a NaN/Inf input, a
diverging state) goes through ``update`` itself, which applies the estimator's policy (or
raises as it would). The electrically adapted PIO
(:class:`~estimators.electrical_adapt.ElectricalAdaptFxEstimator`) runs its sample kernel in
a compiled loop too, which stops after every sample that needs its Python part (a rebuilt
model to adopt or refuse, a NaN step), done there as ``update`` does it. Every other estimator
is fed one ``update`` per sample.
An online identifier fed a whole record: :mod:`estimators.identifier_feed`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from . import _adapt_kernels as _ak
from . import _filter_kernels as _fk
from . import _jit
from .electrical_adapt import ElectricalAdaptFxEstimator
from .identified import IdentifiedFxEstimator
from .interface import ModelBasedEstimator
from .kalman import FxKalmanFilter
from .observer import PIObserver

__all__ = ["run_samples", "run_until_failure"]


def _batch_kernel(est: Any) -> tuple[Any, np.ndarray] | None:
    """(the run kernel, the state array it updates) of an estimator on a fixed model, or None."""
    if type(est) is ModelBasedEstimator:
        core = est.core
    elif type(est) is IdentifiedFxEstimator and est.identifier is None:
        core = est.observer
    else:
        return None
    if type(core) is PIObserver and core._s.shape == (_fk.P_SIZE,) and core._nx == 2:
        return _jit.kernels().pio_run, core._s
    if type(core) is FxKalmanFilter and core._s.shape == (_fk.K_SIZE,):
        return _jit.kernels().kalman_run, core._s
    return None


#: ``advance(U, i, w, out, k)``: the compiled run from sample ``k``, the index it stopped at;
#: ``settle(U, i, w, out, k)``: the estimate ``update`` returns for that sample (or raises)
Runner = tuple[Callable[..., int], Callable[..., float]]


def _runner(est: Any) -> Runner | None:
    """The compiled run of ``est`` over arrays and the Python part of the sample it stops at,
    or None (``est`` is fed one ``update`` per sample)."""
    found = _batch_kernel(est)
    if found is not None:  # stops before the sample left to update: update does it all
        run, state = found

        def advance(U: np.ndarray, i: np.ndarray, w: np.ndarray, out: np.ndarray, k: int) -> int:
            return int(run(U, i, w, state, out, k))

        def settle(U: np.ndarray, i: np.ndarray, w: np.ndarray, out: np.ndarray, k: int) -> float:
            return est.update(float(U[k]), float(i[k]), float(w[k]))

        return advance, settle
    if (
        type(est) is ElectricalAdaptFxEstimator
        and type(est.observer) is PIObserver
        and est.observer._s.shape == (_fk.P_SIZE,)
        and est._es.shape == (_ak.N_ES,)
    ):  # stops after the sample its step processed: the rest of update (NaN policy, new model)
        adapt_run, es, s = _jit.kernels().adapt_run, est._es, est.observer._s

        def advance(U: np.ndarray, i: np.ndarray, w: np.ndarray, out: np.ndarray, k: int) -> int:
            return int(adapt_run(U, i, w, es, s, out, k))

        def settle(U: np.ndarray, i: np.ndarray, w: np.ndarray, out: np.ndarray, k: int) -> float:
            fx = float(out[k])
            if fx != fx:
                return est.observer._after_nan(float(U[k]), float(i[k]), float(w[k]))
            code = es[_ak.E_CODE]
            if code != 0.0:
                est._outcome(int(code) - 1)
            return fx

        return advance, settle
    return None


def _inputs(U: np.ndarray, i: np.ndarray, w: np.ndarray) -> list[np.ndarray]:
    """The three inputs as contiguous float64 vectors of one length."""
    arrays = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in (U, i, w)]
    if any(a.shape[0] != arrays[0].shape[0] for a in arrays):
        raise ValueError(f"U, i and w must have one length, got {[a.shape[0] for a in arrays]}")
    return arrays


def run_samples(est: Any, U: np.ndarray, i: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Fx^ [N] of ``est.update(U[k], i[k], w[k])`` for k = 0, 1, ... (voltage [V], current [A],
    wheel speed [rad/s], arrays of one length), as a float64 array; ``est`` is left in the
    state those calls leave it in, and raises what they raise."""
    arrays = _inputs(U, i, w)
    n = arrays[0].shape[0]
    out = np.empty(n, dtype=np.float64)
    found = _runner(est)
    if found is None:
        update = est.update
        for k, (u_k, i_k, w_k) in enumerate(zip(*(a.tolist() for a in arrays))):
            out[k] = update(u_k, i_k, w_k)
        return out
    advance, settle = found
    k = 0
    while k < n:
        k = advance(*arrays, out, k)
        if k < n:  # the sample the compiled run leaves to the estimator's Python part
            out[k] = settle(*arrays, out, k)
            k += 1
    return out


def run_until_failure(
    est: Any, U: np.ndarray, i: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, int, Exception | None]:
    """``float(est.update(U[k], i[k], w[k]))`` for k = 0, 1, ... (voltage [V], current [A], wheel
    speed [rad/s], arrays of one length) until the first sample that fails: its update raised an
    ``Exception`` or returned a non-finite value (NaN, +-Inf).

    Returns ``(fx, stop, error)``: ``fx`` the float64 estimates [N], valid in ``fx[:stop]``;
    ``stop`` the index of the failing sample, or the length when none failed (no later sample
    is fed to ``est``); ``error`` the exception that sample's update raised, or None (then
    ``fx[stop]`` holds the non-finite value it returned, if ``stop`` < length). The estimates
    before ``stop`` are bit for bit those of one ``update`` per sample: a fixed model's
    compiled run (:func:`run_samples`) hands every sample its step leaves to the caller to the
    estimator's own ``update``.
    """
    arrays = _inputs(U, i, w)
    n = arrays[0].shape[0]
    out = np.empty(n, dtype=np.float64)
    found = _runner(est)
    update, isfinite = est.update, math.isfinite
    if found is None:
        for k, (u_k, i_k, w_k) in enumerate(zip(*(a.tolist() for a in arrays))):
            try:
                fx = float(update(u_k, i_k, w_k))
            except Exception as exc:  # the caller records it as the method's failure
                return out, k, exc
            out[k] = fx
            if not isfinite(fx):
                return out, k, None
        return out, n, None
    advance, settle = found
    k = 0
    while k < n:
        start = k
        k = advance(*arrays, out, k)
        finite = np.isfinite(out[start:k])
        if not finite.all():  # (a step's estimate is finite when it is not NaN)
            return out, start + int(np.argmin(finite)), None
        if k < n:  # the sample the compiled run leaves to the estimator's Python part
            try:
                fx = float(settle(*arrays, out, k))
            except Exception as exc:
                return out, k, exc
            out[k] = fx
            if not isfinite(fx):
                return out, k, None
            k += 1
    return out, n, None
