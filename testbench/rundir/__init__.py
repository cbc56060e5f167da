"""Run directories (layout in ``docs/architecture.md``): the one package that writes and reads them.

The campaign writes a run directory with the writers here, the report and ``--resume`` read it
with the readers here; neither knows the other. Every file is written to a temporary file in the
same folder and moved into place with :func:`os.replace`, so a reader (or an interrupted run)
never sees a half-written file. A cell is finished when its ``status.json`` exists;
``status.json`` is written last, after the cell's data files, so a cell whose status exists has
all its files. Every problem a reader finds is a :class:`RunDirError` naming the file and what
was expected (:func:`load_run` collects them all before raising).

Modules: :mod:`~testbench.rundir.layout` (file and folder names), :mod:`~testbench.rundir.records`
(the typed JSON records), :mod:`~testbench.rundir.atomic` and :mod:`~testbench.rundir.writing`
(atomic writers, encoders), :mod:`~testbench.rundir.reading` (:func:`load_run` and the
single-file readers), :mod:`~testbench.rundir.metrics_table`, :mod:`~testbench.rundir.lock`,
:mod:`~testbench.rundir.errors`. The names below are the package's public ones.
"""

from __future__ import annotations

from .atomic import atomic_write_bytes, atomic_write_text, temporary_beside
from .errors import RunDirError
from .layout import (
    AXES,
    CELL_METRICS_FILE,
    ESTIMATORS_FILE,
    IDENT_COLUMNS,
    METADATA_FILE,
    METRIC_COLUMNS,
    STATUS_FILE,
    STORAGE_KEYS,
    TRACE_PRECISIONS,
    TRACES,
    TRACES_DEFAULT,
    TRACES_FILE,
    TUNING_FILE,
    cell_dir,
    config_as_run,
    estimate_columns,
    keeps_traces,
    new_run_dir,
)
from .lock import run_dir_lock
from .metrics_table import metrics_tables_problem, with_axes
from .reading import (
    RunData,
    cell_file_problems,
    finished_cells,
    load_run,
    read_estimator_record,
    read_metadata,
    read_parquet,
    read_status,
    read_tuning,
    traces_kept,
)
from .records import (
    FORMAT_VERSION,
    CellStatus,
    EstimatorsRecord,
    IdentificationQuality,
    IdentifiedModel,
    MethodTuning,
    RecordVersionError,
    RunMetadata,
    TuningRecord,
    read_json,
    read_record,
)
from .writing import (
    PARQUET_COMPRESSION,
    content_hash,
    file_hash,
    json_bytes,
    parquet_bytes,
    write_csv,
    write_json,
    write_parquet,
)

__all__ = [
    "METRIC_COLUMNS",
    "AXES",
    "with_axes",
    "IDENT_COLUMNS",
    "RunDirError",
    "CellStatus",
    "RunData",
    "load_run",
    "atomic_write_bytes",
    "run_dir_lock",
    "atomic_write_text",
    "temporary_beside",
    "write_json",
    "json_bytes",
    "write_parquet",
    "parquet_bytes",
    "PARQUET_COMPRESSION",
    "content_hash",
    "file_hash",
    "TRACES",
    "TRACES_DEFAULT",
    "keeps_traces",
    "TRACES_FILE",
    "CELL_METRICS_FILE",
    "STATUS_FILE",
    "TUNING_FILE",
    "METADATA_FILE",
    "TRACE_PRECISIONS",
    "estimate_columns",
    "traces_kept",
    "write_csv",
    "new_run_dir",
    "cell_dir",
    "read_json",
    "read_parquet",
    "read_status",
    "finished_cells",
    "cell_file_problems",
    "config_as_run",
    "STORAGE_KEYS",
    "metrics_tables_problem",
    "ESTIMATORS_FILE",
    "read_estimator_record",
    "read_tuning",
    "read_metadata",
    "read_record",
    "FORMAT_VERSION",
    "RecordVersionError",
    "EstimatorsRecord",
    "IdentificationQuality",
    "IdentifiedModel",
    "MethodTuning",
    "TuningRecord",
    "RunMetadata",
]
