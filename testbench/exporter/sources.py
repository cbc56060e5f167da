"""Where the Modelica sources live and the FMUs go, the sources' hash, and parsing them.

From a clone (editable install) the sources are its ``modelica/`` and the FMUs go to its
``fmu/``. An installed wheel ships a copy of ``modelica/`` as package data
(``testbench/exporter/modelica``, copied by ``setup.py`` at build time) and builds its FMUs
beside it, or in the user's cache folder when the package folder is not writable.

The exporter's other file-system work (C sources, compiling, packing FMUs) is in
:mod:`testbench.exporter.build`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

from .errors import ModelicaSourceError, ModelicaSyntaxError

#: Repository root when fxbench runs from a clone (editable install); see fmu/README.md.
REPO_ROOT = Path(__file__).resolve().parents[2]
#: The copy of ``modelica/`` that a wheel ships as package data of ``testbench.exporter``.
PACKAGED_MODELICA_DIR = Path(__file__).resolve().parent / "modelica"
#: Where an installed package builds its FMUs when that folder is writable.
PACKAGED_FMU_DIR = Path(__file__).resolve().parent / "fmu"
#: Name of the Modelica package holding the plant models.
PACKAGE = "FxBench"
#: Why no Modelica sources are found, and the remedy (README, Install).
NO_SOURCE_TREE = (
    "fxbench is installed without its Modelica sources (neither a clone's modelica/ "
    "nor the package data testbench/exporter/modelica/ of a wheel): reinstall "
    "fxbench from a wheel or sdist, or clone the repository and install it with "
    "'pip install -e .' in the clone (README, Install)"
)


def in_clone() -> bool:
    """True when fxbench runs from a clone of the repository (``modelica/`` beside the packages)."""
    return (REPO_ROOT / "modelica").is_dir() and (REPO_ROOT / "pyproject.toml").is_file()


def default_modelica_dir() -> Path:
    """The Modelica sources of the plant FMUs: the clone's ``modelica/``, else the wheel's copy.

    In a clone (editable install) this is ``<repo>/modelica``; in an installed wheel the copy
    shipped as package data, ``testbench/exporter/modelica``. When neither exists it returns the
    clone's path, which :func:`modelica_files` reports as missing with the remedy.
    """
    if in_clone() or not PACKAGED_MODELICA_DIR.is_dir():
        return REPO_ROOT / "modelica"
    return PACKAGED_MODELICA_DIR


def user_cache_dir() -> Path:
    """The user's FMU cache: ``$XDG_CACHE_HOME/fxbench/fmu``, default ``~/.cache/fxbench/fmu``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "fxbench" / "fmu"


def writable(folder: Path) -> bool:
    """True when files can be created in ``folder`` (created first if missing).

    Tries it (a probe file, removed at once), so a read-only file system counts as well as
    the permission bits.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".fxbench-probe-")
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def default_fmu_dir() -> Path:
    """Where the plant FMUs are built and found when no folder is given.

    In a clone: its ``fmu/``. In an installed package: ``testbench/exporter/fmu`` beside the
    shipped sources when that folder is writable, else :func:`user_cache_dir`. Each FMU records
    the hash of the sources it was built from, so a cache shared by two installs rebuilds what
    is stale (``is_stale``).
    """
    if in_clone():
        return REPO_ROOT / "fmu"
    if writable(PACKAGED_FMU_DIR):
        return PACKAGED_FMU_DIR
    return user_cache_dir()


def modelica_files(modelica_dir: Path | str | None = None) -> list[Path]:
    """All ``.mo`` files below ``modelica_dir``, sorted by relative path.

    Raises
    ------
    ModelicaSourceError
        If the folder does not exist or holds no ``.mo`` file.
    """
    default = default_modelica_dir()
    folder = Path(modelica_dir) if modelica_dir is not None else default
    if not folder.is_dir() and folder == default:
        raise ModelicaSourceError(
            f"the Modelica sources of the plant FMUs are missing: {folder} does not exist; {NO_SOURCE_TREE}"
        )
    if not folder.is_dir():
        raise ModelicaSourceError(
            f"Modelica source folder {folder} does not exist (expected the package {PACKAGE}/package.mo inside it)"
        )
    files = sorted(folder.rglob("*.mo"), key=lambda p: p.relative_to(folder).as_posix())
    if not files:
        raise ModelicaSourceError(f"no .mo file found in {folder} (expected {folder / PACKAGE / 'package.mo'})")
    return files


def source_hash(modelica_dir: Path | str | None = None) -> str:
    """SHA-256 (hex) of all Modelica sources: relative paths and contents, in sorted order.

    Parameters
    ----------
    modelica_dir
        Folder holding the ``.mo`` files; default: :func:`default_modelica_dir`.
    """
    folder = Path(modelica_dir) if modelica_dir is not None else default_modelica_dir()
    digest = hashlib.sha256()
    for path in modelica_files(folder):
        rel = path.relative_to(folder).as_posix().encode("utf-8")
        data = path.read_bytes()
        digest.update(len(rel).to_bytes(8, "little") + rel)
        digest.update(len(data).to_bytes(8, "little") + data)
    return digest.hexdigest()


def parse_sources(modelica_dir: Path | str | None = None):
    """Parse every ``.mo`` file with pymoca and merge them into one tree.

    Returns
    -------
    pymoca.ast.Tree
        The merged abstract syntax tree.

    Raises
    ------
    ModelicaSyntaxError
        Naming the file and line of the first syntax error.
    """
    from pymoca import parser

    files = modelica_files(modelica_dir)
    tree = None
    for path in files:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelicaSourceError(f"cannot read Modelica file {path}: {exc}") from exc
        try:
            parsed = parser.parse(text)
        except SyntaxError as exc:  # pymoca.parser.ModelicaSyntaxError subclasses it
            msg = exc.msg if getattr(exc, "msg", None) else str(exc)
            raise ModelicaSyntaxError(msg, str(path), exc.lineno, exc.offset) from None
        except NotImplementedError as exc:
            raise ModelicaSyntaxError(f"construct not supported by the parser: {exc}", str(path), None) from None
        if parsed is None:
            raise ModelicaSyntaxError("file could not be parsed", str(path), None)
        if tree is None:
            tree = parsed
        else:
            tree.extend(parsed)
    return tree
