"""State layout of :class:`estimators.recursive.RecursiveN4SID`: two flat arrays the kernels
update in place (compiled by numba or interpreted, :mod:`estimators._jit`).

An identifier's whole state is ``ia`` (int64) and ``fa`` (float64). Their entries come in
named groups; the scalars are addressed by the constants below, the arrays through one
accessor, :func:`views` (a :class:`RecState` of views, used alike by the kernels and the
Python class), the structured model and the noise variances through :func:`model_A` and
:func:`noise_var` (apart, so that the per-sample :func:`views` builds no view it does not need):

=========================  =============================================================
group                      entries
=========================  =============================================================
``ia`` counters            ``I_POS`` .. ``I_AFF_COUNT``: buffer position, run length,
                           ring position and fill, schedule counters, flags
``ia`` configuration       ``I_ROWS`` .. ``I_FEEDTHROUGH``: dimensions and switches
``ia`` layout              ``O_*`` offsets of the arrays in ``fa``, ``R_M``, ``R_RING``,
                           ``C_Q`` their row/column counts (filled by :func:`new_state`)
``fa`` scalars             ``F_LOGW`` .. ``F_LAST_D``: cumulative log weight, last and
                           adapted forgetting factors, last downdate denominator
``fa`` configuration       ``F_BETA`` .. ``F_INFO_RCOND``: forgetting, tolerances (and
                           ``F_WSUM``, the total column weight the kernels keep)
``fa`` structured model    ``A`` (l x l) at ``F_A``: :func:`model_A`
``fa`` noise variances     m inputs, then l outputs (data units^2): :func:`noise_var`
``fa`` arrays              ``buf``, ``wts``, ``S``, ``M``, ``ring``, ``ring_logw``, ``Q``,
                           ``work`` (see :class:`RecState`)
=========================  =============================================================

The return codes of the per-sample kernels and the status codes of the extractions are here
too, so that the caller and every kernel module read one definition.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["RecState", "new_state", "views", "model_A", "noise_var"]

# ---- int64 state (ia): counters, then configuration, then the layout of fa
# counters (advanced by the kernels)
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
# configuration (set by the caller before the first sample)
I_ROWS = 12  # block rows i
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
# layout (filled by new_state): offsets of the arrays in fa, then their row counts
O_BUF = 24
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
# scalars (advanced by the kernels)
F_LOGW = 0  # log of the product of all forgetting factors so far (log w of the newest column)
F_BETA_LAST = 1
F_AFF_SLOW = 2  # NaN: not initialised
F_AFF_FAST = 3
F_LAST_D = 4  # downdate denominator of a lost-excitation event
# configuration
F_BETA = 5  # forgetting factor (aff: its upper bound)
F_BETA_MIN = 6
F_KAPPA = 7
F_TAU_FAST = 8
F_TAU_SLOW = 9
F_DOWNDATE_TOL = 10
F_ROW_BETA = 11  # block-row weighting factor (<= 0: none)
F_RCOND_TOL = 12
F_WSUM = 13  # state: total weight sum_k w_k of the columns M represents (noise moments' factor)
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
    l: int,  # noqa: E741
    i: int,
    window: int | None,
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


def model_A(fst, l):  # noqa: E741
    """The structured extraction's current ``A`` (l x l, a view of ``fst[F_A:]``)."""
    return fst[F_A : F_A + l * l].reshape((l, l))


def noise_var(fst, m, l):  # noqa: E741
    """The channels' noise variances (m inputs, then l outputs; data units^2; a view)."""
    return fst[F_A + l * l : F_A + l * l + m + l]


KERNELS = ("views", "model_A", "noise_var")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python: none (they run inside the others)."""
    return {}
