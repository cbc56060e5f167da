"""Estimators as FMUs and FMUs as estimators.

* :mod:`.model`: the numbers of a fixed-model estimator (:func:`describe` a Python estimator);
* :mod:`.build`: a Co-Simulation FMU (FMI 3.0 or 2.0) from them, C sources in ``c/``;
* :mod:`.record`: what a run's validation cells recorded (``estimators.json``), selected for
  ``fxbench export-estimator`` (:mod:`.cli`);
* :mod:`.external`: estimator FMUs as methods of a campaign (``[estimator_fmus.<id>]``), run in
  a separate process (:mod:`.child`).

The names below are imported on first use, so the process that steps external FMUs does not
load the estimators.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "EstimatorFmuError": "build",
    "build_fmu": "build",
    "KINDS": "model",
    "EstimatorModel": "model",
    "ExportRefused": "model",
    "describe": "model",
    "EstimatorFmuSpec": "external",
    "read_estimator_fmus": "external",
    "run_estimator_fmus": "external",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
