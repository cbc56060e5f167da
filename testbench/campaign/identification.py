"""Identification cells: dynamometer data with measured Fx, the fair tuning procedure, and the
eigenvalue tracks.

Procedure of one identification cell (one disturbance case):

1. Collect the data in lockstep (:func:`testbench.sim.loop.simulate`): every run (segment) of the
   identification scenario from standstill, with sensors and the case's disturbance on the
   voltage, current, wheel speed and on the dynamometer's measured force.
2. Choose the hyperparameters of every method by the same procedure and the same budget
   (``[tuning]`` of the campaign; ``docs/runs.md``): the last run is held out; the tuner
   (:mod:`testbench.campaign.tuner`) searches the method's knobs over their ranges
   (:mod:`testbench.campaign.search_space`); for every point it tries, the method is fitted on
   the other runs (the identifier runs over them with the measured force,
   ``estimators.pipeline.identify``; one fit per identifier setting, shared by the points that
   differ in the observer's knobs only), then run as in validation on the held-out run
   (``update(U, i, w)``, no force given) and scored by the ``[tuning].metric`` of its estimate
   against the *measured* force of that run (the only force a real bench has). The point with
   the lowest score wins (ties: the first tried). Validation runs are never used.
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
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import pandas as pd

from estimators.batch import run_samples
from estimators.edwm import EDWMParams, discrete_eigenvalues, discretize
from estimators.noise import residual_noise_std
from estimators.quality import identification_quality
from estimators.registry import IDENTIFIED_METHODS

from ..rundir.records import MethodTuning
from ..sim.loop import CellError
from .methods import build_estimator, fit_identification, split_hyper
from .search_space import check_space, hyperparameters, is_identifier_knob, space_record
from .tuner import tune, tuner_seed

__all__ = ["measured_data", "tune_and_fit", "TuneResult", "tuning_record", "TrackSetup", "eigen_tracks"]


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
    """``est.update`` over the samples of ``data``, as in the loop (a filter on a fixed model in
    one compiled loop, bit for bit the same: :func:`estimators.batch.run_samples`)."""
    return run_samples(est, data["U"], data["i"], data["w"])


def _online_track(build: Callable[[], Any], data: Mapping[str, np.ndarray], idx: np.ndarray) -> np.ndarray:
    """Eigenvalues (T, 2) at the samples ``idx`` of a model-based estimator that adapts its model
    online (``pio_adapt``), run over ``data`` as the loop runs it: built afresh at the start of
    every segment (a run from standstill)."""
    out = np.full((idx.size, 2), np.nan, dtype=complex)
    want = np.zeros(len(data["U"]), dtype=bool)
    want[idx] = True
    pos = np.cumsum(want) - 1
    seg = data.get("segment")
    est = None
    for k, (U, i, w) in enumerate(zip(data["U"].tolist(), data["i"].tolist(), data["w"].tolist())):
        if est is None or (seg is not None and k > 0 and seg[k] != seg[k - 1]):
            est = build()
        est.update(U, i, w)
        if want[k]:
            out[pos[k]] = np.asarray(est.eigenvalues(), dtype=complex)[:2]
    return out


def tune_and_fit(
    traces: pd.DataFrame,
    methods: tuple[str, ...],
    spaces: Mapping[str, Mapping[str, Any]],
    metric: str,
    Ts: float,
    params: EDWMParams,
    progress: Callable[[int], None] | None = None,
    truth_params: EDWMParams | None = None,
    budget: int = 1,
    seed: int = 0,
) -> TuneResult:
    """Steps 2 and 3 of the module docstring.

    ``spaces``: per method ``{"space": {knob: {"low", "high", "scale", "integer"}}, "fixed":
    {keyword: value}}`` (:mod:`testbench.campaign.search_space`); every method is searched by
    :func:`testbench.campaign.tuner.tune` with at most ``budget`` evaluations, its Sobol start
    seeded from ``seed`` (the cell's) and the method (:func:`~testbench.campaign.tuner.tuner_seed`).
    A fixed ``meas_std = "from_data"`` (Kalman filter) is replaced by the measurement noise
    estimated from the training runs (:func:`estimators.noise.residual_noise_std` on the nominal
    model). ``truth_params``: the plant's own EDWM parameters (default ``params``), the reference
    of the identification quality (their exact ZOH model at the training runs' mean resistance).

    Returns
    -------
    TuneResult
        With these attributes:
    tuning : dict method -> testbench.rundir.MethodTuning
        Per method, the tuning record: ``space`` (the ranges searched and why they end there),
        ``fixed``, ``budget``, ``seed``, ``evaluations``, ``trials`` (every point tried: its
        knob values, score, stage and error), ``points`` and ``scores`` (the hyperparameter
        point and score of every trial, None if it failed), ``errors`` (message per failed
        trial), ``chosen`` (the point), ``chosen_index``, ``chosen_knobs``, ``at_edge`` (per
        knob ``"low"``, ``"high"`` or False), ``meas_std`` (when estimated from data), and for
        identified methods ``model`` (the winning identified ``A``, ``B_U``, ``B_Fx`` and
        eigenvalues) and ``quality`` (:func:`estimators.quality.identification_quality` of that
        model against the plant's, with its one-step prediction error on the held-out run, and
        ``reference_R``, the mean and range of the winding resistance [Ohm] over the training
        runs).
    fits : dict
        Per method: ``{"identification": IdentificationResult or None, "est_kw": dict}`` for
        the validation cells.
    heldout : dict
        Per method: the chosen point's Fx estimate on the held-out run [N].
    failed : dict
        Methods of which every trial failed -> message (they are absent from ``fits``).

    Raises
    ------
    CellError
        If every method failed.
    """
    seg = traces["segment"].to_numpy()
    last = int(seg.max())
    train_mask = seg < last
    held_mask = seg == last
    R_train = traces["R_FL"].to_numpy()[train_mask]
    data = _TuningData(
        train=measured_data(traces, train_mask),
        held=measured_data(traces, held_mask),
        scored=traces["scored"].to_numpy(dtype=bool)[held_mask],
        metric=metric,
        Ts=Ts,
        params=params,
        progress=progress,
    )
    reference = discretize((truth_params or params).with_R(float(np.mean(R_train))), Ts)
    tuning: dict[str, Any] = {}
    fits: dict[str, Any] = {}
    heldout: dict[str, np.ndarray] = {}
    failed: dict[str, str] = {}
    for m in methods:
        try:
            record, best = _tune_method(m, spaces.get(m, {}), data, budget, seed)
        except ValueError as exc:  # the measurement noise could not be estimated
            failed[m] = str(exc)
            tuning[m] = {"points": [], "scores": [], "errors": {}, "chosen": None, "chosen_index": None}
            continue
        tuning[m] = record
        n_best = record["chosen_index"]
        if n_best is None:
            failed[m] = "every tuning point failed: " + "; ".join(
                f"point {n}: {e}" for n, e in record["errors"].items()
            )
            continue
        best_fit = best["fit"]
        if best_fit is not None:
            align = split_hyper(m, record["chosen"])[0].get("fx_alignment", "zoh")
            tuning[m].update(_winner_record(best_fit.model, reference, R_train, data.held, align))
            best_fit = copy.copy(best_fit)  # the cached fit may be shared by other points
            best_fit.eigenvalue_track = np.empty((0, 2), dtype=complex)  # not needed downstream
        fits[m] = {"identification": best_fit, "est_kw": split_hyper(m, record["chosen"])[1]}
        heldout[m] = best["fx"]
    if len(failed) == len(methods):
        raise CellError("tuning failed for every method: " + "; ".join(f"{m}: {e}" for m, e in failed.items()))
    records = {m: MethodTuning.from_json(r, f"tuning record of {m}") for m, r in tuning.items()}
    return TuneResult(records, fits, heldout, failed)


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune_and_fit` returns: per method its tuning record (``tuning.json``), the
    winning fit for the validation cells, the chosen point's Fx estimate on the held-out run [N],
    and the methods of which every trial failed (-> why)."""

    tuning: dict[str, MethodTuning]
    fits: dict[str, Any]
    heldout: dict[str, np.ndarray]
    failed: dict[str, str]


@dataclass(frozen=True)
class _TuningData:
    """What every method's tuning shares: the training and held-out runs and how to score."""

    train: Mapping[str, np.ndarray]
    held: Mapping[str, np.ndarray]
    scored: np.ndarray
    metric: str
    Ts: float
    params: EDWMParams
    progress: Callable[[int], None] | None


def _tune_method(
    m: str, spec: Mapping[str, Any], data: _TuningData, budget: int, seed: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One method's search: (its tuning record, ``{"score", "fit", "fx", "point"}`` of the best
    point, empty if every point failed).

    Raises
    ------
    ValueError
        ``meas_std = "from_data"`` and the training runs do not give a noise estimate.
    """
    knobs = check_space(m, spec.get("space", {}))
    fixed = dict(spec.get("fixed", {}))
    record: dict[str, Any] = {}
    if fixed.get("meas_std") == "from_data":
        try:
            fixed["meas_std"] = _measurement_noise(data.train, data.params, data.Ts)
        except ValueError as exc:
            raise ValueError(f"measurement noise from the training runs: {exc}") from None
        record["meas_std"] = list(fixed["meas_std"])
    cache: dict[str, Any] = {}  # points with the same identifier keywords share a fit
    points: list[dict[str, Any]] = []
    best: dict[str, Any] = {}

    def objective(values: dict[str, Any]) -> float:
        point = hyperparameters(m, values, fixed, data.Ts)
        points.append(point)
        if data.progress is not None:
            data.progress(0)
        ident_kw, est_kw = split_hyper(m, point)
        key = repr(sorted(ident_kw.items()))
        if key not in cache:
            try:
                cache[key] = fit_identification(m, data.train, data.Ts, ident_kw)
            except Exception as exc:
                cache[key] = exc
        fit = cache[key]
        if isinstance(fit, Exception):
            raise fit
        est = build_estimator(m, data.Ts, data.params, fit, est_kw)
        fx = _run_estimator(est, data.held)
        s = _score(fx[data.scored], data.held["Fx"][data.scored], data.metric)
        if not math.isfinite(s):
            raise FloatingPointError("non-finite estimate on the held-out run")
        if not best or s < best["score"]:  # the tuner's rule: strictly lower wins
            best.update(score=s, fit=fit, fx=fx, point=point)
        return s

    result = tune(knobs, objective, budget, tuner_seed(seed, m), [k for k in knobs if is_identifier_knob(m, k)])
    n_best = result.best
    record.update(
        {
            "space": space_record(knobs),
            "fixed": fixed,
            "budget": budget,
            "seed": result.seed,
            "evaluations": len(result.trials),
            "trials": [
                {"knobs": t.values, "score": t.score, "stage": t.stage, "error": t.error} for t in result.trials
            ],
            "points": points,
            "scores": [t.score for t in result.trials],
            "errors": {n: t.error for n, t in enumerate(result.trials) if t.error is not None},
            "chosen": None if n_best is None else points[n_best],
            "chosen_index": n_best,
            "chosen_knobs": result.best_values,
            "at_edge": result.at_edge,
        }
    )
    return record, best


#: keys of a method's tuning record that metadata.json repeats (the record of the search)
RECORD_KEYS = ("space", "budget", "seed", "evaluations", "trials", "chosen_knobs", "at_edge", "meas_std")


def tuning_record(record: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a method's tuning record (``tuning.json``) that ``metadata.json`` holds:
    the ranges searched, the budget and seed, every trial with its score, the chosen knob
    values and their edge hits (absent keys: a record from before the tuner)."""
    return {k: record[k] for k in RECORD_KEYS if k in record}


def _measurement_noise(train: Mapping[str, np.ndarray], params: EDWMParams, Ts: float) -> tuple[float, float]:
    """Measurement noise std ``(i [A], w [rad/s])`` of the training runs, from the one-step
    residuals of the nominal model (:func:`estimators.noise.residual_noise_std`)."""
    d = discretize(params, Ts)
    std = residual_noise_std(
        d.Ad, d.Bd, d.Dd, np.column_stack([train["i"], train["w"]]), train["U"], train["Fx"], train["segment"]
    )
    return float(std[0]), float(std[1])


def _winner_record(
    model: Any, reference: Any, R_train: np.ndarray, held: Mapping[str, np.ndarray], fx_alignment: str
) -> dict[str, Any]:
    """``model`` (the winning identified model, physical coordinates, C = I) and ``quality``
    (against the plant's, :func:`estimators.quality.identification_quality`) of ``tuning.json``."""
    ev = np.linalg.eigvals(model.A)
    F = held["Fx"]
    if fx_alignment == "midpoint":  # the force as the identifier was given it
        F = np.concatenate([0.5 * (F[:-1] + F[1:]), F[-1:]])
    q = identification_quality(
        model.A, model.B, (reference.Ad, reference.Bd, reference.Dd), (held["U"], F, held["i"], held["w"])
    )
    q["reference_R"] = {"mean": float(np.mean(R_train)), "min": float(np.min(R_train)), "max": float(np.max(R_train))}
    return {
        "model": {
            "A": model.A.tolist(),
            "B_U": model.B[:, 0].tolist(),
            "B_Fx": model.B[:, 1].tolist(),
            "eigenvalues_re": ev.real.tolist(),
            "eigenvalues_im": ev.imag.tolist(),
        },
        "quality": q,
    }


@dataclass(frozen=True)
class TrackSetup:
    """What the eigenvalue tracks of one cell are computed with, beside its traces.

    ``params`` are the nominal parameters the model-based methods were given (their fixed
    model's eigenvalues), ``true_params`` the plant's own (the true eigenvalues) and
    ``plant_values`` the FMU parameters it runs with (a tracking cell's drag and inertia:
    :func:`testbench.campaign.tracking.true_eigenvalues`); ``Ts`` is the sample time [s] and a
    track has a point every ``every`` samples.
    """

    cell_id: str
    methods: tuple[str, ...]
    params: EDWMParams
    true_params: EDWMParams
    plant_values: Mapping[str, float]
    Ts: float
    every: int

    def sample_index(self, n: int) -> np.ndarray:
        """The samples of the track points in a record of ``n`` samples."""
        return np.arange(self.every - 1, n, self.every)


def paired_with_truth(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """``est`` (T, 2) with each row's pair in the order closest to ``true`` (T, 2): of the two
    permutations the one with the smaller sum of distances, the given order on a tie or NaN."""
    direct = np.abs(est[:, 0] - true[:, 0]) + np.abs(est[:, 1] - true[:, 1])
    swapped = np.abs(est[:, 1] - true[:, 0]) + np.abs(est[:, 0] - true[:, 1])
    return np.where((swapped < direct)[:, None], est[:, ::-1], est)


def eigen_tracks(
    traces: pd.DataFrame,
    setup: TrackSetup,
    fits: Mapping[str, Any],
    chosen_ident: Mapping[str, Mapping[str, Any]],
    track_errors: dict[str, str],
) -> pd.DataFrame:
    """Step 4: long table cell_id, t, method, wheel, k, eig_re, eig_im, true_re, true_im, scored.

    The true eigenvalues are those of ``setup.true_params`` with the plant's winding resistance
    at each sample; ``chosen_ident`` gives the identifier keywords of each subspace method's
    chosen point; methods whose whole-record identification fails are skipped and reported in
    ``track_errors``.
    """
    methods, params, Ts, cell_id = setup.methods, setup.params, setup.Ts, setup.cell_id
    idx = setup.sample_index(len(traces))
    t = traces["t"].to_numpy()[idx]
    scored = traces["scored"].to_numpy(dtype=bool)[idx]
    R = traces["R_FL"].to_numpy()[idx]
    true = discrete_eigenvalues(setup.true_params, Ts, R=R)  # (T, 2): the plant's own, at its R(t)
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
            if getattr(model_est, "online", False):  # adapts its model to the data it estimates
                est = _online_track(partial(build_estimator, m, Ts, params, fit, fits[m]["est_kw"]), full, idx)
            else:
                ev = model_est.eigenvalues()
                if ev is None:
                    continue
                est = np.tile(np.asarray(ev, dtype=complex)[:2], (idx.size, 1))
        paired = paired_with_truth(est, true)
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
        return pd.DataFrame(
            columns=["cell_id", "t", "method", "wheel", "k", "eig_re", "eig_im", "true_re", "true_im", "scored"]
        )
    return pd.concat(frames, ignore_index=True).sort_values(["method", "t", "k"], kind="stable").reset_index(drop=True)
