"""Session fixture: the hand-written third-party test FMUs (``tests/fmu_sources``), built once.

Imported by the test modules that need them (``from third_party_fmus import build_fmus, fmus``);
pytest then registers one session fixture per module, so the build itself is cached here to
run once per session.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("build_fmus", Path(__file__).parent / "fmu_sources" / "build_fmus.py")
build_fmus = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(build_fmus)

_CACHE: dict[str, Path] = {}


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """dict FMU name -> Path of a freshly built third-party test FMU."""
    if not _CACHE:
        _CACHE.update(build_fmus.build_all(tmp_path_factory.mktemp("third_party_fmus")))
    return dict(_CACHE)
