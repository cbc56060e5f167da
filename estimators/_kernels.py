"""Compiled (numba) kernels of :class:`estimators.recursive.RecursiveN4SID`.

Two kernels replace the per-sample chain of small numpy calls, which cost about 1 us each in
call overhead, by one compiled call each:

:func:`step`
    One sample: finiteness test, sample buffer, Hankel column with block-row weighting,
    adaptive forgetting factor (``"aff"``), the fused rank-one update/downdate of the swept
    matrix ``S`` (in place, row by row, every term a symmetric product so that ``S`` stays
    exactly symmetric), the moment matrix ``M`` (variants without window) and the window ring.
:func:`extract`
    Model extraction from ``S`` (the subspace extraction): the leading ``n`` eigenvectors of ``Xi`` by warm-started
    orthogonal (subspace) iteration with ``n + 1`` vectors from the previous basis, a
    Rayleigh-Ritz step (cyclic Jacobi on the small ``(n+1) x (n+1)`` matrix) and a residual
    test; without a previous basis or when it does not converge, the numpy path (full
    ``eigh``) extracts the model and provides the next warm start. Then ``A``, ``C`` and the
    least-squares ``B``, ``D``, written with the projector ``I - S_n S_n^T`` instead of an
    explicit complement basis (the same normal equations).

The arithmetic is the one of the numpy path in :mod:`estimators.recursive` and
:mod:`estimators.subspace_core`; the two paths agree to rounding (tested).

Two routines of the structured extraction (known ``C = I``, :mod:`estimators.structured`) are
written once, in numpy operations numba also compiles, and run uncompiled on the numpy path:
:func:`structured_fit` (the least-squares model from the weighted moments ``M``) and
:func:`shift_residual` (the novelty of a column for the adaptive forgetting).

Compilation is lazy: :func:`get` imports numba and compiles on its first call (``cache=True``:
the machine code is cached next to this file, so the cost is paid once per checkout and
Python version). Setting the environment variable ``FXBENCH_NO_NUMBA=1`` (or numba being
absent) makes :func:`get` return None, and the numpy path is used.

State layout
------------
``ist`` (int64) and ``fst`` (float64) hold the scalar state and configuration shared with the
Python class; the ``I_*`` and ``F_*`` constants below are their indices.
"""

from __future__ import annotations

import math
import os
import threading
import warnings

import numpy as np

__all__ = ["get", "numba_enabled", "compile_seconds", "structured_fit", "shift_residual"]

# ---- integer state / configuration (ist)
I_POS = 0  # next write position in the sample buffer
I_RUN = 1  # consecutive valid samples in the buffer
I_RING_POS = 2
I_RING_COUNT = 3
I_RUNNING = 4  # recursion running (0/1)
I_SINCE_REFRESH = 5
I_SINCE_EXTRACT = 6
I_N_SAMPLES = 7
I_N_COLUMNS = 8
I_LOST = 9  # set by step when the downdate lost excitation (Python reports it)
I_HAS_Q = 10  # the warm-start basis Q holds a valid subspace (0/1)
I_AFF_COUNT = 11
I_ROWS = 12  # configuration from here on
I_MI = 13
I_WINDOW = 14  # 0: no window
I_REFRESH_EVERY = 15
I_UPDATE_EVERY = 16
I_AFF = 17  # adaptive forgetting (0/1)
I_HAS_M = 18  # moment matrix M kept (variants without window)
I_N = 19  # model order
I_STRUCT = 20  # structured extraction (0/1): novelty from the model A in fst[F_A:]
N_IST = 21

# ---- float state / configuration (fst)
F_LOGW = 0
F_BETA_LAST = 1
F_AFF_SLOW = 2  # NaN: not initialised
F_AFF_FAST = 3
F_LAST_D = 4  # downdate denominator of a lost-excitation event
F_BETA = 5  # configuration from here on
F_BETA_MIN = 6
F_KAPPA = 7
F_TAU_FAST = 8
F_TAU_SLOW = 9
F_DOWNDATE_TOL = 10
N_FST = 11
F_A = N_FST  # structured extraction: the current A (l x l, row-major) follows the scalars

# return codes of step
BAD_INPUT = -2  # wrong lengths of u or y (nothing changed)
NONFINITE = -1  # NaN/Inf in u or y (nothing changed)
FILLING = 0
ADDED = 1
EXTRACT = 2
SLOW_PATH = 3

# status codes of extract
OK = 0
COND_FAIL = 1
FALLBACK = 2


# ------------------------------------------------------------------ kernels (numba source)
def _step_py(u, y, buf, wts, S, M, ring, ring_logw, Q, work, ist, fst):  # pragma: no cover
    """One sample into the recursion (see module docstring). Returns a code."""
    m = u.shape[0]
    l = y.shape[0]  # noqa: E741
    if m * ist[I_ROWS] != ist[I_MI] or m + l != buf.shape[1]:
        return BAD_INPUT
    for j in range(m):
        if not math.isfinite(u[j]):
            return NONFINITE
    for j in range(l):
        if not math.isfinite(y[j]):
            return NONFINITE
    i = ist[I_ROWS]
    k = ist[I_POS]
    for j in range(m):
        buf[k, j] = u[j]
        buf[k + i, j] = u[j]
    for j in range(l):
        buf[k, m + j] = y[j]
        buf[k + i, m + j] = y[j]
    ist[I_POS] = (k + 1) % i
    ist[I_N_SAMPLES] += 1
    ist[I_RUN] += 1
    if ist[I_RUN] < i:
        return FILLING
    mi = ist[I_MI]
    d = S.shape[0]
    phi = work[0]
    s0 = ist[I_POS]
    for r in range(i):
        for j in range(m):
            c = r * m + j
            phi[c] = buf[s0 + r, j] * wts[c]
        for j in range(l):
            c = mi + r * l + j
            phi[c] = buf[s0 + r, m + j] * wts[c]
    ist[I_N_COLUMNS] += 1
    running = ist[I_RUNNING] != 0
    beta = fst[F_BETA]
    # ---- adaptive forgetting factor from the a-priori residual outside span(S_n)
    if ist[I_AFF] != 0 and running and ist[I_HAS_Q] != 0:
        li = d - mi
        n = ist[I_N]
        e = work[1]
        ee = 0.0
        for a in range(li):
            e[a] = phi[mi + a]
        for b in range(mi):
            pb = phi[b]
            for a in range(li):
                e[a] -= S[b, mi + a] * pb
        for a in range(li):
            ee += e[a] * e[a]
        if ist[I_STRUCT] != 0:
            r = _shift_residual(e[:li], wts[mi:], fst[F_A:F_A + l * l].reshape((l, l)), i)
        else:
            coef = work[2]
            for c in range(n):
                s = 0.0
                for a in range(li):
                    s += Q[a, c] * e[a]
                coef[c] = s
            r = 0.0
            for a in range(li):
                s = e[a]
                for c in range(n):
                    s -= Q[a, c] * coef[c]
                r += s * s
        floor = 1e-300 + 1e-24 * ee
        if math.isnan(fst[F_AFF_SLOW]):
            fst[F_AFF_SLOW] = max(r, floor)
            ist[I_AFF_COUNT] = 1
        else:
            slow = max(fst[F_AFF_SLOW], floor)
            ratio = r / slow
            kappa = fst[F_KAPPA]
            if ratio <= kappa or ist[I_AFF_COUNT] < fst[F_TAU_FAST]:
                ist[I_AFF_COUNT] += 1
                cnt = float(ist[I_AFF_COUNT])
                fst[F_AFF_SLOW] += (r - fst[F_AFF_SLOW]) / min(cnt, fst[F_TAU_SLOW])
            fst[F_AFF_FAST] += (ratio - fst[F_AFF_FAST]) / fst[F_TAU_FAST]
            frac = min(max((fst[F_AFF_FAST] - 1.0) / (kappa - 1.0), 0.0), 1.0)
            beta = beta - (beta - fst[F_BETA_MIN]) * frac
    fst[F_BETA_LAST] = beta
    if beta != 1.0:
        fst[F_LOGW] += math.log(beta)
    logw = fst[F_LOGW]
    # ---- moment matrix (variants without window; windowed ones with structured extraction)
    if ist[I_HAS_M] != 0:
        # (beta = 1: M * 1.0 is exact, the same numbers as without the product)
        for a in range(d):
            for b in range(d):
                M[a, b] = M[a, b] * beta + phi[a] * phi[b]
    window = ist[I_WINDOW]
    full = window > 0 and ist[I_RING_COUNT] == window
    if ist[I_HAS_M] != 0 and full:
        # windowed variant keeping M (structured extraction): the oldest column leaves
        slot = ist[I_RING_POS]
        r1 = math.sqrt(math.exp(logw - ring_logw[slot]))  # scaled first: M stays symmetric
        for a in range(d):
            ra = ring[slot, a] * r1
            for b in range(d):
                M[a, b] -= ra * (ring[slot, b] * r1)
    dg = work[3]
    bm = 1.0 if beta == 1.0 else beta**-0.5
    bp = 1.0 if beta == 1.0 else beta**0.5
    for a in range(mi):
        dg[a] = bm
    for a in range(mi, d):
        dg[a] = bp
    v = work[4]
    alpha = 0.0
    denom = 1.0
    w = work[6]
    u2 = work[5]
    if running and full:
        slot = ist[I_RING_POS]
        s1 = math.sqrt(math.exp(logw - ring_logw[slot]))
        binv = 1.0 if beta == 1.0 else beta**-0.5
        for b in range(mi):
            u2[b] = ring[slot, b] * (s1 * binv)
    if running:
        # v = [P u; y - H u] = -S[:, :mi] u + [0; y], and (full window) S[:, :mi] u2: by the
        # symmetry of S as sums of rows of S (the same terms in the same order as the dot
        # products, but independent across a, so the compiler can vectorise)
        for a in range(d):
            v[a] = 0.0
            w[a] = 0.0
        if full:
            for b in range(mi):
                pb = phi[b]
                qb = u2[b]
                for a in range(d):
                    v[a] += S[b, a] * pb
                    w[a] += S[b, a] * qb
        else:
            for b in range(mi):
                pb = phi[b]
                for a in range(d):
                    v[a] += S[b, a] * pb
        for a in range(d):
            v[a] = -v[a]
        for a in range(mi, d):
            v[a] += phi[a]
        s = 0.0
        for b in range(mi):
            s += phi[b] * v[b]
        denom = beta + s
        alpha = 1.0 / denom
    if running and full:
        vu = 0.0
        for b in range(mi):
            vu += v[b] * u2[b]
        for a in range(d):
            w[a] = w[a] + (alpha * vu) * v[a]
        if beta == 1.0:
            for a in range(d):
                w[a] = -w[a]
        else:
            for a in range(d):
                w[a] = w[a] * -dg[a]
        for a in range(mi, d):
            w[a] += ring[slot, a] * s1
        s = 0.0
        for b in range(mi):
            s += ring[slot, b] * w[b]
        dd = 1.0 - s1 * s
        sa = math.sqrt(alpha)
        for a in range(d):
            v[a] *= sa
        ok = dd > fst[F_DOWNDATE_TOL]
        if ok:
            sd = 1.0 / math.sqrt(dd)
            for a in range(d):
                w[a] *= sd
        if not ok:
            for a in range(d):
                w[a] = 0.0
        _sym_update(S, v, dg, w)
        if not ok:
            fst[F_LAST_D] = dd
            ist[I_LOST] = 1
            ist[I_RUNNING] = 0
    elif running:
        sa = 1.0 / math.sqrt(denom)
        for a in range(d):
            v[a] *= sa
        for a in range(d):
            w[a] = 0.0
        _sym_update(S, v, dg, w)
    if window > 0:
        slot = ist[I_RING_POS]
        if not full:
            ist[I_RING_COUNT] += 1
        for a in range(d):
            ring[slot, a] = phi[a]
        ring_logw[slot] = logw
        ist[I_RING_POS] = (slot + 1) % window
    ist[I_SINCE_REFRESH] += 1
    if ist[I_RUNNING] == 0:
        return SLOW_PATH
    if ist[I_SINCE_REFRESH] >= ist[I_REFRESH_EVERY]:
        return SLOW_PATH
    ist[I_SINCE_EXTRACT] += 1
    if ist[I_SINCE_EXTRACT] >= ist[I_UPDATE_EVERY]:
        return EXTRACT
    return ADDED


def _sym_update_py(S, v, dg, w):  # pragma: no cover
    """``S <- (S + v v^T) * (dg dg^T) - w w^T`` elementwise, in place, row by row.

    Every term is a symmetric product (``v_a v_b = v_b v_a``, ``dg_a dg_b = dg_b dg_a``
    exactly), so a symmetric ``S`` stays exactly symmetric; ``dg = 1`` and ``w = 0`` leave the
    numbers of the shorter formulas (multiplying by 1.0 and subtracting 0.0 are exact).
    """
    d = S.shape[0]
    for a in range(d):
        va = v[a]
        da = dg[a]
        wa = w[a]
        for b in range(d):
            S[a, b] = (S[a, b] + va * v[b]) * (da * dg[b]) - wa * w[b]


def _jacobi_eigh_py(T):  # pragma: no cover
    """Eigen-decomposition of a small symmetric matrix by cyclic Jacobi rotations.

    Returns ``(w, V)`` with ascending eigenvalues ``w`` and orthonormal eigenvectors ``V``
    (columns), like ``numpy.linalg.eigh`` (``T`` is left unchanged).
    """
    k = T.shape[0]
    Awk = T.copy()
    V = np.eye(k)
    for _ in range(60):
        off = 0.0
        dia = 0.0
        for p in range(k):
            dia += Awk[p, p] * Awk[p, p]
            for q in range(p + 1, k):
                off += Awk[p, q] * Awk[p, q]
        if off <= 1e-36 * dia or off == 0.0:
            break
        for p in range(k - 1):
            for q in range(p + 1, k):
                apq = Awk[p, q]
                if apq == 0.0:
                    continue
                tau = (Awk[q, q] - Awk[p, p]) / (2.0 * apq)
                if tau >= 0.0:
                    t = 1.0 / (tau + math.sqrt(1.0 + tau * tau))
                else:
                    t = -1.0 / (-tau + math.sqrt(1.0 + tau * tau))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                for r in range(k):
                    x = Awk[r, p]
                    z = Awk[r, q]
                    Awk[r, p] = c * x - s * z
                    Awk[r, q] = s * x + c * z
                for r in range(k):
                    x = Awk[p, r]
                    z = Awk[q, r]
                    Awk[p, r] = c * x - s * z
                    Awk[q, r] = s * x + c * z
                Awk[p, q] = 0.0
                Awk[q, p] = 0.0
                for r in range(k):
                    x = V[r, p]
                    z = V[r, q]
                    V[r, p] = c * x - s * z
                    V[r, q] = s * x + c * z
    w = np.empty(k)
    for p in range(k):
        w[p] = Awk[p, p]
    # ascending order (insertion sort of the few eigenpairs)
    for p in range(1, k):
        q = p
        while q > 0 and w[q - 1] > w[q]:
            x = w[q - 1]
            w[q - 1] = w[q]
            w[q] = x
            for r in range(k):
                x = V[r, q - 1]
                V[r, q - 1] = V[r, q]
                V[r, q] = x
            q -= 1
    return w, V


def _chol_solve_py(Nm, R):  # pragma: no cover
    """Solve ``Nm X = R`` for a small symmetric positive definite ``Nm`` (in place on copies).

    Returns ``(ok, X, pivot)``; ``ok`` is False when a pivot is not positive (singular ``Nm``);
    ``pivot`` is the smallest squared Cholesky pivot (0 on failure).
    """
    p = Nm.shape[0]
    q = R.shape[1]
    L = np.zeros((p, p))
    scale = 0.0
    for a in range(p):
        scale = max(scale, abs(Nm[a, a]))
    pmin = math.inf
    for a in range(p):
        s = Nm[a, a]
        for c in range(a):
            s -= L[a, c] * L[a, c]
        if not s > 1e-14 * scale:
            return False, R, 0.0
        pmin = min(pmin, s)
        L[a, a] = math.sqrt(s)
        for b in range(a + 1, p):
            t = Nm[b, a]
            for c in range(a):
                t -= L[b, c] * L[a, c]
            L[b, a] = t / L[a, a]
    X = R.copy()
    for j in range(q):
        for a in range(p):
            t = X[a, j]
            for c in range(a):
                t -= L[a, c] * X[c, j]
            X[a, j] = t / L[a, a]
        for a in range(p - 1, -1, -1):
            t = X[a, j]
            for c in range(a + 1, p):
                t -= L[c, a] * X[c, j]
            X[a, j] = t / L[a, a]
    return True, X, pmin


def _extract_py(S, M, Q, ist, n, m, l, i, row_beta, feedthrough, rcond_tol, check_cond,  # noqa: E741
                tol, maxiter):  # pragma: no cover
    """Model ``(A, B, C, D)`` from the swept matrix ``S``; see module docstring.

    Returns ``(status, A, B, C, D, sv, info, iterations)``: ``status`` OK, COND_FAIL (``info`` =
    the condition bound) or FALLBACK (let the numpy path decide: not finite, rank deficient,
    singular least-squares system, no warm start or no convergence within ``maxiter``
    iterations); ``sv`` the ``n + 1`` leading eigenvalues of ``Xi`` (``n`` when ``l i = n``);
    ``iterations`` the subspace iterations used (-1: not converged).
    """
    d = S.shape[0]
    mi = d - (l * i)
    li = l * i
    k = Q.shape[1]
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((l, n))
    D = np.zeros((l, m))
    sv = np.zeros(k)
    if check_cond:
        trP = 0.0
        trM = 0.0
        for a in range(mi):
            trP -= S[a, a]
            trM += M[a, a]
        cb = trP * trM
        if not cb * rcond_tol < 1.0:
            return COND_FAIL, A, B, C, D, sv, cb, 0
    tot = 0.0
    for a in range(mi, d):
        for b in range(d):
            tot += S[a, b]
    if not math.isfinite(tot):
        return FALLBACK, A, B, C, D, sv, 0.0, 0
    Xi = np.empty((li, li))
    for a in range(li):
        for b in range(li):
            Xi[a, b] = S[mi + a, mi + b]
    # ---- leading subspace: warm-started orthogonal iteration + Rayleigh-Ritz
    Qw = np.empty((li, k))
    theta = np.zeros(k)
    iters = -1
    converged = False
    if ist[I_HAS_Q] == 0 or k > li:
        return FALLBACK, A, B, C, D, sv, 0.0, -1
    for a in range(li):
        for c in range(k):
            Qw[a, c] = Q[a, c]
    Z = np.empty((li, k))
    T = np.empty((k, k))
    for it in range(maxiter + 1):
        # Z = Xi Qw
        for a in range(li):
            for c in range(k):
                s = 0.0
                for b in range(li):
                    s += Xi[a, b] * Qw[b, c]
                Z[a, c] = s
        # Ritz: T = Qw^T Z, eigen-pairs in descending order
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
            converged = True
            iters = it
            break
        if it == maxiter:
            break
        # next block: orthonormalise Zn (modified Gram-Schmidt, twice)
        ok = True
        for c in range(k):
            for a in range(li):
                Qw[a, c] = Zn[a, c]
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
                    ok = False
                    break
                for a in range(li):
                    Qw[a, c] /= nrm
            if not ok:
                break
        if not ok:
            break
    if not converged:
        return FALLBACK, A, B, C, D, sv, 0.0, -1
    for c in range(k):
        sv[c] = max(theta[c], 0.0)
    if sv[0] <= 0.0 or sv[n - 1] <= 1e-13 * sv[0]:
        return FALLBACK, A, B, C, D, sv, 0.0, iters
    # sign convention (as in subspace_core.extract_model): largest |entry| of each column > 0
    for c in range(n):
        big = 0
        for a in range(1, li):
            if abs(Qw[a, c]) > abs(Qw[big, c]):
                big = a
        if Qw[big, c] < 0.0:
            for a in range(li):
                Qw[a, c] = -Qw[a, c]
    beta = 1.0 if row_beta <= 0.0 else row_beta
    # ---- A = beta (up^T up)^-1 up^T down, C = Sn[:l] / beta^(i-1)
    G1 = np.zeros((n, n))
    G2 = np.zeros((n, n))
    for c1 in range(n):
        for c2 in range(n):
            s1 = 0.0
            s2 = 0.0
            for a in range(li - l):
                s1 += Qw[a, c1] * Qw[a, c2]
                s2 += Qw[a, c1] * Qw[a + l, c2]
            G1[c1, c2] = s1
            G2[c1, c2] = s2
    ok, X, _ = _chol_solve(G1, G2)
    if not ok:
        return FALLBACK, A, B, C, D, sv, 0.0, iters
    for c1 in range(n):
        for c2 in range(n):
            A[c1, c2] = beta * X[c1, c2]
    cs = beta ** -(i - 1)
    for a in range(l):
        for c in range(n):
            C[a, c] = Qw[a, c] * cs
    # ---- B, D: sum_c (Pi K_c)^T (Pi K_c) theta = sum_c (Pi K_c)^T R_c, Pi = I - Sn Sn^T
    #      K_c = T_l [E_c, shift_(c+1)(T_l^-1 Sn)], R_c = (G P)_c * T_m  (block column c)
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
                    s += K[a, b1] * (S[mi + a, col] * tmc)
                Rm[b1, j] += s
    for b1 in range(nu):
        for b2 in range(b1):
            Nm[b1, b2] = Nm[b2, b1]
    ok, Th, _ = _chol_solve(Nm, Rm)
    if not ok:
        return FALLBACK, A, B, C, D, sv, 0.0, iters
    for b in range(n):
        for j in range(m):
            B[b, j] = Th[off + b, j]
    if feedthrough:
        for a in range(l):
            for j in range(m):
                D[a, j] = Th[a, j]
    for a in range(li):
        for c in range(k):
            Q[a, c] = Qw[a, c]
    ist[I_HAS_Q] = 1
    return OK, A, B, C, D, sv, 0.0, iters


def structured_fit(M, mi, l, m, i, wts, rcond_tol):  # noqa: E741
    """Least-squares model ``x+ = A x + B u`` with known ``C = I`` from the Hankel moments.

    ``M`` (d, d) is the weighted moment matrix ``sum_k w_k phi_k phi_k^T`` of the
    (block-row weighted) Hankel columns ``phi = [u_0; ...; u_(i-1); y_0; ...; y_(i-1)]``, ``wts``
    (d,) the block-row weights of ``phi`` (ones without weighting). The weighting is undone,
    ``M / (wts wts^T)``, and the normal equations of ``y_(r+1) = A y_r + B u_r`` are summed over
    the consecutive block-row pairs ``r = 0 .. i-2``:

        sum_r R_xx(r) [A B]^T = sum_r R_xy(r),   x_r = [y_r; u_r]

    solved after a Jacobi scaling. Returns ``(ok, A (l, l), B (l, m), cond)``; ``ok`` is False
    when the scaled normal matrix is singular or its condition number exceeds ``1/rcond_tol``
    (``cond`` is that condition number).
    """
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


# the helpers the routines above call, bound to their Python versions until _compile replaces
# them by compiled ones (structured_fit and shift_residual also run uncompiled, numpy path)
_chol_solve = _chol_solve_py
_shift_residual = shift_residual


# ------------------------------------------------------------------ lazy compilation
_lock = threading.Lock()
_kernels: tuple | None = None
_tried = False
_compile_seconds: float | None = None


def numba_enabled() -> bool:
    """Whether the compiled path may be used (numba importable, ``FXBENCH_NO_NUMBA`` unset)."""
    if os.environ.get("FXBENCH_NO_NUMBA", "").strip() not in ("", "0"):
        return False
    try:
        import numba  # noqa: F401
    except Exception:  # pragma: no cover - numba absent or broken
        return False
    return True


def compile_seconds() -> float | None:
    """Wall time [s] the first :func:`get` spent loading/compiling the kernels (None: not yet)."""
    return _compile_seconds


def get() -> tuple | None:
    """``(step, extract, structured_fit)`` compiled kernels, or None when the numpy path must
    be used.

    The first call imports numba and compiles (or loads from the on-disk cache); later calls
    return the same objects.
    """
    global _kernels, _tried
    if _tried:
        return _kernels
    with _lock:
        if _tried:
            return _kernels
        if not numba_enabled():
            _tried = True
            return None
        try:
            _kernels = _compile()
        except Exception as exc:  # pragma: no cover - a numba/numpy combination that fails
            warnings.warn(
                f"estimators._kernels: compiling the numba kernels failed ({exc!r}); using the "
                "numpy path (set FXBENCH_NO_NUMBA=1 to skip the attempt)",
                RuntimeWarning,
                stacklevel=3,
            )
            _kernels = None
        _tried = True
        return _kernels


def _compile() -> tuple:
    """Import numba and compile (or load from the on-disk cache) the kernels."""
    global _compile_seconds
    import time

    import numba
    from numba import types as nt

    t0 = time.perf_counter()
    jit = dict(cache=True, nogil=True)
    f8v = nt.float64[:]
    f8v_c = nt.float64[::1]
    f8m = nt.float64[:, ::1]
    i8v = nt.int64[::1]
    g = globals()
    g["_sym_update"] = numba.njit(nt.void(f8m, f8v_c, f8v_c, f8v_c), **jit)(_sym_update_py)
    g["_jacobi_eigh"] = numba.njit(nt.Tuple((f8v_c, f8m))(f8m), **jit)(_jacobi_eigh_py)
    g["_chol_solve"] = numba.njit(
        nt.Tuple((nt.boolean, f8m, nt.float64))(f8m, f8m), **jit
    )(_chol_solve_py)
    g["_shift_residual"] = numba.njit(
        nt.float64(f8v_c, f8v_c, f8m, nt.int64), **jit
    )(shift_residual)
    fit = numba.njit(
        nt.Tuple((nt.boolean, f8m, f8m, nt.float64))(
            f8m, nt.int64, nt.int64, nt.int64, nt.int64, f8v_c, nt.float64
        ),
        **jit,
    )(structured_fit)
    step = numba.njit(
        nt.int64(f8v, f8v, f8m, f8v_c, f8m, f8m, f8m, f8v_c, f8m, f8m, i8v, f8v_c), **jit
    )(_step_py)
    extract = numba.njit(
        nt.Tuple((nt.int64, f8m, f8m, f8m, f8m, f8v_c, nt.float64, nt.int64))(
            f8m, f8m, f8m, i8v, nt.int64, nt.int64, nt.int64, nt.int64, nt.float64,
            nt.boolean, nt.float64, nt.boolean, nt.float64, nt.int64,
        ),
        **jit,
    )(_extract_py)
    _compile_seconds = time.perf_counter() - t0
    return step, extract, fit
