"""Structured model extraction: the states are measured (``C = I``), so the model is a regression.

When every state is an output (``y = x``, as the EDWM's ``[i, w]``), the state-space model
``x[t+1] = A x[t] + B u[t]`` is linear in ``[A B]`` and needs no subspace step: the state
sequence of N4SID is known. Its least-squares fit needs the moments of consecutive samples,
``sum w y[t+1] y[t]^T``, ``sum w y[t+1] u[t]^T``, ``sum w [y; u][t] [y; u][t]^T``, and these are
blocks of the weighted moment matrix of the Hankel columns that the recursive identifiers
compress (:mod:`estimators.recursive`): column ``k`` holds ``u_r = u[k+r]`` and ``y_r = y[k+r]``
for the block rows ``r = 0 .. i-1``, so the pair of block rows ``(r, r+1)`` gives one copy of
the regression over the represented columns. With ``x_r = [y_r; u_r]``, the moment matrix
``M = sum_k w_k phi_k phi_k^T`` (block-row weighting of CFF-SIR undone) and the sums over
``r = 0 .. i-2``,

.. math::

    \\Big(\\sum_r R_{xx}(r)\\Big) [A\\; B]^T = \\sum_r R_{xy}(r), \\qquad
    R_{xx}(r) = \\sum_k w_k x_{r,k} x_{r,k}^T, \\quad R_{xy}(r) = \\sum_k w_k x_{r,k} y_{r+1,k}^T

i.e. weighted least squares of ``y[t+1]`` on ``[y[t]; u[t]]`` over the samples the window,
forgetting and correction of the recursion represent.

**Bias compensation** (``noise_var``). Measured with white noise, ``x_r = x_r^o + v_r`` with
``E v v^T = Sigma = diag(sigma^2)``, least squares is biased (errors in variables): the
regressors' moments hold ``W Sigma`` per block-row pair besides the noise-free ones
(``W = sum_k w_k``, the total column weight), while ``R_xy`` has no noise term (the noise of
``y_(r+1)`` is independent of ``x_r``). For ``W -> inf``,
``[A B]^T_LS -> (R^o + Sigma)^-1 R^o [A B]^T``; subtracting the noise moments,

.. math::

    \\Big(\\sum_r R_{xx}(r) - (i - 1) W \\Sigma\\Big) [A\\; B]^T = \\sum_r R_{xy}(r)

is consistent (bias-compensated least squares). It needs the noise variances (known sensor
noise, or estimated from data) and white noise: after a low-pass the noise is coloured and
``R_xy`` has a noise term too. It is solved after a Jacobi scaling;
a condition number of the scaled normal matrix above ``1 / rcond_tol`` is a failure (the data do
not determine the model). The routine itself is
:func:`estimators._structured_kernels.structured_fit` (one implementation, compiled by numba
when available, :mod:`estimators._jit`).

Why not recover ``U W U^T`` from the swept matrix: the recursion keeps ``P = (U W U^T)^-1``, and
inverting it multiplies the recursion's rounding by the condition number of ``U W U^T``, which a
low-pass prefilter raises to 1e7-1e9 on the EDWM data; the identifiers therefore keep ``M``
itself (an add and, in a window, a remove of ``w phi phi^T`` per column, refreshed exactly from
the stored window with ``S``).

:func:`structured_ls` is the batch twin: the same fit from the Hankel data of whole arrays.

Example
-------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> A = np.array([[0.9, 0.2], [-0.1, 0.8]]); B = np.array([[1.0, 0.0], [0.5, 1.0]])
>>> u = rng.standard_normal((300, 2)); x = np.zeros(2); y = np.empty((300, 2))
>>> for t in range(300):
...     y[t] = x; x = A @ x + B @ u[t]
>>> m = structured_ls(u, y)
>>> bool(np.allclose(m.A, A) and np.allclose(m.B, B))
True
"""

from __future__ import annotations

import numpy as np

from . import _jit
from .errors import ModelExtractionError
from .statespace import StateSpaceModel
from .subspace_core import RCOND_TOL, block_row_weights, hankel_moments
from .validation import check_beta, check_io_arrays, check_orders

__all__ = ["structured_ls", "structured_from_moments"]


def structured_from_moments(
    M: np.ndarray,
    m: int,
    l: int,  # noqa: E741
    block_rows: int,
    row_beta: float | None = None,
    dt: float | None = None,
    rcond_tol: float = RCOND_TOL,
    noise_var: np.ndarray | None = None,
    total_weight: float | None = None,
) -> StateSpaceModel:
    """Model ``(A, B, C = I, D = 0)`` from the weighted Hankel moment matrix ``M``.

    Parameters
    ----------
    M : numpy.ndarray
        ``sum_k w_k phi_k phi_k^T`` of the (block-row weighted) Hankel columns, shape
        ``(m i + l i, m i + l i)``, inputs first (:func:`estimators.subspace_core.moments`).
    row_beta : float, optional
        Block-row weighting factor the columns carry (CFF-SIR); it is undone.
    noise_var : numpy.ndarray, optional
        Variances of white noise on the ``m`` inputs, then the ``l`` outputs (the data's units
        squared): bias compensation (module docstring), with ``total_weight`` ``W``.

    Raises
    ------
    ModelExtractionError
        If the normal equations are singular or worse conditioned than ``1 / rcond_tol``.
    """
    i = int(block_rows)
    mi = m * i
    wts = np.concatenate([block_row_weights(row_beta, i, m), block_row_weights(row_beta, i, l)])
    M = np.array(M, dtype=float, order="C")  # a writeable C copy: the kernel's argument type
    if M.shape != (mi + l * i, mi + l * i):
        raise ValueError(f"M must have shape {(mi + l * i,) * 2}, got {M.shape}")
    comp = np.zeros(l + m)
    if noise_var is not None:
        nv = np.asarray(noise_var, dtype=float).reshape(-1)
        if nv.shape != (m + l,) or total_weight is None:
            raise ValueError(
                f"noise_var must have {m + l} values (inputs, then outputs) and total_weight must be given"
            )
        comp[:l] = (i - 1) * float(total_weight) * nv[m:]
        comp[l:] = (i - 1) * float(total_weight) * nv[:m]
    ok, A, B, cond = _jit.kernels().structured_fit(M, mi, l, m, i, wts, float(rcond_tol), comp)
    if not ok:
        raise ModelExtractionError(
            "structured extraction: the normal equations of x+ = A x + B u are singular "
            f"(condition {cond:.3g} of the scaled [x; u] moments)"
        )
    return StateSpaceModel(A, B, np.eye(l), np.zeros((l, m)), dt)


def structured_ls(
    u: np.ndarray,
    y: np.ndarray,
    block_rows: int = 2,
    weights: np.ndarray | None = None,
    *,
    row_beta: float | None = None,
    dt: float | None = None,
    rcond_tol: float = RCOND_TOL,
    noise_var: np.ndarray | None = None,
) -> StateSpaceModel:
    """Batch structured fit of ``x+ = A x + B u`` with ``y = x`` from whole arrays.

    The batch twin of :class:`estimators.recursive.RecursiveN4SID` with
    ``extraction="structured"``: the same model from the Hankel columns of ``u`` (N, m) and
    ``y`` (N, l) with column weights ``weights`` (N - block_rows + 1,) and block-row weighting
    ``row_beta``. With ``block_rows = 2`` and no weights it is ordinary least squares of
    ``y[t+1]`` on ``[y[t]; u[t]]``; with ``noise_var`` (m + l variances, inputs first) the
    bias-compensated fit (module docstring).

    Raises
    ------
    ValueError
        Bad shapes, non-finite samples, ``block_rows < 2``, wrong weights.
    ModelExtractionError
        Singular or ill-conditioned normal equations.
    """
    u2, y2 = check_io_arrays(u, y)
    N, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    check_orders(l, block_rows, l)
    ncol = N - block_rows + 1
    if ncol < l + m:
        raise ValueError(f"too few samples: {N} give {ncol} Hankel columns, need >= {l + m}")
    w = None
    if weights is not None:
        w = np.asarray(weights, dtype=float)
        if w.shape != (ncol,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"weights must be {ncol} finite values >= 0 (one per column)")
    if row_beta is not None:
        check_beta(row_beta, "row_beta")
    M = hankel_moments(u2, y2, block_rows, w, row_beta)
    W = float(ncol if w is None else np.sum(w))
    return structured_from_moments(M, m, l, block_rows, row_beta, dt, rcond_tol, noise_var, W)
