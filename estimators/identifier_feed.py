"""An online identifier fed a whole record at once (offline identification,
:func:`estimators.identification.identify`): the samples run through its kernel in compiled
runs (:mod:`estimators._batch_kernels`) until one whose code needs the identifier's Python part
(an extraction every ``update_every`` samples, a restart, the NaN policy), which then gets that
code as from ``update``. A subspace identifier with the structured extraction extracts inside
the compiled run as well (:mod:`estimators._feed_kernels`: every ``update_every`` samples, the
models and their eigenvalues written out and set here afterwards); it leaves to the Python
part only the restarts, the excitation losses, the NaN policy and an extraction that gives no
model. The same operations in the same order as one ``update`` per sample, so the models, the
eigenvalue track and the identifier's state are bit for bit the same, without the Python call
of every sample or every extraction.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .online_identifier import OnlineIdentifier
from .recursive import RecursiveN4SID
from .statespace import StateSpaceModel

__all__ = ["feed_identifier"]


def feed_identifier(
    ident: OnlineIdentifier,
    U: np.ndarray,
    Fx: np.ndarray,
    i: np.ndarray,
    w: np.ndarray,
    starts: np.ndarray,
    on_model: Callable[[int], None] | None = None,
) -> np.ndarray:
    """Feed ``ident`` the record ``U`` [V], ``Fx`` [N], ``i`` [A], ``w`` [rad/s] (float64
    arrays of one length), ``ident.break_sequence()`` before every sample where ``starts`` is
    True (a new run); returns the eigenvalue track (N, 2): at each sample the eigenvalues of the
    latest model (NaN before the first). The same as ``update`` per sample, bit for bit.
    ``on_model(t)``, if given, is called right after sample ``t`` brought a new model."""
    arrays = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in (U, Fx, i, w)]
    n = arrays[0].shape[0]
    track = np.full((n, 2), np.nan + 0j)
    breaks = np.flatnonzero(np.asarray(starts, dtype=bool)).tolist()
    ev = None  # the eigenvalues change only with a new model
    if type(ident) is not OnlineIdentifier:  # not the kernels' identifier: one update per sample
        Ua, Fa, ia, wa = (a.tolist() for a in arrays)
        at = set(breaks)
        for t in range(n):
            if t in at:
                ident.break_sequence()
            if ident.update(Ua[t], Fa[t], ia[t], wa[t]):
                ev = ident.eigenvalues()
                if on_model is not None:
                    on_model(t)
            if ev is not None:
                track[t] = ev
        return track
    kern = ident.rec._kernels()
    nb, b = len(breaks), 0
    k = 0
    while k < n:
        if b < nb and breaks[b] == k:
            ident.break_sequence()
            b += 1
        stop = breaks[b] if b < nb else n
        rec = ident.rec  # the state arrays, looked up afresh (a restart may replace them)
        if isinstance(rec, RecursiveN4SID) and rec.extraction == "structured":
            # the extractions too in the compiled run: its models, then the samples after them
            j, code, k, ev = _structured_run(ident, rec, kern, arrays, k, stop, track, ev, on_model)
        elif isinstance(rec, RecursiveN4SID):
            j, code = kern.subspace_run(*arrays, ident._os, ident._lp, rec._fa, rec._ia, k, stop)
        else:
            j, code = kern.regression_run(*arrays, ident._os, ident._lp, rec._ra, rec._ri, k, stop)
        if ev is not None:
            track[k:j] = ev
        if j < stop:  # sample j was fed; its code is the Python part's
            if ident._after_sample(int(code)):
                ev = ident.eigenvalues()
                if on_model is not None:
                    on_model(j)
            if ev is not None:
                track[j] = ev
            k = j + 1
        else:
            k = stop
    return track


def _structured_run(
    ident: OnlineIdentifier,
    rec: RecursiveN4SID,
    kern: Any,
    arrays: list[np.ndarray],
    k: int,
    stop: int,
    track: np.ndarray,
    ev: np.ndarray | None,
    on_model: Callable[[int], None] | None,
) -> tuple[int, int, int, np.ndarray | None]:
    """Samples ``k .. stop - 1`` through :func:`estimators._feed_kernels.structured_feed`: the
    models it took set as the identifier's, each as :meth:`ModelExtraction._structured_outcome`
    sets it (``on_model`` called after each), the track filled up to the last of them.
    Returns ``(j, code, k', ev)``: the kernel's stop and code, the first sample of the track
    still to fill and the eigenvalues it gets."""
    cap = (stop - k) // max(1, rec.update_every) + 2  # more extractions than samples allow
    at = np.empty(cap, dtype=np.int64)
    l, m = rec.l, rec.m  # noqa: E741
    ab = np.empty((cap, l * l + l * m))
    evs = np.empty((cap, 2), dtype=complex)
    has_ev = np.empty(cap, dtype=np.int64)
    j, code, count = kern.structured_feed(*arrays, ident._os, ident._lp, rec._fa, rec._ia, k, stop, at, ab, evs, has_ev)
    for q in range(count):
        t = int(at[q])
        if ev is not None:
            track[k:t] = ev
        A = ab[q, : l * l].reshape(l, l).copy()
        B = ab[q, l * l :].reshape(l, m).copy()
        rec.subspace_iterations_ = 0
        rec._model = StateSpaceModel._trusted(A, B, np.eye(l), np.zeros((l, m)), rec.dt)
        ident._phys = None
        ident._eig = evs[q].copy() if has_ev[q] else rec.eigenvalues()  # as ident.eigenvalues()
        ev = ident._eig.copy()
        if on_model is not None:
            on_model(t)
        track[t] = ev
        k = t + 1
    return int(j), int(code), k, ev
