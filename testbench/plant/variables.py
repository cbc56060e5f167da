"""FMI variables element by element: the size, element names and start values of FMI 3 arrays.

An FMI 3.0 variable may be an array (``<Dimension>`` children; fmpy's ``ModelVariable.shape``).
Its values are exchanged row-major under one value reference.  The testbench names one
element ``name[i]`` or ``name[i,j]`` with 1-based indices, as Modelica does.  FMI 2.0 has
scalars only (shape ``()``: one element).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["n_elements", "element_names", "split_element", "start_values", "dimensions"]


def dimensions(var: Any) -> tuple[int, ...]:
    """The shape of a variable, ``()`` for a scalar."""
    return tuple(int(d) for d in (getattr(var, "shape", None) or ()))


def n_elements(var: Any) -> int:
    """Number of scalar elements of an fmpy ``ModelVariable`` (1 for a scalar)."""
    n = 1
    for d in getattr(var, "shape", None) or ():
        n *= int(d)
    return n


def element_names(var: Any) -> list[str]:
    """``name[i,j,...]`` of every element of an array variable, row-major, 1-based."""
    shape = dimensions(var)
    if not shape:
        return [var.name]
    out: list[list[int]] = [[]]
    for d in shape:
        out = [idx + [k] for idx in out for k in range(1, d + 1)]
    return [f"{var.name}[{','.join(map(str, idx))}]" for idx in out]


_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\s*\d+\s*(?:,\s*\d+\s*)*)\]$")


def split_element(name: str, variables: Mapping[str, Any]) -> tuple[Any, int] | str | None:
    """Look up ``name``: a variable, or one element ``base[i,j]`` (1-based) of an array variable.

    Returns
    -------
    (variable, flat index) when found; a problem text when ``name`` indexes a variable
    wrongly; None when there is no such variable.
    """
    var = variables.get(name)
    if var is not None:
        return var, 0
    m = _ELEMENT.match(name)
    if m is None or m["base"] not in variables:
        return None
    var = variables[m["base"]]
    shape = dimensions(var)
    index = [int(k) for k in m["index"].split(",")]
    if not shape:
        return f"{m['base']!r} is a scalar; it has no element {name!r}"
    if len(index) != len(shape) or any(not 1 <= k <= d for k, d in zip(index, shape)):
        dims = "x".join(map(str, shape))
        return (
            f"{name!r} is outside the array {m['base']!r} of dimensions [{dims}] "
            f"(indices from 1, e.g. {element_names(var)[0]!r})"
        )
    flat = 0
    for k, d in zip(index, shape):
        flat = flat * d + (k - 1)
    return var, flat


def start_values(var: Any) -> np.ndarray:
    """The start values of all elements of a real variable (0 where none is declared).

    Raises
    ------
    ValueError
        When the declared start has neither one value nor one per element.
    """
    n = n_elements(var)
    if var.start is None:
        return np.zeros(n)
    parts = str(var.start).split()
    values = np.array([float(x) for x in parts], dtype=float)
    if values.size == 1 and n > 1:
        return np.full(n, values[0])
    if values.size != n:
        raise ValueError(f"variable {var.name!r} declares {values.size} start values for {n} elements")
    return values
