"""Declarative checking of the input files: a TOML table declared as a pydantic model.

A reader declares each table as a :class:`Table` (a pydantic model that refuses unknown keys and
converts nothing: a string is no number, ``true`` is no integer, ``nan`` and ``inf`` are no
finite numbers), its numbers with :func:`quantity` (unit, range and help in one place; also
inside a list or table, ``Annotated[float, quantity(...)]``), its names from a fixed list with
:func:`choice`, a list without repeats with :func:`distinct`, a path relative to the file with
:func:`existing_path`, a pattern with :func:`matching`, a table that may be written as one
string with :func:`shorthand`, a key no longer read with :func:`retired`. :func:`check`
validates a parsed table and turns every problem pydantic finds (all of them, not the first)
into one line of the form (:func:`validated` raises them)::

    <file> [table.sub].key: expected a number > 0 s, got -1.0 (the sample time)
    <file> [campaign]: unknown key 'seeds'; valid keys: ['cases', ...] (did you mean 'seed'?)
    <file> criteria[0]: missing required key 'method' (a method id such as 'cffsir')

The file and the dotted key are named, a misspelled key or name gets its close matches, a
number its unit and allowed range. A check across keys is a validator of the table that raises
:class:`Problems`, each problem at its own key. What depends on other files (a scenario that
must exist, a method of this campaign) stays with the reader.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import operator
import types
import typing
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import GenericAlias
from typing import Annotated, Any, TypeVar

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    create_model,
)
from pydantic.fields import FieldInfo

from .forms import distinct, exactly_one, existing_path, matching, retired, shorthand

__all__ = [
    "Problems",
    "Table",
    "check",
    "choice",
    "dataclass_table",
    "distinct",
    "close_matches",
    "did_you_mean",
    "entries",
    "exactly_one",
    "existing_path",
    "matching",
    "nonzero",
    "quantity",
    "raise_problems",
    "retired",
    "shorthand",
    "unknown",
    "validated",
]

M = TypeVar("M", bound=BaseModel)


class Table(BaseModel):
    """A TOML table: unknown keys are refused and nothing is converted (pydantic strict mode;
    an integer is still taken for a float), non-finite numbers are refused."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False, populate_by_name=True)


def close_matches(name: str, candidates: Iterable[str], n: int = 3, parts: bool = False) -> list[str]:
    """The candidates closest to ``name`` (case-insensitive; best first, at most ``n``); with
    ``parts``, then those that hold ``name`` or begin it before a ``_`` (``w_FL``: ``w``)."""
    cands = [str(c) for c in candidates]
    lower = {c.lower(): c for c in cands}
    low = str(name).lower()
    found = [lower[m] for m in difflib.get_close_matches(low, list(lower), n=n, cutoff=0.6)]
    if parts:
        found += [c for c in cands if c not in found and (low in c.lower() or low.startswith(c.lower() + "_"))]
    return found[:n]


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """``" (did you mean 'seed'?)"`` or ``""`` when nothing is close."""
    found = close_matches(name, candidates)
    if not found:
        return ""
    return f" (did you mean {' or '.join(map(repr, found))}?)"


def quantity(
    default: Any = ...,
    *,
    unit: str = "",
    help: str = "",
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    alias: str | None = None,
) -> Any:
    """A number field: its default (``...``: required), unit (``"s"``, ``"N"``, ``""`` for none),
    allowed range and help, which the messages quote."""
    return Field(
        default,
        gt=gt,
        ge=ge,
        lt=lt,
        le=le,
        alias=alias,
        description=help or None,
        json_schema_extra={"unit": unit} if unit else None,
    )


def entries(default: Any = ..., *, item: str, help: str = "") -> Any:
    """A list field that needs at least one entry: ``needs at least one <item>`` when empty."""
    return Field(default, min_length=1, description=help or None, json_schema_extra={"item": item})


def choice(values: Sequence[str], noun: str, plural: str = "") -> Any:
    """A string type that must be one of ``values``; a wrong one is ``unknown <noun> 'x';
    valid <plural or noun + s>: [...]`` with the close matches (``Annotated[str, choice(...)]``)."""
    valid = list(values)

    def one_of(value: str) -> str:
        if value not in valid:
            raise ValueError(unknown(noun, value, valid, plural))
        return value

    return AfterValidator(one_of)


def unknown(noun: str, value: str, valid: Sequence[str], plural: str = "") -> str:
    """``unknown <noun> 'x'; valid <plural or noun + s>: [...]`` with the close matches (for a
    name that must be one of a list only a reader knows, such as the scenarios found)."""
    return f"unknown {noun} {value!r}; valid {plural or noun + 's'}: {list(valid)}{did_you_mean(value, valid)}"


class Problems(ValueError):
    """Raised by a validator of a table for problems at keys below it: ``(keys, text)`` each,
    ``keys`` a tuple from the table (``("campaign", "optional")``); each is one message."""

    def __init__(self, found: Iterable[tuple[tuple[Any, ...], str]]) -> None:
        self.found = list(found)
        super().__init__("; ".join(text for _, text in self.found))

    @classmethod
    def raise_any(cls, found: Iterable[tuple[tuple[Any, ...], str]]) -> None:
        """Raise the problems ``found``, if there are any."""
        problems = cls(found)
        if problems.found:
            raise problems


def raise_problems(error: type[Exception], title: str, problems: Sequence[str]) -> None:
    """Raise ``error("<title>:\n  <problem>\n  ...")`` when there are problems."""
    if problems:
        raise error(f"{title}:\n  " + "\n  ".join(problems))


def nonzero(value: float) -> float:
    """A number other than 0 (``Annotated[float, AfterValidator(nonzero)]``: a scale factor)."""
    if value == 0:
        raise ValueError("expected a non-zero number, got 0")
    return value


def check(
    model: type[M],
    data: Any,
    where: str,
    problems: list[str],
    root: str = "",
    tables: bool = True,
    hint: str = "",
    base: Path | None = None,
) -> M | None:
    """``data`` validated as ``model``; every problem is appended to ``problems`` (None then).

    Parameters
    ----------
    model : Table subclass
    data : object
        The parsed TOML (a table, or an array of tables for a ``list[...]`` root).
    where : str
        The file, first in every message.
    root : str
        The name of ``data`` in its file (``"criteria"`` for ``[[criteria]]``; ``""``: the file).
    tables : bool
        Write the keys that lead to a table as ``[a.b]`` (a campaign file) rather than ``a.b``.
    hint : str
        Added to the message of an unknown key (why it has no place here).
    base : Path or None
        The folder the file's relative paths start from (:func:`existing_path`).
    """
    try:
        return model.model_validate(data, context=None if base is None else {"base": base})
    except ValidationError as exc:
        problems.extend(messages(exc, model, data, where, root, tables, hint))
        return None


def validated(model: type[M], data: Any, where: str, error: type[Exception], title: str, base: Path | None = None) -> M:
    """``data`` validated as ``model`` (:func:`check`), or ``error`` raised with every problem
    (:func:`raise_problems`: ``<title>:`` and one line each)."""
    problems: list[str] = []
    table = check(model, data, where, problems, base=base)
    raise_problems(error, title, problems)
    assert table is not None
    return table


def messages(
    exc: ValidationError,
    model: type[BaseModel],
    data: Any,
    where: str,
    root: str = "",
    tables: bool = True,
    hint: str = "",
) -> list[str]:
    """One line per error of ``exc`` (see :func:`check`)."""
    out = []
    for err in exc.errors(include_url=False):
        loc = tuple(k for k in err["loc"] if k != "[key]")  # a bad key of a dict: the key's table
        kind = err["type"]
        if kind in ("extra_forbidden", "missing"):
            parent, key = loc[:-1], str(loc[-1])
            if kind == "extra_forbidden":
                text = _unknown(model, parent, key, root, tables) + hint
            else:
                text = _missing(model, parent, key)
            out.append(_join(where, _path(root, parent, data, tables, whole=True)) + f": {text}")
            continue
        found = (err.get("ctx") or {}).get("error")
        if isinstance(found, Problems):  # a validator's problems, each at its key
            out.extend(_join(where, _path(root, (*loc, *keys), data, tables)) + f": {t}" for keys, t in found.found)
            continue
        whole = kind in ("model_type", "dict_type", "model_attributes_type")  # the key names a table
        path = _path(root, loc, data, tables, whole=whole)
        out.append(_join(where, path) + f": {_text(err, _field(model, loc))}")
    return out


def _join(where: str, path: str) -> str:
    return " ".join(p for p in (where, path) if p)


def _path(root: str, loc: tuple[Any, ...], data: Any, tables: bool, whole: bool = False) -> str:
    """``[a.b].c`` (``whole``: ``[a.b.c]``, the table itself) or, inside an array, ``a[0].b``."""
    if tables and not root and len(loc) >= 2 and isinstance(loc[0], str) and isinstance(loc[1], int):
        head = f"[[{loc[0]}]] #{loc[1] + 1}"  # an array of tables, numbered from 1 as in the file
        return head + "".join(f".{k}" if not isinstance(k, int) else f"[{k}]" for k in loc[2:])
    parts: list[str] = [root] if root else []
    n_table = len(parts)
    value = data
    for i, k in enumerate(loc):
        if isinstance(k, int):
            if parts:
                parts[-1] += f"[{k}]"
            else:
                parts.append(f"[{k}]")
        else:
            parts.append(str(k))
        value = value[k] if isinstance(value, (dict, list)) and _has(value, k) else None
        if isinstance(value, dict) or (whole and i == len(loc) - 1):
            n_table = len(parts)
    if not parts:
        return ""
    indexed = any("[" in p for p in parts[:n_table])
    if not tables or indexed or n_table == 0:
        return ".".join(parts)
    head = "[" + ".".join(parts[:n_table]) + "]"
    return head + "".join("." + p for p in parts[n_table:])


def _has(value: Any, k: Any) -> bool:
    if isinstance(value, dict):
        return k in value
    return isinstance(k, int) and 0 <= k < len(value)


def _models_in(annotation: Any) -> list[Any]:
    """The annotation unwrapped: Optional/Union members, Annotated's type, containers' items."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _models_in(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return [m for a in typing.get_args(annotation) for m in _models_in(a)]
    return [annotation]


def _step(annotation: Any, key: Any) -> Any:
    """The annotation of ``key`` inside a value of type ``annotation`` (None: unknown)."""
    for a in _models_in(annotation):
        if isinstance(a, type) and issubclass(a, BaseModel):
            f = _field_named(a, key)
            if f is not None:
                return f.annotation, f
        origin = typing.get_origin(a)
        if origin in (dict, list, tuple) or (
            isinstance(origin, type) and issubclass(origin, (typing.Mapping, typing.Sequence))
        ):
            args = typing.get_args(a)
            if args:
                item = args[-1] if origin is not tuple else args[0]
                return item, _declared(item)  # an item's own quantity (unit, range, help), if any
    return None, None


def _declared(annotation: Any) -> FieldInfo | None:
    """The field declaration inside ``Annotated[float, quantity(...)]``, or None."""
    if typing.get_origin(annotation) is Annotated:
        return next((m for m in typing.get_args(annotation)[1:] if isinstance(m, FieldInfo)), None)
    return None


def _field_named(model: type[BaseModel], key: Any) -> FieldInfo | None:
    for name, f in model.model_fields.items():
        if key in (name, f.alias):
            return f
    return None


def _at(model: type[BaseModel], loc: tuple[Any, ...]) -> tuple[Any, FieldInfo | None]:
    annotation: Any = model
    field: FieldInfo | None = None
    for k in loc:
        annotation, f = _step(annotation, k)
        if annotation is None:
            return None, None
        if f is not None:
            field = f
        elif not isinstance(k, int):
            field = None
    return annotation, field


def _field(model: type[BaseModel], loc: tuple[Any, ...]) -> FieldInfo | None:
    # pydantic adds the member of a union or the validator to the location ("function-after[...]")
    clean = tuple(
        k for k in loc if isinstance(k, int) or not str(k).startswith(("function-", "list[", "dict[", "[key]"))
    )
    return _at(model, clean)[1]


def _keys(model: type[BaseModel], parent: tuple[Any, ...]) -> list[str]:
    annotation, _ = _at(model, parent) if parent else (model, None)
    for a in _models_in(annotation):
        if isinstance(a, type) and issubclass(a, BaseModel):
            return sorted(f.alias or n for n, f in a.model_fields.items() if not f.exclude)
    return []


def _unknown(model: type[BaseModel], parent: tuple[Any, ...], key: str, root: str, tables: bool) -> str:
    valid = _keys(model, parent)
    if tables and not parent and not root:  # a top-level table of the file
        return f"unknown table [{key}]; valid tables: {valid}{did_you_mean(key, valid)}"
    return f"unknown key {key!r}; valid keys: {valid}{did_you_mean(key, valid)}"


def _missing(model: type[BaseModel], parent: tuple[Any, ...], key: str) -> str:
    f = _field(model, (*parent, key))
    return f"missing required key {key!r}" + (f" ({f.description})" if f is not None and f.description else "")


_TYPES = {
    "int_type": "int",
    "float_type": "float",
    "string_type": "str",
    "bool_type": "bool",
    "list_type": "list",
    "tuple_type": "list",
    "int_from_float": "int",
}


def _text(err: Any, field: FieldInfo | None) -> str:
    """The message of one error: what was expected (unit, range, help) and what arrived."""
    kind, value, ctx = err["type"], err.get("input"), err.get("ctx") or {}
    got = f", got {value!r}"
    help_ = f" ({field.description})" if field is not None and field.description else ""
    if kind in ("model_type", "dict_type", "model_attributes_type"):  # help reads "of plants (...)"
        return "must be a table" + (f" {field.description}" if field is not None and field.description else "") + got
    if kind in _TYPES:
        return f"expected {_TYPES[kind]}{got}{help_}"
    if kind == "string_too_short":
        return f"expected a non-empty string{got}{help_}"
    if kind == "finite_number":
        return f"expected a finite number{_range(field)}{got}{help_}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        noun = "an integer" if field is not None and _is_int(field) else "a number"
        return f"expected {noun}{_range(field)}{got}{help_}"
    if kind == "literal_error":
        return f"expected one of {_literals(field) or ctx.get('expected')}{got}{help_}"
    if kind == "too_short":
        least = ctx.get("min_length", 1)
        item = _extra(field).get("item")
        if least == 1 and item:
            return f"needs at least one {item}"
        return f"needs at least {least} {'entry' if least == 1 else 'entries'}{help_}"
    if kind == "too_long":
        return f"expected at most {ctx.get('max_length')} entries{got}{help_}"
    if kind in ("value_error", "assertion_error"):
        return str(ctx.get("error", err["msg"]))
    return f"{err['msg'][0].lower()}{err['msg'][1:]}{got}{help_}"


def _literals(field: FieldInfo | None) -> list[Any] | None:
    if field is None:
        return None
    for a in _models_in(field.annotation):
        if typing.get_origin(a) is typing.Literal:
            return list(typing.get_args(a))
    return None


def _range(field: FieldInfo | None) -> str:
    """`` > 0 s``, `` in [0, 1)`` or `` in 1..1000``: the field's bounds and unit."""
    if field is None:
        return ""
    bounds: dict[str, float] = {}
    for m in field.metadata:
        for k in ("gt", "ge", "lt", "le"):
            if getattr(m, k, None) is not None:
                bounds[k] = getattr(m, k)
    extra = _extra(field)
    unit = f" {extra['unit']}" if extra.get("unit") else ""
    low = ("gt", bounds["gt"]) if "gt" in bounds else ("ge", bounds["ge"]) if "ge" in bounds else None
    high = ("lt", bounds["lt"]) if "lt" in bounds else ("le", bounds["le"]) if "le" in bounds else None
    if low and high:
        if low[0] == "ge" and high[0] == "le" and _whole(low[1]) and _whole(high[1]) and _is_int(field):
            return f" in {low[1]:g}..{high[1]:g}{unit}"
        return f" in {'(' if low[0] == 'gt' else '['}{low[1]:g}, {high[1]:g}{')' if high[0] == 'lt' else ']'}{unit}"
    ops = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
    one = low or high
    return f" {ops[one[0]]} {one[1]:g}{unit}" if one else unit


def _extra(field: FieldInfo | None) -> dict[str, Any]:
    extra = field.json_schema_extra if field is not None else None
    return extra if isinstance(extra, dict) else {}


def _whole(x: float) -> bool:
    return math.isfinite(x) and float(x).is_integer()


def _is_int(field: FieldInfo) -> bool:
    return any(a is int for a in _models_in(field.annotation))


def dataclass_table(cls: type, **types: Any) -> Any:
    """The :class:`Table` of a dataclass's init fields (one definition: the dataclass's): each
    key optional but for the fields without a default, of the field's type (a tuple is a TOML
    array: ``list[float]``; ``types`` overrides a field's). Build the object from
    ``table.model_dump(exclude_unset=True)``, so that the dataclass's defaults and checks apply."""
    hints = typing.get_type_hints(cls)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init or f.name.startswith("_"):
            continue
        typ = types.get(f.name, hints[f.name])
        if typing.get_origin(typ) is tuple:
            typ = GenericAlias(list, (typing.get_args(typ)[0],))  # tuple[X, ...] read as list[X]
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        fields[f.name] = (typ, ...) if required else (typ | None, None)
    return create_model(f"{cls.__name__}Table", __base__=Table, __doc__=f"The table of {cls.__name__}.", **fields)


# building objects from checked tables, and keys a variant of a table refuses
T = TypeVar("T")


def given(table: BaseModel) -> dict[str, Any]:
    """The keys a checked table was given, with their values (a TOML array as a tuple), to build
    an object from: what was left out keeps the object's default."""
    out = {}
    for key in table.model_fields_set:
        value = getattr(table, key)
        out[key] = tuple(value) if isinstance(value, list) else value
    return out


def built(model: type[BaseModel], make: typing.Callable[..., Any]) -> Any:
    """The type of a table read as the object ``make(**given(table))`` (``key: built(T, cls)``):
    its keys are checked by ``model``, then what ``make`` refuses (a ValueError, such as a
    dataclass's ``__post_init__`` check across keys) is the table's problem."""

    def build(table: BaseModel) -> Any:
        return make(**given(table))

    return Annotated[model, AfterValidator(build)]


def refused(reason: str) -> Any:
    """The type of a key this variant of a table does not take (``key: refused("...") = None``):
    giving it is the problem ``<file> [table].key: <reason>``."""

    def refuse(value: Any) -> Any:
        raise ValueError(reason)

    return Annotated[Any, AfterValidator(refuse)]


def read_as(model: type[BaseModel], make: typing.Callable[..., T], data: Any, root: str, error: type[Exception]) -> T:
    """``make(**given(table))`` of ``data`` checked as ``model``, or ``error`` listing every problem
    ("; "-joined, the keys named from ``root``) or what ``make`` refused (``<root>: ...``)."""
    problems: list[str] = []
    table = check(model, data, "", problems, root=root, tables=False)
    if table is not None:
        try:
            return make(**given(table))
        except ValueError as exc:
            problems.append(f"{root}: {exc}")
    raise error("; ".join(problems))


def ranged(default: Any = dataclasses.MISSING, **bounds: Any) -> Any:
    """A dataclass field with a range and unit, as :func:`quantity` takes them (``rate: float =
    ranged(300.0, gt=0, unit="deg/s")``; no default: required), which :func:`check_ranges` checks
    in ``__post_init__``."""
    spec = quantity(... if default is dataclasses.MISSING else default, **bounds)
    return dataclasses.field(default=default, metadata={"quantity": spec})


def check_ranges(obj: Any, what: str, error: type[Exception]) -> None:
    """Raise ``error`` (``<what> 'rate' must be > 0 deg/s, got -1.0``, "; "-joined) for every field
    of the dataclass ``obj`` that is not a finite number in the range :func:`ranged` declared
    (None passes where it is the default)."""
    problems = []
    for f in dataclasses.fields(obj):
        spec, value = f.metadata.get("quantity"), getattr(obj, f.name)
        if spec is None or (value is None and f.default is None):
            continue
        bounds = [(k, getattr(m, k)) for m in spec.metadata for k in _OPS if getattr(m, k, None) is not None]
        number = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
        if not (number and all(_OPS[k](value, b) for k, b in bounds)):
            problems.append(f"{what} {f.name!r} must be{_range(spec) if bounds else ' a finite number'}, got {value!r}")
    if problems:
        raise error("; ".join(problems))


_OPS = {"gt": operator.gt, "ge": operator.ge, "lt": operator.lt, "le": operator.le}
