"""An online identifier fed a whole record at once (offline identification,
:func:`estimators.identification.identify`): the samples run through its kernel in compiled
runs (:mod:`estimators._batch_kernels`) until one whose code needs the identifier's Python part
(an extraction every ``update_every`` samples, a restart, the NaN policy), which then gets that
code as from ``update``. The same operations in the same order as one ``update`` per sample, so
the models, the eigenvalue track and the identifier's state are bit for bit the same, without
the Python call of every sample.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .online_identifier import OnlineIdentifier
from .recursive import RecursiveN4SID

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
        if isinstance(rec, RecursiveN4SID):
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
