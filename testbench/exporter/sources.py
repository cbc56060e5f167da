"""Where the Modelica sources live, their content hash, and parsing them with file/line errors.

The exporter's other file-system work (C sources, compiling, packing FMUs) is in
:mod:`testbench.exporter.build`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from .errors import ModelicaSourceError, ModelicaSyntaxError

#: Repository root (the exporter is used from a source checkout; see fmu/README.md).
REPO_ROOT = Path(__file__).resolve().parents[2]
#: Default folder holding the Modelica package ``FxBench``.
DEFAULT_MODELICA_DIR = REPO_ROOT / "modelica"
#: Default output folder of the exported FMUs.
DEFAULT_FMU_DIR = REPO_ROOT / "fmu"
#: Name of the Modelica package holding the plant models.
PACKAGE = "FxBench"
#: Why the default folders can be missing, and the remedy (README, Install).
NO_SOURCE_TREE = ("fxbench is installed without its source tree ('pip install .' copies the "
                  "Python packages only, not modelica/): clone the repository and install it "
                  "with 'pip install -e .' in the clone (README, Install)")


def modelica_files(modelica_dir: Path | str | None = None) -> list[Path]:
    """All ``.mo`` files below ``modelica_dir``, sorted by relative path.

    Raises
    ------
    ModelicaSourceError
        If the folder does not exist or holds no ``.mo`` file.
    """
    folder = Path(modelica_dir) if modelica_dir is not None else DEFAULT_MODELICA_DIR
    if not folder.is_dir() and folder == DEFAULT_MODELICA_DIR:
        raise ModelicaSourceError(f"the Modelica sources of the plant FMUs are missing: {folder} "
                                  f"does not exist; {NO_SOURCE_TREE}")
    if not folder.is_dir():
        raise ModelicaSourceError(
            f"Modelica source folder {folder} does not exist (expected the package "
            f"{PACKAGE}/package.mo inside it)"
        )
    files = sorted(folder.rglob("*.mo"), key=lambda p: p.relative_to(folder).as_posix())
    if not files:
        raise ModelicaSourceError(
            f"no .mo file found in {folder} (expected {folder / PACKAGE / 'package.mo'})"
        )
    return files


def source_hash(modelica_dir: Path | str | None = None) -> str:
    """SHA-256 (hex) of all Modelica sources: relative paths and contents, in sorted order.

    Parameters
    ----------
    modelica_dir
        Folder holding the ``.mo`` files; default: ``modelica/`` of the repository.
    """
    folder = Path(modelica_dir) if modelica_dir is not None else DEFAULT_MODELICA_DIR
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
            raise ModelicaSyntaxError(f"construct not supported by the parser: {exc}",
                                      str(path), None) from None
        if parsed is None:
            raise ModelicaSyntaxError("file could not be parsed", str(path), None)
        if tree is None:
            tree = parsed
        else:
            tree.extend(parsed)
    return tree
