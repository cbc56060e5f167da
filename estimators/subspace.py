"""Subspace identification: batch N4SID and the recursive variants (``docs/method.md`` 4, 5).

Public API
----------
:func:`n4sid`
    Batch identification from whole arrays.
:class:`RecursiveN4SID`
    One sample at a time: ``"rn4sid"``, ``"ff"``, ``"csir"``, ``"cffsir"``, ``"aff"``
    (defined in :mod:`estimators.recursive`, re-exported here).

Example
-------
>>> import numpy as np
>>> from estimators.subspace import n4sid
>>> rng = np.random.default_rng(0)
>>> A = np.array([[0.9, 0.2], [-0.1, 0.8]]); B = np.array([[1.0, 0.0], [0.5, 1.0]])
>>> u = rng.standard_normal((400, 2)); x = np.zeros(2); y = np.empty((400, 2))
>>> for t in range(400):
...     y[t] = x; x = A @ x + B @ u[t]
>>> model = n4sid(u, y, n=2, block_rows=5)
>>> np.allclose(np.sort_complex(model.eigenvalues()), np.sort_complex(np.linalg.eigvals(A)))
True
"""

from __future__ import annotations

import numpy as np

from .statespace import StateSpaceModel
from .subspace_core import (
    RCOND_TOL,
    batch_compression,
    compression_from_moments,
    extract_model,
    hankel_moments,
)
from .validation import check_beta, check_io_arrays, check_memory, check_orders

__all__ = ["n4sid", "RecursiveN4SID", "StateSpaceModel", "batch_compression"]


def n4sid(
    u: np.ndarray,
    y: np.ndarray,
    n: int,
    block_rows: int,
    weights: np.ndarray | None = None,
    *,
    feedthrough: bool = True,
    row_beta: float | None = None,
    dt: float | None = None,
    rcond_tol: float = RCOND_TOL,
) -> StateSpaceModel:
    """Batch subspace identification of ``x+ = A x + B u, y = C x + D u``.

    Builds the block Hankel data with ``block_rows`` block rows, the compression
    ``Xi = Y W Y^T - Y W U^T (U W U^T)^-1 U W Y^T`` and extracts ``A, B, C, D`` by
    :func:`estimators.subspace_core.extract_model` (eigendecomposition of ``Xi``, shift
    invariance for ``A``, least squares without initial state for ``B, D``).

    Parameters
    ----------
    u : numpy.ndarray
        Inputs, shape (N, m) (a 1-D array is one input).
    y : numpy.ndarray
        Outputs, shape (N, l).
    n : int
        Model order, ``1 <= n <= l (block_rows - 1)``.
    block_rows : int
        Number of block rows ``i >= 2`` of the Hankel matrices.
    weights : numpy.ndarray, optional
        Per-column weights of the Hankel data, shape (N - block_rows + 1,), finite and >= 0
        (forgetting: ``beta^age``); None means equal weights.
    feedthrough : bool
        Estimate ``D``; False forces ``D = 0`` (strictly proper systems such as the EDWM).
    row_beta : float, optional
        CFF-SIR block-row weighting factor in (0, 1]; None means no block-row weighting.
    dt : float, optional
        Sample time [s], stored on the result.
    rcond_tol : float
        Smallest accepted reciprocal condition number of ``U W U^T``.

    Returns
    -------
    StateSpaceModel
        ``A, B, C, D, dt`` and the singular values of ``Xi``.

    Raises
    ------
    ValueError
        On wrong shapes, non-finite samples, bad ``n``/``block_rows``/``weights``.
    InsufficientExcitationError
        If ``U W U^T`` is singular (input not persistently exciting).
    ModelExtractionError
        If ``Xi`` has fewer than ``n`` significant singular values.
    """
    for name, value in (("n", n), ("block_rows", block_rows)):
        if isinstance(value, (bool, np.bool_)):  # True is an int to Python: was taken as 1
            raise ValueError(f"{name} must be an integer, got {value!r}")
    for name, x in (("u", u), ("y", y)):
        if np.iscomplexobj(x):  # was: cast to its real part, with a warning only
            raise ValueError(
                f"{name} is complex ({np.asarray(x).dtype}); n4sid identifies a real system from real samples"
            )
    u2, y2 = check_io_arrays(u, y)
    N, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    check_orders(n, block_rows, l)
    ncol = N - block_rows + 1
    need = m * block_rows + n
    if ncol < need:
        raise ValueError(
            f"too few samples: {N} samples give {ncol} Hankel columns, need at least "
            f"m*block_rows + n = {need} (i.e. N >= {need + block_rows - 1})"
        )
    d = (m + l) * block_rows
    check_memory(
        8 * (3 * ncol * d + 4 * d * d),
        f"block_rows={block_rows} with N={N} samples",
        "the block Hankel data and its moments",
    )
    w = None
    if weights is not None:
        w = np.asarray(weights, dtype=float)
        if w.shape != (ncol,):
            raise ValueError(f"weights must have shape ({ncol},) (one per Hankel column), got {w.shape}")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and >= 0")
    if row_beta is not None:
        check_beta(row_beta, "row_beta")
    with np.errstate(over="ignore", invalid="ignore"):
        M = hankel_moments(u2, y2, block_rows, w, row_beta)
    mi = m * block_rows
    _check_moments_finite(M, u2, y2)
    comp = compression_from_moments(M, mi, rcond_tol)
    _check_moments_finite(comp.Xi, u2, y2)
    return extract_model(
        comp.Xi,
        comp.H,
        n,
        m,
        l,
        block_rows,
        row_beta=row_beta,
        feedthrough=feedthrough,
        dt=dt,
        ref_energy=float(np.trace(M[mi:, mi:])),
    ).model


def _check_moments_finite(M: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
    """ValueError when the moments of finite ``u``, ``y`` overflowed float64."""
    if not np.isfinite(M).all():
        raise ValueError(
            f"u and y are too large for float64 (largest |u| = {np.max(np.abs(u)):.3g}, "
            f"|y| = {np.max(np.abs(y)):.3g}): their Hankel moments overflow; scale the data "
            "(the identified eigenvalues do not depend on the scaling)"
        )


from .recursive import RecursiveN4SID  # noqa: E402  (re-export)
