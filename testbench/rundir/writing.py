"""Encoders and atomic writers of the files of a run directory (JSON, Parquet, CSV) and the
content hashes ``status.json`` records; every file goes through
:func:`~testbench.rundir.atomic.atomic_write_bytes` (temporary file beside it, then
``os.replace``)."""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Any

import pandas as pd

from .atomic import atomic_write_bytes, atomic_write_text

__all__ = [
    "json_bytes",
    "write_json",
    "PARQUET_COMPRESSION",
    "parquet_bytes",
    "write_parquet",
    "write_csv",
    "content_hash",
    "file_hash",
]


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
