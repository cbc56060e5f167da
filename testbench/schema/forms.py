"""The forms a field may be declared with beyond its type (:mod:`testbench.schema`): a table
written as one string, a string of a pattern, keys that exclude each other, a list without
repeats, a path relative to the file, a key no longer read. Each raises the message the
problem's line quotes; none knows a file format."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from pydantic import AfterValidator, BaseModel, BeforeValidator, ValidationInfo, model_validator

__all__ = ["distinct", "exactly_one", "existing_path", "matching", "retired", "shorthand"]


def shorthand(key: str, expected: str) -> Any:
    """A table that may be written as the string of its one key: ``"x"`` is ``{ <key> = "x" }``;
    a value that is neither is ``expected <expected>, got ...``
    (``Annotated[Binding, shorthand("variable", "a variable name or a table { variable = ... }")]``)."""

    def expand(value: Any) -> Any:
        if isinstance(value, str):
            return {key: value}
        if not isinstance(value, dict):
            raise ValueError(f"expected {expected}, got {value!r}")
        return value

    return BeforeValidator(expand)


def matching(pattern: str, expected: str) -> Any:
    """A string that matches the regular expression ``pattern`` whole; ``expected <expected>,
    got 'x'`` otherwise (``Annotated[str, matching(r"[A-Za-z_]\\w*", "an identifier")]``)."""
    regex = re.compile(pattern)

    def matches(value: str) -> str:
        if not regex.fullmatch(value):
            raise ValueError(f"expected {expected}, got {value!r}")
        return value

    return AfterValidator(matches)


def exactly_one(*names: str) -> Any:
    """A validator of a table: exactly one of the fields ``names`` given (not None), else ``give
    exactly one of 'a' (<its help>) and 'b' (...)``. In the table's body:
    ``_one = exactly_one("class_", "entry_point")``."""

    def one(table: BaseModel) -> BaseModel:
        if sum(getattr(table, n) is not None for n in names) != 1:
            fields = [type(table).model_fields[n] for n in names]
            keys = [
                repr(f.alias or n) + (f" ({f.description})" if f.description else "") for n, f in zip(names, fields)
            ]
            raise ValueError(f"give exactly one of {' and '.join(keys)}")
        return table

    return model_validator(mode="after")(one)


def distinct(noun: str) -> Any:
    """A list that names nothing twice; ``<noun> 'x' is listed twice`` otherwise
    (``Annotated[list[str], distinct("method")]``)."""

    def once(values: list[Any]) -> list[Any]:
        twice = list(dict.fromkeys(v for i, v in enumerate(values) if v in values[:i]))
        if twice:
            raise ValueError(f"{noun} {', '.join(map(repr, twice))} {'is' if len(twice) == 1 else 'are'} listed twice")
        return values

    return AfterValidator(once)


def existing_path(what: str, folder: bool | None = False) -> Any:
    """A path the file gives relative to its own folder (``check(..., base=folder)``; without
    one, the working folder), read as the absolute path; ``<what> '<path>' does not exist`` when
    it is no file (``folder``: no folder; None: neither). ``Annotated[str, existing_path("FMU file")]``."""

    def resolved(value: str, info: ValidationInfo) -> str:
        try:
            path = (Path((info.context or {}).get("base", ".")) / value).resolve()
        except (RuntimeError, OSError) as exc:  # a symlink loop (RuntimeError before 3.13)
            raise ValueError(f"{what} {value!r} cannot be resolved: {exc}") from None
        if not (path.exists() if folder is None else path.is_dir() if folder else path.is_file()):
            raise ValueError(f"{what} {str(path)!r} does not exist")
        return str(path)

    return AfterValidator(resolved)


def retired(message: str) -> Any:
    """A key no longer read: given, it is refused with ``message`` (what to write instead); it
    is no valid key (``grid: Annotated[Any, retired("...")] = Field(None, exclude=True)``)."""

    def refuse(value: Any) -> Any:
        raise ValueError(message)

    return AfterValidator(refuse)
