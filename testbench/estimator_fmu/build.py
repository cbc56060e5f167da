"""Build a Co-Simulation FMU (FMI 3.0 or 2.0) from an :class:`EstimatorModel`.

The FMU holds the C sources of ``c/`` (package data: the FMI front end, the instance core and
the estimator's recursion), a generated ``fxb_config.h`` with the sizes, offsets and start
values of this estimator (defines only), the model description and a Linux binary compiled
with the exporter's :func:`testbench.exporter.build.compile_binary` (gcc, ``-std=c99``: ISO C
mode, so no floating-point contraction, which keeps the C's doubles equal to Python's).
Variables (value references in ``c/fxb_estimator.h``):

========================  ==========  ===========================================
name                      causality   meaning
========================  ==========  ===========================================
``U``, ``i``, ``w``       input       measured voltage [V], current [A], speed [rad/s]
``Fx_hat``                output      force estimate [N] of the last step's sample
``Ts``                    local       sample time [s] (constant)
``skip_nonfinite``        parameter   skip NaN/Inf samples instead of failing
``Ad[1,1]``, ...          parameter   the model and gains (tunable; names from KINDS)
``xhat[1]``, ...          local       the estimator's state
========================  ==========  ===========================================

Every variable is a scalar (matrices as ``name[r,c]`` under the structured naming
convention), so any FMI 2 or FMI 3 host can read and set them.
"""

from __future__ import annotations

import datetime
import importlib.resources
import json
import shutil
import tempfile
import uuid
import xml.etree.ElementTree as ET
from pathlib import Path

from ..exporter.build import compile_binary, write_defines, zip_fmu
from ..exporter.errors import ExportError
from .model import KINDS, EstimatorModel

__all__ = ["EstimatorFmuError", "build_fmu", "SOURCES", "PLATFORM_FOLDERS"]

#: C sources common to both FMI versions (besides the front end and the recursion)
SOURCES = ("fxb_estimator.h", "fxb_core.h", "fxb_core.c", "fxb_front.h")
#: front end per FMI version
FRONT_ENDS = {"3.0": "fxb_fmi3.c", "2.0": "fxb_fmi2.c"}
#: binary folder per FMI version (Linux x86_64)
PLATFORM_FOLDERS = {"3.0": "x86_64-linux", "2.0": "linux64"}
CONFIG_HEADER = "fxb_config.h"
#: provenance and numbers of the estimator (not resources/fxbench.json: that names a plant FMU
#: built from modelica/, which check-fmu checks for staleness)
RESOURCE = "fxbench_estimator.json"

_UNITS = {  # name -> SI base-unit exponents
    "s": {"s": "1"},
    "V": {"kg": "1", "m": "2", "s": "-3", "A": "-1"},
    "A": {"A": "1"},
    "rad/s": {"s": "-1", "rad": "1"},
    "N": {"kg": "1", "m": "1", "s": "-2"},
}
_INPUTS = (
    ("U", "V", "measured voltage [V]"),
    ("i", "A", "measured current [A]"),
    ("w", "rad/s", "measured wheel speed [rad/s]"),
)


class EstimatorFmuError(RuntimeError):
    """The FMU cannot be built (compiler missing or failing, output not writable)."""


def _c_sources() -> Path:
    return Path(str(importlib.resources.files("testbench.estimator_fmu") / "c"))


def _num(v: float) -> str:
    """Shortest text that reads back as the same double."""
    return repr(float(v))


def _config_defines(model: EstimatorModel, token: str) -> dict[str, str]:
    """``fxb_config.h``: kind, sample time, token, offsets and sizes of the parameter and state
    blocks in the arrays of ``fxb_estimator.h``, start values."""
    kind = KINDS[model.kind]
    out = {f"FXB_KIND_{kind.name.upper()}": "1", "FXB_TS": _num(model.Ts), "FXB_TOKEN": f'"{token}"'}
    for prefix, blocks in (("P", kind.parameters), ("S", kind.states)):
        off = 0
        for b in blocks:
            out[f"FXB_{prefix}_{b.name.upper()}"] = str(off)
            off += b.size
        out[f"FXB_N{prefix}"] = str(off)
    starts = ", ".join(_num(v) for _, v, _ in model.flat_parameters())
    out["FXB_P_START"] = f"{{{starts}}}"
    out["FXB_SKIP_START"] = "1" if model.skip_nonfinite else "0"
    return out


def _variables(model: EstimatorModel) -> list[dict[str, str]]:
    """Every variable in value-reference order: name, vr, type, causality, ... (XML attributes)."""
    out = [
        {
            "name": "time",
            "type": "Real",
            "causality": "independent",
            "variability": "continuous",
            "unit": "s",
            "description": "time [s]",
        }
    ]
    for name, unit, desc in _INPUTS:
        out.append(
            {
                "name": name,
                "type": "Real",
                "causality": "input",
                "variability": "continuous",
                "start": "0.0",
                "unit": unit,
                "description": desc,
            }
        )
    out.append(
        {
            "name": "Fx_hat",
            "type": "Real",
            "causality": "output",
            "variability": "discrete",
            "initial": "calculated",
            "unit": "N",
            "description": "force estimate [N] from the inputs of the last step (fx0 before the first step)",
        }
    )
    out.append(
        {
            "name": "Ts",
            "type": "Real",
            "causality": "local",
            "variability": "constant",
            "start": _num(model.Ts),
            "unit": "s",
            "description": "sample time [s]: the model is discrete for it; every step must have this size",
        }
    )
    out.append(
        {
            "name": "skip_nonfinite",
            "type": "Boolean",
            "causality": "parameter",
            "variability": "tunable",
            "start": "true" if model.skip_nonfinite else "false",
            "description": "true: a sample with NaN/Inf is skipped (the estimate is held); false: it fails the step",
        }
    )
    for name, value, desc in model.flat_parameters():
        out.append(
            {
                "name": name,
                "type": "Real",
                "causality": "parameter",
                "variability": "tunable",
                "start": _num(value),
                "description": desc,
            }
        )
    for b in KINDS[model.kind].states:
        for name in b.element_names():
            out.append(
                {
                    "name": name,
                    "type": "Real",
                    "causality": "local",
                    "variability": "discrete",
                    "initial": "calculated",
                    "description": b.description,
                }
            )
    for vr, v in enumerate(out):
        v["valueReference"] = str(vr)
    return out


def _root(model: EstimatorModel, fmi_version: str, model_id: str, token: str, description: str) -> ET.Element:
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    from .. import __version__

    attrs = {
        "fmiVersion": fmi_version,
        "modelName": f"fxbench.{model.method}",
        "description": description,
        "generationTool": f"fxbench {__version__}",
        "generationDateAndTime": now,
        "variableNamingConvention": "structured",
    }
    if fmi_version == "3.0":
        attrs["instantiationToken"] = token
    else:
        attrs["guid"] = token
        attrs["numberOfEventIndicators"] = "0"
    return ET.Element("fmiModelDescription", attrs)


def _common_tail(root: ET.Element, model: EstimatorModel) -> None:
    units = ET.SubElement(root, "UnitDefinitions")
    for name, exps in _UNITS.items():
        ET.SubElement(ET.SubElement(units, "Unit", {"name": name}), "BaseUnit", exps)
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", {"name": "logStatusError", "description": "errors"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stepSize": _num(model.Ts)})


def _description_fmi3(model: EstimatorModel, model_id: str, token: str, text: str) -> bytes:
    root = _root(model, "3.0", model_id, token, text)
    ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model_id,
            "canHandleVariableCommunicationStepSize": "false",
            "fixedInternalStepSize": _num(model.Ts),
            "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true",
            "hasEventMode": "false",
            "providesIntermediateUpdate": "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
        },
    )
    _common_tail(root, model)
    mv = ET.SubElement(root, "ModelVariables")
    variables = _variables(model)
    for v in variables:
        tag = "Float64" if v["type"] == "Real" else "Boolean"
        attrs: dict[str, str] = {
            k: v[k]
            for k in ("name", "valueReference", "description", "causality", "variability", "initial", "start", "unit")
            if k in v
        }
        ET.SubElement(mv, tag, attrs)
    ms = ET.SubElement(root, "ModelStructure")
    fx0 = next(v["valueReference"] for v in variables if v["name"] == "fx0")
    ET.SubElement(ms, "Output", {"valueReference": "4", "dependencies": ""})
    ET.SubElement(ms, "InitialUnknown", {"valueReference": "4", "dependencies": fx0})
    return _xml(root)


def _description_fmi2(model: EstimatorModel, model_id: str, token: str, text: str, sources: list[str]) -> bytes:
    root = _root(model, "2.0", model_id, token, text)
    cs = ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model_id,
            "canHandleVariableCommunicationStepSize": "false",
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0",
        },
    )
    files = ET.SubElement(cs, "SourceFiles")
    for s in sources:
        ET.SubElement(files, "File", {"name": s})
    _common_tail(root, model)
    mv = ET.SubElement(root, "ModelVariables")
    variables = _variables(model)
    for v in variables:
        attrs: dict[str, str] = {
            k: v[k] for k in ("name", "valueReference", "description", "causality", "variability", "initial") if k in v
        }
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        typed: dict[str, str] = {k: v[k] for k in ("start", "unit") if k in v}
        ET.SubElement(sv, v["type"], typed)
    index = {v["name"]: str(k + 1) for k, v in enumerate(variables)}
    ms = ET.SubElement(root, "ModelStructure")
    ET.SubElement(ET.SubElement(ms, "Outputs"), "Unknown", {"index": index["Fx_hat"], "dependencies": ""})
    ET.SubElement(
        ET.SubElement(ms, "InitialUnknowns"), "Unknown", {"index": index["Fx_hat"], "dependencies": index["fx0"]}
    )
    return _xml(root)


def _build_description(model_id: str, sources: list[str]) -> bytes:
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_id})
    sfs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for s in sources:
        ET.SubElement(sfs, "SourceFile", {"name": s})
    ET.SubElement(bc, "Library", {"name": "m"})
    return _xml(root)


def _xml(root: ET.Element) -> bytes:
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def build_fmu(
    model: EstimatorModel,
    out: Path | str,
    fmi_version: str = "3.0",
    model_identifier: str | None = None,
    description: str | None = None,
) -> Path:
    """Write the Co-Simulation FMU of ``model`` to ``out`` (atomically).

    Parameters
    ----------
    model : EstimatorModel
    out : Path
        The ``.fmu`` file to write; its folder is created.
    fmi_version : {"3.0", "2.0"}
    model_identifier : str, optional
        C identifier of the binary (default ``fxbench_<method>``).
    description : str, optional
        The model description's ``description`` (default: the kind's summary).

    Returns
    -------
    Path
        ``out``, the FMU written.

    Raises
    ------
    ValueError
        Unknown FMI version or an identifier that is not a C identifier.
    EstimatorFmuError
        gcc missing or failing.
    """
    if fmi_version not in FRONT_ENDS:
        raise ValueError(f"fmi_version must be '3.0' or '2.0', got {fmi_version!r}")
    model_id = model_identifier or f"fxbench_{model.method}"
    if not model_id.isidentifier() or not model_id.isascii():
        raise ValueError(f"model identifier {model_id!r} is not a C identifier")
    out = Path(out)
    kind = KINDS[model.kind]
    token = "{" + str(uuid.UUID(model.digest()[:32])) + "}"
    text = description or f"fxbench estimator {model.method}: {kind.summary}"
    units = [FRONT_ENDS[fmi_version], "fxb_core.c", kind.source]
    with tempfile.TemporaryDirectory(prefix="fxbench-estfmu-") as tmp:
        tree = Path(tmp) / "fmu"
        src = tree / "sources"
        src.mkdir(parents=True)
        for name in (*SOURCES, FRONT_ENDS[fmi_version], kind.source):
            shutil.copyfile(_c_sources() / name, src / name)
        write_defines(
            src / CONFIG_HEADER,
            f"estimator {model.method} ({kind.name}): sizes, offsets, start values",
            _config_defines(model, token),
        )
        if fmi_version == "3.0":
            xml = _description_fmi3(model, model_id, token, text)
            (src / "buildDescription.xml").write_bytes(_build_description(model_id, units))
        else:
            xml = _description_fmi2(model, model_id, token, text, units)
        (tree / "modelDescription.xml").write_bytes(xml)
        (tree / "resources").mkdir()
        (tree / "resources" / RESOURCE).write_text(
            json.dumps({"generator": "fxbench export-estimator", "estimator": model.to_dict()}, indent=2) + "\n"
        )
        binary = tree / "binaries" / PLATFORM_FOLDERS[fmi_version] / f"{model_id}.so"
        try:
            compile_binary(src, units, binary, model_id)
            zip_fmu(tree, out)
        except ExportError as exc:
            raise EstimatorFmuError(str(exc)) from None
        except OSError as exc:
            raise EstimatorFmuError(f"cannot write {out}: {exc.strerror or exc}") from None
    return out
