"""Kernels of :class:`estimators.least_squares.RecursiveLeastSquares` and
:class:`~estimators.least_squares.RecursiveIV`: one sample of the regression
``y[t+1] = Theta phi[t]``, ``phi = [y; u]`` (``docs/method.md`` section 5b), compiled by numba or
interpreted (:mod:`estimators._jit`).

State: ``ri`` (int64, the ``R_*`` scalars and configuration) and ``ra`` (float64: ``beta``, then
``P`` (q, q), ``Theta`` (n, q), the previous ``phi`` (q), the instrument history (lag, n), the
lagged output of the next row (n) and scratch rows), ``q = n + m``. :func:`new_state` allocates
them, :func:`views` gives the arrays as a :class:`RegState` of views.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._dense_kernels import _chol_solve

__all__ = ["RegState", "new_state", "views", "reg_step", "bcls_theta"]

R_N = 0  # outputs = states
R_M = 1  # inputs
R_IV = 2  # instrumental variables (1) or least squares (0)
R_LAG = 3  # instrument lag d (IV)
R_MIN_ROWS = 4
R_UPDATE_EVERY = 5
R_ROWS = 6  # regression rows processed
R_N_SAMPLES = 7
R_SINCE = 8  # rows since the last model
R_HAS_PREV = 9  # the previous phi is there (0 after a break)
R_HPOS = 10  # IV history ring
R_HCOUNT = 11
R_HAS_LAGGED = 12  # the lagged output for the next row is there
R_DIRECTIONAL = 13  # least squares: directional forgetting (1) or exponential (0)
N_RI = 14

A_BETA = 0
N_RA_SCALARS = 1
N_SCRATCH = 5  # rows of length q: phi, the previous phi, P phi, g (or z^T P), z; then err (n)

# return codes of reg_step
NONFINITE = -1  # NaN/Inf (or overflow of u.u, y.y) in the sample: nothing changed
NO_ROW = 0  # the sample started a run (or the IV history is filling): no row
ROW = 1
MODEL = 2  # a row, and a new model is due (Theta holds it)


class RegState(NamedTuple):
    """Views of a regression identifier's state (see the module docstring)."""

    P: np.ndarray  # (q, q): R^-1 (least squares) or Q^-1 (IV)
    Theta: np.ndarray  # (n, q): [A B]
    prev: np.ndarray  # (q,) phi of the previous sample
    hist: np.ndarray  # (lag, n) past outputs (IV)
    lagged: np.ndarray  # (n,) y[t - lag] of the next row (IV)
    work: np.ndarray  # (N_SCRATCH, q) scratch rows
    err: np.ndarray  # (n,) scratch
    ri: np.ndarray
    ra: np.ndarray


def new_state(n: int, m: int, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Zeroed ``(ri, ra)`` of a regression identifier with these dimensions."""
    q = n + m
    ri = np.zeros(N_RI, dtype=np.int64)
    ri[R_N], ri[R_M], ri[R_LAG] = n, m, lag
    size = N_RA_SCALARS + q * q + n * q + q + lag * n + n + N_SCRATCH * q + n
    return ri, np.zeros(size)


def views(ra, ri):
    """The state arrays of ``(ra, ri)`` as a :class:`RegState` of views."""
    n = ri[R_N]
    q = n + ri[R_M]
    lag = ri[R_LAG]
    o = N_RA_SCALARS
    P = ra[o : o + q * q].reshape((q, q))
    o += q * q
    Theta = ra[o : o + n * q].reshape((n, q))
    o += n * q
    prev = ra[o : o + q]
    o += q
    hist = ra[o : o + lag * n].reshape((lag, n))
    o += lag * n
    lagged = ra[o : o + n]
    o += n
    work = ra[o : o + N_SCRATCH * q].reshape((N_SCRATCH, q))
    o += N_SCRATCH * q
    return RegState(P, Theta, prev, hist, lagged, work, ra[o : o + n], ri, ra)


def reg_step(u, y, ra, ri):  # pragma: no cover - compiled
    """Sample ``u`` (m,), ``y`` (n,): the row ``(phi[t-1], y[t])`` into the regression;
    returns a code (module constants)."""
    st = views(ra, ri)
    n = ri[R_N]
    m = ri[R_M]
    uu = 0.0
    for j in range(m):
        uu += u[j] * u[j]
    yy = 0.0
    for j in range(n):
        yy += y[j] * y[j]
    if not (math.isfinite(uu) and math.isfinite(yy)):
        return NONFINITE
    ri[R_N_SAMPLES] += 1
    phi = st.work[0]
    for j in range(n):
        phi[j] = y[j]
    for j in range(m):
        phi[n + j] = u[j]
    q = n + m
    if ri[R_HAS_PREV] == 0:
        for a in range(q):
            st.prev[a] = phi[a]
        ri[R_HAS_PREV] = 1
        if ri[R_IV] != 0:  # a new run: the instrument history restarts with this sample
            ri[R_HCOUNT] = 0
            _push_output(st, y)
        return NO_ROW
    x = st.work[1]
    for a in range(q):
        x[a] = st.prev[a]
        st.prev[a] = phi[a]
    ok = _iv_row(st, x, y) if ri[R_IV] != 0 else _ls_row(st, x, y)
    if not ok:
        return NO_ROW
    ri[R_ROWS] += 1
    ri[R_SINCE] += 1
    if ri[R_ROWS] >= ri[R_MIN_ROWS] and ri[R_SINCE] >= ri[R_UPDATE_EVERY]:
        ri[R_SINCE] = 0
        return MODEL
    return ROW


def _residual(st, x, y_next):  # pragma: no cover - compiled
    """``err = y_next - Theta x`` into ``st.err``."""
    Theta = st.Theta
    q = x.shape[0]
    for i in range(Theta.shape[0]):
        s = 0.0
        for b in range(q):
            s += Theta[i, b] * x[b]
        st.err[i] = y_next[i] - s


def _matvec(P, x, out):  # pragma: no cover - compiled
    """``out = P x`` (square ``P``), each entry summed in the order of ``x``."""
    q = x.shape[0]
    for a in range(q):
        s = 0.0
        for b in range(q):
            s += P[a, b] * x[b]
        out[a] = s


def _ls_row(st, x, y_next):  # pragma: no cover - compiled
    """Least squares with forgetting, ``r = x^T P x``: exponential, ``g = P x / (beta + r)``,
    ``Theta += err g^T``, ``P = (P - g (P x)^T) / beta``; directional (``R_DIRECTIONAL``), with
    ``eps = beta - (1 - beta) / r`` (``beta`` when ``r = 0``) the information matrix changes
    along ``x`` only, ``R <- R + eps x x^T``: ``g = P x / (1 + eps r)``, ``Theta += err g^T``,
    ``P = P - eps g (P x)^T``; both symmetrised (``docs/method.md`` section 5b)."""
    P = st.P
    q = x.shape[0]
    beta = st.ra[A_BETA]
    directional = st.ri[R_DIRECTIONAL] != 0
    Pphi = st.work[2]
    g = st.work[3]
    _matvec(P, x, Pphi)
    r = 0.0
    for a in range(q):
        r += x[a] * Pphi[a]
    if directional:
        eps = beta - (1.0 - beta) / r if r > 0.0 else beta
        den = 1.0 + eps * r
    else:
        eps = 1.0  # eps * g is g to the bit
        den = beta + r
    for a in range(q):
        g[a] = Pphi[a] / den
    _residual(st, x, y_next)
    for i in range(st.Theta.shape[0]):
        for b in range(q):
            st.Theta[i, b] += st.err[i] * g[b]
    for a in range(q):
        ga = eps * g[a]
        for b in range(q):
            P[a, b] -= ga * Pphi[b]
    if beta != 1.0 and not directional:
        for a in range(q):
            for b in range(q):
                P[a, b] /= beta
    for a in range(q):
        for b in range(a + 1, q):
            v = 0.5 * (P[a, b] + P[b, a])
            P[a, b] = v
            P[b, a] = v
    return True


def _iv_row(st, x, y_next):  # pragma: no cover - compiled
    """Instrumental variables, instruments ``z = [y[t - lag]; u[t]]``: with
    ``c = beta + z^T P x``, ``Theta += err (z^T P) / c``, ``P = (P - P x z^T P / c) / beta``;
    False while the history is shorter than the lag."""
    ri = st.ri
    n = ri[R_N]
    q = x.shape[0]
    had = ri[R_HAS_LAGGED] != 0
    z = st.work[4]
    for a in range(n):
        z[a] = st.lagged[a]  # y[t - lag] of this row (if any), before the push replaces it
    _push_output(st, y_next)
    if not had:
        return False
    for a in range(n, q):
        z[a] = x[a]
    P = st.P
    beta = st.ra[A_BETA]
    Pphi = st.work[2]
    zP = st.work[3]
    _matvec(P, x, Pphi)
    for b in range(q):
        s = 0.0
        for a in range(q):
            s += z[a] * P[a, b]
        zP[b] = s
    s = 0.0
    for b in range(q):
        s += zP[b] * x[b]
    c = beta + s
    _residual(st, x, y_next)
    for i in range(n):
        for b in range(q):
            st.Theta[i, b] += st.err[i] * (zP[b] / c)
    for a in range(q):
        for b in range(q):
            P[a, b] -= Pphi[a] * (zP[b] / c)
    if beta != 1.0:
        for a in range(q):
            for b in range(q):
                P[a, b] /= beta
    return True


def _push_output(st, y):  # pragma: no cover - compiled
    """Store ``y[t]`` in the history ring; the output ``lag`` samples back becomes the next
    row's instrument (``R_HAS_LAGGED`` 0 while the history is shorter)."""
    ri = st.ri
    n = ri[R_N]
    lag = ri[R_LAG]
    pos = ri[R_HPOS]
    if ri[R_HCOUNT] >= lag:
        for a in range(n):
            st.lagged[a] = st.hist[pos, a]
        ri[R_HAS_LAGGED] = 1
    else:
        ri[R_HAS_LAGGED] = 0
    for a in range(n):
        st.hist[pos, a] = y[a]
    ri[R_HPOS] = (pos + 1) % lag
    ri[R_HCOUNT] = min(ri[R_HCOUNT] + 1, lag)


def bcls_theta(ra, ri, sd, W, out):  # pragma: no cover - compiled
    """Bias-compensated least squares from the state (``docs/method.md`` section 5b):
    ``out = Theta_bc`` (n, q) with ``Theta_bc^T = (I - W P D)^-1 Theta^T``, ``D = diag(sd^2)``
    (the regressors' noise variances, ``phi`` order), ``W`` the total row weight, by
    ``(I - W P D)^-1 = I + W P D^1/2 (I - W D^1/2 P D^1/2)^-1 D^1/2`` and a Cholesky solve of
    the symmetric ``I - W D^1/2 P D^1/2`` (positive definite iff ``R - W D`` is). Returns its
    smallest squared Cholesky pivot, 0 when it is not positive definite (``out`` untouched)."""
    st = views(ra, ri)
    P = st.P
    Theta = st.Theta
    n = Theta.shape[0]
    q = Theta.shape[1]
    S = np.empty((q, q))
    rhs = np.empty((q, n))
    for a in range(q):
        for b in range(q):
            S[a, b] = -W * (sd[a] * P[a, b] * sd[b])
        S[a, a] += 1.0
        for i in range(n):
            rhs[a, i] = sd[a] * Theta[i, a]
    ok, X, piv = _chol_solve(S, rhs)
    if not ok:
        return 0.0
    for i in range(n):
        for a in range(q):
            t = 0.0
            for b in range(q):
                t += P[a, b] * (sd[b] * X[b, i])
            out[i, a] = Theta[i, a] + W * t
    return piv


KERNELS = ("views", "reg_step", "_residual", "_matvec", "_ls_row", "_iv_row", "_push_output", "bcls_theta")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8v = nt.float64[:]
    return {
        "reg_step": nt.int64(f8v, f8v, nt.float64[::1], nt.int64[::1]),
        "bcls_theta": nt.float64(nt.float64[::1], nt.int64[::1], nt.float64[::1], nt.float64, nt.float64[:, ::1]),
    }
