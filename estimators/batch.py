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
raises as it would). Every other estimator is fed one ``update`` per sample.
An online identifier fed a whole record: :mod:`estimators.identifier_feed`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _filter_kernels as _fk
from . import _jit
from .identified import IdentifiedFxEstimator
from .interface import ModelBasedEstimator
from .kalman import FxKalmanFilter
from .observer import PIObserver

__all__ = ["run_samples"]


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


def run_samples(est: Any, U: np.ndarray, i: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Fx^ [N] of ``est.update(U[k], i[k], w[k])`` for k = 0, 1, ... (voltage [V], current [A],
    wheel speed [rad/s], arrays of one length), as a float64 array; ``est`` is left in the
    state those calls leave it in, and raises what they raise."""
    arrays = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in (U, i, w)]
    n = arrays[0].shape[0]
    if any(a.shape[0] != n for a in arrays):
        raise ValueError(f"U, i and w must have one length, got {[a.shape[0] for a in arrays]}")
    out = np.empty(n, dtype=np.float64)
    found = _batch_kernel(est)
    if found is None:
        update = est.update
        for k, (u_k, i_k, w_k) in enumerate(zip(*(a.tolist() for a in arrays))):
            out[k] = update(u_k, i_k, w_k)
        return out
    run, state = found
    k = 0
    while k < n:
        k = int(run(arrays[0], arrays[1], arrays[2], state, out, k))
        if k < n:  # the step left this sample to the estimator's own update (policy, error)
            out[k] = est.update(float(arrays[0][k]), float(arrays[1][k]), float(arrays[2][k]))
            k += 1
    return out
