"""How close an identified EDWM is to a reference model, and how well it predicts.

For an identified discrete model ``x[t+1] = A x[t] + B_U U[t] + B_F Fx[t]`` in physical
coordinates (``x = [i, w]``, ``C = I``) and a reference ``(Ad, Bd, Dd)`` (the plant's exact ZOH
model), :func:`identification_quality` gives

* the eigenvalues of both, paired by the closest permutation, and the largest distance;
* the force columns and their ratios, entry by entry: the wheel-speed entry ``B_F[w] / Dd[w]``
  is the one through which the observer reads Fx (its static gain multiplies an error of it),
  1 is right;
* the one-step prediction error of both models on given data (a held-out run):
  ``e[t+1] = y[t+1] - A y[t] - B_U U[t] - B_F Fx[t]``, RMS per output [A], [rad/s], over the
  samples whose successor is in the same run. The reference's error is what the data's sensors
  and the plant's unmodelled dynamics leave; the identified model's is above it by what it
  misses.

Example
-------
>>> import numpy as np
>>> from estimators.edwm import EDWMParams, discretize
>>> d = discretize(EDWMParams(), 1e-3)
>>> q = identification_quality(d.Ad, np.hstack([d.Bd, d.Dd]), (d.Ad, d.Bd, d.Dd))
>>> q["force_ratio"], q["eigenvalue_distance"]
([1.0, 1.0], 0.0)
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["identification_quality"]


def _paired(est: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, float]:
    best, dist = est, math.inf
    for perm in itertools.permutations(range(len(est))):
        e = est[list(perm)]
        d = float(np.max(np.abs(e - ref)))
        if d < dist:
            best, dist = e, d
    return best, dist


def _sorted_eig(A: np.ndarray) -> np.ndarray:
    ev = np.linalg.eigvals(A)
    return ev[np.lexsort((ev.imag, ev.real))]


def identification_quality(
    A: np.ndarray,
    B: np.ndarray,
    reference: tuple[np.ndarray, np.ndarray, np.ndarray],
    data: Sequence[np.ndarray] | None = None,
    segments: np.ndarray | None = None,
) -> dict[str, Any]:
    """Identified model ``(A, B = [B_U, B_F])`` against ``reference = (Ad, Bd, Dd)``.

    Parameters
    ----------
    A : numpy.ndarray
        Identified ``A`` (2, 2), physical coordinates.
    B : numpy.ndarray
        Identified ``[B_U, B_F]`` (2, 2).
    reference : tuple
        ``(Ad (2, 2), Bd (2,) or (2, 1), Dd (2,) or (2, 1))`` of the reference model.
    data : sequence of 4 arrays, optional
        ``(U [V], Fx [N], i [A], w [rad/s])`` of equal length (the force as the identifier was
        given it, e.g. midpoint-aligned); None: no prediction error.
    segments : numpy.ndarray, optional
        Run label per sample: no prediction spans the start of a run.

    Returns
    -------
    dict
        JSON-able: ``eigenvalues_re/_im`` (identified, paired with the reference's),
        ``reference_eigenvalues_re/_im``, ``eigenvalue_distance`` (largest paired distance),
        ``force_column`` and ``reference_force_column`` ([i, w] entries), ``force_ratio``
        (identified / reference, per entry) and, with ``data``, ``prediction_rmse`` and
        ``reference_prediction_rmse`` ([i [A], w [rad/s]]) and ``prediction_samples``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Ad, Bd, Dd = (np.asarray(x, dtype=float) for x in reference)
    Bd, Dd = Bd.reshape(2), Dd.reshape(2)
    ref_ev = _sorted_eig(Ad)
    est_ev, dist = _paired(_sorted_eig(A), ref_ev)
    out: dict[str, Any] = {
        "eigenvalues_re": est_ev.real.tolist(),
        "eigenvalues_im": est_ev.imag.tolist(),
        "reference_eigenvalues_re": ref_ev.real.tolist(),
        "reference_eigenvalues_im": ref_ev.imag.tolist(),
        "eigenvalue_distance": dist,
        "force_column": B[:, 1].tolist(),
        "reference_force_column": Dd.tolist(),
        "force_ratio": [float(B[k, 1] / Dd[k]) if Dd[k] != 0 else math.nan for k in range(2)],
    }
    if data is not None:
        U, F, i, w = (np.asarray(x, dtype=float).reshape(-1) for x in data)
        y = np.column_stack([i, w])
        ok = np.ones(len(U) - 1, dtype=bool)
        if segments is not None:
            seg = np.asarray(segments).reshape(-1)
            ok = seg[1:] == seg[:-1]
        yk, yn = y[:-1][ok], y[1:][ok]
        for key, (AA, bu, bf) in (
            ("prediction_rmse", (A, B[:, 0], B[:, 1])),
            ("reference_prediction_rmse", (Ad, Bd, Dd)),
        ):
            pred = yk @ AA.T + np.outer(U[:-1][ok], bu) + np.outer(F[:-1][ok], bf)
            out[key] = np.sqrt(np.mean((yn - pred) ** 2, axis=0)).tolist()
        out["prediction_samples"] = int(ok.sum())
    return out
