"""The readers of a run directory: :func:`load_run` (everything the report needs, as
:class:`RunData`; every problem found, then one :class:`RunDirError`) and the single-file readers
the campaign's ``--resume`` and the exporters use."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from .. import tomlfile
from .errors import RunDirError
from .layout import AXES, ESTIMATORS_FILE, IDENT_COLUMNS, METADATA_FILE, STATUS_FILE, TRACES_FILE, TUNING_FILE, cell_dir
from .metrics_table import read_metrics
from .records import CellStatus, EstimatorsRecord, RecordVersionError, RunMetadata, TuningRecord, read_record

__all__ = [
    "RunData",
    "load_run",
    "read_parquet",
    "read_status",
    "finished_cells",
    "read_estimator_record",
    "read_tuning",
    "read_metadata",
    "cell_file_problems",
    "traces_kept",
]


def read_parquet(path: Path) -> pd.DataFrame:
    """Read a Parquet file of a run directory, naming the file on failure."""
    path = Path(path)
    if not path.is_file():
        raise RunDirError(f"{path} does not exist")
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise RunDirError(f"{path}: cannot read Parquet: {exc}") from exc


def read_status(run_dir: Path, cell_id: str) -> CellStatus | None:
    """The cell's ``status.json``, or None when the cell has not finished.

    Raises
    ------
    RunDirError
        The file is not JSON or not a status record (:class:`CellStatus`).
    """
    p = cell_dir(run_dir, cell_id) / STATUS_FILE
    if not p.exists():
        return None
    return read_record(p, CellStatus)


def finished_cells(run_dir: Path) -> dict[str, CellStatus]:
    """cell_id -> status of every cell with a ``status.json`` whose state is ``done``."""
    out: dict[str, CellStatus] = {}
    cells = Path(run_dir) / "cells"
    if not cells.is_dir():
        return out
    for d in sorted(cells.iterdir()):
        st = read_status(run_dir, d.name)
        if st is not None and st.state == "done" and (d / TRACES_FILE).exists():
            out[d.name] = st
    return out


def read_tuning(run_dir: Path, cell_id: str) -> TuningRecord:
    """The identification cell's ``tuning.json``.

    Raises
    ------
    RunDirError
        The file is missing, not JSON or not a tuning record (:class:`TuningRecord`).
    """
    return read_record(cell_dir(run_dir, cell_id) / TUNING_FILE, TuningRecord)


def read_estimator_record(run_dir: Path, cell_id: str) -> EstimatorsRecord | None:
    """The cell's ``estimators.json``, or None when the cell has none (older runs)."""
    p = cell_dir(run_dir, cell_id) / ESTIMATORS_FILE
    if not p.exists():
        return None
    return read_record(p, EstimatorsRecord)


def read_metadata(run_dir: Path) -> RunMetadata | None:
    """The run's ``metadata.json``, or None when it has none.

    Raises
    ------
    RunDirError
        The file is not JSON or not a metadata record (:class:`RunMetadata`).
    """
    p = Path(run_dir) / METADATA_FILE
    if not p.exists():
        return None
    return read_record(p, RunMetadata)


@dataclass
class RunData:
    """Everything the report needs from one run directory.

    Attributes
    ----------
    path : Path
        The run directory.
    config : dict
        Parsed ``config.toml`` (empty when absent).
    config_text : str
        Verbatim ``config.toml``.
    metadata : dict
        Parsed ``metadata.json`` (empty when absent).
    cells : list of CellStatus
        Sorted by kind (identification first), then manoeuvre, case, variant (nominal first) and
        repeat.
    metrics : pandas.DataFrame
        Tidy metrics table with :data:`METRIC_COLUMNS` (may be empty); a run from before the
        variant and repeat axes reads as variant ``"nominal"``, repeat 0 (:func:`with_axes`).
    identification : pandas.DataFrame or None
        Eigenvalue tracks, or None when the file is absent.
    record : RunMetadata
        ``metadata.json`` as its typed record (every field None when absent).
    """

    path: Path
    config: dict[str, Any]
    config_text: str
    metadata: dict[str, Any]
    cells: list[CellStatus]
    metrics: pd.DataFrame
    identification: pd.DataFrame | None
    record: RunMetadata = field(default_factory=RunMetadata)

    @property
    def git_commit(self) -> str | None:
        """Git commit of the run (``git.commit`` or ``git_commit`` in metadata.json)."""
        git = self.metadata.get("git")
        commit = git.get("commit") if isinstance(git, dict) else None
        commit = commit or self.metadata.get("git_commit")
        return str(commit) if commit else None

    @property
    def name(self) -> str:
        """Run name: the run directory's name."""
        return self.path.name

    @property
    def planned_cells(self) -> list[str] | None:
        """Every cell the run planned (``metadata.json`` ``cells``, written when the cells
        start and again at the end), or None for a run that does not record them."""
        cells = self.metadata.get("cells")
        return list(cells) if isinstance(cells, dict) else None

    @property
    def missing_cells(self) -> list[str]:
        """Planned cells without a ``status.json``: the run did not finish them."""
        have = {c.cell_id for c in self.cells}
        return [c for c in self.planned_cells or () if c not in have]

    def traces_file(self, cell_id: str) -> Path:
        """Path of a cell's ``traces.parquet``."""
        return self.path / "cells" / cell_id / "traces.parquet"

    def load_traces(self, cell_id: str) -> pd.DataFrame | None:
        """A cell's traces, or None when the file does not exist."""
        path = self.traces_file(cell_id)
        if not path.is_file():
            return None
        df = read_parquet(path)
        if "t" not in df.columns:
            raise RunDirError(f"{path}: expected a column 't' [s]; columns are {list(df.columns)}")
        return df

    def cell(
        self, manoeuvre: str, case: str, variant: str | None = None, repeat: int | None = None
    ) -> CellStatus | None:
        """The cell of a manoeuvre and case (and variant, repeat when given: else the first
        such cell), or None."""
        for c in self.cells:
            if (
                c.manoeuvre == manoeuvre
                and c.case == case
                and variant in (None, c.variant)
                and repeat in (None, c.repeat)
            ):
                return c
        return None


_KIND_ORDER = {"identification": 0, "validation": 1}


def _read_status(path: Path, problems: list[str]) -> CellStatus | None:
    try:
        return read_record(path, CellStatus)
    except RecordVersionError:
        raise
    except RunDirError as exc:
        problems.append(str(exc))
        return None


def cell_file_problems(cell: Path, samples: int | None) -> list[str]:
    """What is wrong with the traces of a finished cell (folder ``cell``) as a reader of the run
    uses them: ``traces.parquet`` missing or unreadable (its footer is read, not its data),
    without the ``t`` column, or with another number of rows than the cell's ``samples``. A
    cell that did not keep its traces (``[campaign] traces``: its ``status.json`` records its
    files without ``traces.parquet``) needs only the files it records."""
    import pyarrow.parquet as pq

    path = cell / TRACES_FILE
    files = _recorded_files(cell)
    if files is not None and TRACES_FILE not in files:
        return [
            f"{cell / name} does not exist (status.json records it)" for name in files if not (cell / name).is_file()
        ]
    if not path.is_file():
        return [f"{path} does not exist"]
    try:
        meta = pq.read_metadata(path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        return [f"{path}: cannot read Parquet: {exc}"]
    if "t" not in set(meta.schema.names):
        return [f"{path}: no column 't'"]
    if samples is not None and meta.num_rows != samples:
        return [f"{path}: {meta.num_rows} rows, but status.json records {samples} samples"]
    return []


def _recorded_files(cell: Path) -> dict[str, str] | None:
    """The files a cell's ``status.json`` records (name -> content hash), or None (a run from
    before the record, or an unreadable status)."""
    try:
        files = json.loads((cell / "status.json").read_text(encoding="utf-8")).get("files")
    except (OSError, ValueError, AttributeError):
        return None
    return {str(k): str(v) for k, v in files.items()} if isinstance(files, dict) else None


def traces_kept(cell: CellStatus) -> bool:
    """Whether a done cell kept its traces (False: dropped by ``[campaign] traces``)."""
    return bool(cell.extra.get("traces_kept", True))


def load_run(run_dir: str | os.PathLike[str]) -> RunData:
    """Read a run directory.

    Parameters
    ----------
    run_dir : path-like
        A directory written by ``fxbench run`` (or following its layout).

    Returns
    -------
    RunData

    Raises
    ------
    RunDirError
        When the directory does not exist, or one of its files is malformed (all problems are
        listed together).
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirError(f"run directory {str(path)!r} does not exist or is not a directory")
    problems: list[str] = []
    config: dict[str, Any] = {}
    config_text = ""
    cfg_path = path / "config.toml"
    if cfg_path.is_file():
        try:
            config_text = tomlfile.decode(cfg_path.read_bytes(), cfg_path, RunDirError)
            config = tomlfile.loads(config_text)
        except RunDirError as exc:
            problems.append(str(exc))
        except tomlfile.TOMLDecodeError as exc:
            problems.append(f"{cfg_path}: invalid TOML: {exc}")
    metadata: dict[str, Any] = {}
    record = RunMetadata()
    meta_path = path / METADATA_FILE
    if meta_path.is_file():
        try:
            metadata = json.loads(meta_path.read_text(encoding="utf-8"))
        except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
            problems.append(f"{meta_path}: invalid JSON: {exc}")
        try:
            record = RunMetadata.from_json(metadata, str(meta_path))
        except RecordVersionError:
            raise
        except RunDirError as exc:
            problems.append(str(exc))
        if not isinstance(metadata, dict):
            metadata = {}
    cells: list[CellStatus] = []
    cells_dir = path / "cells"
    if cells_dir.is_dir():
        for status_path in sorted(cells_dir.glob("*/status.json")):
            st = _read_status(status_path, problems)
            if st is not None:
                cells.append(st)
    if not cells_dir.is_dir() and not cfg_path.is_file() and not meta_path.is_file():
        problems.append(f"{path}: not a run directory (no config.toml, metadata.json or cells/)")
    cells.sort(
        key=lambda c: (
            _KIND_ORDER.get(c.kind, 2),
            c.manoeuvre,
            c.case,
            c.variant != AXES["variant"],
            c.variant,
            c.repeat,
            c.cell_id,
        )
    )
    metrics = read_metrics(path, problems)
    ident = None
    ident_path = path / "identification.parquet"
    if ident_path.is_file():
        try:
            ident = pd.read_parquet(ident_path)
        except Exception as exc:
            problems.append(f"{ident_path}: cannot read Parquet: {exc}")
        else:
            missing = [c for c in IDENT_COLUMNS if c not in ident.columns]
            if missing:
                problems.append(f"{ident_path}: missing column(s) {missing}; expected {list(IDENT_COLUMNS)}")
                ident = None
    if problems:
        raise RunDirError("; ".join(problems))
    return RunData(path, config, config_text, metadata, cells, metrics, ident, record)
