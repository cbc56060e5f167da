"""Modelica -> FMU exporter of fxbench (``fxbench export``).

Default backend: pymoca + casadi -> FMI 3.0 Model Exchange, patched and validated
(docs/plant.md). Optional backend: OpenModelica (``omc`` through OMPython) -> FMI 2.0 ME + CS.
"""

from .api import (
    BACKENDS,
    EXPORTER_VERSION,
    MODELS,
    FmuFileError,
    ensure_fmu,
    export_model,
    fmu_metadata,
    fmu_source_hash,
    is_stale,
)
from .errors import (
    AlgebraicLoopError,
    BackendUnavailableError,
    CompileError,
    ExportError,
    ModelicaSourceError,
    ModelicaSyntaxError,
    UnknownModelError,
    UnsupportedConstructError,
)
from .sources import source_hash

__all__ = [
    "BACKENDS", "EXPORTER_VERSION", "MODELS", "FmuFileError", "ensure_fmu", "export_model",
    "fmu_metadata", "fmu_source_hash", "is_stale", "source_hash", "AlgebraicLoopError",
    "BackendUnavailableError", "CompileError", "ExportError", "ModelicaSourceError",
    "ModelicaSyntaxError", "UnknownModelError", "UnsupportedConstructError",
]
