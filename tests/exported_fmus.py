"""Session fixture: export every plant model once, into a temporary folder (not fmu/)."""

from __future__ import annotations

import time

import pytest

from testbench.exporter import MODELS, export_model

EXPORT_SECONDS: dict[str, float] = {}


@pytest.fixture(scope="session")
def exported_fmus(tmp_path_factory):
    """dict model name -> Path of a freshly exported FMU (about 4 s for all three models)."""
    out = tmp_path_factory.mktemp("fmu")
    paths = {}
    for name in MODELS:
        t0 = time.perf_counter()
        paths[name] = export_model(name, out_dir=out)
        EXPORT_SECONDS[name] = time.perf_counter() - t0
    return paths
