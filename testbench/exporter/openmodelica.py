"""Optional backend: OpenModelica's ``omc`` through OMPython -> FMI 2.0 Model Exchange + CS.

``omc`` is not installable on the project machines (no Debian package, nothing on PyPI ships
it); on a user's machine with OpenModelica installed this backend exports the same Modelica
sources with a full Modelica compiler. The commands sent to omc are built by
:func:`omc_commands` and can be inspected without omc.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from .errors import BackendUnavailableError, ExportError
from .sources import PACKAGE

INSTALL_HINT = (
    "install OpenModelica (https://openmodelica.org/download/; Debian/Ubuntu packages from "
    "https://build.openmodelica.org/apt) so that 'omc' is on PATH, and 'pip install OMPython'; "
    "or use the default backend: fxbench export --backend casadi"
)


def _modelica_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def omc_commands(name: str, modelica_dir: Path, build_dir: Path) -> list[str]:
    """The omc scripting commands that build ``FxBench.<name>`` as an FMI 2.0 ME+CS FMU."""
    package = modelica_dir / PACKAGE / "package.mo"
    return [
        f"loadFile({_modelica_string(package.as_posix())})",
        f"cd({_modelica_string(build_dir.as_posix())})",
        f'buildModelFMU({PACKAGE}.{name}, version="2.0", fmuType="me_cs", '
        f'fileNamePrefix={_modelica_string(name)}, platforms={{"static"}})',
    ]


class OmcSession(Protocol):
    """What the build needs of an omc session (OMPython's ``OMCSessionZMQ``)."""

    def sendExpression(self, expr: str) -> Any:  # OMPython's name
        ...


def default_session() -> OmcSession:
    """An OMPython session to omc; raises :class:`BackendUnavailableError` if impossible."""
    if shutil.which("omc") is None:
        raise BackendUnavailableError(
            f"the OpenModelica backend needs the compiler 'omc', which is not on PATH: {INSTALL_HINT}"
        )
    try:
        from OMPython import OMCSessionZMQ
    except ImportError as exc:
        raise BackendUnavailableError(
            f"the OpenModelica backend needs the Python package OMPython: {INSTALL_HINT}"
        ) from exc
    return OMCSessionZMQ()


def export_openmodelica(
    name: str, target: Path, modelica_dir: Path, metadata: dict, session_factory: Callable[[], OmcSession] | None = None
) -> Path:
    """Build ``target`` (FMI 2.0 ME + CS) with omc and record ``metadata`` in it.

    Parameters
    ----------
    session_factory
        Returns an object with ``sendExpression(str)`` (OMPython's session); default
        :func:`default_session`.
    """
    package = modelica_dir / PACKAGE / "package.mo"
    if not package.is_file():
        from .errors import ModelicaSourceError

        raise ModelicaSourceError(f"Modelica package file {package} does not exist")
    session = (session_factory or default_session)()
    build_dir = target.parent / ".build" / f"{name}-omc"
    build_dir.mkdir(parents=True, exist_ok=True)
    load, cd, build = omc_commands(name, modelica_dir, build_dir)
    if session.sendExpression(load) is not True:
        raise ExportError(f"omc could not load {package}: {session.sendExpression('getErrorString()')}")
    session.sendExpression(cd)
    result = session.sendExpression(build)
    if not result:
        raise ExportError(
            f"omc buildModelFMU failed for {PACKAGE}.{name}: {session.sendExpression('getErrorString()')}"
        )
    built = Path(str(result))
    if not built.is_absolute():
        built = build_dir / built
    if not built.is_file():
        raise ExportError(f"omc reported {built} but no such FMU was written")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(".fmu.tmp")
    shutil.copyfile(built, tmp)
    with zipfile.ZipFile(tmp, "a") as zf:
        zf.writestr("resources/fxbench.json", json.dumps(metadata, indent=2, sort_keys=True))
    tmp.replace(target)
    return target
