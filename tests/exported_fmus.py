"""Session fixture: export every plant model once, into a temporary folder (not fmu/).

A pytest plugin of the suite (``pytest_plugins`` in tests/conftest.py): a test names
``exported_fmus`` as an argument; the export runs once per session (about 3 s for the three
models).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from testbench.exporter import MODELS, export_model


@pytest.fixture(scope="session")
def exported_fmus(tmp_path_factory) -> dict[str, Path]:
    """dict model name -> Path of a freshly exported FMU."""
    out = tmp_path_factory.mktemp("fmu")
    return {name: export_model(name, out_dir=out) for name in MODELS}
