"""Session fixture: export every plant model once, into a temporary folder (not fmu/).

Imported by several test modules (``from exported_fmus import exported_fmus``); pytest then
registers one session fixture per module, so the export itself is cached here to run once per
session (about 3 s for the three models).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from testbench.exporter import MODELS, export_model

EXPORT_SECONDS: dict[str, float] = {}
_CACHE: dict[str, Path] = {}


@pytest.fixture(scope="session")
def exported_fmus(tmp_path_factory):
    """dict model name -> Path of a freshly exported FMU."""
    if not _CACHE:
        out = tmp_path_factory.mktemp("fmu")
        for name in MODELS:
            t0 = time.perf_counter()
            _CACHE[name] = export_model(name, out_dir=out)
            EXPORT_SECONDS[name] = time.perf_counter() - t0
    return dict(_CACHE)
