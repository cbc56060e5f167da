"""Start values handed to a plant: checked against the model description before any binary runs.

:func:`validate_start_values` checks names (unknown ones get close matches), whether the
variable may be given a start value at all, its type and its declared ``min``/``max``, and
reports every problem at once.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from testbench.plant.errors import ParameterError
from testbench.plant.variables import dimensions, element_names, n_elements, split_element, start_values

__all__ = ["StartValue", "validate_start_values"]

_REAL = ("Real", "Float64", "Float32")


@dataclass(frozen=True)
class StartValue:
    """A checked start value: the fmpy ``ModelVariable`` and the value of its type."""

    variable: Any
    value: Any


def _settable(md: Any) -> list[str]:
    return [
        v.name
        for v in md.modelVariables
        if v.causality in ("parameter", "input") or (v.initial in ("exact", "approx") and v.variability != "constant")
    ]


def _fixed(var: Any) -> bool:
    """True for a variable that cannot be given a start value."""
    return (
        var.variability == "constant"
        or var.causality in ("calculatedParameter", "independent")
        or var.initial == "calculated"
        or (var.causality in ("output", "local") and var.initial not in ("exact", "approx"))
    )


def validate_start_values(md: Any, parameters: Mapping[str, Any], label: str) -> tuple[StartValue, ...]:
    """Check start values by FMU variable name and convert them to the variables' types.

    An FMI 3 array variable takes a sequence with one value per element (nested sequences
    are read row-major) under its own name, or single elements as ``name[i]`` /
    ``name[i,j]`` (1-based; the other elements keep their declared start values).

    Parameters
    ----------
    md : fmpy ModelDescription
    parameters : mapping of str to value
        Parameters, or states / inputs with an exact or approximate start.
    label : str
        The FMU, for the message.

    Returns
    -------
    tuple of StartValue
        One per variable; the value of an array variable is a list of all its elements.

    Raises
    ------
    ParameterError
        Listing every unknown name (with close matches), fixed variable, wrong type, wrong
        array size or index, or value outside ``[min, max]``.
    """
    variables = {v.name: v for v in md.modelVariables}
    problems: list[str] = []
    scalars: list[StartValue] = []
    arrays: dict[str, tuple[Any, list]] = {}
    for name, value in parameters.items():
        hit = split_element(name, variables)
        if hit is None:
            close = difflib.get_close_matches(name, _settable(md), n=5, cutoff=0.6)
            hint = f" Close matches: {', '.join(close)}." if close else ""
            problems.append(f"unknown parameter {name!r}.{hint}")
            continue
        if isinstance(hit, str):
            problems.append(hit)
            continue
        var, index = hit
        if _fixed(var):
            problems.append(
                f"{var.name!r} (causality {var.causality}, variability {var.variability}, "
                f"initial {var.initial}) cannot be given a start value"
            )
            continue
        try:
            if not dimensions(var):
                scalars.append(StartValue(var, _convert(var, value)))
            elif name == var.name:
                arrays[var.name] = (var, _convert_array(var, value))
            else:
                values = arrays.get(var.name, (var, _declared(var)))[1]
                values[index] = _convert(var, value)
                arrays[var.name] = (var, values)
        except ParameterError as exc:
            problems.append(str(exc))
    if problems:
        raise ParameterError(f"{label}: bad parameters:\n  - " + "\n  - ".join(problems))
    return tuple(scalars) + tuple(StartValue(var, values) for var, values in arrays.values())


def _declared(var: Any) -> list:
    """The declared start values of a numeric array variable, in its type."""
    if var.type not in _REAL and var.type in ("Boolean", "String", "Binary", "Clock"):
        raise ParameterError(
            f"{var.name!r} is an array of {var.type}: only numeric arrays can be given start values element by element"
        )
    try:
        values = start_values(var)
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    return [float(x) if var.type in _REAL else int(x) for x in values]


def _convert_array(var: Any, value: Any) -> list:
    """All elements of an array start value, converted and checked."""
    shape = dimensions(var)
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ParameterError(
            f"{var.name!r} is an array of dimensions "
            f"[{'x'.join(map(str, shape))}]: give a sequence of "
            f"{n_elements(var)} values or set elements as "
            f"{element_names(var)[0]!r}"
        )
    flat = np.asarray(value, dtype=object).reshape(-1).tolist()
    if len(flat) != n_elements(var):
        raise ParameterError(
            f"{var.name!r} has {n_elements(var)} elements ([{'x'.join(map(str, shape))}]), got {len(flat)} values"
        )
    _declared(var)  # refuses non-numeric arrays
    return [_convert(var, x) for x in flat]


def _convert(var: Any, value: Any) -> Any:
    """Convert a parameter value to the FMU variable's type, checking min/max."""
    t = var.type
    name = var.name
    if t in _REAL:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise ParameterError(f"{name!r} expects a real number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{name!r} must be finite, got {value!r}")
    elif t == "Boolean":
        if not isinstance(value, (bool, np.bool_)):
            raise ParameterError(f"{name!r} expects a boolean, got {value!r}")
        value = bool(value)
    elif t == "String":
        if not isinstance(value, str):
            raise ParameterError(f"{name!r} expects a string, got {value!r}")
        return value
    elif t in ("Binary", "Clock"):
        raise ParameterError(f"{name!r} is of type {t}, which cannot be set as a parameter")
    else:
        if isinstance(value, (bool, np.bool_)) or not (
            isinstance(value, (int, np.integer)) or (isinstance(value, float) and value.is_integer())
        ):
            raise ParameterError(f"{name!r} expects an integer ({t}), got {value!r}")
        value = int(value)
    for bound, op in (("min", lambda v, b: v < b), ("max", lambda v, b: v > b)):
        limit = getattr(var, bound, None)
        if limit is not None and t != "Boolean":
            try:
                b = float(limit)
            except (TypeError, ValueError):
                continue
            if op(value, b):
                raise ParameterError(f"{name!r} = {value!r} is outside {_range(var)} (the FMU's declared min/max)")
    return value


def _range(var: Any) -> str:
    """``[min, max]`` of a variable as written for a reader (``-inf``/``inf`` where none)."""

    def fmt(limit: Any, default: str) -> str:
        try:
            return f"{float(limit):g}"
        except (TypeError, ValueError):
            return default

    return f"[{fmt(var.min, '-inf')}, {fmt(var.max, 'inf')}]"
