"""An FMI 3.0 ``modelDescription.xml`` of our exporter translated to FMI 2.0 (ME + CS).

Value references are kept; FMI 2 refers to variables by their 1-based index, so ``derivative``
and the ``Outputs``, ``Derivatives`` and ``InitialUnknowns`` of the model structure are
re-indexed. Type definitions, units, log categories and the default experiment are carried
over; the FMI 2 ``guid`` is the FMI 3 ``instantiationToken``. Used by
:mod:`testbench.exporter.fmi2`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from .errors import ExportError

__all__ = ["Fmi2WrapError", "Fmi2Description", "convert_description"]

_FMI3_VAR_TAGS = {
    "Float64": "Real",
    "Float32": "Real",
    "Int32": "Integer",
    "Int64": "Integer",
    "Int16": "Integer",
    "Int8": "Integer",
    "UInt32": "Integer",
    "UInt16": "Integer",
    "UInt8": "Integer",
    "UInt64": "Integer",
    "Boolean": "Boolean",
    "String": "String",
    "Enumeration": "Enumeration",
}
_REAL_ATTRS = (
    "declaredType",
    "quantity",
    "unit",
    "displayUnit",
    "relativeQuantity",
    "min",
    "max",
    "nominal",
    "unbounded",
    "start",
    "reinit",
)
_INT_ATTRS = ("declaredType", "quantity", "min", "max", "start")
_ROOT_ATTRS = (
    "modelName",
    "description",
    "author",
    "version",
    "copyright",
    "license",
    "generationTool",
    "generationDateAndTime",
    "variableNamingConvention",
)


class Fmi2WrapError(ExportError):
    """The FMI 3 FMU cannot be turned into an FMI 2 FMU (input not as expected, compile error)."""


def _fail(path: Path, msg: str) -> Fmi2WrapError:
    return Fmi2WrapError(f"{path}: {msg}")


@dataclass(frozen=True)
class Fmi2Description:
    """The translated model description and what the C wrapper needs to know of it.

    Attributes
    ----------
    xml : bytes
        The FMI 2.0 ``modelDescription.xml``.
    nx, nz : int
        Numbers of continuous states and of event indicators.
    token : str
        The FMI 3 instantiationToken (the FMI 2 guid).
    """

    xml: bytes
    nx: int
    nz: int
    token: str


def convert_description(md3: Path, model_id: str, sources: list[str]) -> Fmi2Description:
    """Translate the FMI 3 ``modelDescription.xml`` at ``md3`` to FMI 2.0 ME + CS.

    Parameters
    ----------
    md3 : Path
        The FMI 3.0 model description (Model Exchange).
    model_id : str
        Model identifier of both FMI 2 interfaces.
    sources : list of str
        C files listed as ``SourceFiles`` of both interfaces.

    Raises
    ------
    Fmi2WrapError
        Unparsable file, not FMI 3.0 ME, a type, array or reference without FMI 2 equivalent.
    """
    try:
        root = ET.parse(md3).getroot()
    except ET.ParseError as exc:
        raise _fail(md3, f"cannot parse: {exc}") from None
    me = root.find("ModelExchange")
    if root.get("fmiVersion") != "3.0" or me is None:
        raise _fail(md3, "expected an FMI 3.0 Model Exchange model description")
    token = root.get("instantiationToken") or ""
    structure = root.find("ModelStructure")
    n_z = len(structure.findall("EventIndicator")) if structure is not None else 0

    out = _root_element(root, token, n_z)
    directional = me.get("providesDirectionalDerivatives") == "true"
    _interface(out, "ModelExchange", model_id, sources, directional, completedIntegratorStepNotNeeded="true")
    _interface(out, "CoSimulation", model_id, sources, directional, canHandleVariableCommunicationStepSize="true")
    for tag in ("UnitDefinitions",):
        if (el := root.find(tag)) is not None:
            out.append(el)
    _type_definitions(root, out, md3)
    for tag in ("LogCategories", "DefaultExperiment"):
        if (el := root.find(tag)) is not None:
            out.append(el)
    index, n_x = _variables(root, out, md3)
    _model_structure(structure, out, index, md3)
    ET.indent(out, space="  ")
    xml = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(out, encoding="utf-8")
    return Fmi2Description(xml, n_x, n_z, token)


def _attr(el: ET.Element, key: str, md3: Path) -> str:
    """Attribute ``key`` of ``el``; an :class:`Fmi2WrapError` naming the element if it is missing."""
    value = el.get(key)
    if value is None:
        name = el.get("name")
        raise _fail(md3, f"<{el.tag}>{f' {name!r}' if name else ''} has no attribute {key!r}")
    return value


def _root_element(root: ET.Element, token: str, n_z: int) -> ET.Element:
    out = ET.Element("fmiModelDescription")
    out.set("fmiVersion", "2.0")
    for key in _ROOT_ATTRS:
        if (value := root.get(key)) is not None:
            out.set(key, value)
    out.set("guid", token)
    tool = root.get("generationTool")
    out.set("generationTool", (tool + " + " if tool else "") + "fxbench FMI 2.0 wrapper")
    out.set("numberOfEventIndicators", str(n_z))
    return out


def _interface(out: ET.Element, tag: str, model_id: str, sources: list[str], directional: bool, **flags: str) -> None:
    el = ET.SubElement(out, tag, {"modelIdentifier": model_id, **flags})
    if directional:
        el.set("providesDirectionalDerivative", "true")
    files = ET.SubElement(el, "SourceFiles")
    for name in sources:
        ET.SubElement(files, "File", name=name)


def _type_definitions(root: ET.Element, out: ET.Element, md3: Path) -> None:
    types3 = root.find("TypeDefinitions")
    if types3 is None:
        return
    types2 = ET.SubElement(out, "TypeDefinitions")
    for t in types3:
        base = _FMI3_VAR_TAGS.get(t.tag.replace("Type", ""))
        if base is None:
            raise _fail(md3, f"type definition <{t.tag}> has no FMI 2.0 equivalent")
        st = ET.SubElement(types2, "SimpleType", name=_attr(t, "name", md3))
        if description := t.get("description"):
            st.set("description", description)
        inner = ET.SubElement(st, base)
        for k, v in t.attrib.items():
            if k not in ("name", "description"):
                inner.set(k, v)


def _variables(root: ET.Element, out: ET.Element, md3: Path) -> tuple[dict[str, int], int]:
    """``ScalarVariable`` s; returns (1-based index by value reference, number of states)."""
    model_variables = root.find("ModelVariables")
    if model_variables is None:
        raise _fail(md3, "no <ModelVariables>")
    vars3 = [v for v in model_variables if v.get("causality") != "independent"]
    index_of_vr: dict[tuple[str, str], int] = {}
    plain_index: dict[str, int] = {}
    mv = ET.SubElement(out, "ModelVariables")
    n_x = 0
    for i, v in enumerate(vars3, start=1):
        base = _FMI3_VAR_TAGS.get(v.tag)
        if base is None:
            raise _fail(md3, f"variable {v.get('name')!r} of type {v.tag} has no FMI 2.0 equivalent")
        if v.find("Dimension") is not None:
            raise _fail(md3, f"array variable {v.get('name')!r} is not supported in FMI 2.0")
        vr = _attr(v, "valueReference", md3)
        sv = ET.SubElement(mv, "ScalarVariable", name=_attr(v, "name", md3), valueReference=vr)
        for key in ("description", "causality", "variability", "initial"):
            if (value := v.get(key)) is not None:
                sv.set(key, value)
        child = ET.SubElement(sv, base)
        for key in _REAL_ATTRS if base == "Real" else _INT_ATTRS if base == "Integer" else ("start",):
            if (value := v.get(key)) is not None:
                if base == "Boolean" and key == "start":
                    value = "true" if value in ("true", "1") else "false"
                child.set(key, value)
        if (derivative := v.get("derivative")) is not None:
            child.set("derivative", derivative)  # remapped below
            n_x += 1
        index_of_vr[(base, vr)] = i
        plain_index.setdefault(vr, i)
    for sv in mv:
        real = sv.find("Real")
        if real is not None and (state_vr := real.get("derivative")) is not None:
            if ("Real", state_vr) not in index_of_vr:
                raise _fail(md3, f"derivative {sv.get('name')!r} refers to unknown value reference {state_vr}")
            real.set("derivative", str(index_of_vr[("Real", state_vr)]))
    return plain_index, n_x


def _model_structure(structure: ET.Element | None, out: ET.Element, index: dict[str, int], md3: Path) -> None:
    ms = ET.SubElement(out, "ModelStructure")
    for tag3, tag2 in (
        ("Output", "Outputs"),
        ("ContinuousStateDerivative", "Derivatives"),
        ("InitialUnknown", "InitialUnknowns"),
    ):
        rows = []
        for el in structure.findall(tag3) if structure is not None else []:
            idx = index.get(el.get("valueReference", ""))
            if idx is None:
                raise _fail(md3, f"<{tag3}> refers to unknown value reference {el.get('valueReference')}")
            unk = ET.Element("Unknown", index=str(idx))
            deps = el.get("dependencies")
            if deps is not None:
                unk.set("dependencies", " ".join(str(index[d]) for d in deps.split() if d in index))
            rows.append((idx, unk))
        if rows:
            group = ET.SubElement(ms, tag2)
            for _, unk in sorted(rows, key=lambda r: r[0]):
                group.append(unk)
