"""Run directories (layout in ``docs/architecture.md``): the one module that writes and reads them.

The campaign writes a run directory with the writers here, the report and ``--resume`` read it
with the readers here; neither knows the other. Every file is written to a temporary file in the
same folder and moved into place with :func:`os.replace`, so a reader (or an interrupted run)
never sees a half-written file. A cell is finished when its ``status.json`` exists;
``status.json`` is written last, after the cell's data files, so a cell whose status exists has
all its files. Every problem a reader finds is a :class:`RunDirError` naming the file and what
was expected (:func:`load_run` collects them all before raising).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from . import tomlfile
from .atomicfile import temporary_beside
from .sim.metrics import TABLE_COLUMNS as METRIC_COLUMNS  # columns of metrics.csv / .parquet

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
]


# ----------------------------------------------------------------------------- layout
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


class RunDirError(ValueError):
    """A run directory is missing a file, holds a malformed one, or cannot be created."""


# ----------------------------------------------------------------------------- writers
def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder + os.replace);
    the file gets the permissions of a plain ``open()`` (``0o666`` less the umask)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = temporary_beside(path)
    except OSError as exc:  # read-only folder, full disk: name the file (was: a raw errno)
        raise RunDirError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError):
            raise RunDirError(f"cannot write {path}: {exc.strerror or exc}") from None
        raise


class run_dir_lock:
    """Hold ``run_dir/.lock`` while a run writes the directory: a second ``fxbench run`` on the
    same directory (two ``--resume`` at once) is refused instead of writing the same cells twice.

    An advisory lock (``fcntl.flock``; where the platform has none, nothing is locked); the
    operating system drops it when the holding process dies. The file is removed when the run
    ends (``__exit__``, while still locked); a ``.lock`` left by a killed run is stale: nobody
    holds its lock, :meth:`holder` reports None and :meth:`stale` its recorded pid, and the next
    run takes it over. Use as a context manager.

    Raises
    ------
    RunDirError
        Another process holds the lock (the message gives its pid).
    """

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / ".lock"
        self._fh: Any = None

    def __enter__(self) -> run_dir_lock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        for _ in range(100):
            fh = open(self.path, "a+", encoding="utf-8")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                holder = fh.read().strip() or "unknown pid"
                fh.close()
                raise RunDirError(
                    f"{self.path.parent} is in use by another fxbench run ({holder}); wait until it ends, or stop it"
                ) from None
            try:  # the holder before us may have removed the file between our open and flock
                same = os.fstat(fh.fileno()).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            fh.close()
        else:  # pragma: no cover - a hundred runs ending in between
            raise RunDirError(f"{self.path}: cannot take the lock (the file keeps being replaced)")
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            import fcntl

            try:
                os.unlink(self.path)
            except OSError:
                pass
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    @staticmethod
    def holder(run_dir: Path) -> str | None:
        """``"pid N"`` of the process running in ``run_dir`` now, or None."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return None
        path = Path(run_dir) / ".lock"
        if not path.is_file():
            return None
        try:
            fh = open(path, "r+", encoding="utf-8")
        except FileNotFoundError:  # removed by its run ending just now
            return None
        with fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return fh.read().strip() or "unknown pid"
            fcntl.flock(fh, fcntl.LOCK_UN)
        return None

    @staticmethod
    def stale(run_dir: Path) -> str | None:
        """What a stale ``.lock`` records (``"pid N"``): the file of a run that was killed (its
        lock released by the operating system, the file left behind), or None when there is no
        such file or a running process holds it."""
        path = Path(run_dir) / ".lock"
        if not path.is_file() or run_dir_lock.holder(run_dir) is not None:
            return None
        try:
            return path.read_text(encoding="utf-8").strip() or "unknown pid"
        except OSError:
            return None


def atomic_write_text(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def json_bytes(obj: Any) -> bytes:
    """``obj`` as indented JSON (NaN/inf as null), the bytes :func:`write_json` writes."""
    return (json.dumps(_json_safe(obj), indent=2, sort_keys=False) + "\n").encode("utf-8")


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON atomically (NaN/inf written as null)."""
    atomic_write_bytes(path, json_bytes(obj))


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return _json_safe(obj.item())
    if isinstance(obj, Path):
        return str(obj)
    return obj


#: Parquet compression of every table a run directory holds (lossless)
PARQUET_COMPRESSION = "zstd"


def parquet_bytes(df: pd.DataFrame, float_dictionary: bool = True) -> bytes:
    """``df`` encoded as Parquet (pyarrow, zstd), the bytes :func:`write_parquet` writes.

    ``float_dictionary=False``: float columns without dictionary encoding but with the
    byte-stream-split encoding (the other columns keep the dictionary). For sampled signals,
    whose values seldom repeat, the dictionary costs time and space, while byte-stream-split
    (the k-th bytes of all values stored together) lets zstd find what neighbouring samples
    share (sign, exponent, leading mantissa bytes). Both are lossless: the values read back are
    the float64 values written, bit for bit.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    kw: dict[str, Any] = {"compression": PARQUET_COMPRESSION}
    floats = [i for i, c in enumerate(df.columns) if df[c].dtype.kind == "f"]
    for i in floats:  # NaN stays NaN (not null), with its bits: no pandas missing-value mapping
        table = table.set_column(i, table.field(i), pa.array(df.iloc[:, i].to_numpy(), from_pandas=False))
    if not float_dictionary:
        kw["use_dictionary"] = [str(c) for i, c in enumerate(df.columns) if i not in floats]
        if floats:
            kw["use_byte_stream_split"] = [str(df.columns[i]) for i in floats]
    buf = io.BytesIO()
    pq.write_table(table, buf, **kw)
    return buf.getvalue()


def content_hash(data: bytes) -> str:
    """SHA-256 of a file's bytes as ``"sha256:<hex>"`` (what ``status.json`` ``files`` records)."""
    return "sha256:" + hashlib.sha256(data).hexdigest()


def file_hash(path: Path) -> str | None:
    """:func:`content_hash` of the file at ``path``, or None when it cannot be read."""
    try:
        return content_hash(Path(path).read_bytes())
    except OSError:
        return None


def write_parquet(path: Path, df: pd.DataFrame, float_dictionary: bool = True) -> None:
    """Write ``df`` as Parquet (pyarrow) atomically (``float_dictionary``: :func:`parquet_bytes`)."""
    atomic_write_bytes(path, parquet_bytes(df, float_dictionary))


def write_csv(path: Path, df: pd.DataFrame) -> None:
    """Write ``df`` as CSV atomically (full float precision)."""
    atomic_write_text(path, df.to_csv(index=False, float_format="%.17g"))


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


# ----------------------------------------------------------------------------- readers
def read_json(path: Path) -> Any:
    """Read a JSON file, naming the file on failure."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunDirError(f"{path} does not exist") from None
    except OSError as exc:
        raise RunDirError(f"{path}: cannot read ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunDirError(f"{path} is not valid JSON: {exc}") from None


def read_parquet(path: Path) -> pd.DataFrame:
    """Read a Parquet file of a run directory, naming the file on failure."""
    path = Path(path)
    if not path.is_file():
        raise RunDirError(f"{path} does not exist")
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise RunDirError(f"{path}: cannot read Parquet: {exc}") from exc


def read_status(run_dir: Path, cell_id: str) -> dict[str, Any] | None:
    """The cell's ``status.json``, or None when the cell has not finished."""
    p = cell_dir(run_dir, cell_id) / "status.json"
    if not p.exists():
        return None
    return read_json(p)


def finished_cells(run_dir: Path) -> dict[str, dict[str, Any]]:
    """cell_id -> status of every cell with a ``status.json`` whose state is ``done``."""
    out = {}
    cells = Path(run_dir) / "cells"
    if not cells.is_dir():
        return out
    for d in sorted(cells.iterdir()):
        st = read_status(run_dir, d.name)
        if st is not None and st.get("state") == "done" and (d / "traces.parquet").exists():
            out[d.name] = st
    return out


#: per validation cell: the numbers its estimators started from (testbench.estimator_fmu.record)
ESTIMATORS_FILE = "estimators.json"


def read_estimator_record(run_dir: Path, cell_id: str) -> Any:
    """The cell's ``estimators.json``, or None when the cell has none (older runs)."""
    p = cell_dir(run_dir, cell_id) / ESTIMATORS_FILE
    if not p.exists():
        return None
    return read_json(p)


@dataclass(frozen=True)
class CellStatus:
    """Contents of ``cells/<cell_id>/status.json``.

    Attributes
    ----------
    cell_id, manoeuvre, case, kind : str
        Identity of the cell; kind is ``"identification"`` or ``"validation"``.
    state : str
        ``"done"`` or ``"failed"`` (anything else is shown as is, e.g. an interrupted cell).
    error : str or None
        Error message of a failed cell.
    wall_time_s : float or None
        Wall time of the cell [s].
    extra : dict
        Any further keys (scenario metadata such as event times), kept for display.
    variant : str
        Plant variant (``"nominal"`` when the status has none: a run from before the axis).
    repeat : int
        Repeat number (0 when the status has none).
    """

    cell_id: str
    manoeuvre: str
    case: str
    kind: str
    state: str
    error: str | None
    wall_time_s: float | None
    extra: dict[str, Any] = field(default_factory=dict)
    variant: str = "nominal"
    repeat: int = 0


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
    """

    path: Path
    config: dict[str, Any]
    config_text: str
    metadata: dict[str, Any]
    cells: list[CellStatus]
    metrics: pd.DataFrame
    identification: pd.DataFrame | None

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
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:  # JSONDecodeError, UnicodeDecodeError
        problems.append(f"{path}: cannot read JSON: {exc}")
        return None
    if not isinstance(raw, dict):
        problems.append(f"{path}: expected a JSON object, got {type(raw).__name__}")
        return None
    missing = [k for k in ("cell_id", "manoeuvre", "case", "kind", "state") if k not in raw]
    if missing:
        problems.append(f"{path}: missing key(s) {missing}; keys present: {sorted(raw)}")
        return None
    known = {"cell_id", "manoeuvre", "case", "kind", "state", "error", "wall_time_s", *AXES}
    wall = raw.get("wall_time_s")
    repeat = raw.get("repeat", AXES["repeat"])
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 0:
        problems.append(f"{path}: 'repeat' must be an integer >= 0, got {repeat!r}")
        return None
    return CellStatus(
        cell_id=str(raw["cell_id"]),
        manoeuvre=str(raw["manoeuvre"]),
        case=str(raw["case"]),
        kind=str(raw["kind"]),
        state=str(raw["state"]),
        error=None if raw.get("error") is None else str(raw["error"]),
        wall_time_s=float(wall) if isinstance(wall, (int, float)) else None,
        extra={k: v for k, v in raw.items() if k not in known},
        variant=str(raw.get("variant") or AXES["variant"]),
        repeat=repeat,
    )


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


def _read_metrics(run_dir: Path, problems: list[str]) -> pd.DataFrame:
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
    meta_path = path / "metadata.json"
    if meta_path.is_file():
        try:
            metadata = json.loads(meta_path.read_text(encoding="utf-8"))
        except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
            problems.append(f"{meta_path}: invalid JSON: {exc}")
        if not isinstance(metadata, dict):
            problems.append(f"{meta_path}: expected a JSON object, got {type(metadata).__name__}")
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
    metrics = _read_metrics(path, problems)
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
    return RunData(path, config, config_text, metadata, cells, metrics, ident)
