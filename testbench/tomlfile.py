"""TOML reading for every configuration file of the testbench (one home for the tomllib fallback).

Python 3.11 has :mod:`tomllib`; on 3.10 (the floor in ``pyproject.toml``) the same parser is the
``tomli`` package, a dependency there.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["TOMLDecodeError", "decode", "loads", "read_toml"]

TOMLDecodeError = tomllib.TOMLDecodeError


def loads(text: str) -> dict[str, Any]:
    """Parse TOML text (raises :data:`TOMLDecodeError`)."""
    return tomllib.loads(text)


def read_toml(path: Path | str, error: type[Exception], what: str = "file") -> dict[str, Any]:
    """Read and parse a TOML file; every failure is raised as ``error`` naming the file.

    Parameters
    ----------
    path : path-like
    error : exception class
        Raised (with a message naming ``path``) when the file is missing, unreadable or not TOML.
    what : str
        What the file is, for the messages (e.g. ``"configuration"``).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} {str(path)!r} does not exist") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    text = decode(data, path, error)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


_BOMS = {b"\xff\xfe": "UTF-16", b"\xfe\xff": "UTF-16", b"\x00\x00\xfe\xff": "UTF-32", b"\xff\xfe\x00\x00": "UTF-32"}


def decode(data: bytes, path: Path | str, error: type[Exception]) -> str:
    """The text of a TOML file: UTF-8 (a leading UTF-8 byte-order mark is dropped).

    Raises
    ------
    error
        The bytes are not UTF-8; the message names the file, where the first bad byte is and,
        for a UTF-16/32 byte-order mark, the encoding the file was saved in.
    """
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        for bom, name in sorted(_BOMS.items(), key=lambda kv: -len(kv[0])):
            if data.startswith(bom):
                raise error(f"{path}: saved as {name}; TOML files must be UTF-8 (re-save it as UTF-8)") from None
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise error(
            f"{path}: not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line}, "
            f"column {col}; TOML files must be UTF-8 (re-save it as UTF-8)"
        ) from None
