"""The FMI 3 -> FMI 2 model description of the FMI 2.0 wrapper (testbench.exporter.fmi2_description):
a small description translated element by element, and a description missing a required element
or attribute refused with a message naming it (was: an AttributeError or TypeError on None)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from testbench.exporter.fmi2 import _build_sources
from testbench.exporter.fmi2_description import Fmi2WrapError, convert_description

MD3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Lag" instantiationToken="{{tok}}">
  <ModelExchange modelIdentifier="Lag" providesDirectionalDerivatives="true"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" start="0"/>
    <Float64 name="x" {x_vr} causality="local" variability="continuous" initial="exact" start="0.5"/>
    <Float64 name="der(x)" valueReference="3" causality="local" variability="continuous" derivative="2"/>
    <Boolean name="on" valueReference="4" causality="parameter" variability="fixed" start="1"/>
  </ModelVariables>
  <ModelStructure>
    <ContinuousStateDerivative valueReference="3" dependencies="1 2"/>
  </ModelStructure>
</fmiModelDescription>
"""


def _md3(tmp_path: Path, x_vr: str = 'valueReference="2"', text: str | None = None) -> Path:
    path = tmp_path / "modelDescription.xml"
    path.write_text(MD3.format(x_vr=x_vr) if text is None else text)
    return path


def test_a_small_description_is_translated_variable_by_variable(tmp_path):
    desc = convert_description(_md3(tmp_path), "Lag", ["lag.c"])
    root = ET.fromstring(desc.xml)
    assert root.get("fmiVersion") == "2.0" and root.get("guid") == "{tok}"
    assert desc.nx == 1 and desc.nz == 0
    me, cs = root.find("ModelExchange"), root.find("CoSimulation")
    assert me is not None and cs is not None
    assert me.get("modelIdentifier") == cs.get("modelIdentifier") == "Lag"
    assert me.get("providesDirectionalDerivative") == "true"
    assert [f.get("name") for f in me.iter("File")] == ["lag.c"]
    svs = root.findall("ModelVariables/ScalarVariable")
    # the independent variable has no FMI 2 counterpart: 4 of the 5 remain, 1-based indices
    assert [(v.get("name"), v.get("valueReference")) for v in svs] == [
        ("u", "1"),
        ("x", "2"),
        ("der(x)", "3"),
        ("on", "4"),
    ]
    assert svs[1].find("Real").get("start") == "0.5" and svs[1].get("initial") == "exact"
    assert svs[2].find("Real").get("derivative") == "2"  # index of x (2nd variable), not its reference
    assert svs[3].find("Boolean").get("start") == "true"
    (der,) = root.findall("ModelStructure/Derivatives/Unknown")
    assert der.get("index") == "3" and der.get("dependencies") == "1 2"


def test_a_variable_without_a_value_reference_is_named(tmp_path):
    with pytest.raises(Fmi2WrapError, match=r"modelDescription\.xml: <Float64> 'x' has no attribute 'valueReference'"):
        convert_description(_md3(tmp_path, x_vr=""), "Lag", ["lag.c"])


def test_a_description_without_model_variables_is_refused(tmp_path):
    text = MD3.split("<ModelVariables>")[0] + "</fmiModelDescription>\n"
    with pytest.raises(Fmi2WrapError, match=r"modelDescription\.xml: no <ModelVariables>"):
        convert_description(_md3(tmp_path, text=text), "Lag", ["lag.c"])


def test_a_build_description_with_a_nameless_source_file_is_refused(tmp_path):
    (tmp_path / "sources").mkdir()
    (tmp_path / "sources" / "lag.c").write_text("")
    (tmp_path / "sources" / "buildDescription.xml").write_text(
        '<fmiBuildDescription><BuildConfiguration><SourceFileSet><SourceFile name="lag.c"/><SourceFile/>'
        "</SourceFileSet></BuildConfiguration></fmiBuildDescription>"
    )
    with pytest.raises(Fmi2WrapError, match=r"buildDescription\.xml: a <SourceFile> has no name"):
        _build_sources(tmp_path, tmp_path / "sources" / "lag.c")
