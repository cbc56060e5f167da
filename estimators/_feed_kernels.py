"""The compiled runs of :func:`estimators.identifier_feed.feed_identifier` that take the models
too (compiled by numba or interpreted, :mod:`estimators._jit`): a recursive subspace identifier
with the structured extraction (:func:`structured_feed`) and a regression identifier, rls or riv
(:func:`regression_feed`).

:func:`structured_feed` runs :func:`~estimators._online_kernels.subspace_sample` over the
samples and, where a sample's code asks for an extraction, the identifier's structured
extraction (:func:`~estimators._structured_kernels.extract_structured`) right there, as
:meth:`estimators.recursive_extraction.ModelExtraction._extract_structured` would: the same
kernels in the same order, so the state and every model are bit for bit those of one
``update`` per sample. Each model it takes is written out (its sample, ``A`` and ``B``, and the
eigenvalues of ``A`` as :meth:`estimators.statespace.StateSpaceModel.eigenvalues` gives them);
the run stops at the first sample whose code needs the identifier's Python part (a restart, an
excitation loss, the NaN policy, an extraction that did not give a model), or when the output
is full, and leaves that sample's code to the caller.

:func:`regression_feed` does the same with
:func:`~estimators._online_kernels.regression_sample`: a sample whose code says a new model is
due has its ``[A B]`` in ``Theta`` (what ``_RecursiveRegression._after_step`` copies), written out
the same way.
"""

from __future__ import annotations

import math

import numpy as np

from ._lin2_kernels import eig2
from ._online_kernels import regression_sample, subspace_sample
from ._rec_state import EXTRACT, I_SINCE_EXTRACT, I_STRUCT, OK
from ._regression_kernels import MODEL, R_M, R_N, views
from ._structured_kernels import extract_structured

__all__ = ["structured_feed", "regression_feed", "ordered_eig2"]


def ordered_eig2(A):  # pragma: no cover - compiled
    """``(ok, l1, l2)``: the eigenvalues of a real 2x2 ``A`` in the order of
    :meth:`estimators.statespace.StateSpaceModel.eigenvalues` (descending imaginary part, then
    descending real part) by the same closed form; ``ok`` False when the sum of the entries of
    ``A`` is not finite (the method then leaves them to LAPACK)."""
    s = 0.0
    for a in range(2):
        for b in range(2):
            s += A[a, b]
    if not math.isfinite(s):
        return False, 0j, 0j
    l1, l2, _ = eig2(A)
    # the tuple comparison (l2.imag, l2.real) > (l1.imag, l1.real)
    if l2.imag == l1.imag:
        swap = l2.real > l1.real
    else:
        swap = l2.imag > l1.imag
    if swap:
        return True, l2, l1
    return True, l1, l2


def structured_feed(volt, force, cur, speed, os, lp, fa, ia, start, stop, at, ab, ev, has_ev):  # pragma: no cover
    """Samples ``start .. stop - 1`` of ``volt`` [V], ``force`` [N], ``cur`` [A], ``speed``
    [rad/s] into the identifier ``fa``, ``ia`` (through the scales and prefilter ``os``,
    ``lp``), extracting the structured model where a sample asks for it.

    Model ``q`` is written to ``at[q]`` (its sample), ``ab[q]`` (``A`` (l, l) row-major, then
    ``B`` (l, m) row-major) and, for ``l = 2``, ``ev[q]`` with ``has_ev[q] = 1`` (0: left to the
    caller). Returns ``(k, code, n)``: ``n`` models written; ``k = stop`` (``code`` 0) or the
    first sample whose ``code`` the caller handles (already fed; an extraction code whose
    extraction gave no model has changed nothing the caller's extraction would not)."""
    cap = at.shape[0]
    n = 0
    for k in range(start, stop):
        code = subspace_sample(volt[k], force[k], cur[k], speed[k], os, lp, fa, ia)
        if code == 0 or code == 1:
            continue
        if code != EXTRACT or ia[I_STRUCT] == 0 or n >= cap:
            return k, code, n
        ia[I_SINCE_EXTRACT] = 0  # as ModelExtraction._extract
        status, A, B, info = extract_structured(fa, ia)
        if status != OK:  # nothing changed: the caller's extraction gives the same outcome
            return k, code, n
        _write_model(A, B, n, at, ab, ev, has_ev, k)
        n += 1
    return stop, 0, n


def _write_model(A, B, q, at, ab, ev, has_ev, k):  # pragma: no cover - compiled
    """Model ``q``, taken at sample ``k``, into the outputs of :func:`structured_feed`."""
    l = A.shape[0]  # noqa: E741
    m = B.shape[1]
    at[q] = k
    for a in range(l):
        for b in range(l):
            ab[q, a * l + b] = A[a, b]
        for b in range(m):
            ab[q, l * l + a * m + b] = B[a, b]
    has_ev[q] = 0
    if l == 2:
        ok, l1, l2 = ordered_eig2(A)
        if ok:
            ev[q, 0] = l1
            ev[q, 1] = l2
            has_ev[q] = 1


def regression_feed(volt, force, cur, speed, os, lp, ra, ri, start, stop, at, ab, ev, has_ev):  # pragma: no cover
    """As :func:`structured_feed`, for a regression identifier ``ra``, ``ri``: each model
    ``[A B] = Theta`` of a sample whose code says a new model is due."""
    nx = ri[R_N]
    m = ri[R_M]
    cap = at.shape[0]
    n = 0
    A = np.empty((nx, nx))
    B = np.empty((nx, m))
    for k in range(start, stop):
        code = regression_sample(volt[k], force[k], cur[k], speed[k], os, lp, ra, ri)
        if code == 0 or code == 1:
            continue
        if code != MODEL or n >= cap:
            return k, code, n
        Theta = views(ra, ri).Theta
        for a in range(nx):
            for b in range(nx):
                A[a, b] = Theta[a, b]
            for b in range(m):
                B[a, b] = Theta[a, nx + b]
        _write_model(A, B, n, at, ab, ev, has_ev, k)
        n += 1
    return stop, 0, n


KERNELS = ("ordered_eig2", "structured_feed", "_write_model", "regression_feed")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8c, i8c, i8 = nt.float64[::1], nt.int64[::1], nt.int64
    sig = nt.UniTuple(i8, 3)(
        f8c, f8c, f8c, f8c, f8c, f8c, f8c, i8c, i8, i8, i8c, nt.float64[:, ::1], nt.complex128[:, ::1], i8c
    )
    return {"structured_feed": sig, "regression_feed": sig}
