"""Structured extraction (known ``C = I``, ``docs/method.md`` section 4b) of
:class:`estimators.recursive.RecursiveN4SID` from the weighted Hankel moments ``M``, written
once (compiled by numba or interpreted, :mod:`estimators._jit`).

:func:`extract_structured`
    The identifier's step: the excitation test, the noise moments of the bias compensation,
    :func:`structured_fit`, and the model kept for the adaptive forgetting's novelty.
:func:`structured_fit`
    The least squares of ``y_(r+1) = A y_r + B u_r`` over the block-row pairs of ``M``
    (also the batch routine of :mod:`estimators.structured`).
:func:`shift_residual`
    The novelty of a new column under the structured model (adaptive forgetting).
"""

from __future__ import annotations

import math

import numpy as np

from ._dense_kernels import _chol_solve
from ._rec_extract import cond_bound
from ._rec_state import (
    COND_FAIL,
    F_INFO_RCOND,
    F_NOISE,
    F_RCOND_TOL,
    F_WSUM,
    FALLBACK,
    I_HAS_Q,
    I_L,
    I_M,
    I_MI,
    I_ROWS,
    OK,
    model_A,
    noise_var,
    views,
)

__all__ = ["extract_structured", "structured_fit", "shift_residual"]


def extract_structured(fa, ia):  # pragma: no cover - compiled
    """Structured model from the moments: ``(status, A, B, info)``; status OK (the model is
    also kept as the novelty's, :func:`~estimators._rec_state.model_A`), COND_FAIL (``info``
    the condition bound) or FALLBACK (singular normal equations, ``info`` their condition)."""
    st = views(fa, ia)
    ist = st.ist
    fst = st.fst
    mi = ist[I_MI]
    l = ist[I_L]  # noqa: E741
    cb = cond_bound(st.S, st.M, mi)
    if not cb * fst[F_RCOND_TOL] < 1.0:
        return COND_FAIL, np.zeros((l, l)), np.zeros((l, ist[I_M])), cb
    m = ist[I_M]
    comp = np.zeros(l + m)  # the noise moments of x = [y; u] over the block-row pairs
    if fst[F_NOISE] != 0.0:
        # (i - 1) W sigma^2: i - 1 block-row pairs, W the total column weight
        f = (ist[I_ROWS] - 1) * fst[F_WSUM]
        nv = noise_var(fst, m, l)
        for a in range(l):
            comp[a] = f * nv[m + a]
        for a in range(m):
            comp[l + a] = f * nv[a]
    # excitation-aware updating: the stricter of the two limits on the normal matrix
    rtol = max(fst[F_RCOND_TOL], fst[F_INFO_RCOND])
    ok, A, B, cond = structured_fit(st.M, mi, l, m, ist[I_ROWS], st.wts, rtol, comp)
    if not ok:
        return FALLBACK, A, B, cond
    kept = model_A(fst, l)
    for a in range(l):
        for b in range(l):
            kept[a, b] = A[a, b]
    ist[I_HAS_Q] = 1  # the novelty of the adaptive forgetting has its model
    return OK, A, B, 0.0


def structured_fit(M, mi, l, m, i, wts, rcond_tol, comp):  # noqa: E741
    """Least-squares model ``x+ = A x + B u`` with known ``C = I`` from the Hankel moments.

    ``M`` (d, d) is the weighted moment matrix ``sum_k w_k phi_k phi_k^T`` of the
    (block-row weighted) Hankel columns ``phi = [u_0; ...; u_(i-1); y_0; ...; y_(i-1)]``, ``wts``
    (d,) the block-row weights of ``phi`` (ones without weighting). The weighting is undone,
    ``M / (wts wts^T)``, and the normal equations of ``y_(r+1) = A y_r + B u_r`` are summed over
    the consecutive block-row pairs ``r = 0 .. i-2``:

        sum_r R_xx(r) [A B]^T = sum_r R_xy(r),   x_r = [y_r; u_r]

    solved after a Jacobi scaling. ``comp`` (l + m,) is subtracted from the diagonal of
    ``sum_r R_xx(r)`` first: the noise moments of white measurement noise on ``x = [y; u]``
    (bias compensation, ``docs/method.md`` section 4b; zeros: plain least squares). Returns
    ``(ok, A (l, l), B (l, m), cond)``; ``ok`` is False when the scaled normal matrix is
    singular (a compensation larger than the data's moments among the causes) or its condition
    number exceeds ``1/rcond_tol`` (``cond`` is that condition number).
    """
    Rxx, Rxy = _structured_moments(M, mi, l, m, i, wts)
    q = l + m
    for a in range(q):
        Rxx[a, a] -= comp[a]
    A = np.zeros((l, l))
    B = np.zeros((l, m))
    sc = np.zeros(q)
    for a in range(q):
        if not (Rxx[a, a] > 0.0 and math.isfinite(Rxx[a, a])):
            return False, A, B, math.inf
        sc[a] = 1.0 / math.sqrt(Rxx[a, a])
    Rs = np.empty((q, q))
    Ry = np.empty((q, l))
    for a in range(q):
        for b in range(q):
            Rs[a, b] = Rxx[a, b] * sc[a] * sc[b]
        for b in range(l):
            Ry[a, b] = Rxy[a, b] * sc[a]
    # condition estimate of the unit-diagonal Rs: q / (smallest squared Cholesky pivot)
    ok, X, piv = _chol_solve(Rs, Ry)  # scaled [A B]^T
    cond = q / piv if piv > 0.0 else math.inf
    if not (ok and cond * rcond_tol < 1.0):
        return False, A, B, cond
    for a in range(l):
        for b in range(l):
            A[b, a] = X[a, b] * sc[a]
    for a in range(m):
        for b in range(l):
            B[b, a] = X[l + a, b] * sc[l + a]
    return True, A, B, cond


def _structured_moments(M, mi, l, m, i, wts):  # noqa: E741
    """``sum_r R_xx(r)`` (l + m, l + m) and ``sum_r R_xy(r)`` (l + m, l) from ``M``, the
    block-row weighting undone."""
    q = l + m
    Rxx = np.zeros((q, q))
    Rxy = np.zeros((q, l))
    for r in range(i - 1):
        y0 = mi + r * l
        y1 = y0 + l
        u0 = r * m
        for a in range(l):
            for b in range(l):
                Rxx[a, b] += M[y0 + a, y0 + b] / (wts[y0 + a] * wts[y0 + b])
                Rxy[a, b] += M[y0 + a, y1 + b] / (wts[y0 + a] * wts[y1 + b])
            for b in range(m):
                v = M[y0 + a, u0 + b] / (wts[y0 + a] * wts[u0 + b])
                Rxx[a, l + b] += v
                Rxx[l + b, a] += v
        for a in range(m):
            for b in range(m):
                Rxx[l + a, l + b] += M[u0 + a, u0 + b] / (wts[u0 + a] * wts[u0 + b])
            for b in range(l):
                Rxy[l + a, b] += M[u0 + a, y1 + b] / (wts[u0 + a] * wts[y1 + b])
    return Rxx, Rxy


def shift_residual(e, wy, A, i):
    """Novelty of a column's residual under the structured model: ``sum_r |e_(r+1) - A e_r|^2``.

    ``e`` (l i,) is the a-priori output residual of the new (block-row weighted) column,
    ``e = y - G P u``; without noise and with the model right, its unweighted blocks
    ``e_r = e[r] / wy[r]`` follow the free dynamics ``e_(r+1) = A e_r`` (the inputs' share is
    removed), so the sum is zero and grows with what the model does not explain.
    """
    l = A.shape[0]  # noqa: E741
    r = 0.0
    for k in range(i - 1):
        for a in range(l):
            s = e[(k + 1) * l + a] / wy[(k + 1) * l + a]
            for b in range(l):
                s -= A[a, b] * (e[k * l + b] / wy[k * l + b])
            r += s * s
    return r


KERNELS = ("extract_structured", "structured_fit", "_structured_moments", "shift_residual")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8c = nt.float64[::1]
    f8m = nt.float64[:, ::1]
    i8c = nt.int64[::1]
    return {
        "extract_structured": nt.Tuple((nt.int64, f8m, f8m, nt.float64))(f8c, i8c),
        "structured_fit": nt.Tuple((nt.boolean, f8m, f8m, nt.float64))(
            f8m, nt.int64, nt.int64, nt.int64, nt.int64, f8c, nt.float64, f8c
        ),
    }
