"""Run directories: layout of ``docs/architecture.md``, atomic writes, cell status, resume.

Every file is written to a temporary file in the same folder and moved into place with
:func:`os.replace`, so a reader (or an interrupted run) never sees a half-written file. A cell is
finished when its ``status.json`` exists; ``status.json`` is written last, after the cell's data
files, so a cell whose status exists has all its files.
"""

from __future__ import annotations

import io
import json
import os
import re
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = [
    "RunDirError",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_json",
    "write_parquet",
    "write_csv",
    "read_json",
    "new_run_dir",
    "cell_dir",
    "read_status",
    "finished_cells",
]


class RunDirError(ValueError):
    """A run directory is missing or inconsistent."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder + os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON atomically (NaN/inf written as null)."""
    atomic_write_text(path, json.dumps(_json_safe(obj), indent=2, sort_keys=False) + "\n")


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


def write_parquet(path: Path, df: pd.DataFrame) -> None:
    """Write ``df`` as Parquet (pyarrow) atomically."""
    buf = io.BytesIO()
    df.to_parquet(buf, engine="pyarrow", index=False)
    atomic_write_bytes(path, buf.getvalue())


def write_csv(path: Path, df: pd.DataFrame) -> None:
    """Write ``df`` as CSV atomically (full float precision)."""
    atomic_write_text(path, df.to_csv(index=False, float_format="%.17g"))


def read_json(path: Path) -> Any:
    """Read a JSON file, naming the file on failure."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise RunDirError(f"{path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{path} is not valid JSON: {exc}") from None


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "run"


def new_run_dir(reports_dir: Path, config_name: str, clock: Callable[[], float] = time.time) -> Path:
    """Create ``reports_dir/<YYYYmmdd-HHMMSS>-<config>/`` (with a suffix if it exists)."""
    reports_dir = Path(reports_dir)
    reports_dir.mkdir(parents=True, exist_ok=True)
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
    raise RunDirError(f"cannot create a new run directory under {reports_dir}")


def cell_dir(run_dir: Path, cell_id: str) -> Path:
    """Folder of one cell."""
    return Path(run_dir) / "cells" / cell_id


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

