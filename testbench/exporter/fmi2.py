"""FMI 2.0 (Model Exchange + Co-Simulation) from one of our casadi-exported FMI 3.0 FMUs.

The FMI 3.0 FMU carries its C sources: the casadi-generated model code ``<id>.c`` and the
(exporter-patched) FMI 3 wrapper ``<id>_wrap.c``.  The package's ``c/fxbench_fmi2.c``, written
for fxbench, compiles that wrapper in the same translation unit with its functions renamed
(``FMI3_FUNCTION_PREFIX``, hidden) and implements the FMI 2.0 API on top of it; the sizes it
needs come from a generated ``fxbench_fmi2_config.h``:

* Model Exchange maps one to one onto the FMI 3 functions (states, derivatives, event
  indicators, event iteration, directional derivatives);
* Co-Simulation ``fmi2DoStep`` integrates the model over the communication step with the
  inputs held, by an embedded **Dormand-Prince 5(4)** Runge-Kutta method with adaptive steps
  (error per step below ``rtol`` = the experiment tolerance, default 1e-6, absolute tolerance
  ``rtol * nominal``).  For our plants the fastest mode is the electrical pole, about
  -250 1/s at every speed, far inside the method's stability region at 1 ms; a stiffer model
  only limits the step to about 3.3 / |lambda| while the error control keeps the solution
  accurate.  State events are located by halving the step until the crossing lies within
  1e-10 s; time events are hit exactly.

The binary links only libc and libm.  The FMU carries all its sources, so
``python -m fmpy compile`` rebuilds it.

API: :func:`fmi3_to_fmi2` (zipped FMU in, zipped FMU out) and :func:`wrap_fmi3_tree` (unzipped
trees).  :func:`testbench.exporter.ensure_fmi2` keeps ``fmu/fmi2/<name>.fmu`` up to date.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .build import compile_binary, copy_c_source, write_defines, zip_fmu
from .fmi2_description import Fmi2WrapError, convert_description
from .patches import INTEGRATOR_HEADER

__all__ = [
    "fmi3_to_fmi2",
    "wrap_fmi3_tree",
    "wrapped_from",
    "sha256_of",
    "Fmi2WrapError",
    "WRAPPER_FILE",
    "CONFIG_HEADER",
]

WRAPPER_FILE = "fxbench_fmi2.c"
"""Name of the FMI 2 wrapper source (package data, copied into the FMU's ``sources/``)."""
CONFIG_HEADER = "fxbench_fmi2_config.h"
"""Header with the model's sizes, guid and FMI 3 wrapper file name, written per FMU."""
_INCLUDED_ONLY = ("fxbench_fmi3_patch.c",)
"""C files of the FMI 3 sources that are included by another file, never compiled alone."""

PLATFORM = "linux64"  # FMI 2.0 platform folder of the binary built here


def _fail(path: Path, msg: str) -> Fmi2WrapError:
    return Fmi2WrapError(f"{path}: {msg}")


def _build_sources(fmu_tree: Path, model_c: Path) -> list[str]:
    """C files of the FMI 3 build (``sources/buildDescription.xml``, else every ``.c``)."""
    bd = fmu_tree / "sources" / "buildDescription.xml"
    if bd.is_file():
        try:
            listed = [el.get("name") for el in ET.parse(bd).getroot().iter("SourceFile")]
        except ET.ParseError as exc:
            raise _fail(bd, f"cannot parse: {exc}") from None
        names = [n for n in listed if n is not None]
        if len(names) < len(listed):
            raise _fail(bd, "a <SourceFile> has no name")
        missing = [n for n in names if not (fmu_tree / "sources" / n).is_file()]
        if missing:
            raise _fail(bd, f"lists missing source file(s) {', '.join(missing)}")
        if names:
            return names
    return sorted(f.name for f in (fmu_tree / "sources").glob("*.c") if f.name not in _INCLUDED_ONLY)


def wrap_fmi3_tree(
    fmu_tree: Path, out_dir: Path, model_identifier: str | None = None, metadata: dict | None = None
) -> Path:
    """Build the unzipped FMI 2.0 ME+CS FMU tree ``out_dir`` from an unzipped FMI 3.0 tree.

    Parameters
    ----------
    fmu_tree : Path
        Unzipped FMI 3.0 FMU of our casadi backend with ``sources/<id>.c`` and
        ``sources/<id>_wrap.c``.
    out_dir : Path
        Folder to create (replaced if it exists).
    model_identifier : str, optional
        Model identifier (default: the one of the FMI 3 FMU).
    metadata : dict, optional
        Written to ``resources/fxbench.json`` (default: the FMI 3 FMU's record, if any, with
        ``fmi_version`` set to ``"2.0"``).

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    Fmi2WrapError
        Missing sources, an FMI 3 construct without FMI 2 equivalent, a compile error.
    """
    fmu_tree, out_dir = Path(fmu_tree), Path(out_dir)
    md3 = fmu_tree / "modelDescription.xml"
    if not md3.is_file():
        raise _fail(fmu_tree, "has no modelDescription.xml")
    root = ET.parse(md3).getroot()
    me = root.find("ModelExchange")
    model_id = model_identifier or (me.get("modelIdentifier") if me is not None else None)
    if not model_id:
        raise _fail(md3, "no Model Exchange modelIdentifier")
    src3 = fmu_tree / "sources"
    model_c, wrap_c = src3 / f"{model_id}.c", src3 / f"{model_id}_wrap.c"
    for f in (model_c, wrap_c):
        if not f.is_file():
            raise _fail(fmu_tree, f"has no sources/{f.name} (casadi-exported FMU with sources expected)")

    shutil.rmtree(out_dir, ignore_errors=True)
    (out_dir / "sources").mkdir(parents=True)
    for f in src3.iterdir():
        if f.suffix in (".c", ".h"):
            shutil.copy(f, out_dir / "sources" / f.name)
    sources = [WRAPPER_FILE] + [f for f in _build_sources(fmu_tree, model_c) if f != wrap_c.name]
    desc = convert_description(md3, model_id, sources)
    if not re.fullmatch(r"[0-9A-Za-z{}\-]+", desc.token):  # written into a C string
        raise _fail(md3, f"unexpected instantiationToken {desc.token!r}")
    copy_c_source(WRAPPER_FILE, out_dir / "sources")
    copy_c_source(INTEGRATOR_HEADER, out_dir / "sources")
    write_defines(
        out_dir / "sources" / CONFIG_HEADER,
        f"sizes of {model_id} for {WRAPPER_FILE}",
        {"FXB_FMI3_WRAPPER": f'"{wrap_c.name}"', "FXB_NX": desc.nx, "FXB_NZ": desc.nz, "FXB_GUID": f'"{desc.token}"'},
    )
    (out_dir / "modelDescription.xml").write_bytes(desc.xml)

    if (fmu_tree / "resources").is_dir():
        shutil.copytree(fmu_tree / "resources", out_dir / "resources")
    meta_path = out_dir / "resources" / "fxbench.json"
    if metadata is None and meta_path.is_file():
        try:
            metadata = dict(json.loads(meta_path.read_text()), fmi_version="2.0")
        except json.JSONDecodeError:
            metadata = None
    if metadata is not None:
        meta_path.parent.mkdir(exist_ok=True)
        meta_path.write_text(json.dumps(metadata, indent=2, sort_keys=True))

    compile_binary(
        out_dir / "sources", sources, out_dir / "binaries" / PLATFORM / f"{model_id}.so", f"{model_id} (FMI 2.0)"
    )
    return out_dir


def sha256_of(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def wrapped_from(fmu: Path) -> str | None:
    """SHA-256 of the FMI 3.0 FMU an FMI 2.0 FMU was wrapped from (its record), or None."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            meta = json.loads(zf.read("resources/fxbench.json"))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return None
    value = meta.get("wrapped_fmi3_sha256") if isinstance(meta, dict) else None
    return value if isinstance(value, str) else None


def fmi3_to_fmi2(fmi3_fmu: Path, out: Path) -> Path:
    """Turn one of our FMI 3.0 FMUs (with its C sources) into an FMI 2.0 ME + CS FMU at ``out``.

    Parameters
    ----------
    fmi3_fmu : Path
        The FMI 3.0 ``.fmu`` (with its C sources).
    out : Path
        The FMI 2.0 ``.fmu`` to write (atomically).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    Fmi2WrapError
        See :func:`wrap_fmi3_tree`; also for a file that is not a zip archive.
    """
    fmi3_fmu, out = Path(fmi3_fmu), Path(out)
    if not zipfile.is_zipfile(fmi3_fmu):
        raise _fail(fmi3_fmu, "not an FMU (not a zip archive)")
    with tempfile.TemporaryDirectory(prefix="fxbench-fmi2-") as tmp:
        tree3 = Path(tmp) / "fmi3"
        with zipfile.ZipFile(fmi3_fmu) as zf:
            zf.extractall(tree3)
        meta_path = tree3 / "resources" / "fxbench.json"
        metadata = None
        if meta_path.is_file():
            try:
                metadata = json.loads(meta_path.read_text())
            except json.JSONDecodeError:
                metadata = None
        if isinstance(metadata, dict):
            metadata = dict(metadata, fmi_version="2.0", wrapped_fmi3_sha256=sha256_of(fmi3_fmu))
        else:
            metadata = None
        tree2 = wrap_fmi3_tree(tree3, Path(tmp) / "fmi2", metadata=metadata)
        zip_fmu(tree2, out)
    return out
