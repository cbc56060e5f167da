"""Cells: one manoeuvre x one disturbance case, as a self-contained task.

:func:`execute_cell` is what an executor runs (in this process, a worker process, or a Dask
worker): it takes a :class:`CellTask` (everything the cell needs, picklable) and returns a
:class:`CellOutcome` (its traces and results, or its error). It never raises for a failure of
the cell itself; the error is returned and recorded, so the other cells go on. The task and
outcome records are :mod:`testbench.campaign.cell_task`'s.
"""

from __future__ import annotations

import contextlib
import hashlib
import threading
import time
import traceback
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import pandas as pd

from ..estimator_fmu.external import run_estimator_fmus
from ..estimator_fmu.record import entry_of as estimator_entry
from ..estimator_fmu.record import record_of as estimator_record
from ..rundir import (
    CELL_METRICS_FILE,
    ESTIMATORS_FILE,
    TRACES_FILE,
    TUNING_FILE,
    estimate_columns,
    json_bytes,
    parquet_bytes,
)
from ..rundir.records import MethodTuning, TuningRecord
from ..sim.loop import CellError, simulate
from ..sim.metrics import TABLE_COLUMNS, cell_metrics, identification_metrics
from ..sim.replay import replay
from ..sim.tracking_metrics import tracking_metrics
from .cell_task import CellOutcome, CellTask
from .identification import TrackSetup, eigen_tracks, measured_data, tune_and_fit
from .methods import build_estimator, fit_identification, split_hyper
from .plugins import plugin_context
from .tracking import memory_sweep, tracking_tracks

__all__ = [
    "execute_cell",
    "failed_outcome",
    "ident_spec_of",
    "refit",
    "metrics_of",
    "encode_files",
]


class _Progress:
    """Batches progress messages (a queue put per 500 samples at most)."""

    def __init__(self, channel: Any, cell_id: str, every: int = 500) -> None:
        self.channel, self.cell_id, self.every, self.pending = channel, cell_id, every, 0

    def __call__(self, n: int) -> None:
        self.pending += n
        if self.pending >= self.every:
            self.flush()

    def flush(self) -> None:
        if self.pending and self.channel is not None:
            try:
                self.channel.put((self.cell_id, self.pending))
            except Exception:  # progress is best-effort, never fails a cell
                pass
        self.pending = 0


def _plant_factory(task: CellTask):
    from ..plant import Plant

    def make() -> Any:
        return Plant.from_fmu(
            task.fmu_path,
            signals=task.signals,
            parameters=task.plant_values,
            solver=task.solver,
        )

    return make


def _error_ratios(traces: pd.DataFrame, wheels: tuple[str, ...]) -> dict[str, float]:
    """RMS(measured - true) / RMS(true) per channel over the cell (the achieved disturbance)."""
    out = {}
    for ch in ("U", "i", "w"):
        num = den = 0.0
        for w in wheels:
            meas, true = traces[f"{ch}_{w}"].to_numpy(), traces[f"{ch}_true_{w}"].to_numpy()
            num += float(np.mean((meas - true) ** 2))
            den += float(np.mean(true**2))
        out[ch] = float(np.sqrt(num / den)) if den > 0 else float("nan")
    if "fx_meas_FL" in traces:
        true = traces["fx_true_FL"].to_numpy()
        out["Fx"] = float(np.sqrt(np.mean((traces["fx_meas_FL"].to_numpy() - true) ** 2) / np.mean(true**2)))
    return out


def refit(spec: Mapping[str, Any], methods: tuple[str, ...], Ts: float) -> tuple[dict[str, Any], dict[str, str]]:
    """Fits of the chosen points from an ``ident_spec`` -> (fits, errors per method): the
    identification cell's own fits when the spec carries them, else fitted anew from its
    training arrays."""
    fits: dict[str, Any] = {}
    errors = {m: f"identification cell: {e}" for m, e in spec.get("errors", {}).items()}
    given = spec.get("fits") or {}
    for m in methods:
        if m not in spec["chosen"]:
            errors.setdefault(m, "identification cell: no chosen hyperparameters")
            continue
        ident_kw, est_kw = split_hyper(m, spec["chosen"][m])
        if m in given:
            fits[m] = {"identification": given[m], "est_kw": est_kw}
            continue
        try:
            fits[m] = {"identification": fit_identification(m, spec["data"], Ts, ident_kw), "est_kw": est_kw}
        except Exception as exc:
            errors[m] = f"identification failed: {type(exc).__name__}: {exc}"
    return fits, errors


def _validation(task: CellTask, progress: _Progress) -> CellOutcome:
    Ts = task.scenario.dt
    if task.ident_spec is None:
        raise CellError(f"cell {task.cell_id}: no identification result to start from")
    fits, fits_errors = refit(task.ident_spec, task.methods, Ts)

    recorded: dict[str, dict[str, Any]] = {}  # method -> wheel -> what it started from

    def builder(wheel: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for m in task.methods:
            if m not in fits:
                out[m] = RuntimeError(f"no identification/tuning result: {fits_errors.get(m, 'missing')}")
            else:
                try:
                    out[m] = build_estimator(m, Ts, task.params, fits[m]["identification"], fits[m]["est_kw"])
                except Exception as exc:  # recorded by the loop as this method's failure
                    out[m] = exc
            if wheel not in recorded.setdefault(m, {}):  # first run: before any sample
                recorded[m][wheel] = estimator_entry(out[m], m, Ts)
        return out

    failures: dict[str, str] = {}
    with plugin_context(task.plugins, task.ident_spec["data"]):
        if task.scenario.recorded is not None:  # a log replayed: no plant
            traces = replay(task.scenario, task.case, task.seed, builder, task.methods, progress, failures=failures)
        else:
            traces = simulate(
                task.scenario,
                task.case,
                task.seed,
                _plant_factory(task),
                builder,
                task.methods,
                progress,
                failures=failures,
            )
    failures.update(run_estimator_fmus(task.estimator_fmus, traces, task.scenario.wheels, Ts))
    failed_methods = _failed_methods(failures, task.all_methods, task.scenario.wheels)
    if len(failed_methods) == len(task.all_methods):
        raise CellError("every method failed: " + "; ".join(f"{k}: {v}" for k, v in failures.items()))
    out = _outcome(task, "done", traces=traces, estimators=estimator_record(recorded, Ts))
    out.info["method_failures"] = failures
    return out


def _failed_methods(failures: Mapping[str, str], methods: tuple[str, ...], wheels: tuple[str, ...]) -> list[str]:
    return [m for m in methods if any(f"{m}/{w}" in failures for w in wheels)]


def _identification(task: CellTask, progress: _Progress) -> CellOutcome:
    Ts = task.scenario.dt
    if task.scenario.recorded is not None:  # a dynamometer log replayed: no plant
        traces = replay(task.scenario, task.case, task.seed, None, (), progress, default_R=task.params.R)
    else:
        traces = simulate(task.scenario, task.case, task.seed, _plant_factory(task), None, (), progress)
    with plugin_context(task.plugins, training_data(traces)):
        tuned = tune_and_fit(
            traces,
            task.methods,
            task.spaces,
            task.tuning_metric,
            Ts,
            task.params,
            truth_params=task.truth,  # identification quality against the plant's own model
            budget=task.tuning_budget,
            seed=task.seed,
        )
    tuning, fits, heldout, failed = tuned.tuning, tuned.fits, tuned.heldout, tuned.failed
    held = traces["segment"].to_numpy() == traces["segment"].max()
    for m in task.methods:
        col = np.full(len(traces), np.nan)
        if m in heldout:
            col[held] = heldout[m]
        traces[f"fx_{m}_FL"] = col
    chosen_ident = {m: split_hyper(m, tuning[m].chosen or {})[0] for m in fits}  # a fit has a chosen point
    track_errors: dict[str, str] = {}
    with plugin_context(task.plugins, training_data(traces)):
        tracks = eigen_tracks(traces, _track_setup(task), fits, chosen_ident, track_errors)
    tracks.insert(1, "variant", task.variant)
    tracks.insert(2, "repeat", task.repeat)
    summary = {m: {"chosen": t.chosen, "score": t.chosen_score} for m, t in tuning.items()}
    out = _outcome(
        task,
        "done",
        traces=traces,
        tracks=tracks,
        tuning=tuning,
        ident_spec=ident_spec_of(traces, tuning, failed, fits),
    )
    out.info["hyperparameters"] = summary
    out.info["method_failures"] = {
        **{f"{m}/FL": f"tuning: {e}" for m, e in failed.items()},
        **{f"{m}/FL": f"eigenvalue track: {e}" for m, e in track_errors.items()},
    }
    return out


def _tracking(task: CellTask, progress: _Progress) -> CellOutcome:
    """A tracking cell (:mod:`testbench.campaign.tracking`)."""
    if task.ident_spec is None:
        raise CellError(f"cell {task.cell_id}: no identification result to start from")
    traces = simulate(task.scenario, task.case, task.seed, _plant_factory(task), None, (), progress)
    errors: dict[str, str] = {}
    setup = _track_setup(task)
    tracks = tracking_tracks(traces, setup, task.ident_spec, errors)
    if tracks.empty:
        raise CellError("no eigenvalue track: " + "; ".join(f"{m}: {e}" for m, e in errors.items()))
    tracks.insert(1, "variant", task.variant)
    tracks.insert(2, "repeat", task.repeat)
    out = _outcome(task, "done", traces=traces, tracks=tracks)
    out.info["hyperparameters"] = {
        m: {"chosen": p} for m, p in task.ident_spec.get("chosen", {}).items() if m in task.methods
    }
    out.info["method_failures"] = {f"{m}/FL": f"eigenvalue track: {e}" for m, e in errors.items()}
    sweep = memory_sweep(traces, setup, task.ident_spec, task.scenario.tracking)
    if sweep:  # the delay/spread trade-off of the report (testbench/report/tracking.py)
        out.info["memory_sweep"] = sweep
    return out


def _track_setup(task: CellTask) -> TrackSetup:
    """The eigenvalue tracks' setup of an identification or tracking cell."""
    scenario = task.scenario
    return TrackSetup(
        task.cell_id, task.methods, task.params, task.truth, task.plant_values, scenario.dt, scenario.eig_every
    )


def training_data(traces: pd.DataFrame) -> dict[str, np.ndarray]:
    """The identification cell's training runs (all but the held-out last run): what the
    identifiers and a plug-in's ``fit`` are given."""
    seg = traces["segment"].to_numpy()
    return measured_data(traces, seg < seg.max())


def ident_spec_of(
    traces: pd.DataFrame,
    tuning: Mapping[str, MethodTuning | Mapping[str, Any]],
    failed: Mapping[str, str],
    fits: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``ident_spec`` of an identification cell: its training runs and chosen points, and
    the winning identifications of ``fits`` (:func:`tune_and_fit`) when given. ``tuning``: per
    method its record, or the record's JSON object (as ``tuning.json`` holds it)."""
    tuning = {m: MethodTuning.from_json(t, f"tuning record of {m}") for m, t in tuning.items()}
    spec = {
        "data": training_data(traces),
        "chosen": {m: t.chosen for m, t in tuning.items() if t.chosen is not None},
        "errors": {m: f"tuning failed: {e}" for m, e in failed.items()},
    }
    if fits is not None:
        spec["fits"] = {m: f["identification"] for m, f in fits.items()}  # None: not identified
    return spec


def failed_outcome(task: CellTask, error: str, tb: str | None = None) -> CellOutcome:
    """The outcome of a cell that failed (or could not run) with ``error``."""
    return _outcome(task, "failed", error=error, tb=tb)


def _outcome(task: CellTask, state: str, **kw: Any) -> CellOutcome:
    return CellOutcome(
        cell_id=task.cell_id,
        manoeuvre=task.scenario.name,
        case=task.case.name,
        kind=task.kind,
        state=state,
        error=kw.pop("error", None),
        traceback=kw.pop("tb", None),
        wall_time_s=0.0,
        variant=task.variant,
        repeat=task.repeat,
        **kw,
    )


def metrics_of(task: CellTask, traces: pd.DataFrame | None, tracks: pd.DataFrame | None) -> pd.DataFrame:
    """The cell's rows of the metrics table: Fx error metrics from a validation cell's traces,
    ``eig_err`` from an identification cell's eigenvalue tracks (:mod:`testbench.sim.metrics`), and
    from a tracking cell's ``eig_err``, ``track_delay`` and ``track_spread``
    (:mod:`testbench.sim.tracking_metrics`).

    Raises
    ------
    testbench.sim.metrics.MetricsError
        A column or the scored samples are missing.
    """
    if task.kind == "validation":
        log = task.scenario.recorded
        wheels = task.scenario.wheels if log is None else log.scored_wheels  # with a reference
        if not wheels:  # a log without reference force: estimates, no error metrics
            return pd.DataFrame(columns=list(TABLE_COLUMNS))
        return cell_metrics(
            traces, task.scenario.name, task.case.name, task.all_methods, wheels, task.variant, task.repeat
        )
    log = task.scenario.recorded
    if log is not None and not log.has("R_FL"):  # no resistance logged: no true eigenvalues
        return pd.DataFrame(columns=list(TABLE_COLUMNS))
    rows = identification_metrics(
        tracks, task.scenario.name, task.case.name, task.scenario.score_from, task.variant, task.repeat
    )
    if task.kind == "tracking":  # eig_err, then track_delay and track_spread
        rows = pd.concat(
            [
                rows,
                tracking_metrics(
                    tracks, task.scenario.name, task.case.name, task.scenario.tracking, task.variant, task.repeat
                ),
            ],
            ignore_index=True,
        )
    return rows


#: the trace columns of an identification cell that :func:`ident_spec_of` reads (its training
#: data, as measured)
TRAINING_COLUMNS = ("U_FL", "fx_meas_FL", "i_FL", "w_FL", "segment")


def training_hash(traces: pd.DataFrame) -> str:
    """Content hash (``"sha256:<hex>"``) of the training data of an identification cell's
    traces: the values of :data:`TRAINING_COLUMNS`, with their names and dtypes."""
    h = hashlib.sha256()
    for c in TRAINING_COLUMNS:
        a = np.ascontiguousarray(traces[c].to_numpy())
        h.update(f"{c}:{a.dtype.str}:{a.size};".encode())
        h.update(a.tobytes())
    return "sha256:" + h.hexdigest()


def replay_training(task: CellTask) -> pd.DataFrame:
    """The training data of an identification cell that kept no traces: its plant, sensors and
    disturbance run again (the same seed: the same samples, which :func:`training_hash`
    checks against the record), the identification and tuning not; columns
    :data:`TRAINING_COLUMNS`."""
    with numeric_threads(NUMERIC_THREADS):
        traces = simulate(task.scenario, task.case, task.seed, _plant_factory(task), None, ())
    return traces.loc[:, list(TRAINING_COLUMNS)]


def encode_files(out: CellOutcome, keep_traces: bool = True, precision: str = "float64") -> None:
    """Move the outcome's traces, tuning record and estimator record into ``out.files``,
    encoded as the run directory holds them (the traces' float columns without dictionary,
    :func:`testbench.rundir.parquet_bytes`); the eigenvalue tracks are encoded and kept (the
    campaign assembles ``identification.parquet`` from them). Done where the cell runs, so that
    a worker sends the campaign's process compact bytes it only has to write.

    The cell's rows of the metrics table (``out.metrics``) are encoded as ``metrics.parquet``.
    With ``keep_traces=False`` the traces are dropped instead of encoded, unless the metrics
    could not be computed (then the traces are kept, in full precision: the assembly computes
    the rows from them and reports the problem). With ``precision="float32"`` the estimate
    columns are stored rounded to float32 (the metrics were computed from the float64 values
    before). An identification cell without traces records the content hash of its training
    data (``training_hash``: :func:`training_hash`), which ``--resume`` simulates again to fit
    its validation cells (:func:`replay_training`). ``out.info["traces_kept"]`` records whether
    the traces were kept."""
    if out.metrics is not None:
        out.files[CELL_METRICS_FILE] = parquet_bytes(out.metrics)
    if out.traces is not None:
        if keep_traces or out.metrics is None:
            traces = out.traces
            if precision == "float32" and out.metrics is not None:  # metrics: from float64
                traces = traces.astype({c: np.float32 for c in estimate_columns(traces.columns)})
                out.info["trace_precision"] = precision
            out.files[TRACES_FILE] = parquet_bytes(traces, float_dictionary=False)
        elif out.kind == "identification":  # what its validation cells are fitted from (resume)
            out.info["training_hash"] = training_hash(out.traces)
        out.traces = None
    out.info["traces_kept"] = TRACES_FILE in out.files
    if out.tracks is not None:
        out.files["eigenvalues.parquet"] = parquet_bytes(out.tracks, float_dictionary=False)
    if out.tuning is not None:
        out.files[TUNING_FILE], out.tuning = json_bytes(TuningRecord(out.tuning).to_json()), None
    if out.estimators is not None:
        out.files[ESTIMATORS_FILE], out.estimators = json_bytes(out.estimators.to_json()), None


def execute_cell(task: CellTask) -> CellOutcome:
    """Run one cell; failures are returned as a ``failed`` outcome with the error message.

    The numeric libraries run single-threaded inside (:data:`NUMERIC_THREADS`), so a cell's
    results do not depend on where it runs (see :func:`numeric_threads`).
    """
    t0 = time.perf_counter()
    progress = _Progress(task.progress, task.cell_id)
    with numeric_threads(NUMERIC_THREADS) as threads:
        try:
            if task.kind == "identification":
                out = _identification(task, progress)
            elif task.kind == "tracking":
                out = _tracking(task, progress)
            else:
                out = _validation(task, progress)
            out.info["error_ratio"] = _error_ratios(out.traces, task.scenario.wheels)
            try:
                out.metrics = metrics_of(task, out.traces, out.tracks)
            except (ValueError, KeyError):  # MetricsError: the assembly reports it
                out.metrics = None
            encode_files(out, task.keep_traces, task.trace_precision)
        except Exception as exc:
            msg = str(exc) if isinstance(exc, CellError) else f"{type(exc).__name__}: {exc}"
            out = failed_outcome(task, msg, traceback.format_exc())
    progress.flush()
    out.wall_time_s = time.perf_counter() - t0
    out.info["seed"] = task.seed
    out.info["plant_parameters"] = task.plant_values
    out.info["samples"] = task.total_samples()
    out.info["duration_s"] = task.scenario.duration
    out.info["numeric_threads"] = threads
    return out


#: threads of the numeric libraries (BLAS and LAPACK behind numpy and scipy, OpenMP) while a
#: cell runs, whatever the executor and the machine
NUMERIC_THREADS = 1


@contextlib.contextmanager
def numeric_threads(n: int) -> Iterator[dict[str, int]]:
    """Limit the thread pools of the numeric libraries loaded in this process to ``n`` threads
    while the block runs; yields ``{library: threads}`` as they were inside.

    Why: a multithreaded BLAS splits its reductions by the number of threads, so the same cell
    gave results differing in the last bits, amplified to 4e-4 relative in the recursive
    identifiers' metrics, between a local process (OpenBLAS with one thread per core) and a Dask
    worker (whose nanny sets ``OPENBLAS_NUM_THREADS=1``). With the limit every executor, and
    every machine whatever its core count, computes the same numbers.

    The pools belong to the process, so blocks on several threads of one process (cells on a
    multi-threaded Dask worker) share one limit: set by the first block to start, lifted when
    the last one ends (one ending first would lift it under the others). A block asking for
    another ``n`` than the running ones raises ``ValueError``.
    """
    from threadpoolctl import threadpool_info, threadpool_limits

    with _NUMERIC_LOCK:
        if not _numeric_blocks:
            _numeric_blocks.update(limiter=threadpool_limits(limits=n), n=n, count=0)
        elif _numeric_blocks["n"] != n:
            raise ValueError(f"numeric_threads({n}) inside numeric_threads({_numeric_blocks['n']}) of this process")
        _numeric_blocks["count"] += 1
    try:
        inside = {
            f"{p['internal_api']} {p.get('version') or ''}".strip(): int(p["num_threads"]) for p in threadpool_info()
        }
        yield inside
    finally:
        with _NUMERIC_LOCK:
            _numeric_blocks["count"] -= 1
            if not _numeric_blocks["count"]:
                _numeric_blocks.pop("limiter").restore_original_limits()
                _numeric_blocks.clear()


_NUMERIC_LOCK = threading.Lock()
#: the limit of :func:`numeric_threads` while blocks run in this process: limiter, n, count
_numeric_blocks: dict[str, Any] = {}
