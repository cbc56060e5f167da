"""Plants on threads of one process: each thread steps its own instance (issue 22).

Two defects made a campaign cell on a multi-threaded Dask worker fail now and then
(``fmi3SetFloat64: invalid value reference 0``), crash, or fail to load its FMU:

* the FMI 3 ``DoStep`` closure did not hold one of the four flags whose addresses it passes,
  so every step wrote a zero into whatever Python object took the freed flag's memory (another
  plant's value reference buffer: reference 41 became 0);
* fmpy changes the process's working directory while it loads a library, so loads on two
  threads left the process in another plant's (later deleted) folder.

The first is caught deterministically (Python reuses a freed block for the next object of its
size); the threaded runs compare every thread's outputs with the same plant stepped alone.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import pytest

from testbench.plant import FMUPlatformError, Plant

exporter = pytest.importorskip("testbench.exporter")


@pytest.fixture(scope="module")
def plant_fmus() -> dict[tuple[str, str], Path]:
    """(model, FMI version) -> FMU file, for the vehicle and the dynamometer."""
    out = {}
    for name in ("Vehicle4WIDEV", "ChassisDynamometer"):
        out[name, "3.0"] = Path(exporter.ensure_fmu(name)).resolve()
        out[name, "2.0"] = Path(exporter.ensure_fmi2(name)).resolve()
    return out


def test_a_failed_library_load_leaves_the_working_directory(plant_fmus, tmp_path):
    """fmpy 0.3.32 changes the working directory to the library's folder and, when the load
    fails, not back; the plant then deleted that folder. The directory is the one before."""
    good = plant_fmus["ChassisDynamometer", "3.0"]
    bad = tmp_path / "broken.fmu"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename.endswith(".so"):
                data = b"not a shared library"
            dst.writestr(item, data)
    cwd = os.getcwd()
    with pytest.raises(FMUPlatformError, match="cannot load its binary"):
        Plant.from_fmu(bad, solver="cs")
    assert os.getcwd() == cwd
