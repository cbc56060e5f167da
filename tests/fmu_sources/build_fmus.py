"""Build the hand-written test FMUs of this folder (gcc + zip), for the test suite.

Each ``<name>.c`` here with its ``<name>.xml`` (the modelDescription) becomes ``<name>.fmu``
with a binary for this platform and, optionally, its C sources.  The test FMUs include the
shared headers of this folder (:data:`SHARED_HEADERS`: FMI 2.0 ``fmi2_common.h`` and
``fmi2_stubs.h``, FMI 3.0 ``fmi3_common.h``); the FMI headers come from fmpy's ``c-code`` folder.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy

HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).parent / "c-code"

#: test FMU -> FMI version
FMUS = {
    "lag_cs": "2.0",
    "stiff_me": "2.0",
    "ball_me": "2.0",
    "mass_cs3": "3.0",
    "array_ss3": "3.0",
    "crash_cs": "2.0",
    "bad_est": "2.0",
}

#: FMI version -> the headers of this folder its test FMUs may include (shipped with the sources)
SHARED_HEADERS = {"2.0": ("fmi2_common.h", "fmi2_stubs.h"), "3.0": ("fmi3_common.h",)}


def _platform(fmi_version: str) -> str:
    return fmpy.platform if fmi_version == "2.0" else fmpy.platform_tuple


def build_fmu(name: str, out_dir: Path, *, binary: bool = True, sources: bool = False) -> Path:
    """Compile ``name.c`` and zip ``out_dir/name.fmu`` (cached: rebuilt only if missing)."""
    suffix = ("" if binary else "_nobin") + ("_src" if sources else "")
    fmu = out_dir / f"{name}{suffix}.fmu"
    if fmu.exists():
        return fmu
    version = FMUS[name]
    work = out_dir / f"{name}{suffix}.d"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    shutil.copy(HERE / f"{name}.xml", work / "modelDescription.xml")
    if binary:
        bindir = work / "binaries" / _platform(version)
        bindir.mkdir(parents=True)
        cmd = [
            "gcc",
            "-std=c99",
            "-O2",
            "-shared",
            "-fPIC",
            "-fvisibility=hidden",
            f"-I{HEADERS}",
            f"-I{HERE}",
            str(HERE / f"{name}.c"),
            "-o",
            str(bindir / f"{name}{fmpy.sharedLibraryExtension}"),
            "-lm",
        ]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    if sources:
        src = work / "sources"
        src.mkdir()
        shutil.copy(HERE / f"{name}.c", src)
        for header in SHARED_HEADERS[version]:
            shutil.copy(HERE / header, src)
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for f in sorted(work.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(work).as_posix())
    tmp.replace(fmu)
    return fmu


def build_all(out_dir: Path) -> dict[str, Path]:
    """Build every test FMU with a binary; returns name -> path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return {name: build_fmu(name, out_dir) for name in FMUS}
