"""Session fixture: the hand-written third-party test FMUs (``tests/fmu_sources``), built once.

A pytest plugin of the suite (``pytest_plugins`` in tests/conftest.py): a test names ``fmus`` as
an argument; ``build_fmus`` (the builder module) is imported where a test builds one itself.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("build_fmus", Path(__file__).parent / "fmu_sources" / "build_fmus.py")
build_fmus = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(build_fmus)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """dict FMU name -> Path of a freshly built third-party test FMU."""
    return build_fmus.build_all(tmp_path_factory.mktemp("third_party_fmus"))
