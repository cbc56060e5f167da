"""Default backend: explicit model -> casadi ``DaeBuilder`` -> patched FMI 3.0 FMU (ME and CS).

casadi 3.8 generates the model C code, an FMI 3 Model Exchange wrapper and
``modelDescription.xml``; this module fixes their defects (docs/plant.md section 5: see
:mod:`.patches` for the C side, with the package's ``c/fxbench_fmi3_patch.c``, and
:func:`fix_model_description` for the XML side), adds Co-Simulation (an embedded Dormand-Prince 5(4)
with adaptive steps in ``fmi3DoStep``), compiles a binary that links only libc and libm with hidden visibility, and
lays out the FMU with its C sources.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as ca

from ..plant.cwd_lock import CWD_LOCK
from .build import compile_binary, copy_c_source, write_defines
from .errors import ExportError
from .explicit import ExplicitModel
from .patches import CONFIG_HEADER, INTEGRATOR_HEADER, PATCH_SOURCE, config_defines, patch_wrapper

#: FMI 3 platform tuple of the binary built here
PLATFORM_TUPLE = "x86_64-linux"


_CWD_LOCK = CWD_LOCK  # also held while fmpy loads a plant's library (it changes the directory too)


@contextlib.contextmanager
def _cwd(path: Path):
    """casadi writes the FMU files into the current directory: change it for the export only.

    Exports in threads of one process, and fmpy's loads of plant libraries (which change the
    directory too), are serialised by one lock (:mod:`testbench.plant.cwd_lock`);
    other threads of the process that use relative paths during an export would still see the
    changed directory.
    """
    with _CWD_LOCK:
        old = os.getcwd()
        os.chdir(path)
        try:
            yield
        finally:
            os.chdir(old)


def _opts(var, **extra) -> dict:
    opts = {}
    if var.description:
        opts["description"] = var.description
    if var.unit:
        opts["unit"] = var.unit
    if var.min is not None:
        opts["min"] = var.min
    if var.max is not None:
        opts["max"] = var.max
    opts.update(extra)
    return opts


def build_dae(model: ExplicitModel, model_id: str) -> tuple[ca.DaeBuilder, list[str]]:
    """A DaeBuilder holding the explicit model; returns it and the names of calculated states."""
    dae = ca.DaeBuilder(model_id)
    dae.add("time", "independent", "continuous", model.t, {})
    for var, sym in zip(model.parameters, model.p):
        dae.add(var.name, "parameter", "tunable", sym, _opts(var, start=var.start))
    for var, sym in zip(model.inputs, model.u):
        dae.add(var.name, "input", "continuous", sym, _opts(var, start=var.start or 0.0))
    output_names = {v.name for v in model.outputs}
    calculated = []
    for var, sym, init in zip(model.states, model.x, model.init):
        causality = "output" if var.name in output_names else "local"
        opts = _opts(var)
        if var.nominal:
            opts["nominal"] = var.nominal
        if isinstance(init, float):
            opts.update(start=init, initial="exact")
        else:
            opts.update(initial="calculated")
            calculated.append(var.name)
        dae.add(var.name, causality, "continuous", sym, opts)
    state_names = {v.name for v in model.states}
    for var, sym in zip(model.outputs, model.y_sym):
        if var.name not in state_names:
            dae.add(var.name, "output", "continuous", sym, _opts(var))
    for var, sym in zip(model.locals, model.w_sym):
        dae.add(var.name, "local", "continuous", sym, _opts(var))
    # pymoca's der(x) symbols -> the DaeBuilder's; assignments in dependency order.
    ders = [dae.der(x) for x in model.x]
    state_of = {d.name(): k for k, d in enumerate(model.der)}
    exprs = ca.substitute([e for _, e in model.assignments], model.der, ders)
    for (sym, _), expr in zip(model.assignments, exprs):
        k = state_of.get(sym.name())
        dae.eq(ders[k] if k is not None else sym, expr)
    return dae, calculated


def init_function(model: ExplicitModel, model_id: str, calculated: list[str]) -> ca.Function:
    """``x0_calc = f(p)`` for the states whose initial value depends on parameters."""
    p = ca.vertcat(*model.p) if model.p else ca.MX.sym("p", 0)
    exprs = [init for var, init in zip(model.states, model.init) if var.name in calculated]
    bad = [
        var.name
        for var, init in zip(model.states, model.init)
        if var.name in calculated and ca.depends_on(init, ca.vertcat(*model.x, *model.u))
    ]
    if bad:
        raise ExportError(
            f"initial values of {', '.join(bad)} in {model.name} depend on states or inputs; "
            f"only expressions of parameters are supported"
        )
    return ca.Function(f"{model_id}_fxb_init", [p], [ca.vertcat(*exprs)], ["p"], ["x0"])


def fix_model_description(path: Path, model: ExplicitModel, calculated: list[str]) -> None:
    """Rewrite casadi's modelDescription.xml so that ``validate_fmu`` reports no problem.

    * helper variables ``__assign__...__`` are removed (illegal under "structured" naming and
      of no use to a host);
    * ``InitialUnknowns`` lists exactly the outputs and states with initial="calculated" and
      all state derivatives (casadi also lists states with initial="exact");
    * units are declared in ``UnitDefinitions``; the model gets its description and a default
      experiment with the 1 ms step of the testbench.
    """
    tree = ET.parse(path)
    root = tree.getroot()
    root.set("description", model.description)
    root.set("generationTool", f"fxbench exporter (pymoca + casadi {ca.__version__})")  # type: ignore[attr-defined]  # not in its stubs
    root.set("variableNamingConvention", "structured")
    variables = root.find("ModelVariables")
    structure = root.find("ModelStructure")
    me = root.find("ModelExchange")
    if variables is None or structure is None or me is None:
        raise ExportError(f"{path}: casadi wrote no <ModelVariables>, <ModelStructure> or <ModelExchange>")
    cs = ET.Element(
        "CoSimulation",
        modelIdentifier=me.get("modelIdentifier", ""),
        canHandleVariableCommunicationStepSize="true",
        canBeInstantiatedOnlyOncePerProcess="false",
    )
    root.insert(list(root).index(me) + 1, cs)
    removed = set()
    for var in list(variables):
        if var.get("name", "").startswith("__"):
            removed.add(var.get("valueReference"))
            variables.remove(var)
    units = sorted({unit for v in variables if (unit := v.get("unit"))})
    index = list(root).index(variables)
    extra = []
    if units:
        unit_defs = ET.Element("UnitDefinitions")
        for u in units:
            ET.SubElement(unit_defs, "Unit", name=u)
        extra.append(unit_defs)
    extra.append(ET.Element("DefaultExperiment", startTime="0", stopTime="10", stepSize="0.001"))
    for k, elem in enumerate(extra):
        root.insert(index + k, elem)
    by_vr = {v.get("valueReference"): v for v in variables}
    for elem in list(structure):
        if elem.tag == "InitialUnknown":
            structure.remove(elem)
        elif elem.get("valueReference") in removed:
            structure.remove(elem)
    initial = []
    for v in variables:
        vr = v.get("valueReference", "")
        if v.get("causality") == "output" and v.get("initial", "calculated") != "exact":
            initial.append(int(vr))
        elif v.get("name") in calculated:
            initial.append(int(vr))
        elif v.get("derivative") is not None:
            initial.append(int(vr))
    for vr_int in sorted(set(initial)):
        ET.SubElement(structure, "InitialUnknown", valueReference=str(vr_int))
    if by_vr.get("0") is None or by_vr["0"].get("name") != "time":
        raise ExportError("time is expected at value reference 0 in the generated model description")
    ET.indent(tree, space="    ")
    tree.write(path, encoding="UTF-8", xml_declaration=True)


def write_build_description(path: Path, model_id: str, sources: list[str]) -> None:
    """FMI 3 build description listing the C sources and the libm dependency."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    conf = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model_id)
    fileset = ET.SubElement(conf, "SourceFileSet", language="C99")
    for name in sources:
        ET.SubElement(fileset, "SourceFile", name=name)
    ET.SubElement(conf, "Library", name="m", description="C math library (sin, sqrt, ...)")
    tree = ET.ElementTree(root)
    ET.indent(tree, space="    ")
    tree.write(path, encoding="UTF-8", xml_declaration=True)


def export_fmi3(model: ExplicitModel, build_dir: Path, model_id: str, metadata: dict) -> Path:
    """Generate, patch and compile the FMU tree of ``model`` in ``build_dir``.

    Returns
    -------
    Path
        The folder holding the unpacked FMU (``modelDescription.xml``, ``sources/``,
        ``binaries/``, ``resources/``), ready to be zipped.
    """
    import json

    if build_dir.exists():
        shutil.rmtree(build_dir)
    gen = build_dir / "gen"
    gen.mkdir(parents=True)
    dae, calculated = build_dae(model, model_id)
    with _cwd(gen):
        files = dae.export_fmu({"no_warning": True, "with_serialization": False})
        if calculated:
            init = init_function(model, model_id, calculated)
            cg = ca.CodeGenerator(f"{model_id}_fxb_init.c", {"with_header": True})
            cg.add(init)
            cg.generate()
    fmu = build_dir / "fmu"
    src = fmu / "sources"
    src.mkdir(parents=True)
    for local, archive in files.items():
        if archive.startswith("sources/") and local.endswith((".c", ".h")):
            shutil.copy(gen / local, src / Path(archive).name)
    shutil.copy(gen / "modelDescription.xml", fmu / "modelDescription.xml")
    c_files = [f"{model_id}.c", f"{model_id}_wrap.c"]
    if calculated:
        shutil.copy(gen / f"{model_id}_fxb_init.c", src)
        shutil.copy(gen / f"{model_id}_fxb_init.h", src)
        c_files.append(f"{model_id}_fxb_init.c")
    init_vrs = [dae.value_reference(name) for name in calculated]
    nominals = [v.nominal or 1.0 for v in model.states]
    token = ET.parse(fmu / "modelDescription.xml").getroot().get("instantiationToken", "")
    wrap = src / f"{model_id}_wrap.c"
    wrap.write_text(patch_wrapper(wrap.read_text()))
    write_defines(
        src / CONFIG_HEADER,
        f"constants of {model_id}_wrap.c and {PATCH_SOURCE}",
        config_defines(model_id, nominals, init_vrs, token),
    )
    copy_c_source(PATCH_SOURCE, src)
    copy_c_source(INTEGRATOR_HEADER, src)
    write_build_description(src / "buildDescription.xml", model_id, c_files)
    fix_model_description(fmu / "modelDescription.xml", model, calculated)
    (fmu / "resources").mkdir()
    (fmu / "resources" / "fxbench.json").write_text(json.dumps(metadata, indent=2, sort_keys=True))
    compile_binary(src, c_files, fmu / "binaries" / PLATFORM_TUPLE / f"{model_id}.so", model_id)
    return fmu
