"""Every method against the best one of each validation cell: the ratio-to-best table and the
leaderboard per disturbance case (what the summary chart, the report's tables and the console
show).

Pure table arithmetic on :class:`~testbench.report.statistics.RunStatistics` (no I/O). The
error is chosen explicitly (:data:`ERROR_METRIC`, the mean absolute Fx error averaged over the
wheels), so further metric rows in the table change nothing here.

* :func:`ratio_to_best`: per validation cell (manoeuvre, case, variant) and method, the mean
  over the repeats with its 95 % interval (the rows of ``statistics.csv``), the cell's best
  method (lowest finite mean) and each method's mean over the best one's (1 for the best).
* :func:`leaderboard`: per case, each method's geometric mean of its ratios over the cells of
  the case, the number of cells it is best in, ranked; a pick (``case -> method``, or
  ``case -> {variant: method}``, e.g. the method a tuning procedure selects) can be passed in
  and is marked (:func:`picked`), never computed here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from .statistics import RunStatistics

__all__ = [
    "ERROR_METRIC",
    "CELL_COLUMNS",
    "RATIO_COLUMNS",
    "BOARD_COLUMNS",
    "ratio_to_best",
    "leaderboard",
    "picked",
    "Pick",
]

#: a pick to mark: case -> method, or case -> {variant: method} (:func:`picked`)
Pick = Mapping[str, "str | Mapping[str, str]"]
#: the error every method is ranked by: mean absolute Fx error [N], mean over the wheels
ERROR_METRIC = "mae"
#: a validation cell
CELL_COLUMNS = ("manoeuvre", "case", "variant")
#: columns of :func:`ratio_to_best`
RATIO_COLUMNS = (*CELL_COLUMNS, "method", "n", "mean", "ci_low", "ci_high", "best", "ratio")
#: columns of :func:`leaderboard`
BOARD_COLUMNS = ("case", "rank", "method", "gmean_ratio", "cells", "cells_total", "best_in", "pick")


def ratio_to_best(stats: RunStatistics, metric: str = ERROR_METRIC) -> pd.DataFrame:
    """Each method's mean error over the lowest mean error of its cell.

    The best method of a cell is the one with the lowest finite mean over the repeats; a
    method without a finite mean (it failed or diverged) has ratio NaN. A cell where no method
    has a finite mean has no best (``best`` empty, every ratio NaN). Read from the
    ``best_method`` and ``ratio_to_best`` columns of ``statistics.csv``
    (:func:`testbench.report.statistics.with_reference`, the one place they are computed).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`RATIO_COLUMNS`; ``ratio`` >= 1, exactly 1 for the best.
    """
    s = stats.summary
    s = s[(s["wheel"] == "mean") & (s["metric"] == metric)]
    out = s.loc[:, [*CELL_COLUMNS, "method", "n", "mean", "ci_low", "ci_high"]].reset_index(drop=True)
    out["best"] = s["best_method"].fillna("").astype(str).to_numpy()
    out["ratio"] = s["ratio_to_best"].to_numpy(dtype=float)
    return out.loc[:, list(RATIO_COLUMNS)]


def picked(pick: Pick | None, case: str, method: str, variant: str | None = None) -> bool:
    """Whether ``method`` is the pick of ``case``: ``pick`` maps a case to a method, or to
    ``{variant: method}`` (then: of ``variant``, or of any variant when none is given)."""
    p = (pick or {}).get(case)
    if p is None:
        return False
    if isinstance(p, str):
        return p == method
    return p.get(variant) == method if variant is not None else method in p.values()


def leaderboard(ratios: pd.DataFrame, pick: Pick | None = None, cases: Sequence[str] | None = None) -> pd.DataFrame:
    """Per case, every method ranked by its geometric-mean ratio to the cell's best.

    Parameters
    ----------
    ratios : pandas.DataFrame
        :func:`ratio_to_best`.
    pick : mapping case -> method (or -> {variant: method}), optional
        A method to mark per case (``pick`` column True; with variants: the pick of any
        variant), e.g. the method a selection procedure chose; given, not computed here.
    cases : sequence of str, optional
        Case order (default: as they occur).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`BOARD_COLUMNS`: ``gmean_ratio`` the geometric mean of the method's
        finite ratios over the ``cells`` cells of the case where it has one (``cells_total``:
        the cells of the case), ``best_in`` the number of cells it is best in. Methods with a
        ratio in every cell come first, by ``gmean_ratio``; then the others, by the number of
        cells they have one in. ``rank`` counts from 1 within the case.
    """
    pick = dict(pick or {})
    order = list(cases) if cases is not None else list(dict.fromkeys(ratios["case"]))
    rows = []
    for case in order:
        g = ratios[ratios["case"] == case]
        if g.empty:
            continue
        total = len(g.drop_duplicates(list(CELL_COLUMNS)))
        best_in = g.drop_duplicates(list(CELL_COLUMNS))["best"].value_counts()
        entries: list[dict[str, Any]] = []
        for method, h in g.groupby("method", sort=False):
            r = h["ratio"].to_numpy(dtype=float)
            fin = r[np.isfinite(r)]
            gm = float(np.exp(np.mean(np.log(fin)))) if fin.size else math.nan
            entries.append(
                dict(
                    case=case,
                    method=str(method),
                    gmean_ratio=gm,
                    cells=int(fin.size),
                    cells_total=total,
                    best_in=int(best_in.get(method, 0)),
                    pick=picked(pick, case, str(method)),
                )
            )
        entries.sort(
            key=lambda x: (
                x["cells"] < x["cells_total"],
                -x["cells"],
                x["gmean_ratio"] if math.isfinite(x["gmean_ratio"]) else math.inf,
                x["method"],
            )
        )
        for rank, x in enumerate(entries, start=1):
            rows.append({**x, "rank": rank})
    return pd.DataFrame(rows, columns=list(BOARD_COLUMNS))
