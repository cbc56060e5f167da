"""The loop of a recorded cell: a log (:mod:`testbench.scenarios.recorded`) replayed through the
estimators, with the cell's disturbance case laid over it.

At every sample :math:`t_k` of the log (at the scenario's sample time) every estimator of every
wheel is updated with the logged :math:`(U_k, i_k, \\omega_k)` plus the case's disturbance of
that sample (the arrays of :func:`testbench.disturbances.make_disturbance`, drawn from the
cell's seed exactly as a simulated cell of the same scenario seed draws them). The log is what
was measured: no plant, driver or sensor model runs. A method that raises or returns a
non-finite estimate is stopped for that wheel, as in :mod:`testbench.loop`.

The traces have the columns of a simulated cell: ``U_<w>``, ``i_<w>``, ``w_<w>`` as the
estimators got them, ``U_true_<w>``, ``i_true_<w>``, ``w_true_<w>`` the log's values,
``fx_true_<w>`` the log's reference force (NaN where it has none), ``R_<w>`` NaN, ``vx``, ``vy``,
``yaw_rate``, ``delta`` from the log or NaN, ``segment`` 0 and ``scored`` (from ``score_from``
after the log's first sample).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from .disturbances import DisturbanceCase, make_disturbance
from .loop import CellError, EstimatorBuilder, _channels, _segment_seed
from .scenarios import Scenario

__all__ = ["replay"]

VEHICLE_COLUMNS = ("vx", "vy", "yaw_rate", "delta")


def replay(
    scenario: Scenario,
    case: DisturbanceCase,
    seed: int,
    estimator_builder: EstimatorBuilder | None = None,
    methods: tuple[str, ...] = (),
    progress: Callable[[int], None] | None = None,
    failures: dict[str, str] | None = None,
) -> pd.DataFrame:
    """Replay the log of ``scenario`` (``scenario.recorded``); the traces (module docstring).

    Parameters are those of :func:`testbench.loop.simulate` without a plant.
    """
    log = scenario.recorded
    if log is None:
        raise CellError(f"scenario {scenario.name!r} has no recorded log")
    failures = failures if failures is not None else {}
    data = log.arrays()
    n = scenario.samples(scenario.segments[0])
    dt = scenario.dt
    wheels = scenario.wheels
    dist = make_disturbance(case, _channels(scenario), n, dt, _segment_seed(seed, 0))
    cols: dict[str, np.ndarray] = {"t": data["t"][:n].copy()}
    meas: dict[str, tuple[list[float], list[float], list[float]]] = {}
    for q in ("U", "i", "w"):
        for w in wheels:
            cols[f"{q}_{w}"] = data[f"{q}_{w}"][:n] + dist[f"{q}_{w}"]
    for q in ("U", "i", "w"):
        for w in wheels:
            cols[f"{q}_true_{w}"] = data[f"{q}_{w}"][:n].copy()
    for w in wheels:
        ref = data.get(f"fx_ref_{w}")
        cols[f"fx_true_{w}"] = ref[:n].copy() if ref is not None else np.full(n, math.nan)
    for w in wheels:
        cols[f"R_{w}"] = np.full(n, math.nan)
        meas[w] = tuple(cols[f"{q}_{w}"].tolist() for q in ("U", "i", "w"))  # type: ignore[assignment]
    estimates = {(m, w): np.full(n, math.nan) for w in wheels for m in methods}
    if estimator_builder is not None:
        for w in wheels:
            _run_wheel(w, dict(estimator_builder(w)), methods, meas[w], estimates, cols["t"], failures)
    if progress is not None:
        progress(n)
    for w in wheels:
        for m in methods:
            cols[f"fx_{m}_{w}"] = estimates[(m, w)]
    for c in VEHICLE_COLUMNS:
        cols[c] = data[c][:n].copy() if c in data else np.full(n, math.nan)
    cols["segment"] = np.zeros(n, dtype=np.int32)
    cols["scored"] = np.arange(n) * dt >= scenario.score_from
    return pd.DataFrame(cols)


def _run_wheel(w: str, built: Mapping[str, Any], methods: tuple[str, ...],
               meas: tuple[list[float], list[float], list[float]],
               estimates: dict[tuple[str, str], np.ndarray], t: np.ndarray,
               failures: dict[str, str]) -> None:
    """Every method of wheel ``w`` over the samples; failures as in the lockstep loop."""
    if tuple(built) != tuple(methods):
        raise CellError(f"estimator builder returned methods {list(built)}, expected {list(methods)}")
    U, i, wm = meas
    isfinite = math.isfinite
    for m, est in built.items():
        col = estimates[(m, w)]
        if isinstance(est, BaseException):
            failures.setdefault(f"{m}/{w}", f"could not be built: {type(est).__name__}: {est}")
            continue
        update = est.update
        for k in range(len(U)):
            try:
                fx = float(update(U[k], i[k], wm[k]))
            except Exception as exc:  # one method failing must not stop the others
                failures.setdefault(f"{m}/{w}", f"{type(exc).__name__}: {exc} at t = {t[k]:.3f} s (run 1)")
                break
            if not isfinite(fx):
                failures.setdefault(f"{m}/{w}", f"non-finite Fx estimate ({fx!r}) at t = {t[k]:.3f} s (run 1)")
                break
            col[k] = fx
