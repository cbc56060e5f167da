"""Modelica -> FMU exporter of fxbench (``fxbench export``).

Default backend: pymoca + casadi -> FMI 3.0 Model Exchange and Co-Simulation, patched and
validated, and its FMI 2.0 ME + CS twin (docs/plant.md). Optional backend: OpenModelica
(``omc`` through OMPython) -> FMI 2.0 ME + CS. FMI 3.0 files go to ``fmu/``, FMI 2.0 files to
``fmu/fmi2/`` (:func:`fmu_path`). C sources, compiler and packing: :mod:`.build`.
"""

from .api import (
    BACKENDS,
    EXPORTER_VERSION,
    MODELS,
    FmuFileError,
    ensure_fmi2,
    ensure_fmu,
    export_model,
    fmu_metadata,
    fmu_path,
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
    "BACKENDS",
    "EXPORTER_VERSION",
    "MODELS",
    "FmuFileError",
    "ensure_fmi2",
    "ensure_fmu",
    "export_model",
    "fmu_metadata",
    "fmu_path",
    "fmu_source_hash",
    "is_stale",
    "source_hash",
    "AlgebraicLoopError",
    "BackendUnavailableError",
    "CompileError",
    "ExportError",
    "ModelicaSourceError",
    "ModelicaSyntaxError",
    "UnknownModelError",
    "UnsupportedConstructError",
]
