"""The layout of a run directory (``docs/architecture.md``, "Run directory"): file and folder
names, the axes of a campaign, which cells keep their traces, and making the folders."""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..sim.metrics import TABLE_COLUMNS as METRIC_COLUMNS  # columns of metrics.csv / .parquet
from .errors import RunDirError

__all__ = [
    "METRIC_COLUMNS",
    "AXES",
    "IDENT_COLUMNS",
    "TRACES",
    "TRACES_DEFAULT",
    "TRACES_FILE",
    "CELL_METRICS_FILE",
    "STATUS_FILE",
    "TUNING_FILE",
    "ESTIMATORS_FILE",
    "METADATA_FILE",
    "TRACE_PRECISIONS",
    "STORAGE_KEYS",
    "estimate_columns",
    "keeps_traces",
    "config_as_run",
    "new_run_dir",
    "cell_dir",
]

#: the axes of a campaign beyond manoeuvre and case, and their value in a run without them
#: (docs/architecture.md, "The variant and repeat axes")
AXES: dict[str, Any] = {"variant": "nominal", "repeat": 0}
#: Columns of identification.parquet.
IDENT_COLUMNS = ("cell_id", "t", "method", "wheel", "k", "eig_re", "eig_im", "true_re", "true_im")


#: ``[campaign] traces``: which cells keep their ``traces.parquet`` (every cell keeps its
#: ``status.json`` and its rows of the metrics table, ``metrics.parquet``, whatever the value)
TRACES = ("all", "first", "none")
#: the default: the traces of repeat 0, the ones the report draws
TRACES_DEFAULT = "first"
#: a cell's traces and its rows of the metrics table (cells/<cell_id>/)
TRACES_FILE = "traces.parquet"
CELL_METRICS_FILE = "metrics.parquet"
#: a cell's record (written last: a cell is finished when it exists), its tuning record
#: (identification cells) and what its estimators started from (validation cells)
STATUS_FILE = "status.json"
TUNING_FILE = "tuning.json"
#: per validation cell: the numbers its estimators started from (testbench.estimator_fmu.record)
ESTIMATORS_FILE = "estimators.json"
#: the run's record (versions, seeds, planned cells, the tuning, the methods)
METADATA_FILE = "metadata.json"


#: ``[campaign] trace_precision``: ``"float64"`` stores every trace column as computed
#: (lossless, the default); ``"float32"`` stores the estimates ``fx_<method>_<wheel>`` rounded to
#: float32 (relative error at most 2**-24 = 6e-8 of the value: 0.2 mN at 3 kN), every other
#: column in full; the metrics are computed from the float64 values either way
TRACE_PRECISIONS = ("float64", "float32")
_ESTIMATE_COLUMN = re.compile(r"^fx_(?!true_|meas_).+_(FL|FR|RL|RR)$")


def estimate_columns(columns: Any) -> list[str]:
    """The estimate columns ``fx_<method>_<wheel>`` among trace column names (not ``fx_true_``
    or ``fx_meas_``): what ``trace_precision = "float32"`` rounds."""
    return [str(c) for c in columns if _ESTIMATE_COLUMN.match(str(c))]


def keeps_traces(setting: str, repeat: int) -> bool:
    """Whether a cell of ``repeat`` keeps its traces under ``[campaign] traces = setting``
    (:data:`TRACES`): ``"all"`` every cell, ``"first"`` the cells of repeat 0, ``"none"`` none."""
    if setting not in TRACES:
        raise ValueError(f"traces must be one of {list(TRACES)}, got {setting!r}")
    return setting == "all" or (setting == "first" and repeat == 0)


#: ``[campaign]`` keys that say only what a run keeps, not what it computes: a run from before
#: them (or resumed with another value) ran the same cells with the same results
STORAGE_KEYS = ("traces", "trace_precision")


def config_as_run(config: dict[str, Any]) -> dict[str, Any]:
    """A resolved configuration without what only judges a run (``[[criteria]]`` and
    ``[campaign].compare``), which may be edited after the run, and without what only says
    what it keeps (:data:`STORAGE_KEYS`); the rest is what ran."""
    out = {k: v for k, v in config.items() if k != "criteria"}
    if isinstance(out.get("campaign"), dict):
        out["campaign"] = {k: v for k, v in out["campaign"].items() if k != "compare" and k not in STORAGE_KEYS}
    return out


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "run"


def new_run_dir(reports_dir: Path, config_name: str, clock: Callable[[], float] = time.time) -> Path:
    """Create ``reports_dir/<YYYYmmdd-HHMMSS>-<config>/`` (with a suffix if it exists)."""
    reports_dir = Path(reports_dir)
    try:
        reports_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        what = "it is a file, not a folder" if reports_dir.is_file() else (exc.strerror or str(exc))
        raise RunDirError(f"cannot create run directories under {reports_dir}: {what}") from None
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(clock()))
    base = f"{stamp}-{_slug(config_name)}"
    for n in range(1000):
        path = reports_dir / (base if n == 0 else f"{base}-{n}")
        try:
            path.mkdir()
            (path / "cells").mkdir()
            return path
        except FileExistsError:
            continue
        except OSError as exc:
            raise RunDirError(f"cannot create {path}: {exc.strerror or exc}") from None
    raise RunDirError(f"cannot create a new run directory under {reports_dir}")


def cell_dir(run_dir: Path, cell_id: str) -> Path:
    """Folder of one cell."""
    return Path(run_dir) / "cells" / cell_id
