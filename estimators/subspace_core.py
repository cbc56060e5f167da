"""Shared numerics of batch and recursive subspace identification (``docs/method.md`` 4, 5).

Conventions used throughout :mod:`estimators.subspace` and :mod:`estimators.recursive`:

* A Hankel *column* ``k`` stacks ``i`` consecutive samples, ``u_k = [u[k]; ...; u[k+i-1]]``
  (length ``m i``) and likewise ``y_k`` (length ``l i``). Internally the columns are stored as
  the rows of arrays of shape ``(n_columns, m i)`` and ``(n_columns, l i)``.
* Column weights ``w_k >= 0`` (forgetting: ``w_k = beta^age``) enter as
  ``U W U^T``, ``Y W U^T``, ``Y W Y^T`` with ``W = diag(w)``.
* Optional block-row weighting of CFF-SIR (``docs/method.md`` section 5): each column is
  multiplied by ``T = diag(beta_r^(i-1) I, ..., beta_r I, I)`` before it enters the data.

The data compression matrix and its companions:

.. math::

    P = (U W U^T)^{-1}, \\quad G = Y W U^T, \\quad H = G P, \\quad
    \\Xi = Y W Y^T - G P G^T

The *swept* matrix ``S = [[-P, H^T], [H, Xi]]`` is what the recursion updates (see
:mod:`estimators.recursive`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from . import _jit, _rec_state
from .errors import InsufficientExcitationError, ModelExtractionError
from .statespace import StateSpaceModel

__all__ = [
    "Compression",
    "block_row_weights",
    "hankel_columns",
    "moments",
    "compression_from_moments",
    "batch_compression",
    "hankel_moments",
    "Extraction",
    "extract_model",
]

#: default threshold on the reciprocal condition number of ``U W U^T``
RCOND_TOL = 1e-12


class Compression(NamedTuple):
    """Batch data compression: ``P`` (mi, mi), ``G`` (li, mi), ``H = G P`` (li, mi), ``Xi`` (li, li)."""

    P: np.ndarray
    G: np.ndarray
    H: np.ndarray
    Xi: np.ndarray


class Extraction(NamedTuple):
    """What :func:`extract_model` finds: the model, the basis ``S_n`` (l i, n) of the identified
    subspace and ``S_perp`` (l i, l i - n) of its complement, both in the (row-weighted)
    coordinates of ``Xi``."""

    model: StateSpaceModel
    S_n: np.ndarray
    S_perp: np.ndarray


def block_row_weights(beta: float | None, block_rows: int, dim: int) -> np.ndarray:
    """Diagonal of ``T = diag(beta^(i-1) I_dim, ..., beta I_dim, I_dim)``, shape (i dim,).

    ``beta`` None or 1 gives ones (no block-row weighting).
    """
    if beta is None or beta == 1.0:
        return np.ones(block_rows * dim)
    powers = beta ** np.arange(block_rows - 1, -1, -1, dtype=float)
    return np.repeat(powers, dim)


def hankel_columns(x: np.ndarray, block_rows: int) -> np.ndarray:
    """Block Hankel columns of a signal, as rows: shape (N - i + 1, i dim).

    Parameters
    ----------
    x : numpy.ndarray
        Signal, shape (N, dim).
    block_rows : int
        Number of block rows ``i``.
    """
    x = np.asarray(x, dtype=float)
    N, dim = x.shape
    ncol = N - block_rows + 1
    if ncol < 1:
        raise ValueError(f"need at least block_rows={block_rows} samples, got {N}")
    view = np.lib.stride_tricks.sliding_window_view(x, (block_rows, dim))[:, 0]
    return view.reshape(ncol, block_rows * dim).copy()


def moments(Uh: np.ndarray, Yh: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted moment matrix ``M = Phi^T W Phi`` of ``Phi = [Uh, Yh]``, shape (mi+li, mi+li)."""
    Phi = np.hstack([Uh, Yh])
    if weights is None:
        return Phi.T @ Phi
    return (Phi * weights[:, None]).T @ Phi


def compression_from_moments(M: np.ndarray, mi: int, rcond_tol: float = RCOND_TOL) -> Compression:
    """``P, G, H, Xi`` from the moment matrix ``M = [[UU^T, UY^T], [YU^T, YY^T]]``.

    Raises
    ------
    InsufficientExcitationError
        If ``U W U^T`` is singular or its reciprocal condition number is below ``rcond_tol``.
    """
    Ruu = M[:mi, :mi]
    rc = reciprocal_condition(Ruu)
    if not rc >= rcond_tol:
        raise InsufficientExcitationError(
            "insufficient excitation: U U^T of the input Hankel data is singular "
            f"(reciprocal condition {rc:.3g} < {rcond_tol:.3g}); the input must be persistently "
            "exciting of order block_rows (more varied input, more samples, or fewer block rows)"
        )
    try:
        cf = cho_factor(Ruu, lower=False, check_finite=False)
    except LinAlgError:
        raise InsufficientExcitationError(
            "insufficient excitation: U U^T of the input Hankel data is not positive definite"
        ) from None
    P = cho_solve(cf, np.eye(mi), check_finite=False)
    P = 0.5 * (P + P.T)
    G = M[mi:, :mi].copy()
    H = G @ P
    Xi = M[mi:, mi:] - H @ G.T
    Xi = 0.5 * (Xi + Xi.T)
    return Compression(P, G, H, Xi)


def reciprocal_condition(Ruu: np.ndarray) -> float:
    """Reciprocal 2-norm condition number of a symmetric positive semi-definite matrix."""
    ev = np.linalg.eigvalsh(Ruu)
    if not np.all(np.isfinite(ev)) or ev[-1] <= 0.0:
        return 0.0
    return float(max(ev[0], 0.0) / ev[-1])


def batch_compression(
    u: np.ndarray,
    y: np.ndarray,
    block_rows: int,
    weights: np.ndarray | None = None,
    row_beta: float | None = None,
    rcond_tol: float = RCOND_TOL,
) -> Compression:
    """Batch ``P, G, H, Xi`` over all Hankel columns of ``u`` (N, m) and ``y`` (N, l).

    This is the batch twin of :class:`estimators.recursive.RecursiveN4SID`: the recursion's
    ``P``, ``G``, ``Xi`` equal this function's output over the columns (and column weights) the
    recursion represents.

    Parameters
    ----------
    weights : numpy.ndarray, optional
        Per-column weights, shape (N - block_rows + 1,); None means all ones.
    row_beta : float, optional
        Block-row weighting factor of CFF-SIR (applied to every column); None means none.
    """
    u = np.asarray(u, dtype=float)
    M = hankel_moments(u, y, block_rows, weights, row_beta)
    return compression_from_moments(M, u.shape[1] * block_rows, rcond_tol)


def hankel_moments(
    u: np.ndarray,
    y: np.ndarray,
    block_rows: int,
    weights: np.ndarray | None = None,
    row_beta: float | None = None,
) -> np.ndarray:
    """Weighted moment matrix ``M`` (:func:`moments`) of the (block-row weighted) Hankel
    columns of ``u`` (N, m) and ``y`` (N, l), shape (m i + l i, m i + l i)."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    Uh = hankel_columns(u, block_rows) * block_row_weights(row_beta, block_rows, u.shape[1])
    Yh = hankel_columns(y, block_rows) * block_row_weights(row_beta, block_rows, y.shape[1])
    return moments(Uh, Yh, None if weights is None else np.asarray(weights, dtype=float))


def extract_model(
    Xi: np.ndarray,
    H: np.ndarray,
    n: int,
    m: int,
    l: int,  # noqa: E741
    block_rows: int,
    row_beta: float | None = None,
    feedthrough: bool = True,
    dt: float | None = None,
    ref_energy: float | None = None,
) -> Extraction:
    """State-space model from the compression ``Xi`` and ``H = G P`` (``docs/method.md`` 4).

    Steps (all on small matrices: ``Xi`` is ``l i x l i``):

    1. ``Xi`` is symmetric positive semi-definite, so its SVD is its eigendecomposition:
       ``Xi = S Sigma S^T`` from ``numpy.linalg.eigh`` (cheaper than an SVD, same subspace).
       ``S_n`` = the eigenvectors of the ``n`` largest eigenvalues (span of ``T_l Gamma``),
       ``S_perp`` = the others.
    2. ``C^ = S_n[:l] / beta^(i-1)``, ``A^ = beta (up^T up)^-1 up^T S_n[l:]`` with
       ``up = S_n[:-l]`` (``beta`` = the block-row weighting factor, 1 without weighting).
    3. ``B^, D^`` by linear least squares from the projection, without an initial state
       (MOESP-type): with ``Gamma = T_l^-1 S_n`` (blocks ``Gamma_k = C A^k``) and its left
       annihilator ``Gamma_perp = T_l S_perp``, ``Gamma_perp^T G P = Gamma_perp^T Htoep`` since
       ``G P = Gamma X U^T P + Htoep``. Column block ``c`` of the block-Toeplitz ``Htoep`` is
       ``[0; ...; 0; D; CB; CAB; ...]``, so
       ``Gamma_perp_c^T D + sum_k Gamma_perp_(c+1+k)^T Gamma_k B = (Gamma_perp^T G P)_c``
       for ``c = 0..i-1``: ``i (l i - n)`` equations for the ``(l + n) m`` unknowns
       (when ``feedthrough`` is False, ``D = 0`` and only ``B`` is solved for). Their normal
       equations are formed with the projector ``I - S_n S_n^T = S_perp S_perp^T`` and solved
       by Cholesky, by ``lstsq`` (minimum norm) when they are singular.

    Steps 2 and 3 are :func:`estimators._rec_extract.model_from_basis`, the same routine the
    recursion's warm-started extraction uses.

    ``ref_energy`` (optional, e.g. ``trace(Y W Y^T)``) makes the rank test absolute: singular
    values below ``1e-12 ref_energy`` count as zero (rounding level).

    The basis ``S_n`` is made unique by a sign convention (largest-magnitude entry of each
    vector positive), so the realisation of the model does not depend on the eigensolver.

    Returns
    -------
    Extraction
        ``(model, S_n, S_perp)``: ``S_n`` is the basis above (the recursion's next warm start),
        ``S_perp`` the orthonormal basis of the complement of the identified subspace (used by
        the adaptive forgetting).

    Raises
    ------
    ModelExtractionError
        If ``Xi`` carries no n-dimensional signal subspace (rank < n) or is not finite.
    """
    li = l * block_rows
    # one reduction each (a sum of finite values overflowing is left to the exact test)
    if not math.isfinite(float(Xi.sum()) + float(H.sum())) and not (np.isfinite(Xi).all() and np.isfinite(H).all()):
        raise ModelExtractionError("Xi or G P contains NaN/Inf; cannot extract a model")
    evals, evecs = np.linalg.eigh(Xi)
    sv = np.clip(evals[::-1], 0.0, None)
    floor = 1e-13 * sv[0] if ref_energy is None else max(1e-13 * sv[0], 1e-12 * ref_energy)
    if sv[0] <= 0.0 or sv[n - 1] <= floor:
        raise ModelExtractionError(
            f"Xi has fewer than n={n} significant singular values "
            f"(sigma_1={sv[0]:.3g}, sigma_n={sv[n - 1]:.3g}): the data carry no "
            f"{n}-dimensional state information"
        )
    kern = _jit.kernels()
    Sn = np.ascontiguousarray(evecs[:, li - n :][:, ::-1])
    # sign convention (the warm-started extraction's, estimators._rec_extract): the entry of largest
    # magnitude of each basis vector is positive, so the realisation does not depend on the
    # eigensolver's arbitrary signs
    kern.sign_convention(Sn, n)
    Sp = evecs[:, : li - n]
    beta = -1.0 if row_beta is None or row_beta == 1.0 else float(row_beta)
    status, A, B, C, D, Nm, Rm = kern.model_from_basis(
        Sn, np.array(H, dtype=float, order="C"), n, m, l, block_rows, beta, bool(feedthrough)
    )
    if status == _rec_state.A_SINGULAR:
        raise ModelExtractionError(
            "the shift equations of the extended observability matrix are singular "
            "(S_n[:-l] has rank below n): no state matrix A can be extracted"
        )
    if status == _rec_state.BD_SINGULAR:  # the least-squares solution of minimum norm
        theta = np.linalg.lstsq(Nm, Rm, rcond=None)[0]
        off = l if feedthrough else 0
        B = theta[off:]
        D = theta[:l] if feedthrough else np.zeros((l, m))
    return Extraction(StateSpaceModel._trusted(A, B, C, D, dt, sv), Sn, Sp)
