"""Read and check an FMU file before any binary is loaded.

The model description (with clear errors for a missing, corrupt or unsupported file), the
platforms it has binaries for, the check that it has one for this machine, the choice between
its Model Exchange and Co-Simulation interfaces, and whether it declares directional
derivatives.  Used by :class:`testbench.plant.Plant` and ``fxbench check-fmu``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

from testbench.plant.errors import FMUFileError, FMUPlatformError

__all__ = [
    "read_fmu_description",
    "binary_platforms",
    "this_platform",
    "require_binary",
    "choose_interface",
    "provides_directional_derivatives",
]


def read_fmu_description(path: str | Path) -> Any:
    """Read and parse the ``modelDescription.xml`` of an FMU, with clear errors.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.

    Returns
    -------
    fmpy.model_description.ModelDescription

    Raises
    ------
    FMUFileError
        Missing file, not a zip archive, no or unparsable ``modelDescription.xml``,
        FMI version other than 2.0 / 3.0.
    """
    import fmpy

    path = Path(path)
    if not path.is_file():
        raise FMUFileError(not_a_file(path))
    if not zipfile.is_zipfile(path):
        raise FMUFileError(f"{path} is not an FMU: not a zip archive (corrupt or wrong file?)")
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError) as exc:
        raise FMUFileError(f"{path} is a corrupt zip archive: {exc}") from None
    if bad is not None:
        raise FMUFileError(f"{path} is a corrupt zip archive: member {bad!r} fails its CRC check")
    unsafe = [n for n in names if _unsafe_member(n)]
    if unsafe:
        raise FMUFileError(
            f"{path}: unsafe zip entr{'ies' if len(unsafe) > 1 else 'y'} "
            f"{unsafe[:3]} (an absolute path or '..' would be extracted outside "
            "the FMU's folder); not a valid FMU"
        )
    if "modelDescription.xml" not in names:
        raise FMUFileError(f"{path} is not an FMU: it has no modelDescription.xml at its root")
    root, attrib = _xml_root(path)
    if root != "fmiModelDescription":
        raise FMUFileError(
            f"{path}: modelDescription.xml is not an FMI model description (its "
            f"root element is <{root}>, expected <fmiModelDescription>)"
        )
    if attrib is not None and not attrib.get("fmiVersion"):
        raise FMUFileError(
            f"{path}: modelDescription.xml has no fmiVersion attribute on "
            '<fmiModelDescription>; expected fmiVersion="2.0" or "3.0"'
        )
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises bare Exception for XML problems
        raise FMUFileError(f"{path}: cannot parse modelDescription.xml: {exc}") from None
    if md.fmiVersion not in ("2.0", "3.0"):
        raise FMUFileError(f"{path}: FMI version {md.fmiVersion!r} is not supported; expected 2.0 or 3.0")
    return md


def not_a_file(path: Path) -> str:
    """Why ``path`` (not a regular file) is no FMU: missing, a folder (an unzipped FMU?), or
    another kind of file."""
    if path.is_dir():
        if (path / "modelDescription.xml").is_file():
            return (
                f"{path} is a folder holding an unzipped FMU; an FMU is the zip archive: "
                f"zip its contents into a .fmu file (cd {path} && zip -r ../model.fmu .)"
            )
        return f"{path} is a folder, not an FMU file (.fmu, a zip archive)"
    if path.exists():
        return f"{path} is not a regular file (a FIFO, a device or a socket), not an FMU"
    if path.is_symlink():
        return f"FMU not found: {path} (a dangling symbolic link)"
    return f"FMU not found: {path}"


def _unsafe_member(name: str) -> bool:
    """Whether a zip entry would be extracted outside its folder (absolute, a drive, ``..``)."""
    parts = name.replace("\\", "/").split("/")
    return name.startswith(("/", "\\")) or ".." in parts or (len(name) > 1 and name[1] == ":")


def _xml_root(path: Path) -> tuple[str, dict[str, str] | None]:
    """The root element's name and attributes of the FMU's ``modelDescription.xml``
    (``("fmiModelDescription", None)`` when unparsable: fmpy's parser then says why)."""
    import xml.etree.ElementTree as ET

    try:
        with zipfile.ZipFile(path) as zf, zf.open("modelDescription.xml") as fh:
            for _, elem in ET.iterparse(fh, events=("start",)):
                return elem.tag.rpartition("}")[2], dict(elem.attrib)
    except Exception:  # noqa: BLE001 - fmpy's parser reports it below
        pass
    return "fmiModelDescription", None


def binary_platforms(path: str | Path) -> list[str]:
    """Platforms the FMU has binaries for, as its own folders name them (``binaries/<platform>/``
    holding a shared library: ``linux64`` in FMI 2, ``x86_64-linux`` in FMI 3; fmpy's names
    called both ``linux64``), plus ``"c-code"`` when it carries C sources."""
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    out = ["c-code"] if any(n.startswith("sources/") and n.endswith(".c") for n in names) else []
    for n in names:
        parts = n.split("/")
        if (
            len(parts) == 3
            and parts[0] == "binaries"
            and parts[2].endswith((".so", ".dll", ".dylib"))
            and parts[1] not in out
        ):
            out.append(parts[1])
    return out


def this_platform(fmi_version: str) -> str:
    """fmpy's name of this machine's binaries folder for ``fmi_version`` ("2.0" or "3.0")."""
    import fmpy

    return fmpy.platform if fmi_version == "2.0" else fmpy.platform_tuple


def choose_interface(md: Any, interface: str | None, path: Path) -> str:
    """The interface to use: ``"ModelExchange"`` or ``"CoSimulation"``.

    Parameters
    ----------
    md : fmpy.model_description.ModelDescription
        The FMU's model description.
    interface : {"ModelExchange", "CoSimulation", "me", "cs"} or None
        The requested one; ``None`` takes Model Exchange when the FMU has it.
    path : Path
        The ``.fmu`` file (for messages).

    Raises
    ------
    FMUFileError
        The FMU declares no interface, or not the requested one.
    ValueError
        ``interface`` is none of the accepted names.
    """
    available = [
        name
        for name, attr in (("ModelExchange", md.modelExchange), ("CoSimulation", md.coSimulation))
        if attr is not None
    ]
    if not available:
        raise FMUFileError(f"{path}: declares neither Model Exchange nor Co-Simulation")
    if interface is None:
        return available[0]
    aliases = {"me": "ModelExchange", "cs": "CoSimulation"}
    wanted = aliases.get(interface.lower(), interface)
    if wanted not in ("ModelExchange", "CoSimulation"):
        raise ValueError(f"interface must be 'ModelExchange' ('me') or 'CoSimulation' ('cs'), got {interface!r}")
    if wanted not in available:
        raise FMUFileError(f"{path}: has no {wanted} interface (it offers {', '.join(available)})")
    return wanted


def require_binary(path: Path, md: Any, iface: Any) -> None:
    """Check that the FMU has the shared library of ``iface`` for this platform.

    Parameters
    ----------
    path : Path
        The ``.fmu`` file.
    md : fmpy.model_description.ModelDescription
        Its model description (:func:`read_fmu_description`).
    iface : fmpy interface description
        ``md.modelExchange`` or ``md.coSimulation``.

    Raises
    ------
    FMUPlatformError
        No binary for this platform; names the platforms it has and, when the FMU carries C
        sources, how to compile one.
    """
    import fmpy

    platform = this_platform(md.fmiVersion)
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    lib = f"binaries/{platform}/{iface.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if lib not in names:
        have = [p for p in binary_platforms(path) if p != "c-code"]
        has_src = any(n.startswith("sources/") and n.endswith(".c") for n in names)
        hint = f" It carries C sources: build a binary with `python -m fmpy compile {path}`." if has_src else ""
        raise FMUPlatformError(
            f"{path}: no binary for this platform ({platform}; expected {lib}); "
            f"it has binaries for: {', '.join(have) or 'none'}.{hint}"
        )


def provides_directional_derivatives(path: Path, fmi3: bool, md: Any) -> bool:
    """Whether the ME interface declares directional derivatives (fmpy reads only FMI 2's)."""
    if not fmi3:
        return bool(md.modelExchange.providesDirectionalDerivative)
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    me = root.find("ModelExchange")
    return me is not None and me.get("providesDirectionalDerivatives") in ("true", "1")
