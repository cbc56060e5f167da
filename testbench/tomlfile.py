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

__all__ = ["TOMLDecodeError", "loads", "read_toml"]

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
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{what} {str(path)!r} does not exist") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
