"""Tracking cells: dynamometer runs on which the plant's parameters change in a known way, and
how closely each identifier follows them (docs/runs.md, "Tracking runs").

Procedure of one tracking cell (one tracking scenario x disturbance case x repeat):

1. Collect the data in lockstep as on the identification runs (sensors, the case's
   disturbance, the measured force of the roller torque sensor, the identification runs'
   voltage and absorber excitation): one run during which the winding heats strongly, or the
   wheel's drag and inertia step or vary periodically (the scenario's ``[plant_parameters]``,
   ``docs/plant.md`` section 1).
2. Every identified method runs its recursive identifier over the whole run, from scratch, with
   the hyperparameters its identification cell of the same case, variant and repeat chose (the
   tuning on the held-out identification run: nothing here is chosen by looking at a tracking
   run); its eigenvalues every ``eig_every`` samples are the track. The model-based methods'
   fixed models give constant tracks (the frozen datasheet model a tracker must beat).
3. The true eigenvalues at every sample: the EDWM of the plant's own parameters with its winding
   resistance ``R(t)`` (a plant output) and its drag ``b(t)`` and inertia ``J(t)`` from the
   same FMU parameters the plant runs with (:func:`true_eigenvalues`).
4. Metrics: ``eig_err`` (as on the identification runs) and, per the scenario's ``[tracking]``
   table, ``track_delay`` and ``track_spread`` (:mod:`testbench.sim.tracking_metrics`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from estimators.edwm import EDWMParams

from .identification import TrackSetup, eigen_tracks, paired_with_truth
from .methods import split_hyper

__all__ = ["MECHANICAL_PARAMETERS", "mechanical_parameters", "true_eigenvalues", "tracking_tracks"]

#: FMU parameters of the dynamometer's time-varying drag and inertia, with the values of a plant
#: without them (docs/plant.md, section 1)
MECHANICAL_PARAMETERS: dict[str, float] = {
    "stepTime": 1.0e9,
    "wheelBStep": 1.0,
    "wheelJStep": 1.0,
    "wheelBSineAmp": 0.0,
    "wheelJSineAmp": 0.0,
    "wheelSinePeriod": 10.0,
}


def mechanical_parameters(
    t: np.ndarray, b: float, J: float, values: Mapping[str, float]
) -> tuple[np.ndarray, np.ndarray]:
    """The wheel's drag b(t) [N m s/rad] and inertia J(t) [kg m^2] at the times ``t`` [s] of a
    dynamometer run whose FMU parameters are ``values`` (those of
    :data:`MECHANICAL_PARAMETERS` absent from it take their defaults)."""
    p = {**MECHANICAL_PARAMETERS, **{k: float(v) for k, v in values.items() if k in MECHANICAL_PARAMETERS}}
    t = np.asarray(t, dtype=float)
    on = t >= p["stepTime"]
    s = np.sin(2.0 * np.pi * t / p["wheelSinePeriod"])
    bt = b * np.where(on, p["wheelBStep"], 1.0) * (1.0 + p["wheelBSineAmp"] * s)
    Jt = J * np.where(on, p["wheelJStep"], 1.0) * (1.0 + p["wheelJSineAmp"] * s)
    return bt, Jt


def true_eigenvalues(
    params: EDWMParams, Ts: float, t: np.ndarray, R: np.ndarray, values: Mapping[str, float]
) -> np.ndarray:
    """The plant's discrete eigenvalues ``exp(s Ts)`` at every sample, shape (T, 2): the roots
    of ``s^2 + (R/L + b/J) s + (R b + Ka Kt)/(L J)`` with ``R(t)`` [Ohm] and ``b(t)``, ``J(t)``
    (:func:`mechanical_parameters`), the pair ordered as :func:`estimators.edwm.continuous_eigenvalues`."""
    b, J = mechanical_parameters(t, params.b, params.J, values)
    R = np.asarray(R, dtype=float)
    trace = -(R / params.L + b / J)
    det = (R * b + params.Ka * params.Kt) / (params.L * J)
    disc = np.sqrt((trace * trace / 4.0 - det).astype(complex))
    return np.exp(np.stack([trace / 2.0 + disc, trace / 2.0 - disc], axis=-1) * Ts)


def tracking_tracks(
    traces: pd.DataFrame, setup: TrackSetup, spec: Mapping[str, Any], errors: dict[str, str]
) -> pd.DataFrame:
    """Steps 2 and 3 of the module docstring: the eigenvalue tracks of a tracking cell.

    ``spec`` is the ``ident_spec`` of the identification cell of the same case (its ``chosen``
    points); methods without a chosen point, or whose identification fails on the run, are
    left out and reported in ``errors``.
    """
    chosen = spec.get("chosen", {})
    fits: dict[str, Any] = {}
    chosen_ident: dict[str, Any] = {}
    for m in setup.methods:
        if m not in chosen:
            errors[m] = spec.get("errors", {}).get(m, "identification cell: no chosen hyperparameters")
            continue
        ident_kw, est_kw = split_hyper(m, chosen[m])
        fits[m] = {"identification": None, "est_kw": est_kw}
        chosen_ident[m] = ident_kw
    tracks = eigen_tracks(traces, setup, fits, chosen_ident, errors)
    return _with_truth(tracks, traces, setup)


def _with_truth(tracks: pd.DataFrame, traces: pd.DataFrame, setup: TrackSetup) -> pd.DataFrame:
    """``tracks`` (:func:`eigen_tracks`: the truth from R alone) with the true eigenvalues of
    :func:`true_eigenvalues` (R, b and J at each recorded time), each identified pair paired
    with them again by the closest permutation."""
    if tracks.empty:
        return tracks
    idx = setup.sample_index(len(traces))
    t, R = traces["t"].to_numpy()[idx], traces["R_FL"].to_numpy()[idx]
    true = true_eigenvalues(setup.true_params, setup.Ts, t, R, setup.plant_values)
    out = tracks.copy()
    for m in pd.unique(out["method"]):
        rows = np.flatnonzero((out["method"] == m).to_numpy())  # sorted by t, then k
        est = (out["eig_re"].to_numpy()[rows] + 1j * out["eig_im"].to_numpy()[rows]).reshape(-1, 2)
        if est.shape[0] != idx.size:
            raise ValueError(f"eigenvalue track of {m}: {est.shape[0]} times, expected {idx.size}")
        est = paired_with_truth(est, true)
        for col, values in (("eig_re", est.real), ("eig_im", est.imag), ("true_re", true.real), ("true_im", true.imag)):
            out.loc[out.index[rows], col] = values.reshape(-1)
    return out


#: the memory knob of each recursive method and the values of the trade-off sweep (a run with
#: a step and a stationary stretch; memory times of 0.2 to 5 s): the sliding window p
#: [columns] of C-SIR, the forgetting
#: factor beta of the others (CFF-SIR's correction term, the adaptive factor's upper bound, RLS
#: and RIV); every other keyword as the identification cell chose
MEMORY_SWEEP: dict[str, tuple[str, tuple[float, ...]]] = {
    "csir": ("window", (1000, 2000, 5000)),
    "cffsir": ("beta", (0.995, 0.998, 0.999)),
    "aff": ("beta", (0.995, 0.998, 0.999)),
    "rls": ("beta", (0.995, 0.998, 0.999)),
    "riv": ("beta", (0.995, 0.998, 0.999)),
}


def memory_sweep(
    traces: pd.DataFrame, setup: TrackSetup, spec: Mapping[str, Any], tracking: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """The memory-knob sweep and the prefilter lever of one tracking cell: per method of
    :data:`MEMORY_SWEEP` with a chosen point in ``spec``, the identifier over the whole run with
    each knob value (when the scenario's ``[tracking]`` has both a step and a stationary
    stretch) and, when its chosen point low-passes the data, once without the prefilter at the
    chosen memory (knob ``"prefilter"``, value None: both rows fitted on the raw data, without
    the row split, which needs the prefilter; the lever on the electrical eigenvalue,
    docs/findings.md); records ``method``, ``knob``, ``value``, ``track_delay`` (a lower bound
    when not settled), ``track_delay_censored`` (True: not settled by the end of the run),
    ``track_spread``, ``eig_err`` (None: not defined or not finite) and ``error`` (the message
    of a failed fit, else None)."""
    from ..sim.metrics import eigenvalue_error
    from ..sim.tracking_metrics import track_delay_censored, track_spread, tracked_eigenvalue
    from .identification import measured_data
    from .methods import fit_identification

    sweep = tracking.get("step_time") is not None and tracking.get("stationary") is not None
    Ts = setup.Ts
    idx = setup.sample_index(len(traces))
    t = traces["t"].to_numpy()[idx]
    scored = traces["scored"].to_numpy(dtype=bool)[idx]
    true = true_eigenvalues(setup.true_params, Ts, t, traces["R_FL"].to_numpy()[idx], setup.plant_values)
    data = measured_data(traces)
    out: list[dict[str, Any]] = []
    for m in setup.methods:
        if m not in MEMORY_SWEEP or m not in spec.get("chosen", {}):
            continue
        knob, values = MEMORY_SWEEP[m]
        base = split_hyper(m, spec["chosen"][m])[0]
        points: list[tuple[str, float | None, dict[str, Any]]] = [
            (knob, v, {**base, knob: v}) for v in (values if sweep else ())
        ]
        if base.get("prefilter") is not None:  # the row split needs the prefilter: both dropped
            raw = {k: x for k, x in base.items() if k not in ("prefilter", "electrical_row")}
            points.append(("prefilter", None, raw))
        for knob_, v, kw in points:
            rec: dict[str, Any] = {
                "method": m,
                "knob": knob_,
                "value": v,
                "track_delay": None,
                "track_delay_censored": None,
                "track_spread": None,
                "eig_err": None,
                "error": None,
            }
            try:
                est = paired_with_truth(fit_identification(m, data, Ts, kw).eigenvalue_track[idx], true)
                e, tv = tracked_eigenvalue(est, true, tracking["eigenvalue"])
                ok = scored & np.all(np.isfinite(est), axis=1)
                if tracking.get("step_time") is not None:
                    rec["track_delay"], rec["track_delay_censored"] = track_delay_censored(
                        t, e, tv, tracking["step_time"]
                    )
                if tracking.get("stationary") is not None:
                    rec["track_spread"] = track_spread(t, e, tv, *tracking["stationary"])
                rec["eig_err"] = eigenvalue_error(est[ok], true[ok]) if ok.any() else float("nan")
            except Exception as exc:  # recorded; the other points go on
                rec["error"] = f"{type(exc).__name__}: {exc}"
            out.append({k: (None if isinstance(x, float) and not np.isfinite(x) else x) for k, x in rec.items()})
    return out
