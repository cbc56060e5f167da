"""The loop of a recorded cell: a log (:mod:`testbench.scenarios.recorded`) replayed through the
estimators, with the cell's disturbance case laid over it.

Run by run (the log's ``run`` channel; one run without it), at every sample :math:`t_k` of the
log (at the scenario's sample time) every estimator of every wheel is updated with the logged
:math:`(U_k, i_k, \\omega_k)` plus the case's disturbance of that sample: the arrays of
:func:`testbench.sim.disturbances.make_disturbance`, drawn per run from the cell's seed exactly as a
simulated cell of the same seeds draws them. Every run starts fresh estimators. The log is what
was measured: no plant, driver or sensor model runs. A method that raises or returns a
non-finite estimate is stopped for that wheel for the rest of the run, as in
:mod:`testbench.sim.loop`.

The traces have the columns of a simulated cell of the same plant and kind
(:class:`testbench.sim.loop.SignalLayout`): ``U_<w>``, ``i_<w>``, ``w_<w>`` as the estimators got
them, ``U_true_<w>``, ``i_true_<w>``, ``w_true_<w>`` the log's values, ``fx_true_<w>`` the log's
reference force (NaN where it has none), ``R_<w>`` the log's winding resistance (else NaN; on an
identification log the nominal one, ``default_R``), vehicle channels from the log or NaN,
``w_roller`` NaN; on an identification log ``fx_meas_FL``, the reference force plus the case's
force disturbance (what the identifiers get); ``segment`` and ``scored`` (from ``score_from``
after each run's first sample).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from estimators.batch import run_until_failure

from ..scenarios import Scenario
from .disturbances import DisturbanceCase, make_disturbance
from .loop import CellError, EstimatorBuilder, SignalLayout, _channels, _segment_seed, failure_reason

__all__ = ["replay"]


def replay(
    scenario: Scenario,
    case: DisturbanceCase,
    seed: int,
    estimator_builder: EstimatorBuilder | None = None,
    methods: tuple[str, ...] = (),
    progress: Callable[[int], None] | None = None,
    failures: dict[str, str] | None = None,
    default_R: float = math.nan,
) -> pd.DataFrame:
    """Replay the log of ``scenario`` (``scenario.recorded``); the traces (module docstring).

    Parameters are those of :func:`testbench.sim.loop.simulate` without a plant; ``default_R``
    [Ohm] fills ``R_<w>`` of an identification log without a resistance channel.
    """
    log = scenario.recorded
    if log is None:
        raise CellError(f"scenario {scenario.name!r} has no recorded log")
    cell = _Replay(
        scenario, case, estimator_builder, tuple(methods), failures if failures is not None else {}, default_R
    )
    data = log.arrays()
    frames, start = [], 0
    for r, seg in enumerate(scenario.segments):
        n = scenario.samples(seg)
        rows = slice(start, start + n)
        frames.append(_run(cell, _segment_seed(seed, r), r, {k: v[rows] for k, v in data.items()}))
        start += n
        if progress is not None:
            progress(n)
    return pd.concat(frames, ignore_index=True)


@dataclass(frozen=True)
class _Replay:
    """What every run of a replayed cell shares (the arguments of :func:`replay`)."""

    scenario: Scenario
    case: DisturbanceCase
    estimator_builder: EstimatorBuilder | None
    methods: tuple[str, ...]
    failures: dict[str, str]
    default_R: float


def _run(cell: _Replay, seed: int, r: int, data: Mapping[str, np.ndarray]) -> pd.DataFrame:
    """Run ``r`` of the log (its samples ``data``, disturbances from ``seed``): its traces."""
    scenario, methods = cell.scenario, cell.methods
    layout = SignalLayout.of(scenario)
    n, wheels = data["t"].size, scenario.wheels
    dist = make_disturbance(cell.case, _channels(scenario), n, scenario.dt, seed)
    nan = np.full(n, math.nan)
    cols: dict[str, np.ndarray] = {c: nan for c in layout.columns(methods)}
    cols["t"] = data["t"].copy()
    meas: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for w in wheels:
        for q in ("U", "i", "w"):
            cols[f"{q}_{w}"] = data[f"{q}_{w}"] + dist[f"{q}_{w}"]
            cols[f"{q}_true_{w}"] = data[f"{q}_{w}"].copy()
        if f"fx_ref_{w}" in data:
            cols[f"fx_true_{w}"] = data[f"fx_ref_{w}"].copy()
        if f"R_{w}" in data:
            cols[f"R_{w}"] = data[f"R_{w}"].copy()
        elif scenario.kind == "identification":
            cols[f"R_{w}"] = np.full(n, float(cell.default_R))
        meas[w] = (cols[f"U_{w}"], cols[f"i_{w}"], cols[f"w_{w}"])
    if layout.identification:
        cols["fx_meas_FL"] = data["fx_ref_FL"] + dist["Fx_FL"]
    for c in layout.VEHICLE_OUTPUTS + ("delta",):
        if c in cols and c in data:
            cols[c] = data[c].copy()
    if cell.estimator_builder is not None:
        for w in wheels:
            est = {(m, w): np.full(n, math.nan) for m in methods}
            _run_wheel(cell, w, dict(cell.estimator_builder(w)), meas[w], est, cols["t"], r)
            for m in methods:
                cols[f"fx_{m}_{w}"] = est[(m, w)]
    out = {c: (v.copy() if v is nan else v) for c, v in cols.items()}
    out["segment"] = np.full(n, r, dtype=np.int32)
    out["scored"] = np.arange(n) * scenario.dt >= scenario.score_from
    return pd.DataFrame(out)


def _run_wheel(
    cell: _Replay,
    w: str,
    built: Mapping[str, Any],
    meas: tuple[np.ndarray, np.ndarray, np.ndarray],
    estimates: dict[tuple[str, str], np.ndarray],
    t: np.ndarray,
    r: int,
) -> None:
    """Every method of wheel ``w`` (estimators ``built``) over the measured ``meas`` (U [V], i [A],
    w [rad/s]) of run ``r``, into ``estimates``, one method after the other
    (:func:`estimators.batch.run_until_failure`); failures as in the lockstep loop."""
    methods, failures = cell.methods, cell.failures
    if tuple(built) != tuple(methods):
        raise CellError(f"estimator builder returned methods {list(built)}, expected {list(methods)}")
    U, i, wm = meas
    for m, est in built.items():
        col = estimates[(m, w)]
        if isinstance(est, BaseException):
            failures.setdefault(f"{m}/{w}", f"could not be built: {type(est).__name__}: {est}")
            continue
        fx, stop, error = run_until_failure(est, U, i, wm)  # one method failing must not stop the others
        col[:stop] = fx[:stop]
        if stop < len(U):
            why = failure_reason(fx, stop, error)
            failures.setdefault(f"{m}/{w}", f"{why} at t = {t[stop]:.3f} s (run {r + 1})")
