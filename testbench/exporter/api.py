"""Public API of the exporter: build, locate and check the plant FMUs.

    from testbench.exporter import ensure_fmu, ensure_fmi2, export_model, is_stale, MODELS
    path = ensure_fmu("Vehicle4WIDEV")      # fmu/Vehicle4WIDEV.fmu (FMI 3.0), rebuilt when stale
    path2 = ensure_fmi2("Vehicle4WIDEV")    # fmu/fmi2/Vehicle4WIDEV.fmu (FMI 2.0), likewise

FMI 3.0 files live in ``<out_dir>/``, FMI 2.0 files in ``<out_dir>/fmi2/``
(:func:`fmu_path`); each file is checked for staleness on its own. The default ``out_dir``
is ``fmu/`` of a clone, and for an installed wheel the package folder or the user's cache
(:func:`~testbench.exporter.sources.default_fmu_dir`).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import shutil
import time
import zipfile
from pathlib import Path

from .build import zip_fmu
from .errors import ExportError, UnknownModelError
from .fmi2 import fmi3_to_fmi2, sha256_of, wrapped_from
from .sources import PACKAGE, default_fmu_dir, default_modelica_dir, parse_sources, source_hash

#: The plant models of package FxBench that the testbench exports.
MODELS: tuple[str, ...] = ("ElectricDriveWheel", "Vehicle4WIDEV", "ChassisDynamometer")
#: Backends of :func:`export_model`.
BACKENDS: tuple[str, ...] = ("casadi", "openmodelica")
#: Bumped whenever the generated FMU changes for the same Modelica source (forces a rebuild).
EXPORTER_VERSION = "5"
#: Archive path of the metadata recorded in every FMU.
METADATA_PATH = "resources/fxbench.json"
#: FMI versions the exporter writes, and the subfolder of the output folder each goes to.
FMI_FOLDERS: dict[str, str] = {"3.0": "", "2.0": "fmi2"}


class FmuFileError(ExportError, ValueError):
    """An ``.fmu`` file is missing, not a zip archive, or unreadable."""


def _check_name(name: str) -> None:
    if name not in MODELS:
        raise UnknownModelError(f"unknown model '{name}'; known models: {', '.join(MODELS)}")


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
        "tools": {"pymoca": pymoca.__version__, "casadi": casadi.__version__},  # type: ignore[attr-defined]  # not in casadi's stubs
        "generated": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def fmu_path(name: str, out_dir: Path | str | None = None, fmi_version: str = "3.0") -> Path:
    """Where the FMU of model ``name`` for ``fmi_version`` lives.

    ``<out_dir>/<name>.fmu`` for FMI 3.0 and ``<out_dir>/fmi2/<name>.fmu`` for FMI 2.0, so that
    the two never replace each other; ``out_dir`` defaults to
    :func:`~testbench.exporter.sources.default_fmu_dir` (``fmu/`` of a clone).
    """
    if fmi_version not in FMI_FOLDERS:
        raise ExportError(f"fmi_version must be one of {', '.join(FMI_FOLDERS)}, got '{fmi_version}'")
    folder = Path(out_dir) if out_dir is not None else default_fmu_dir()
    if FMI_FOLDERS[fmi_version]:
        folder = folder / FMI_FOLDERS[fmi_version]
    return folder / f"{name}.fmu"


def export_model(
    name: str,
    out_dir: Path | str | None = None,
    backend: str = "casadi",
    fmi_version: str | None = None,
    modelica_dir: Path | str | None = None,
    keep_build: bool = False,
) -> Path:
    """Export model ``FxBench.<name>`` to :func:`fmu_path` ``(name, out_dir, fmi_version)``.

    Parameters
    ----------
    name
        One of :data:`MODELS` (other classes of the package are accepted too, e.g. for
        third-party models placed in ``modelica_dir``).
    out_dir
        Output folder; default :func:`~testbench.exporter.sources.default_fmu_dir` (``fmu/``
        of a clone). FMI 2.0 files go to its ``fmi2/``.
    backend
        ``"casadi"`` (pymoca + casadi, FMI 3.0 Model Exchange and Co-Simulation; default) or
        ``"openmodelica"`` (omc through OMPython, FMI 2.0 ME + CS).
    fmi_version
        Casadi backend: ``"3.0"`` (default) or ``"2.0"``: the FMI 3.0 FMU (exported first
        into ``<out_dir>/<name>.fmu`` if missing or stale, else reused) wrapped by
        :mod:`testbench.exporter.fmi2`. OpenModelica backend: ``"2.0"`` only.
    modelica_dir
        Folder with the Modelica sources; default
        :func:`~testbench.exporter.sources.default_modelica_dir` (``modelica/`` of a clone).
    keep_build
        Keep the build folder ``<out_dir>/.build/<name>`` (C sources, unzipped FMU).

    Returns
    -------
    Path
        The written ``.fmu``.
    """
    if backend not in BACKENDS:
        raise ExportError(f"unknown backend '{backend}'; choose one of {', '.join(BACKENDS)}")
    modelica_dir = Path(modelica_dir) if modelica_dir is not None else default_modelica_dir()
    out_dir = Path(out_dir) if out_dir is not None else default_fmu_dir()
    fmi_version = fmi_version or ("2.0" if backend == "openmodelica" else "3.0")
    target = fmu_path(name, out_dir, fmi_version)
    if backend == "openmodelica":
        if fmi_version != "2.0":
            raise ExportError(f"the openmodelica backend writes FMI 2.0 only, not '{fmi_version}'")
        from .openmodelica import export_openmodelica

        return export_openmodelica(name, target, modelica_dir, _metadata(name, backend, fmi_version, modelica_dir))
    fmi3_fmu = fmu_path(name, out_dir, "3.0")
    if fmi_version == "3.0" or is_stale(fmi3_fmu, modelica_dir, fmi_version="3.0"):
        _export_casadi(name, fmi3_fmu, modelica_dir, keep_build)
    if fmi_version == "2.0":
        fmi3_to_fmi2(fmi3_fmu, target)
    return target


def _export_casadi(name: str, target: Path, modelica_dir: Path, keep_build: bool) -> None:
    """pymoca + casadi: the FMI 3.0 FMU of ``FxBench.<name>`` into ``target``."""
    from .explicit import make_explicit
    from .fmi3_casadi import export_fmi3
    from .frontend import flatten_model

    tree = parse_sources(modelica_dir)
    flat = flatten_model(tree, PACKAGE, name)
    model = make_explicit(flat)
    build_dir = target.parent / ".build" / name
    fmu_tree = export_fmi3(model, build_dir, name, _metadata(name, "casadi", "3.0", modelica_dir))
    zip_fmu(fmu_tree, target)
    if not keep_build:
        shutil.rmtree(build_dir, ignore_errors=True)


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


def is_stale(path: Path | str, modelica_dir: Path | str | None = None, fmi_version: str | None = None) -> bool:
    """True when the FMU at ``path`` must be rebuilt.

    That is when it is missing or unreadable, records no or another Modelica source hash, was
    made by another exporter version than this one, or (with ``fmi_version`` given) records
    another FMI version.
    """
    path = Path(path)
    if not path.is_file():
        return True
    try:
        meta = fmu_metadata(path)
    except FmuFileError:
        return True
    if not meta:
        return True
    if fmi_version is not None and meta.get("fmi_version") != fmi_version:
        return True
    return meta.get("modelica_sha256") != source_hash(modelica_dir) or meta.get("exporter_version") != EXPORTER_VERSION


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


def ensure_fmu(name: str, fmu_dir: Path | str | None = None, modelica_dir: Path | str | None = None) -> Path:
    """Path of the FMI 3.0 FMU ``<fmu_dir>/<name>.fmu``, exported first if missing or stale.

    Safe to call from several processes at once: one builds, the others wait and reuse it.
    """
    _check_name(name)
    out_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    path = fmu_path(name, out_dir, "3.0")
    if not is_stale(path, modelica_dir, fmi_version="3.0"):
        return path
    with _build_lock(out_dir, name):
        if is_stale(path, modelica_dir, fmi_version="3.0"):  # another process may have built it
            export_model(name, out_dir, modelica_dir=modelica_dir)
    return path


def ensure_fmi2(name: str, fmu_dir: Path | str | None = None, modelica_dir: Path | str | None = None) -> Path:
    """Path of ``<fmu_dir>/fmi2/<name>.fmu``, the FMI 2.0 ME + CS twin of the FMI 3.0 FMU.

    The FMI 3.0 FMU comes from :func:`ensure_fmu`; the FMI 2.0 one is rebuilt when it is
    missing, stale (:func:`is_stale` for FMI 2.0) or was wrapped from another FMI 3.0 file
    (SHA-256 recorded in its ``resources/fxbench.json``).  Safe to call from several processes
    at once (file lock).

    Returns
    -------
    Path
        The FMI 2.0 FMU; ``Plant.from_fmu(path, interface="cs")`` steps it with its embedded
        Dormand-Prince integrator.
    """
    src = ensure_fmu(name, fmu_dir, modelica_dir)
    out = fmu_path(name, src.parent, "2.0")
    digest = sha256_of(src)

    def fresh() -> bool:
        return not is_stale(out, modelica_dir, fmi_version="2.0") and wrapped_from(out) == digest

    if fresh():
        return out
    with _build_lock(src.parent, f"{name}-fmi2"):
        if not fresh():
            fmi3_to_fmi2(src, out)
    return out
