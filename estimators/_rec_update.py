"""Per-sample recursion of :class:`estimators.recursive.RecursiveN4SID` (``docs/method.md``
section 5), written once (compiled by numba or interpreted, :mod:`estimators._jit`).

A sample ``(u, y)`` enters the doubled sample buffer; once ``i`` consecutive valid samples are
there, the block-row weighted Hankel column ``phi = T [u_0; ...; u_(i-1); y_0; ...; y_(i-1)]``,
``T = diag(T_m, T_l)``, is added. The three quantities of the paper, ``P = (U W U^T)^-1``,
``G = Y W U^T`` and ``Xi = Y W Y^T - G P G^T``, are kept together with ``H = G P`` in one
symmetric *swept* matrix

.. math::

    S = \\begin{bmatrix} -P & H^T \\\\ H & \\Xi \\end{bmatrix}

Adding a column ``(u, y)`` with forgetting ``beta`` is one rank-one update and a
diagonal scaling: with ``v = [P u; e]``, ``e = y - H u = y - G P u`` and
``alpha = 1 / (beta + u^T P u)``,

.. math::

    S \\leftarrow D_\\beta (S + \\alpha v v^T) D_\\beta, \\quad
    D_\\beta = \\mathrm{diag}(\\beta^{-1/2} I_{mi}, \\beta^{1/2} I_{li})

which reproduces the paper's forgetting update ``P <- (P - alpha Pu Pu^T)/beta``,
``Xi <- beta (Xi + alpha e e^T)`` exactly (and ``H <- H + alpha e (Pu)^T``). Removing the oldest
column of the window, already scaled by the square root of its weight (``beta^(p/2)`` for
constant ``beta``, CFF-SIR), is the rank-one downdate

.. math::

    S \\leftarrow S - v_1 v_1^T / d, \\quad v_1 = [P u_1; \\varepsilon], \\quad
    \\varepsilon = y_1 - G P u_1, \\quad d = 1 - u_1^T P u_1

which is the paper's correction ``dXi = y1 y1^T - G (P - P2) G^T - y1 u1^T P2 G^T
- (G - y1 u1^T) P2 u1 y1^T`` simplified (it equals ``eps eps^T / d``; the identity is tested).

In the kernels the update and the downdate are fused into one pass over ``S``, row by row,
``S_jk <- (S_jk + a v_j v_k) (d_j d_k) - w_j w_k`` (:func:`_sym_update`: every term a
symmetric product, so ``S`` stays exactly symmetric). The weighted moments
``M = sum_k w_k phi_k phi_k^T`` follow the same weights when they are kept. The state layout is
:mod:`estimators._rec_state`; the return codes (``FILLING`` .. ``SLOW_PATH``) are defined there.
"""

from __future__ import annotations

import math

from ._rec_state import (
    ADDED,
    BAD_INPUT,
    EXTRACT,
    F_AFF_FAST,
    F_AFF_SLOW,
    F_BETA,
    F_BETA_LAST,
    F_BETA_MIN,
    F_DOWNDATE_TOL,
    F_KAPPA,
    F_LAST_D,
    F_LOGW,
    F_TAU_FAST,
    F_TAU_SLOW,
    F_WSUM,
    FILLING,
    I_AFF,
    I_AFF_COUNT,
    I_HAS_M,
    I_HAS_Q,
    I_L,
    I_LOST,
    I_M,
    I_MI,
    I_N,
    I_N_COLUMNS,
    I_N_SAMPLES,
    I_POS,
    I_REFRESH_EVERY,
    I_RING_COUNT,
    I_RING_POS,
    I_ROWS,
    I_RUN,
    I_RUNNING,
    I_SINCE_EXTRACT,
    I_SINCE_REFRESH,
    I_STRUCT,
    I_UPDATE_EVERY,
    I_WINDOW,
    NONFINITE,
    SLOW_PATH,
    model_A,
    views,
)
from ._structured_kernels import shift_residual

__all__ = ["step", "column"]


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
        r = shift_residual(e[:li], st.wts[mi:], model_A(fst, ist[I_L]), ist[I_ROWS])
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
    dg = work[3]  # D_beta = diag(beta^-1/2 I_mi, beta^1/2 I_li)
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
    if full:  # the leaving column u1 scaled by sqrt(w1), w1 its weight, and by beta^-1/2
        u2 = work[5]
        s1 = math.sqrt(math.exp(logw - st.ring_logw[slot]))
        binv = 1.0 if beta == 1.0 else beta**-0.5
        for b in range(mi):
            u2[b] = st.ring[slot, b] * (s1 * binv)
    denom = beta + _swept_products(st, phi, full)  # beta + u^T P u
    alpha = 1.0 / denom
    if full:
        _downdate(st, beta, alpha, s1, slot)
        return
    sa = 1.0 / math.sqrt(denom)  # v <- sqrt(alpha) v: S <- D (S + v v^T) D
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
    vu = 0.0  # v_u . u1~
    for b in range(mi):
        vu += v[b] * u2[b]
    for a in range(d):  # S[:, :mi] u1~ + alpha v (v_u . u1~) = (S + alpha v v^T)[:, :mi] u1~
        w[a] = w[a] + (alpha * vu) * v[a]
    # times -D: S[:, :mi] = [-P; H], so this is [P' u1; -H' u1] (scaled by sqrt(w1))
    if beta == 1.0:
        for a in range(d):
            w[a] = -w[a]
    else:
        for a in range(d):
            w[a] = w[a] * -dg[a]
    for a in range(mi, d):  # + [0; y1]: v1 = [P' u1; y1 - H' u1]
        w[a] += ring[slot, a] * s1
    s = 0.0
    for b in range(mi):
        s += ring[slot, b] * w[b]
    dd = 1.0 - s1 * s  # d = 1 - u1^T P' u1, u1 the leaving column times sqrt(w1)
    sa = math.sqrt(alpha)
    for a in range(d):
        v[a] *= sa
    ok = dd > st.fst[F_DOWNDATE_TOL]
    if ok:  # w = v1 / sqrt(d): S <- S' - v1 v1^T / d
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


KERNELS = (
    "step",
    "column",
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
)


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8v = nt.float64[:]
    f8c = nt.float64[::1]
    i8c = nt.int64[::1]
    return {"step": nt.int64(f8v, f8v, f8c, i8c), "column": nt.int64(f8c, i8c)}
