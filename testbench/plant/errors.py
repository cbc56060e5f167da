"""Exceptions raised by :class:`testbench.plant.Plant` and the FMU file and FMI call layers.

Two families: mistakes in what the user hands over (``ValueError`` subclasses: the FMU file, its
platform binaries, parameter values) and failures while the plant runs (``PlantError``, a
``RuntimeError``: FMI status, integrator, call order).  All are re-exported by
:mod:`testbench.plant`; the signal-map errors are in :mod:`testbench.plant.signal_map`.
"""

from __future__ import annotations

__all__ = [
    "PlantError",
    "FMUFileError",
    "FMUPlatformError",
    "ParameterError",
    "FMIStatusError",
    "IntegrationError",
    "PlantStateError",
]


class PlantError(RuntimeError):
    """Base class of the runtime failures of a plant."""


class FMUFileError(ValueError):
    """The FMU file is missing, not a zip archive, or has no valid modelDescription.xml."""


class FMUPlatformError(FMUFileError):
    """The FMU has no binary for this platform (or for the requested interface)."""


class ParameterError(ValueError):
    """A parameter name, type or value does not fit the FMU."""


class FMIStatusError(PlantError):
    """An FMI function returned Discard, Error or Fatal (or asked to terminate)."""

    def __init__(self, message: str, function: str = "", status: int = 0):
        super().__init__(message)
        self.function = function
        self.status = status


class IntegrationError(PlantError):
    """The Model Exchange integrator failed (e.g. CVODE could not reach the next sample)."""


class PlantStateError(PlantError):
    """A plant method was called in the wrong state (e.g. ``advance`` before ``reset``)."""
