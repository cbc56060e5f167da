"""Public API of the exporter: build, locate and check the plant FMUs.

    from testbench.exporter import ensure_fmu, export_model, is_stale, MODELS
    path = ensure_fmu("Vehicle4WIDEV")      # fmu/Vehicle4WIDEV.fmu, (re)built when stale
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import shutil
import tempfile
import time
import zipfile
from pathlib import Path

from .errors import BackendUnavailableError, ExportError, UnknownModelError
from .sources import DEFAULT_FMU_DIR, DEFAULT_MODELICA_DIR, PACKAGE, parse_sources, source_hash

#: The plant models of package FxBench that the testbench exports.
MODELS: tuple[str, ...] = ("ElectricDriveWheel", "Vehicle4WIDEV", "ChassisDynamometer")
#: Backends of :func:`export_model`.
BACKENDS: tuple[str, ...] = ("casadi", "openmodelica")
#: Bumped whenever the generated FMU changes for the same Modelica source (forces a rebuild).
EXPORTER_VERSION = "3"
#: Archive path of the metadata recorded in every FMU.
METADATA_PATH = "resources/fxbench.json"


class FmuFileError(ExportError, ValueError):
    """An ``.fmu`` file is missing, not a zip archive, or unreadable."""


def _check_name(name: str) -> None:
    if name not in MODELS:
        raise UnknownModelError(
            f"unknown model '{name}'; known models: {', '.join(MODELS)}"
        )


def _metadata(name: str, backend: str, fmi_version: str, modelica_dir: Path) -> dict:
    import casadi
    import pymoca

    return {
        "model": f"{PACKAGE}.{name}",
        "modelica_sha256": source_hash(modelica_dir),
        "modelica_dir": str(modelica_dir),
        "backend": backend,
        "fmi_version": fmi_version,
        "exporter_version": EXPORTER_VERSION,
        "tools": {"pymoca": pymoca.__version__, "casadi": casadi.__version__},
        "generated": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def _zip_dir(folder: Path, target: Path) -> None:
    """Zip ``folder`` into ``target`` atomically (temporary file + os.replace)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=".fmu.tmp", dir=target.parent)
    os.close(fd)
    os.chmod(tmp, 0o644)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(folder.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(folder).as_posix())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def export_model(name: str, out_dir: Path | str | None = None, backend: str = "casadi",
                 fmi_version: str | None = None, modelica_dir: Path | str | None = None,
                 keep_build: bool = False) -> Path:
    """Export model ``FxBench.<name>`` to ``<out_dir>/<name>.fmu``.

    Parameters
    ----------
    name
        One of :data:`MODELS` (other classes of the package are accepted too, e.g. for
        third-party models placed in ``modelica_dir``).
    out_dir
        Output folder; default ``fmu/`` of the repository.
    backend
        ``"casadi"`` (pymoca + casadi, FMI 3.0 Model Exchange; default) or ``"openmodelica"``
        (omc through OMPython, FMI 2.0 ME + CS).
    fmi_version
        ``"3.0"`` (default of the casadi backend) or ``"2.0"``: the casadi model C code wrapped
        by :mod:`testbench.exporter.fmi2` when that module is present.
    modelica_dir
        Folder with the Modelica sources; default ``modelica/`` of the repository.
    keep_build
        Keep the build folder ``<out_dir>/.build/<name>`` (C sources, unzipped FMU).

    Returns
    -------
    Path
        The written ``.fmu``.
    """
    if backend not in BACKENDS:
        raise ExportError(f"unknown backend '{backend}'; choose one of {', '.join(BACKENDS)}")
    modelica_dir = Path(modelica_dir) if modelica_dir is not None else DEFAULT_MODELICA_DIR
    out_dir = Path(out_dir) if out_dir is not None else DEFAULT_FMU_DIR
    target = out_dir / f"{name}.fmu"
    if backend == "openmodelica":
        from .openmodelica import export_openmodelica

        return export_openmodelica(name, target, modelica_dir,
                                   _metadata(name, backend, fmi_version or "2.0", modelica_dir))
    fmi_version = fmi_version or "3.0"
    if fmi_version not in ("3.0", "2.0"):
        raise ExportError(f"fmi_version must be '3.0' or '2.0', got '{fmi_version}'")
    from .explicit import make_explicit
    from .fmi3_casadi import export_fmi3
    from .frontend import flatten_model

    tree = parse_sources(modelica_dir)
    flat = flatten_model(tree, PACKAGE, name)
    model = make_explicit(flat)
    metadata = _metadata(name, backend, "3.0", modelica_dir)
    build_dir = out_dir / ".build" / name
    fmu_tree = export_fmi3(model, build_dir, name, metadata)
    if fmi_version == "2.0":
        try:
            from . import fmi2
        except ImportError as exc:
            raise BackendUnavailableError(
                "FMI 2.0 from the casadi backend needs testbench/exporter/fmi2.py (the FMI 2.0 "
                "wrapper around the FMI 3 C sources), which is not installed"
            ) from exc
        fmu_tree = fmi2.wrap_fmi3_tree(fmu_tree, build_dir / "fmi2", name,
                                       dict(metadata, fmi_version="2.0"))
    _zip_dir(fmu_tree, target)
    if not keep_build:
        shutil.rmtree(build_dir, ignore_errors=True)
    return target


def fmu_metadata(path: Path | str) -> dict | None:
    """The ``resources/fxbench.json`` record of an FMU, or None for an FMU not built here.

    Raises
    ------
    FmuFileError
        If ``path`` does not exist or is not a zip archive.
    """
    path = Path(path)
    if not path.is_file():
        raise FmuFileError(f"FMU file {path} does not exist")
    try:
        with zipfile.ZipFile(path) as zf:
            try:
                raw = zf.read(METADATA_PATH)
            except KeyError:
                return None
    except zipfile.BadZipFile as exc:
        raise FmuFileError(f"{path} is not an FMU: not a zip archive ({exc})") from None
    try:
        data = json.loads(raw)
    except json.JSONDecodeError:
        return None
    return data if isinstance(data, dict) else None


def fmu_source_hash(path: Path | str) -> str | None:
    """SHA-256 of the Modelica sources recorded in the FMU, or None if it records none."""
    meta = fmu_metadata(path)
    value = meta.get("modelica_sha256") if meta else None
    return value if isinstance(value, str) else None


def is_stale(path: Path | str, modelica_dir: Path | str | None = None) -> bool:
    """True when ``path`` is missing, records no or another Modelica source hash, or was made
    by another exporter version than this one."""
    path = Path(path)
    if not path.is_file():
        return True
    try:
        meta = fmu_metadata(path)
    except FmuFileError:
        return True
    if not meta:
        return True
    return (meta.get("modelica_sha256") != source_hash(modelica_dir)
            or meta.get("exporter_version") != EXPORTER_VERSION)


@contextlib.contextmanager
def _build_lock(out_dir: Path, name: str, timeout: float = 600.0):
    """Inter-process lock so that parallel workers do not build the same FMU twice."""
    import fcntl

    lock_dir = out_dir / ".build"
    lock_dir.mkdir(parents=True, exist_ok=True)
    with open(lock_dir / f"{name}.lock", "w") as handle:
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise ExportError(f"timed out waiting for the build lock of {name}") from None
                time.sleep(0.1)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def ensure_fmu(name: str, fmu_dir: Path | str | None = None,
               modelica_dir: Path | str | None = None) -> Path:
    """Path of ``<fmu_dir>/<name>.fmu``, exported first if missing or stale.

    Safe to call from several processes at once: one builds, the others wait and reuse it.
    """
    _check_name(name)
    out_dir = Path(fmu_dir) if fmu_dir is not None else DEFAULT_FMU_DIR
    path = out_dir / f"{name}.fmu"
    if not is_stale(path, modelica_dir):
        return path
    with _build_lock(out_dir, name):
        if is_stale(path, modelica_dir):  # another process may have built it meanwhile
            export_model(name, out_dir, modelica_dir=modelica_dir)
    return path
