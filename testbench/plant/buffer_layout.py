"""Where the bound elements of one direction (inputs or outputs) of a plant sit in its FMI
value buffer."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from testbench.plant.fmi_calls import vr_buffer
from testbench.plant.signal_map import MappingError, VariableElement
from testbench.plant.variables import n_elements, start_values

__all__ = ["BufferLayout"]


@dataclass(frozen=True)
class BufferLayout:
    """Where the bound elements of one direction (inputs or outputs) sit in the FMI buffer.

    The buffer holds every element of each distinct bound variable (value references
    :attr:`vr`, in order of first use); :attr:`positions` are the bound elements' places in
    it.  ``direct``: scalars, each bound once, in order (the buffer is the signal vector).
    """

    variables: tuple[Any, ...]
    vr: Any
    n_refs: int
    n_values: int
    positions: np.ndarray
    starts: np.ndarray
    direct: bool

    @classmethod
    def of(cls, refs: list[VariableElement], label: str) -> BufferLayout:
        if any(r.variable.type == "Float32" for r in refs):
            raise MappingError(f"{label}: Float32 signals are not supported; map Float64 variables")
        variables: list[Any] = []
        offset: dict[int, int] = {}
        for r in refs:
            if r.variable.valueReference not in offset:
                offset[r.variable.valueReference] = sum(n_elements(v) for v in variables)
                variables.append(r.variable)
        n_values = sum(n_elements(v) for v in variables)
        positions = np.array([offset[r.variable.valueReference] + r.index for r in refs], dtype=np.intp)
        starts = np.concatenate([start_values(v) for v in variables]) if variables else np.zeros(0)
        direct = n_values == len(refs) and bool(np.all(positions == np.arange(len(refs))))
        return cls(
            tuple(variables),
            vr_buffer(v.valueReference for v in variables),
            len(variables),
            n_values,
            positions,
            starts,
            direct,
        )
