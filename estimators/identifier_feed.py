"""An online identifier fed a whole record at once (offline identification,
:func:`estimators.identification.identify`): the samples run through its kernel in compiled
runs until one whose code needs the identifier's Python part, which then gets that code as from
``update``. The runs take the models too (:mod:`estimators._feed_kernels`): a subspace
identifier with the structured extraction extracts inside the run every ``update_every``
samples, a regression identifier (rls, riv) copies its ``[A B]``; the models and their
eigenvalues are written out and set here afterwards. The Python part gets only the restarts,
the excitation losses, the NaN policy, an extraction that gives no model, and the extractions
of the SVD (``"subspace"``) extraction, whose runs stop at each (:mod:`estimators._batch_kernels`).
The same operations in the same order as one ``update`` per sample, so the models, the
eigenvalue track and the identifier's state are bit for bit the same, without the Python call
of every sample or every model.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .online_identifier import OnlineIdentifier
from .recursive import RecursiveN4SID
from .statespace import StateSpaceModel

__all__ = ["feed_identifier"]

#: what receives the new models of a run: their samples (K,) and their ``A`` (K, n, n), the
#: identifier's own (scaled) coordinates, in the order they came
ModelsCallback = Callable[[np.ndarray, np.ndarray], None]


def feed_identifier(
    ident: OnlineIdentifier,
    U: np.ndarray,
    Fx: np.ndarray,
    i: np.ndarray,
    w: np.ndarray,
    starts: np.ndarray,
    on_model: Callable[[int], None] | None = None,
    on_models: ModelsCallback | None = None,
) -> np.ndarray:
    """Feed ``ident`` the record ``U`` [V], ``Fx`` [N], ``i`` [A], ``w`` [rad/s] (float64
    arrays of one length), ``ident.break_sequence()`` before every sample where ``starts`` is
    True (a new run); returns the eigenvalue track (N, 2): at each sample the eigenvalues of the
    latest model (NaN before the first). The same as ``update`` per sample, bit for bit.

    ``on_model(t)``, if given, is called right after sample ``t`` brought a new model (which is
    then the identifier's). ``on_models(ts, As)``, if given, gets every new model too, in
    order, several at once: the samples that brought them and their ``A`` matrices (of
    ``ident.rec.model()``), without a model object per sample (the cheaper of the two)."""
    arrays = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in (U, Fx, i, w)]
    n = arrays[0].shape[0]
    track = np.full((n, 2), np.nan + 0j)
    breaks = np.flatnonzero(np.asarray(starts, dtype=bool)).tolist()
    ev = None  # the eigenvalues change only with a new model

    def one_model(t: int) -> None:  # the callbacks of a model the Python part took
        if on_model is not None:
            on_model(t)
        if on_models is not None:
            on_models(np.array([t]), ident.rec.model().A[None].copy())

    if type(ident) is not OnlineIdentifier:  # not the kernels' identifier: one update per sample
        Ua, Fa, ia, wa = (a.tolist() for a in arrays)
        at = set(breaks)
        for t in range(n):
            if t in at:
                ident.break_sequence()
            if ident.update(Ua[t], Fa[t], ia[t], wa[t]):
                ev = ident.eigenvalues()
                one_model(t)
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
        if isinstance(rec, RecursiveN4SID) and rec.extraction != "structured":
            j, code = kern.subspace_run(*arrays, ident._os, ident._lp, rec._fa, rec._ia, k, stop)
        elif not isinstance(rec, RecursiveN4SID) and rec.noise_var is not None:
            # bias-compensated least squares: its Python part forms each model (the kernels'
            # models are plain least squares)
            j, code = kern.regression_run(*arrays, ident._os, ident._lp, rec._ra, rec._ri, k, stop)
        else:  # the models in the compiled run, then the samples after the last of them
            j, code, k, ev = _model_run(ident, kern, arrays, k, stop, track, ev, on_model, on_models)
        if ev is not None:
            track[k:j] = ev
        if j < stop:  # sample j was fed; its code is the Python part's
            if ident._after_sample(int(code)):
                ev = ident.eigenvalues()
                one_model(j)
            if ev is not None:
                track[j] = ev
            k = j + 1
        else:
            k = stop
    return track


def _model_run(
    ident: OnlineIdentifier,
    kern: Any,
    arrays: list[np.ndarray],
    k: int,
    stop: int,
    track: np.ndarray,
    ev: np.ndarray | None,
    on_model: Callable[[int], None] | None,
    on_models: ModelsCallback | None,
) -> tuple[int, int, int, np.ndarray | None]:
    """Samples ``k .. stop - 1`` through :func:`estimators._feed_kernels.structured_feed` (or
    ``regression_feed``); the models it took become the identifier's as its Python part sets
    them (each in turn when ``on_model`` needs it, else the last), the track is filled up to
    the last of them. Returns ``(j, code, k', ev)``: the kernel's stop and code, the first
    sample of the track still to fill and the eigenvalues it gets."""
    rec = ident.rec
    l = rec.l if isinstance(rec, RecursiveN4SID) else rec.n  # noqa: E741
    m = rec.m
    cap = (stop - k) // max(1, rec.update_every) + 2  # more models than the samples allow
    at = np.empty(cap, dtype=np.int64)
    ab = np.empty((cap, l * l + l * m))
    evs = np.empty((cap, 2), dtype=complex)
    has_ev = np.empty(cap, dtype=np.int64)
    if isinstance(rec, RecursiveN4SID):
        j, code, count = kern.structured_feed(
            *arrays, ident._os, ident._lp, rec._fa, rec._ia, k, stop, at, ab, evs, has_ev
        )
    else:
        j, code, count = kern.regression_feed(
            *arrays, ident._os, ident._lp, rec._ra, rec._ri, k, stop, at, ab, evs, has_ev
        )
    if count == 0:
        return int(j), int(code), k, ev
    if on_models is not None:
        on_models(at[:count].copy(), ab[:count, : l * l].reshape(count, l, l).copy())
    for q in range(count) if on_model is not None else (count - 1,):
        evs[q] = _set_model(ident, l, m, ab[q], evs[q] if has_ev[q] else None)
        if on_model is not None:
            on_model(int(at[q]))
    for q in np.flatnonzero(has_ev[: count - 1] == 0).tolist() if on_model is None else ():
        A = ab[q, : l * l].reshape(l, l).copy()  # left to LAPACK, as the model's eigenvalues()
        evs[q] = StateSpaceModel._trusted(A, None, None, None).eigenvalues()
    t = at[:count]
    if ev is not None:
        track[k : t[0]] = ev
    reps = np.diff(np.append(t, t[-1] + 1))  # model q holds from its sample to the next model's
    track[t[0] : t[-1] + 1] = np.repeat(evs[:count], reps, axis=0)
    return int(j), int(code), int(t[-1]) + 1, evs[count - 1].copy()


def _set_model(
    ident: OnlineIdentifier,
    l: int,  # noqa: E741
    m: int,
    row: np.ndarray,
    eig: np.ndarray | None,
) -> np.ndarray:
    """The model ``row`` (``A`` (l, l), then ``B`` (l, m), row-major) as the identifier's, as
    its Python part sets a new one (``ModelExtraction._structured_outcome``,
    ``_RecursiveRegression._after_step``), with its eigenvalues ``eig`` (None: computed);
    returns them."""
    rec = ident.rec
    A = row[: l * l].reshape(l, l).copy()
    B = row[l * l :].reshape(l, m).copy()
    if isinstance(rec, RecursiveN4SID):
        rec.subspace_iterations_ = 0
    rec._model = StateSpaceModel._trusted(A, B, np.eye(l), np.zeros((l, m)), rec.dt)
    ident._phys = None
    ev = eig.copy() if eig is not None else rec.eigenvalues()  # as ident.eigenvalues()
    ident._eig = ev
    return ev
