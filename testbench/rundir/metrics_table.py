"""The tidy metrics table of a run (``metrics.csv``, ``metrics.parquet``): its columns with the
variant and repeat axes, reading it, and checking that the two files hold one table."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from .errors import RunDirError
from .layout import AXES, METRIC_COLUMNS

if TYPE_CHECKING:
    from .reading import RunData

__all__ = ["with_axes", "read_metrics", "metrics_tables_problem"]


def _empty_metrics() -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series(dtype=object) for c in METRIC_COLUMNS})


def with_axes(metrics: pd.DataFrame, source: str = "metrics table") -> pd.DataFrame:
    """A copy of a tidy metrics table with every column of :data:`METRIC_COLUMNS`, in order.

    A table from before the variant and repeat axes gets them with the values of :data:`AXES`
    (``"nominal"``, 0); an empty ``variant`` is ``"nominal"``. Other columns are dropped.

    Raises
    ------
    RunDirError
        A required column is missing, or ``repeat`` holds something other than integers >= 0.
    """
    required = [c for c in METRIC_COLUMNS if c not in AXES]
    missing = [c for c in required if c not in metrics.columns]
    if missing:
        raise RunDirError(
            f"{source}: missing column(s) {missing}; expected {list(METRIC_COLUMNS)} "
            f"({' and '.join(AXES)} optional), found {list(metrics.columns)}"
        )
    df = metrics.copy()
    for axis, default in AXES.items():
        if axis not in df.columns:
            df[axis] = default
    df = df.loc[:, list(METRIC_COLUMNS)]
    for c in ("manoeuvre", "case", "method", "wheel", "metric", "unit", "variant"):
        df[c] = df[c].fillna("").astype(str)
    df.loc[df["variant"] == "", "variant"] = AXES["variant"]
    rep = pd.to_numeric(df["repeat"], errors="coerce")
    bad = rep.isna() | (rep < 0) | (rep != rep.round())
    if bad.any():
        raise RunDirError(
            f"{source}: column 'repeat' must hold integers >= 0; got {sorted(set(map(str, df.loc[bad, 'repeat'])))[:5]}"
        )
    df["repeat"] = rep.astype(int)
    df["value"] = pd.to_numeric(df["value"], errors="coerce").astype(float)
    return df


def read_metrics(run_dir: Path, problems: list[str]) -> pd.DataFrame:
    pq, csv = run_dir / "metrics.parquet", run_dir / "metrics.csv"
    try:
        if pq.is_file():
            df, src = pd.read_parquet(pq), pq
        elif csv.is_file():
            df, src = _read_metrics_csv(csv), csv
        else:
            return with_axes(_empty_metrics())
    except Exception as exc:
        problems.append(f"{run_dir}: cannot read the metrics table: {exc}")
        return with_axes(_empty_metrics())
    try:
        table = with_axes(df, str(src))
    except RunDirError as exc:
        problems.append(str(exc))
        return with_axes(_empty_metrics())
    return table


def _read_metrics_csv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


def metrics_tables_problem(run: RunData) -> str | None:
    """What is wrong when ``metrics.csv`` does not hold the table of ``metrics.parquet`` (both
    are written from one table, the CSV with 17 significant digits, which round-trips float64
    exactly), or None."""
    pq, csv = run.path / "metrics.parquet", run.path / "metrics.csv"
    if not (pq.is_file() and csv.is_file()):
        return None
    try:
        other = with_axes(_read_metrics_csv(csv), str(csv))
        pd.testing.assert_frame_equal(
            run.metrics.reset_index(drop=True), other.reset_index(drop=True), check_dtype=False, check_exact=True
        )
    except Exception:  # unreadable, other columns, other values: not the same table
        return f"{csv} does not match {pq.name} (edited or damaged?)"
    return None
