"""The Model Exchange model as the integrators see it: sizes and status-checked FMI closures.

A :class:`ModelExchangeModel` is built by :class:`testbench.plant.Plant` for each FMU instance
(after instantiation) and handed to the integrators of :mod:`testbench.plant.integrators`; they
use nothing else of the plant.  Buffers are ctypes arrays or raw addresses of ``double``
arrays (:func:`testbench.plant.fmi_calls.real_buffer`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["ModelExchangeModel"]


@dataclass(frozen=True)
class ModelExchangeModel:
    """One ME instance: its continuous states, event indicators and right-hand side.

    Attributes
    ----------
    label : str
        The FMU, for messages.
    nx, nz : int
        Numbers of continuous states and of event indicators.
    set_time : callable ``(t)``
        Set the time [s].
    set_x, get_x : callable ``(buf, n)``
        Set / read the ``n`` continuous states.
    get_z : callable ``(buf, n)``
        Read the ``n`` event indicators.
    derivatives : callable ``(t, x, dx, n)``
        Right-hand side: set the time (only when it changed since the last call of this or of
        ``set_time``) and the states ``x``, read the state derivatives into ``dx``.
    directional : callable ``(seed, out)`` or None
        ``out = (d xdot / d x) @ seed`` when the FMU provides directional derivatives (and
        the plant was asked to use them).
    completed_step : callable ``()`` -> bool
        ``CompletedIntegratorStep`` (a no-op returning False when the FMU does not need it);
        True when the FMU asks for event mode.
    nominals : callable ``()`` -> ndarray, shape (nx,)
        Nominal values of the states (positive).
    """

    label: str
    nx: int
    nz: int
    set_time: Callable[[float], None]
    set_x: Callable[[Any, int], None]
    get_x: Callable[[Any, int], None]
    get_z: Callable[[Any, int], None]
    derivatives: Callable[[float, Any, Any, int], None]
    directional: Callable[[Any, Any], None] | None
    completed_step: Callable[[], bool]
    nominals: Callable[[], np.ndarray]
