"""Error metrics of Fx estimates and of identified eigenvalues, and the tidy metrics table.

For an estimate :math:`\\hat F_k` of the true force :math:`F_k` over the scored samples
:math:`k \\in S` (the trace column ``scored``; the first ``score_from`` seconds of every run are
excluded so that the observers' start-up transient from a zero initial state is not scored), with
:math:`e_k = \\hat F_k - F_k` and :math:`N = |S|`:

.. math::

    \\mathrm{mae} = \\frac1N \\sum |e_k|, \\quad
    \\mathrm{mse} = \\frac1N \\sum e_k^2, \\quad
    \\mathrm{rmse} = \\sqrt{\\mathrm{mse}}, \\quad
    \\mathrm{max\\_abs} = \\max |e_k|, \\quad
    \\mathrm{nrmse\\_pct} = 100\\, \\mathrm{rmse} / \\max_{k \\in S} |F_k| .

Units: N, N^2, N, N, %. The paper's "mean error" and "mean square error" correspond to mae and
mse (its units are not stated). The row ``wheel = "mean"`` is the arithmetic mean of the four
wheels' values of the same metric.

Eigenvalue tracking error (identification runs): at every recorded time the estimated discrete
eigenvalues :math:`\\hat\\lambda` are paired with the plant's true ones :math:`\\lambda` (from
its current winding resistance R) by the permutation that minimises the summed distance, and

.. math:: \\mathrm{eig\\_err} = \\frac{1}{T n} \\sum_t \\sum_{k=1}^{n} |\\hat\\lambda_{t,k} - \\lambda_{t,\\pi_t(k)}|

over the recorded times :math:`t` with ``t >= score_from`` (unit: dimensionless, discrete-time
eigenvalues at the sample time of the run).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

__all__ = [
    "METRICS",
    "METRIC_UNITS",
    "MetricsError",
    "error_metrics",
    "pair_eigenvalues",
    "eigenvalue_error",
    "cell_metrics",
    "identification_metrics",
]

#: Fx error metrics, in table order
METRICS: tuple[str, ...] = ("mae", "mse", "rmse", "max_abs", "nrmse_pct")
#: unit of every metric
METRIC_UNITS: dict[str, str] = {
    "mae": "N",
    "mse": "N^2",
    "rmse": "N",
    "max_abs": "N",
    "nrmse_pct": "%",
    "eig_err": "-",
    "track_delay": "s",  # tracking runs (testbench.sim.tracking_metrics)
    "track_spread": "-",
    "track_delay_censored": "-",  # 1: track_delay not settled, its value a lower bound
}
#: columns of the tidy metrics table (metrics.csv; docs/architecture.md, "The variant and repeat axes")
TABLE_COLUMNS = ("manoeuvre", "case", "variant", "repeat", "method", "wheel", "metric", "value", "unit")


class MetricsError(ValueError):
    """Metrics cannot be computed from the given data."""


def error_metrics(estimate: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """The Fx error metrics of one estimate (see the module docstring).

    Parameters
    ----------
    estimate, truth : numpy.ndarray, shape (N,)
        Estimated and true Fx over the scored samples [N].

    Returns
    -------
    dict
        ``mae``, ``mse``, ``rmse``, ``max_abs`` [N, N^2, N, N] and ``nrmse_pct`` [%]. A
        non-finite estimate gives non-finite metrics (NaN/inf are reported, never hidden).
    """
    est = np.asarray(estimate, dtype=float)
    tru = np.asarray(truth, dtype=float)
    if est.shape != tru.shape or est.ndim != 1:
        raise MetricsError(f"estimate and truth must be 1-D of the same length, got {est.shape} and {tru.shape}")
    if est.size == 0:
        raise MetricsError("no scored samples: cannot compute metrics of an empty trace")
    e = est - tru
    mse = float(np.mean(e * e))
    rmse = float(np.sqrt(mse))
    peak = float(np.max(np.abs(tru)))
    return {
        "mae": float(np.mean(np.abs(e))),
        "mse": mse,
        "rmse": rmse,
        "max_abs": float(np.max(np.abs(e))),
        "nrmse_pct": 100.0 * rmse / peak if peak > 0 else float("nan"),
    }


def pair_eigenvalues(estimated: Sequence[complex], true: Sequence[complex]) -> np.ndarray:
    """Reorder ``estimated`` to the permutation closest to ``true`` (summed distance).

    Parameters
    ----------
    estimated, true : sequence of complex, length n (n small, e.g. 2)

    Returns
    -------
    numpy.ndarray of complex, shape (n,)
        ``estimated`` permuted so that entry k pairs with ``true[k]``.
    """
    est = np.asarray(estimated, dtype=complex)
    tru = np.asarray(true, dtype=complex)
    if est.shape != tru.shape:
        raise MetricsError(f"estimated and true eigenvalues differ in number: {est.size} and {tru.size}")
    best, best_cost = est, np.inf
    for perm in itertools.permutations(range(est.size)):
        cand = est[list(perm)]
        cost = float(np.sum(np.abs(cand - tru)))
        if cost < best_cost:
            best, best_cost = cand, cost
    return best


def eigenvalue_error(estimated: np.ndarray, true: np.ndarray) -> float:
    """Mean paired distance between eigenvalue tracks.

    Parameters
    ----------
    estimated, true : numpy.ndarray of complex, shape (T, n)
        Tracks at the same T times; ``estimated`` rows need not be paired yet.
    """
    est = np.asarray(estimated, dtype=complex)
    tru = np.asarray(true, dtype=complex)
    if est.shape != tru.shape or est.ndim != 2 or est.shape[0] == 0:
        raise MetricsError(
            f"eigenvalue tracks must be (T, n) with T > 0 and equal shapes, got {est.shape} and {tru.shape}"
        )
    # pair_eigenvalues row by row, for all rows at once: the first permutation of least summed
    # distance (a NaN cost never wins, so a row with NaN keeps its order)
    paired, best = est, np.full(est.shape[0], np.inf)
    for perm in itertools.permutations(range(est.shape[1])):
        cand = est[:, list(perm)]
        cost = np.sum(np.abs(cand - tru), axis=1)
        better = cost < best
        if better.any():
            paired = np.where(better[:, None], cand, paired)
            best = np.where(better, cost, best)
    return float(np.mean(np.abs(paired - tru).mean(axis=1)))


def _row(cell: tuple[str, str, str, int], method: str, wheel: str, metric: str, value: float) -> dict:
    manoeuvre, case, variant, repeat = cell
    return {
        "manoeuvre": manoeuvre,
        "case": case,
        "variant": variant,
        "repeat": int(repeat),
        "method": method,
        "wheel": wheel,
        "metric": metric,
        "value": float(value),
        "unit": METRIC_UNITS[metric],
    }


def cell_metrics(
    traces: pd.DataFrame,
    manoeuvre: str,
    case: str,
    methods: Iterable[str],
    wheels: Sequence[str],
    variant: str = "nominal",
    repeat: int = 0,
) -> pd.DataFrame:
    """Tidy Fx metrics of one validation cell from its traces.

    Parameters
    ----------
    traces : pandas.DataFrame
        Columns ``scored`` (bool), ``fx_true_<w>`` and ``fx_<m>_<w>`` [N].
    manoeuvre, case : str
    methods : iterable of str
        Method ids present in the traces.
    wheels : sequence of str
        Wheels of the plant (``["FL"]`` for the dynamometer).
    variant, repeat : str, int
        The cell's plant variant and repeat (the columns of the same name).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`TABLE_COLUMNS`; one row per (method, wheel or "mean", metric).
    """
    if "scored" not in traces:
        raise MetricsError("traces have no 'scored' column")
    mask = traces["scored"].to_numpy(dtype=bool)
    cell = (manoeuvre, case, variant, repeat)
    rows: list[dict] = []
    for m in methods:
        per_wheel: dict[str, dict[str, float]] = {}
        for w in wheels:
            for col in (f"fx_true_{w}", f"fx_{m}_{w}"):
                if col not in traces:
                    raise MetricsError(f"traces have no column {col!r}")
            per_wheel[w] = error_metrics(
                traces[f"fx_{m}_{w}"].to_numpy()[mask], traces[f"fx_true_{w}"].to_numpy()[mask]
            )
            rows += [_row(cell, m, w, k, v) for k, v in per_wheel[w].items()]
        for k in METRICS:
            rows.append(_row(cell, m, "mean", k, float(np.mean([per_wheel[w][k] for w in wheels]))))
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))


def identification_metrics(
    tracks: pd.DataFrame,
    manoeuvre: str,
    case: str,
    score_from: float,
    variant: str = "nominal",
    repeat: int = 0,
) -> pd.DataFrame:
    """Tidy ``eig_err`` rows of one identification cell from its eigenvalue tracks.

    Parameters
    ----------
    tracks : pandas.DataFrame
        Columns of ``identification.parquet``: t, method, wheel, k, eig_re, eig_im, true_re,
        true_im, and optionally ``scored`` (bool: the rows to score, e.g. past ``score_from``
        within each of several runs).
    manoeuvre, case : str
    score_from : float
        Without a ``scored`` column, times ``t < score_from`` are not scored [s].
    variant, repeat : str, int
        The cell's plant variant and repeat.
    """
    cell = (manoeuvre, case, variant, repeat)
    rows: list[dict] = []
    if tracks.empty:
        return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    if "scored" in tracks:
        scored = tracks[tracks["scored"].to_numpy(dtype=bool)]
    else:
        scored = tracks[tracks["t"].to_numpy() >= score_from]
    for (method, wheel), grp in scored.groupby(["method", "wheel"], sort=True):
        grp = grp.sort_values(["t", "k"])
        n = int(grp["k"].max()) + 1
        est = (grp["eig_re"].to_numpy() + 1j * grp["eig_im"].to_numpy()).reshape(-1, n)
        tru = (grp["true_re"].to_numpy() + 1j * grp["true_im"].to_numpy()).reshape(-1, n)
        rows.append(_row(cell, method, wheel, "eig_err", eigenvalue_error(est, tru)))
    df = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    means = [_row(cell, m, "mean", "eig_err", g["value"].mean()) for m, g in df.groupby("method", sort=True)]
    return pd.concat([df, pd.DataFrame(means, columns=list(TABLE_COLUMNS))], ignore_index=True)
