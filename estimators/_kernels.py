"""Kernels of :class:`estimators.recursive.RecursiveN4SID`: the per-sample recursion and the
model extractions, written once (compiled by numba or interpreted, :mod:`estimators._jit`).

:func:`step`
    One sample: finiteness test, the sample buffer, the Hankel column with block-row
    weighting, the adaptive forgetting factor (``"aff"``), the fused rank-one update/downdate of
    the swept matrix ``S`` (``docs/method.md`` section 5; in place, row by row, every term a
    symmetric product so that ``S`` stays exactly symmetric), the moment matrix ``M`` and the
    window ring. :func:`column` is the same from a Hankel column already formed.
:func:`extract`
    The subspace extraction from ``S`` (``docs/method.md`` sections 4 and 5): the leading ``n``
    eigenvectors of ``Xi`` by warm-started orthogonal iteration with ``n + 1`` vectors from the
    previous basis, a Rayleigh-Ritz step (cyclic Jacobi on the small ``(n+1) x (n+1)`` matrix)
    and a residual test; without a previous basis or when it does not converge the caller's
    full ``eigh`` decides. Then ``A``, ``C`` and the least-squares ``B``, ``D``, written with the
    projector ``I - S_n S_n^T`` instead of an explicit complement basis.
:func:`extract_structured`
    The structured extraction (known ``C = I``, ``docs/method.md`` section 4b) from the moments:
    :func:`structured_fit`; :func:`shift_residual` is its novelty for the adaptive forgetting.

State
-----
An identifier's whole state is two arrays: ``ia`` (int64: the scalar state, the configuration
and the layout) and ``fa`` (float64: the scalar state, the configuration, then every array:
sample buffer, block-row weights, ``S``, ``M``, window ring, its log weights, the warm-start
basis ``Q`` and scratch rows). :func:`new_state` allocates them, :func:`views` gives the arrays
as a :class:`RecState` of views (the kernels and the Python class use the same views). The
``I_*`` and ``F_*`` constants are the indices of the scalars.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "RecState",
    "new_state",
    "views",
    "step",
    "column",
    "extract",
    "extract_structured",
    "model_from_basis",
    "sign_convention",
    "structured_fit",
    "shift_residual",
    "cond_bound",
]

# ---- int64 state (ia): scalar state, then configuration, then the layout of fa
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
I_HAS_Q = 10  # the warm-start basis Q (or the structured A) holds a model (0/1)
I_AFF_COUNT = 11
I_ROWS = 12  # configuration from here on
I_MI = 13
I_WINDOW = 14  # 0: no window
I_REFRESH_EVERY = 15
I_UPDATE_EVERY = 16
I_AFF = 17  # adaptive forgetting (0/1)
I_HAS_M = 18  # moment matrix M kept (0/1)
I_N = 19  # model order
I_STRUCT = 20  # structured extraction (0/1): novelty from the model A in fst[F_A:]
I_M = 21  # inputs
I_L = 22  # outputs
I_FEEDTHROUGH = 23  # estimate D (0/1)
O_BUF = 24  # offsets of the arrays in fa, then their row counts
O_WTS = 25
O_S = 26
O_M = 27
O_RING = 28
O_RING_LOGW = 29
O_Q = 30
O_WORK = 31
R_M = 32  # rows of M (d, or 1 when not kept)
R_RING = 33  # rows of the ring (window, or 1)
C_Q = 34  # columns of Q (min(n + 1, l i))
N_IST = 35

# ---- float64 state (fa[:N_FST + l*l + m + l]): scalar state, configuration, the structured A,
# the channels' noise variances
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
F_ROW_BETA = 11  # block-row weighting factor (<= 0: none)
F_RCOND_TOL = 12
F_WSUM = 13  # total weight sum_k w_k of the columns M represents (the noise moments' factor)
F_NOISE = 14  # structured extraction: subtract the noise moments (0/1; variances at F_A + l*l)
F_INFO_RCOND = 15  # structured extraction: no new model while cond(normal matrix) > 1 / this
N_FST = 16
F_A = N_FST  # structured extraction: the current A (l x l, row-major) follows the scalars,
# then the noise variance of every channel (m inputs, then l outputs; data units^2)

N_WORK = 7  # scratch rows of length d: phi, e, coef, dg, v, u2, w

# return codes of step / column
BAD_INPUT = -2  # wrong lengths of u or y (nothing changed)
NONFINITE = -1  # NaN/Inf in u or y (nothing changed)
FILLING = 0
ADDED = 1
EXTRACT = 2
SLOW_PATH = 3  # not running (start attempts) or an exact refresh due: the caller's part

# status codes of the extractions
OK = 0
COND_FAIL = 1  # trace(P) trace(U W U^T) above 1 / rcond_tol
FALLBACK = 2  # subspace: let the full eigh decide; structured: singular normal equations
A_SINGULAR = 3  # model_from_basis: the shift equations of A are singular
BD_SINGULAR = 4  # model_from_basis: the normal equations of B, D are singular


class RecState(NamedTuple):
    """Views of an identifier's state arrays (see the module docstring)."""

    buf: np.ndarray  # (2 i, m + l) samples [u, y], each stored twice
    wts: np.ndarray  # (d,) block-row weights of a column
    S: np.ndarray  # (d, d) swept matrix [[-P, H^T], [H, Xi]]
    M: np.ndarray  # (d, d) weighted moments (1 x 1 when not kept)
    ring: np.ndarray  # (window, d) stored columns (1 x d without window)
    ring_logw: np.ndarray  # (window,) cumulative log weight when each column was added
    Q: np.ndarray  # (l i, k) warm-start basis of the subspace extraction
    work: np.ndarray  # (N_WORK, d) scratch rows
    ist: np.ndarray  # the int64 state (ia)
    fst: np.ndarray  # the float64 scalars, the structured A, the noise variances


def new_state(
    n: int,
    m: int,
    l: int,
    i: int,
    window: int | None,  # noqa: E741
    keep_m: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Zeroed ``(ia, fa)`` of an identifier with these dimensions, layout filled in."""
    d = (m + l) * i
    k = min(n + 1, l * i)
    ia = np.zeros(N_IST, dtype=np.int64)
    ia[I_ROWS], ia[I_MI], ia[I_N], ia[I_M], ia[I_L] = i, m * i, n, m, l
    ia[I_WINDOW] = 0 if window is None else window
    ia[R_M] = d if keep_m else 1
    ia[R_RING] = 1 if window is None else window
    ia[C_Q] = k
    sizes = (
        (O_BUF, 2 * i * (m + l)),
        (O_WTS, d),
        (O_S, d * d),
        (O_M, ia[R_M] * ia[R_M]),
        (O_RING, ia[R_RING] * d),
        (O_RING_LOGW, ia[R_RING]),
        (O_Q, l * i * k),
        (O_WORK, N_WORK * d),
    )
    off = N_FST + l * l + m + l
    for slot, size in sizes:
        ia[slot] = off
        off += size
    return ia, np.zeros(off)


def views(fa, ia):
    """The state arrays of ``(fa, ia)`` as a :class:`RecState` of views."""
    i = ia[I_ROWS]
    m = ia[I_M]
    l = ia[I_L]  # noqa: E741
    d = (m + l) * i
    rm = ia[R_M]
    rr = ia[R_RING]
    k = ia[C_Q]
    return RecState(
        fa[ia[O_BUF] : ia[O_BUF] + 2 * i * (m + l)].reshape((2 * i, m + l)),
        fa[ia[O_WTS] : ia[O_WTS] + d],
        fa[ia[O_S] : ia[O_S] + d * d].reshape((d, d)),
        fa[ia[O_M] : ia[O_M] + rm * rm].reshape((rm, rm)),
        fa[ia[O_RING] : ia[O_RING] + rr * d].reshape((rr, d)),
        fa[ia[O_RING_LOGW] : ia[O_RING_LOGW] + rr],
        fa[ia[O_Q] : ia[O_Q] + l * i * k].reshape((l * i, k)),
        fa[ia[O_WORK] : ia[O_WORK] + N_WORK * d].reshape((N_WORK, d)),
        ia,
        fa[: N_FST + l * l + m + l],
    )


# ------------------------------------------------------------------ per-sample recursion
def step(u, y, fa, ia):  # pragma: no cover - compiled
    """One sample ``u`` (m,), ``y`` (l,) into the recursion; returns a code (module constants).

    Wrong lengths (BAD_INPUT) or a NaN/Inf (NONFINITE) change nothing.
    """
    st = views(fa, ia)
    m = ia[I_M]
    l = ia[I_L]  # noqa: E741
    if u.shape[0] != m or y.shape[0] != l:
        return BAD_INPUT
    for j in range(m):
        if not math.isfinite(u[j]):
            return NONFINITE
    for j in range(l):
        if not math.isfinite(y[j]):
            return NONFINITE
    if not _push_sample(st, u, y):
        return FILLING
    _hankel_column(st)
    return _add_column(st)


def column(fa, ia):  # pragma: no cover - compiled
    """The Hankel column already in the first scratch row (``work[0]``, weighted) into the
    recursion; returns a code like :func:`step`."""
    return _add_column(views(fa, ia))


def _push_sample(st, u, y):  # pragma: no cover - compiled
    """Sample into the doubled buffer (rows ``k`` and ``k + i``); True once a column is full."""
    ist = st.ist
    buf = st.buf
    m = ist[I_M]
    l = ist[I_L]  # noqa: E741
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
    return ist[I_RUN] >= i


def _hankel_column(st):  # pragma: no cover - compiled
    """``phi = [u_0; ...; u_(i-1); y_0; ...; y_(i-1)]`` times the block-row weights into
    ``work[0]`` (the buffer's oldest sample first)."""
    ist = st.ist
    buf = st.buf
    wts = st.wts
    phi = st.work[0]
    m = ist[I_M]
    l = ist[I_L]  # noqa: E741
    mi = ist[I_MI]
    s0 = ist[I_POS]
    for r in range(ist[I_ROWS]):
        for j in range(m):
            c = r * m + j
            phi[c] = buf[s0 + r, j] * wts[c]
        for j in range(l):
            c = mi + r * l + j
            phi[c] = buf[s0 + r, m + j] * wts[c]


def _add_column(st):  # pragma: no cover - compiled
    """The column ``work[0]`` into ``S``, ``M`` and the ring; returns the schedule's code."""
    ist = st.ist
    fst = st.fst
    phi = st.work[0]
    ist[I_N_COLUMNS] += 1
    running = ist[I_RUNNING] != 0
    beta = fst[F_BETA]
    if ist[I_AFF] != 0 and running and ist[I_HAS_Q] != 0:
        beta = _adaptive_beta(st, phi)
    fst[F_BETA_LAST] = beta
    if beta != 1.0:
        fst[F_LOGW] += math.log(beta)
    logw = fst[F_LOGW]
    window = ist[I_WINDOW]
    full = window > 0 and ist[I_RING_COUNT] == window
    if ist[I_HAS_M] != 0:
        _update_moments(st, phi, beta, full, logw)
    if running:
        _update_swept(st, phi, beta, full, logw)
    if window > 0:
        _push_ring(st, phi, logw, full)
    return _schedule(st)


def _adaptive_beta(st, phi):  # pragma: no cover - compiled
    """Forgetting factor of the new column from its novelty (``docs/method.md`` section 5):
    ``r_t`` the a-priori residual ``e = y - H u`` outside the model, slow mean ``s_t`` and fast
    mean ``z_t`` of ``r_t / s_t``, ``beta_t = beta - (beta - beta_min) clip((z_t - 1) /
    (kappa - 1), 0, 1)``."""
    ist = st.ist
    fst = st.fst
    S = st.S
    mi = ist[I_MI]
    li = S.shape[0] - mi
    e = st.work[1]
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
        l = ist[I_L]  # noqa: E741
        r = shift_residual(e[:li], st.wts[mi:], fst[F_A : F_A + l * l].reshape((l, l)), ist[I_ROWS])
    else:
        r = _outside_basis(e, st.Q, li, ist[I_N], st.work[2])
    beta = fst[F_BETA]
    floor = 1e-300 + 1e-24 * ee
    if math.isnan(fst[F_AFF_SLOW]):
        fst[F_AFF_SLOW] = max(r, floor)
        ist[I_AFF_COUNT] = 1
        return beta
    slow = max(fst[F_AFF_SLOW], floor)
    ratio = r / slow
    kappa = fst[F_KAPPA]
    if ratio <= kappa or ist[I_AFF_COUNT] < fst[F_TAU_FAST]:
        # running mean at first, then exponential with time constant aff_tau_slow
        ist[I_AFF_COUNT] += 1
        cnt = float(ist[I_AFF_COUNT])
        fst[F_AFF_SLOW] += (r - fst[F_AFF_SLOW]) / min(cnt, fst[F_TAU_SLOW])
    fst[F_AFF_FAST] += (ratio - fst[F_AFF_FAST]) / fst[F_TAU_FAST]
    frac = min(max((fst[F_AFF_FAST] - 1.0) / (kappa - 1.0), 0.0), 1.0)
    return beta - (beta - fst[F_BETA_MIN]) * frac


def _outside_basis(e, Q, li, n, coef):  # pragma: no cover - compiled
    """``|e - Q_n Q_n^T e|^2`` for the first ``n`` (orthonormal) columns of ``Q``."""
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
    return r


def _update_moments(st, phi, beta, full, logw):  # pragma: no cover - compiled
    """``M <- beta M + phi phi^T`` and, full window, minus the leaving column scaled by the
    square root of its weight first (both terms symmetric products: ``M`` stays symmetric)."""
    M = st.M
    d = M.shape[0]
    # (beta = 1: M * 1.0 is exact, the same numbers as without the product)
    for a in range(d):
        for b in range(d):
            M[a, b] = M[a, b] * beta + phi[a] * phi[b]
    st.fst[F_WSUM] = st.fst[F_WSUM] * beta + 1.0
    if full:
        ring = st.ring
        slot = st.ist[I_RING_POS]
        w1 = math.exp(logw - st.ring_logw[slot])
        st.fst[F_WSUM] -= w1
        r1 = math.sqrt(w1)
        for a in range(d):
            ra = ring[slot, a] * r1
            for b in range(d):
                M[a, b] -= ra * (ring[slot, b] * r1)


def _update_swept(st, phi, beta, full, logw):  # pragma: no cover - compiled
    """The rank-one update with forgetting of ``S`` and, full window, the downdate of the
    leaving column, fused into one pass (``S <- (S + a v v^T) (d d^T) - w w^T``)."""
    ist = st.ist
    S = st.S
    work = st.work
    mi = ist[I_MI]
    d = S.shape[0]
    dg = work[3]
    bm = 1.0 if beta == 1.0 else beta**-0.5
    bp = 1.0 if beta == 1.0 else beta**0.5
    for a in range(mi):
        dg[a] = bm
    for a in range(mi, d):
        dg[a] = bp
    v = work[4]
    w = work[6]
    slot = ist[I_RING_POS]
    s1 = 0.0
    if full:
        u2 = work[5]
        s1 = math.sqrt(math.exp(logw - st.ring_logw[slot]))
        binv = 1.0 if beta == 1.0 else beta**-0.5
        for b in range(mi):
            u2[b] = st.ring[slot, b] * (s1 * binv)
    denom = beta + _swept_products(st, phi, full)
    alpha = 1.0 / denom
    if full:
        _downdate(st, beta, alpha, s1, slot)
        return
    sa = 1.0 / math.sqrt(denom)
    for a in range(d):
        v[a] *= sa
    for a in range(d):
        w[a] = 0.0
    _sym_update(S, v, dg, w)


def _swept_products(st, phi, full):  # pragma: no cover - compiled
    """``v = [P u; y - H u] = -S[:, :mi] u + [0; y]`` into ``work[4]`` and, full window,
    ``S[:, :mi] u2`` into ``work[6]``; returns ``u^T P u``.

    By the symmetry of ``S`` both are sums of rows of ``S`` (the same terms in the same order as
    the dot products, but independent across the entries, so the compiler can vectorise).
    """
    S = st.S
    work = st.work
    mi = st.ist[I_MI]
    d = S.shape[0]
    v = work[4]
    w = work[6]
    u2 = work[5]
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
    return s


def _downdate(st, beta, alpha, s1, slot):  # pragma: no cover - compiled
    """Fused update and downdate: the downdate vector ``v1 = [P' u1; y1 - H' u1]`` of the
    *updated* ``S' = D (S + a v v^T) D`` is ``D (S[:, :mi] u1~ + a v (v_u . u1~))`` with
    ``u1~ = beta^-1/2 u1``; ``d = 1 - u1^T P' u1 <= downdate_tol`` loses excitation (flagged,
    the update alone is applied)."""
    ist = st.ist
    S = st.S
    work = st.work
    ring = st.ring
    mi = ist[I_MI]
    d = S.shape[0]
    dg = work[3]
    v = work[4]
    u2 = work[5]
    w = work[6]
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
    ok = dd > st.fst[F_DOWNDATE_TOL]
    if ok:
        sd = 1.0 / math.sqrt(dd)
        for a in range(d):
            w[a] *= sd
    else:
        for a in range(d):
            w[a] = 0.0
    _sym_update(S, v, dg, w)
    if not ok:
        st.fst[F_LAST_D] = dd
        ist[I_LOST] = 1
        ist[I_RUNNING] = 0


def _sym_update(S, v, dg, w):  # pragma: no cover - compiled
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


def _push_ring(st, phi, logw, full):  # pragma: no cover - compiled
    """The new column and its cumulative log weight into the window ring."""
    ist = st.ist
    slot = ist[I_RING_POS]
    if not full:
        ist[I_RING_COUNT] += 1
    d = phi.shape[0]
    for a in range(d):
        st.ring[slot, a] = phi[a]
    st.ring_logw[slot] = logw
    ist[I_RING_POS] = (slot + 1) % ist[I_WINDOW]


def _schedule(st):  # pragma: no cover - compiled
    """Counters after a column; SLOW_PATH when the caller must (re)start or refresh."""
    ist = st.ist
    ist[I_SINCE_REFRESH] += 1
    if ist[I_RUNNING] == 0:
        return SLOW_PATH
    ist[I_SINCE_EXTRACT] += 1
    if ist[I_SINCE_REFRESH] >= ist[I_REFRESH_EVERY]:
        return SLOW_PATH
    if ist[I_SINCE_EXTRACT] >= ist[I_UPDATE_EVERY]:
        return EXTRACT
    return ADDED


# ------------------------------------------------------------------ model extraction
def cond_bound(S, M, mi):  # pragma: no cover - compiled
    """``trace(P) trace(U W U^T)``, an upper bound of the condition number of ``U W U^T``."""
    trP = 0.0
    trM = 0.0
    for a in range(mi):
        trP -= S[a, a]
        trM += M[a, a]
    return trP * trM


def extract_structured(fa, ia):  # pragma: no cover - compiled
    """Structured model from the moments: ``(status, A, B, info)``; status OK (the model is
    also the novelty's, ``fst[F_A:]``), COND_FAIL (``info`` the condition bound) or FALLBACK
    (singular normal equations, ``info`` their condition)."""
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
        nv = F_A + l * l
        f = (ist[I_ROWS] - 1) * fst[F_WSUM]
        for a in range(l):
            comp[a] = f * fst[nv + m + a]
        for a in range(m):
            comp[l + a] = f * fst[nv + a]
    # excitation-aware updating: the stricter of the two limits on the normal matrix
    rtol = max(fst[F_RCOND_TOL], fst[F_INFO_RCOND])
    ok, A, B, cond = structured_fit(st.M, mi, l, m, ist[I_ROWS], st.wts, rtol, comp)
    if not ok:
        return FALLBACK, A, B, cond
    for a in range(l):
        for b in range(l):
            fst[F_A + a * l + b] = A[a, b]
    ist[I_HAS_Q] = 1  # the novelty of the adaptive forgetting has its model
    return OK, A, B, 0.0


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


# ------------------------------------------------------------------ small dense algebra
def _jacobi_eigh(T):  # pragma: no cover - compiled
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
                if Awk[p, q] != 0.0:
                    _jacobi_rotate(Awk, V, p, q)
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


def _jacobi_rotate(Awk, V, p, q):  # pragma: no cover - compiled
    """One Jacobi rotation zeroing ``Awk[p, q]`` (in place on ``Awk`` and ``V``)."""
    k = Awk.shape[0]
    apq = Awk[p, q]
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


def _chol_solve(Nm, R):  # pragma: no cover - compiled
    """Solve ``Nm X = R`` for a small symmetric positive definite ``Nm`` (on copies).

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


# ------------------------------------------------------------------ structured extraction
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


KERNELS = (
    "views",
    "step",
    "column",
    "extract",
    "extract_structured",
    "cond_bound",
    "structured_fit",
    "shift_residual",
    "sign_convention",
    "_push_sample",
    "_hankel_column",
    "_add_column",
    "_adaptive_beta",
    "_outside_basis",
    "_update_moments",
    "_update_swept",
    "_swept_products",
    "_downdate",
    "_sym_update",
    "_push_ring",
    "_schedule",
    "_leading_subspace",
    "_ritz",
    "_gram_schmidt2",
    "model_from_basis",
    "_bd_normal_equations",
    "_jacobi_eigh",
    "_jacobi_rotate",
    "_chol_solve",
    "_structured_moments",
)


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8v = nt.float64[:]
    f8c = nt.float64[::1]
    f8m = nt.float64[:, ::1]
    i8c = nt.int64[::1]
    return {
        "step": nt.int64(f8v, f8v, f8c, i8c),
        "column": nt.int64(f8c, i8c),
        "extract": nt.Tuple((nt.int64, f8m, f8m, f8m, f8m, f8c, nt.float64, nt.int64))(f8c, i8c, nt.float64, nt.int64),
        "extract_structured": nt.Tuple((nt.int64, f8m, f8m, nt.float64))(f8c, i8c),
        "structured_fit": nt.Tuple((nt.boolean, f8m, f8m, nt.float64))(
            f8m, nt.int64, nt.int64, nt.int64, nt.int64, f8c, nt.float64, f8c
        ),
        "model_from_basis": nt.Tuple((nt.int64, f8m, f8m, f8m, f8m, f8m, f8m))(
            f8m, f8m, nt.int64, nt.int64, nt.int64, nt.int64, nt.float64, nt.boolean
        ),
        "sign_convention": nt.void(f8m, nt.int64),
    }
