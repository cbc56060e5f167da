"""Estimators as FMUs and FMUs as estimators.

* :mod:`.model`: the numbers of a fixed-model estimator (:func:`describe` a Python estimator);
* :mod:`.build`: a Co-Simulation FMU (FMI 3.0 or 2.0) from them, C sources in ``c/``.
"""

from .build import EstimatorFmuError, build_fmu
from .model import KINDS, EstimatorModel, ExportRefused, describe

__all__ = ["EstimatorFmuError", "build_fmu", "KINDS", "EstimatorModel", "ExportRefused", "describe"]
