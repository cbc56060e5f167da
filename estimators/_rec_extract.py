"""Subspace model extraction of :class:`estimators.recursive.RecursiveN4SID` from the swept
matrix ``S`` (``docs/method.md`` sections 4 and 5), written once (compiled by numba or
interpreted, :mod:`estimators._jit`).

:func:`extract`
    The leading ``n``-dimensional subspace ``S_n`` of ``Xi`` (the ``l i x l i`` block of ``S``)
    by warm-started orthogonal iteration on ``k = n + 1`` vectors from the previous basis,

        Z = Xi Q,  T = Q^T Z = V diag(theta) V^T,  Q <- orth(Z V)

    (Rayleigh-Ritz by cyclic Jacobi on the small ``k x k`` matrix ``T``), converged when every
    Ritz residual ``|Z v_c - theta_c Q v_c| <= tol (theta_n - theta_(n+1))``; without a previous
    basis, or without convergence, the caller's full ``eigh`` decides.
:func:`model_from_basis`
    ``A``, ``C`` from the shift structure of ``S_n`` and the least-squares ``B``, ``D``,
    written with the projector ``I - S_n S_n^T`` instead of an explicit complement basis.
:func:`cond_bound`
    ``trace(P) trace(U W U^T)``, the excitation test of every extraction.

The status codes (``OK``, ``COND_FAIL``, ``FALLBACK``, ``A_SINGULAR``, ``BD_SINGULAR``) are
defined in :mod:`estimators._rec_state`.
"""

from __future__ import annotations

import math

import numpy as np

from ._dense_kernels import _chol_solve, _jacobi_eigh
from ._rec_state import (
    A_SINGULAR,
    BD_SINGULAR,
    COND_FAIL,
    F_RCOND_TOL,
    F_ROW_BETA,
    FALLBACK,
    I_FEEDTHROUGH,
    I_HAS_M,
    I_HAS_Q,
    I_L,
    I_M,
    I_MI,
    I_N,
    I_ROWS,
    OK,
    views,
)

__all__ = ["extract", "model_from_basis", "sign_convention", "cond_bound"]


def cond_bound(S, M, mi):  # pragma: no cover - compiled
    """``trace(P) trace(U W U^T)``, an upper bound of the condition number of ``U W U^T``."""
    trP = 0.0
    trM = 0.0
    for a in range(mi):
        trP -= S[a, a]
        trM += M[a, a]
    return trP * trM


def extract(fa, ia, tol, maxiter):  # pragma: no cover - compiled
    """Subspace model ``(A, B, C, D)`` from ``S``.

    Returns ``(status, A, B, C, D, sv, info, iterations)``: ``status`` OK, COND_FAIL (``info``
    = the condition bound, checked when ``M`` is kept) or FALLBACK (let the full ``eigh``
    decide: not finite, rank deficient, singular least-squares system, no warm start or no
    convergence within ``maxiter`` iterations); ``sv`` the ``n + 1`` leading eigenvalues of
    ``Xi`` (``n`` when ``l i = n``); ``iterations`` the subspace iterations used (-1: none
    converged).
    """
    st = views(fa, ia)
    ist = st.ist
    S = st.S
    n = ist[I_N]
    m = ist[I_M]
    l = ist[I_L]  # noqa: E741
    mi = ist[I_MI]
    d = S.shape[0]
    li = d - mi
    k = st.Q.shape[1]
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((l, n))
    D = np.zeros((l, m))
    sv = np.zeros(k)
    if ist[I_HAS_M] != 0:
        cb = cond_bound(S, st.M, mi)
        if not cb * st.fst[F_RCOND_TOL] < 1.0:
            return COND_FAIL, A, B, C, D, sv, cb, 0
    tot = 0.0
    for a in range(mi, d):
        for b in range(d):
            tot += S[a, b]
    if not math.isfinite(tot):
        return FALLBACK, A, B, C, D, sv, 0.0, 0
    if ist[I_HAS_Q] == 0 or k > li:
        return FALLBACK, A, B, C, D, sv, 0.0, -1
    Xi = np.empty((li, li))
    for a in range(li):
        for b in range(li):
            Xi[a, b] = S[mi + a, mi + b]
    converged, Qw, theta, iters = _leading_subspace(Xi, st.Q, n, tol, maxiter)
    if not converged:
        return FALLBACK, A, B, C, D, sv, 0.0, -1
    for c in range(k):
        sv[c] = max(theta[c], 0.0)
    if sv[0] <= 0.0 or sv[n - 1] <= 1e-13 * sv[0]:
        return FALLBACK, A, B, C, D, sv, 0.0, iters
    sign_convention(Qw, n)
    status, A, B, C, D, _, _ = model_from_basis(
        Qw, S[mi:, :mi], n, m, l, ist[I_ROWS], st.fst[F_ROW_BETA], ist[I_FEEDTHROUGH] != 0
    )
    if status != OK:
        return FALLBACK, A, B, C, D, sv, 0.0, iters
    for a in range(li):
        for c in range(k):
            st.Q[a, c] = Qw[a, c]
    ist[I_HAS_Q] = 1
    return OK, A, B, C, D, sv, 0.0, iters


def _leading_subspace(Xi, Q, n, tol, maxiter):  # pragma: no cover - compiled
    """Orthogonal iteration on ``k = Q.shape[1]`` vectors from ``Q`` with a Rayleigh-Ritz step:
    ``(converged, basis (descending Ritz values), theta, iterations)``; converged when the Ritz
    residuals of the first ``n`` are ``<= tol`` times the gap ``theta_n - theta_(n+1)``."""
    li = Xi.shape[0]
    k = Q.shape[1]
    Qw = np.empty((li, k))
    theta = np.zeros(k)
    for a in range(li):
        for c in range(k):
            Qw[a, c] = Q[a, c]
    Z = np.empty((li, k))
    for it in range(maxiter + 1):
        # Z = Xi Qw
        for a in range(li):
            for c in range(k):
                s = 0.0
                for b in range(li):
                    s += Xi[a, b] * Qw[b, c]
                Z[a, c] = s
        Qn, Zn = _ritz(Qw, Z, theta)
        gap = theta[n - 1] - (theta[n] if k > n else 0.0)
        worst = 0.0
        for c in range(n):
            s = 0.0
            for a in range(li):
                x = Zn[a, c] - theta[c] * Qn[a, c]
                s += x * x
            worst = max(worst, math.sqrt(s))
        Qw = Qn
        if gap > 0.0 and worst <= tol * gap:
            return True, Qw, theta, it
        if it == maxiter:
            break
        # next block: orthonormalise Zn (modified Gram-Schmidt, twice)
        for c in range(k):
            for a in range(li):
                Qw[a, c] = Zn[a, c]
        if not _gram_schmidt2(Qw):
            break
    return False, Qw, theta, -1


def _ritz(Qw, Z, theta):  # pragma: no cover - compiled
    """Rayleigh-Ritz: ``T = Qw^T Z = V diag(theta) V^T`` (Jacobi), descending ``theta`` (in
    place); returns ``(Qw V, Z V)``."""
    li = Qw.shape[0]
    k = Qw.shape[1]
    T = np.empty((k, k))
    for c1 in range(k):
        for c2 in range(c1, k):
            s = 0.0
            for a in range(li):
                s += Qw[a, c1] * Z[a, c2]
            T[c1, c2] = s
            T[c2, c1] = s
    tw, tv = _jacobi_eigh(T)
    Qn = np.zeros((li, k))
    Zn = np.zeros((li, k))
    for c in range(k):
        src = k - 1 - c
        theta[c] = tw[src]
        for a in range(li):
            sq = 0.0
            sz = 0.0
            for c2 in range(k):
                sq += Qw[a, c2] * tv[c2, src]
                sz += Z[a, c2] * tv[c2, src]
            Qn[a, c] = sq
            Zn[a, c] = sz
    return Qn, Zn


def _gram_schmidt2(Qw):  # pragma: no cover - compiled
    """Orthonormalise the columns of ``Qw`` in place (modified Gram-Schmidt, two passes);
    False when a column vanishes."""
    li = Qw.shape[0]
    k = Qw.shape[1]
    for _ in range(2):
        for c in range(k):
            for c2 in range(c):
                s = 0.0
                for a in range(li):
                    s += Qw[a, c2] * Qw[a, c]
                for a in range(li):
                    Qw[a, c] -= s * Qw[a, c2]
            s = 0.0
            for a in range(li):
                s += Qw[a, c] * Qw[a, c]
            nrm = math.sqrt(s)
            if not nrm > 0.0:
                return False
            for a in range(li):
                Qw[a, c] /= nrm
    return True


def sign_convention(Qw, n):  # pragma: no cover - compiled
    """Each of the first ``n`` columns of ``Qw`` with its largest-magnitude entry positive (the
    first such entry), so the realisation does not depend on the eigensolver's signs."""
    li = Qw.shape[0]
    for c in range(n):
        big = 0
        for a in range(1, li):
            if abs(Qw[a, c]) > abs(Qw[big, c]):
                big = a
        if Qw[big, c] < 0.0:
            for a in range(li):
                Qw[a, c] = -Qw[a, c]


def model_from_basis(Sn, H, n, m, l, i, row_beta, feedthrough):  # noqa: E741
    """Model from the leading basis ``S_n`` (the first ``n`` columns of ``Sn``, sign convention
    applied) and ``H = G P`` (l i, m i) (``docs/method.md`` section 4, steps 2 and 3):
    ``C = S_n[:l] / beta^(i-1)``, ``A = beta (up^T up)^-1 up^T down`` (``up = S_n[:-l]``,
    ``down = S_n[l:]``) and ``B``, ``D`` by the normal equations of
    :func:`_bd_normal_equations`, both solved by Cholesky (``beta = row_beta``, 1 when
    ``row_beta <= 0``).

    Returns ``(status, A, B, C, D, Nm, Rm)``: status OK, A_SINGULAR or BD_SINGULAR (then
    ``Nm theta = Rm`` are the normal equations of ``theta = [D; B]``, or ``B`` without
    feedthrough, for the caller's least-squares solve).
    """
    li = Sn.shape[0]
    beta = 1.0 if row_beta <= 0.0 else row_beta
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((l, n))
    D = np.zeros((l, m))
    # ---- A = beta (up^T up)^-1 up^T down, C = Sn[:l] / beta^(i-1)
    G1 = np.zeros((n, n))
    G2 = np.zeros((n, n))
    for c1 in range(n):
        for c2 in range(n):
            s1 = 0.0
            s2 = 0.0
            for a in range(li - l):
                s1 += Sn[a, c1] * Sn[a, c2]
                s2 += Sn[a, c1] * Sn[a + l, c2]
            G1[c1, c2] = s1
            G2[c1, c2] = s2
    Nm, Rm = _bd_normal_equations(Sn, H, n, m, l, i, beta, feedthrough)
    ok, X, _ = _chol_solve(G1, G2)
    if not ok:
        return A_SINGULAR, A, B, C, D, Nm, Rm
    for c1 in range(n):
        for c2 in range(n):
            A[c1, c2] = beta * X[c1, c2]
    cs = beta ** -(i - 1)
    for a in range(l):
        for c in range(n):
            C[a, c] = Sn[a, c] * cs
    ok, Th, _ = _chol_solve(Nm, Rm)
    if not ok:
        return BD_SINGULAR, A, B, C, D, Nm, Rm
    off = l if feedthrough else 0
    for b in range(n):
        for j in range(m):
            B[b, j] = Th[off + b, j]
    if feedthrough:
        for a in range(l):
            for j in range(m):
                D[a, j] = Th[a, j]
    return OK, A, B, C, D, Nm, Rm


def _bd_normal_equations(Qw, H, n, m, l, i, beta, feedthrough):  # noqa: E741
    """Normal equations of ``B, D``: ``sum_c (Pi K_c)^T (Pi K_c) theta = sum_c (Pi K_c)^T R_c``
    with ``Pi = I - S_n S_n^T``, ``K_c = T_l [E_c, shift_(c+1)(T_l^-1 S_n)]`` and
    ``R_c = (G P)_c T_m`` (block column ``c`` of ``H``): the least squares of
    ``Gamma_perp^T G P = Gamma_perp^T Htoep`` without an explicit complement basis."""
    li = Qw.shape[0]
    nu = l + n if feedthrough else n
    off = l if feedthrough else 0
    Nm = np.zeros((nu, nu))
    Rm = np.zeros((nu, m))
    K = np.zeros((li, nu))
    coef = np.zeros((n, nu))
    for c in range(i):
        for a in range(li):
            for b in range(nu):
                K[a, b] = 0.0
        tmc = beta ** (i - 1 - c)  # block c of T_m and of T_l
        if feedthrough:
            for a in range(l):
                K[c * l + a, a] = tmc
        # shifted block rows: row (c+1+kk) l + a <- T_l^-1 Sn row kk l + a, times T_l there
        fac = beta ** -(c + 1)
        for kk in range(i - 1 - c):
            for a in range(l):
                for b in range(n):
                    K[(c + 1 + kk) * l + a, off + b] = fac * Qw[kk * l + a, b]
        # Pi K = K - Sn (Sn^T K)
        for b in range(n):
            for b2 in range(nu):
                s = 0.0
                for a in range(li):
                    s += Qw[a, b] * K[a, b2]
                coef[b, b2] = s
        for a in range(li):
            for b2 in range(nu):
                s = K[a, b2]
                for b in range(n):
                    s -= Qw[a, b] * coef[b, b2]
                K[a, b2] = s
        for b1 in range(nu):
            for b2 in range(b1, nu):
                s = 0.0
                for a in range(li):
                    s += K[a, b1] * K[a, b2]
                Nm[b1, b2] += s
            for j in range(m):
                col = c * m + j
                s = 0.0
                for a in range(li):
                    s += K[a, b1] * (H[a, col] * tmc)
                Rm[b1, j] += s
    for b1 in range(nu):
        for b2 in range(b1):
            Nm[b1, b2] = Nm[b2, b1]
    return Nm, Rm


KERNELS = (
    "cond_bound",
    "extract",
    "_leading_subspace",
    "_ritz",
    "_gram_schmidt2",
    "sign_convention",
    "model_from_basis",
    "_bd_normal_equations",
)


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8c = nt.float64[::1]
    f8m = nt.float64[:, ::1]
    i8c = nt.int64[::1]
    return {
        "extract": nt.Tuple((nt.int64, f8m, f8m, f8m, f8m, f8c, nt.float64, nt.int64))(f8c, i8c, nt.float64, nt.int64),
        "model_from_basis": nt.Tuple((nt.int64, f8m, f8m, f8m, f8m, f8m, f8m))(
            f8m, f8m, nt.int64, nt.int64, nt.int64, nt.int64, nt.float64, nt.boolean
        ),
        "sign_convention": nt.void(f8m, nt.int64),
    }
