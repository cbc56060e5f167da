"""Identification cells: dynamometer data with measured Fx, the fair tuning procedure, and the
eigenvalue tracks.

Procedure of one identification cell (one disturbance case):

1. Collect the data in lockstep (:func:`testbench.loop.simulate`): every run (segment) of the
   identification scenario from standstill, with sensors and the case's disturbance on the
   voltage, current, wheel speed and on the dynamometer's measured force.
2. Choose the hyperparameters of every method by the same procedure and the same budget
   (``[tuning]`` of the campaign; ``docs/runs.md``): the last run is held out; for every grid
   point the method is fitted on the other runs (the identifier runs over them with the measured
   force, ``estimators.pipeline.identify``), then run as in validation on the held-out run
   (``update(U, i, w)``, no force given) and scored by the ``[tuning].metric`` of its estimate
   against the *measured* force of that run (the only force a real bench has). The point with
   the lowest score wins (ties: the first in grid order). Validation runs are never used.
3. The winning fit (the identification on the training runs that was scored: its model, and
   the identifier's state for online adaptation) is what the validation cells use, so the model
   validated is exactly the model that won the tuning. The identification cell hands these
   fits to its validation cells (``ident_spec["fits"]``); after ``--resume`` they are recomputed
   from the training data and the chosen point (the identification is deterministic).
4. Eigenvalue tracks: every subspace method with its chosen point runs over all identification
   runs (``identify`` on the whole record); its identified eigenvalues every ``eig_every``
   samples (and, for the model-based methods, their fixed model's eigenvalues) are paired with
   the plant's true discrete eigenvalues, computed from its winding resistance ``R`` at that
   sample and the plant's own EDWM parameters (those of its variant: a deviated plant's true
   eigenvalues are not the nominal model's; :func:`estimators.edwm.discrete_eigenvalues`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from estimators.edwm import EDWMParams, discrete_eigenvalues, discretize
from estimators.quality import identification_quality
from estimators.pipeline import IDENTIFIED_METHODS

from ..loop import CellError
from .methods import build_estimator, fit_identification, split_hyper

__all__ = ["measured_data", "tune_and_fit", "eigen_tracks"]


def measured_data(traces: pd.DataFrame, mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Identification arrays (measured U, Fx, i, w) of the rows ``mask`` of the traces."""
    sel = slice(None) if mask is None else mask
    return {
        "U": traces["U_FL"].to_numpy()[sel],
        "Fx": traces["fx_meas_FL"].to_numpy()[sel],
        "i": traces["i_FL"].to_numpy()[sel],
        "w": traces["w_FL"].to_numpy()[sel],
        "segment": traces["segment"].to_numpy()[sel],  # runs from standstill: breaks
    }


def _score(fx: np.ndarray, ref: np.ndarray, metric: str) -> float:
    e = fx - ref
    if metric == "mae":
        return float(np.mean(np.abs(e)))
    if metric == "mse":
        return float(np.mean(e * e))
    if metric == "max_abs":
        return float(np.max(np.abs(e)))
    return float(np.sqrt(np.mean(e * e)))


def _run_estimator(est: Any, data: Mapping[str, np.ndarray]) -> np.ndarray:
    """``est.update`` over the samples of ``data``, given Python floats as in the loop."""
    update = est.update
    return np.array([update(U, i, w) for U, i, w in zip(data["U"].tolist(), data["i"].tolist(),
                                                          data["w"].tolist())], dtype=float)


def tune_and_fit(
    traces: pd.DataFrame,
    methods: tuple[str, ...],
    grids: Mapping[str, list[dict[str, Any]]],
    metric: str,
    Ts: float,
    params: EDWMParams,
    progress: Callable[[int], None] | None = None,
    truth_params: EDWMParams | None = None,
) -> tuple[dict[str, Any], dict[str, Any], dict[str, np.ndarray], dict[str, str]]:
    """Steps 2 and 3 of the module docstring.

    ``truth_params``: the plant's own EDWM parameters (default ``params``), the reference of
    the identification quality (their exact ZOH model at the training runs' mean resistance).

    Returns
    -------
    tuning : dict
        Per method: ``chosen`` (the point), ``scores`` (one per point, None if it failed),
        ``errors`` (message per failed point), ``points``, and for identified methods ``model``
        (the winning identified ``A``, ``B_U``, ``B_Fx`` and eigenvalues) and ``quality``
        (:func:`estimators.quality.identification_quality` of that model against the plant's,
        with its one-step prediction error on the held-out run, and ``reference_R``, the mean
        and range of the winding resistance [Ohm] over the training runs).
    fits : dict
        Per method: ``{"identification": IdentificationResult or None, "est_kw": dict}`` for
        the validation cells.
    heldout : dict
        Per method: the chosen point's Fx estimate on the held-out run [N].
    failed : dict
        Methods of which every grid point failed -> message (they are absent from ``fits``).

    Raises
    ------
    CellError
        If every method failed.
    """
    seg = traces["segment"].to_numpy()
    last = int(seg.max())
    train_mask = seg < last
    held_mask = seg == last
    train = measured_data(traces, train_mask)
    held = measured_data(traces, held_mask)
    R_train = traces["R_FL"].to_numpy()[train_mask]
    reference = discretize((truth_params or params).with_R(float(np.mean(R_train))), Ts)
    scored = traces["scored"].to_numpy(dtype=bool)[held_mask]
    tuning: dict[str, Any] = {}
    fits: dict[str, Any] = {}
    heldout: dict[str, np.ndarray] = {}
    failed: dict[str, str] = {}
    for m in methods:
        points = grids[m]
        scores: list[float | None] = []
        errors: dict[int, str] = {}
        best_fit: Any = None
        best_fx: np.ndarray | None = None
        best: int | None = None
        cache: dict[str, Any] = {}  # points differing only in observer keywords share a fit
        for n, point in enumerate(points):
            ident_kw, est_kw = split_hyper(m, point)
            key = repr(sorted(ident_kw.items()))
            try:
                if key not in cache:
                    try:
                        cache[key] = fit_identification(m, train, Ts, ident_kw)
                    except Exception as exc:
                        cache[key] = exc
                fit = cache[key]
                if isinstance(fit, Exception):
                    raise fit
                est = build_estimator(m, Ts, params, fit, est_kw)
                fx = _run_estimator(est, held)
                s = _score(fx[scored], held["Fx"][scored], metric)
                if not math.isfinite(s):
                    raise FloatingPointError("non-finite estimate on the held-out run")
                scores.append(s)
                if best is None or s < scores[best]:
                    best, best_fit, best_fx = n, fit, fx
            except Exception as exc:  # a failing point is recorded, the others compete
                scores.append(None)
                errors[n] = f"{type(exc).__name__}: {exc}"
            if progress is not None:
                progress(0)
        tuning[m] = {"points": points, "scores": scores, "errors": errors,
                     "chosen": None if best is None else points[best], "chosen_index": best}
        if best is None:
            failed[m] = "every grid point failed: " + "; ".join(
                f"point {n}: {e}" for n, e in errors.items()
            )
            continue
        if best_fit is not None:
            align = split_hyper(m, points[best])[0].get("fx_alignment", "zoh")
            tuning[m].update(_winner_record(best_fit.model, reference, R_train, held, align))
            best_fit = copy.copy(best_fit)  # the cached fit may be shared by other points
            best_fit.eigenvalue_track = np.empty((0, 2), dtype=complex)  # not needed downstream
        fits[m] = {"identification": best_fit, "est_kw": split_hyper(m, points[best])[1]}
        heldout[m] = best_fx
    if len(failed) == len(methods):
        raise CellError("tuning failed for every method: " + "; ".join(f"{m}: {e}" for m, e in failed.items()))
    return tuning, fits, heldout, failed


def _winner_record(model: Any, reference: Any, R_train: np.ndarray,
                   held: Mapping[str, np.ndarray], fx_alignment: str) -> dict[str, Any]:
    """``model`` (the winning identified model, physical coordinates, C = I) and ``quality``
    (against the plant's, :func:`estimators.quality.identification_quality`) of ``tuning.json``."""
    ev = np.linalg.eigvals(model.A)
    F = held["Fx"]
    if fx_alignment == "midpoint":  # the force as the identifier was given it
        F = np.concatenate([0.5 * (F[:-1] + F[1:]), F[-1:]])
    q = identification_quality(model.A, model.B, (reference.Ad, reference.Bd, reference.Dd),
                               (held["U"], F, held["i"], held["w"]))
    q["reference_R"] = {"mean": float(np.mean(R_train)), "min": float(np.min(R_train)),
                        "max": float(np.max(R_train))}
    return {"model": {"A": model.A.tolist(), "B_U": model.B[:, 0].tolist(),
                      "B_Fx": model.B[:, 1].tolist(), "eigenvalues_re": ev.real.tolist(),
                      "eigenvalues_im": ev.imag.tolist()},
            "quality": q}


def eigen_tracks(
    traces: pd.DataFrame,
    methods: tuple[str, ...],
    fits: Mapping[str, Any],
    params: EDWMParams,
    true_params: EDWMParams,
    Ts: float,
    every: int,
    cell_id: str,
    chosen_ident: Mapping[str, Mapping[str, Any]],
    track_errors: dict[str, str],
) -> pd.DataFrame:
    """Step 4: long table cell_id, t, method, wheel, k, eig_re, eig_im, true_re, true_im, scored.

    ``params`` are the nominal parameters the model-based methods were given (their fixed
    model's eigenvalues), ``true_params`` the plant's own (the true eigenvalues, with its winding
    resistance at each sample); ``chosen_ident`` gives the identifier keywords of each subspace
    method's chosen point; methods whose whole-record identification fails are skipped and
    reported in ``track_errors``.
    """
    n = len(traces)
    idx = np.arange(every - 1, n, every)
    t = traces["t"].to_numpy()[idx]
    scored = traces["scored"].to_numpy(dtype=bool)[idx]
    R = traces["R_FL"].to_numpy()[idx]
    true = discrete_eigenvalues(true_params, Ts, R=R)  # (T, 2): the plant's own, at its R(t)
    frames = []
    full = measured_data(traces)
    for m in methods:
        if m not in fits:
            continue
        fit = fits[m]["identification"]
        if m in IDENTIFIED_METHODS:
            try:
                est = fit_identification(m, full, Ts, chosen_ident[m]).eigenvalue_track[idx]
            except Exception as exc:  # recorded; the other tracks go on
                track_errors[m] = f"{type(exc).__name__}: {exc}"
                continue
        else:
            model_est = build_estimator(m, Ts, params, fit, fits[m]["est_kw"])
            ev = model_est.eigenvalues()
            if ev is None:
                continue
            est = np.tile(np.asarray(ev, dtype=complex)[:2], (idx.size, 1))
        # pair each estimate with the true eigenvalues (closest permutation of two)
        direct = np.abs(est[:, 0] - true[:, 0]) + np.abs(est[:, 1] - true[:, 1])
        swapped = np.abs(est[:, 1] - true[:, 0]) + np.abs(est[:, 0] - true[:, 1])
        sw = swapped < direct
        paired = est.copy()
        paired[sw] = est[sw][:, ::-1]
        for k in range(2):
            frames.append(
                pd.DataFrame(
                    {
                        "cell_id": cell_id,
                        "t": t,
                        "method": m,
                        "wheel": "FL",
                        "k": k,
                        "eig_re": paired[:, k].real,
                        "eig_im": paired[:, k].imag,
                        "true_re": true[:, k].real,
                        "true_im": true[:, k].imag,
                        "scored": scored & np.isfinite(paired[:, k].real),
                    }
                )
            )
    if not frames:
        return pd.DataFrame(columns=["cell_id", "t", "method", "wheel", "k", "eig_re", "eig_im",
                                     "true_re", "true_im", "scored"])
    return pd.concat(frames, ignore_index=True).sort_values(["method", "t", "k"], kind="stable").reset_index(drop=True)
