"""Plant stepping and signal maps: FMI 3 ME (casadi-exported) against the matrix exponential,
our EDWM FMU against the exact linear solution, the Plant API contract and its errors."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from plant_runs import outputs_of_steps
from scipy.linalg import expm

from testbench.plant import FMUFileError, Plant, PlantStateError
from testbench.plant.signal_map import (
    MappingError,
    MappingFileError,
    SignalBinding,
    SignalMap,
    builtin_map,
    default_map,
    load_mapping,
    resolve,
)
from testbench.signals import PLANT_SIGNALS

A_TINY = np.array([[-2.0e4, 0.0], [1.0, -1.0]])  # stiff: eigenvalues -2e4 and -1 1/s
B_TINY = np.array([1.0, 0.0])


def _pack_casadi(dae, name: str, work: Path) -> Path:
    """Export a DaeBuilder model (FMI 3.0 ME), compile it with gcc, zip it with its sources."""
    cwd = os.getcwd()
    os.chdir(work)
    try:
        files = dae.export_fmu()
    finally:
        os.chdir(cwd)
    binary = work / "binaries" / fmpy.platform_tuple / f"{name}.so"
    binary.parent.mkdir(parents=True)
    c_files = [work / Path(f).name for f in files if f.endswith(".c")]
    subprocess.run(
        [
            "gcc",
            "-O2",
            "-shared",
            "-fPIC",
            "-fvisibility=hidden",
            f"-I{Path(fmpy.__file__).parent / 'c-code'}",
            *map(str, c_files),
            "-o",
            str(binary),
            "-lm",
        ],
        check=True,
        capture_output=True,
    )
    fmu = work / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.write(work / "modelDescription.xml", "modelDescription.xml")
        zf.write(binary, f"binaries/{fmpy.platform_tuple}/{name}.so")
        for f in work.iterdir():
            if f.suffix in (".c", ".h"):
                zf.write(f, f"sources/{f.name}")
    return fmu


@pytest.fixture(scope="session")
def casadi_fmu(tmp_path_factory) -> Path:
    """A tiny stiff linear FMI 3.0 ME FMU exported by casadi's DaeBuilder."""
    ca = pytest.importorskip("casadi")
    dae = ca.DaeBuilder("tiny")
    u = dae.add("u", "input", "continuous", dict(start=0.0))
    a = dae.add("a", "parameter", "tunable", dict(start=-1.0))
    x1 = dae.add("x1", "local", "continuous", dict(start=1.0, initial="exact"))
    x2 = dae.add("x2", "local", "continuous", dict(start=0.0, initial="exact"))
    y = dae.add("y", "output", "continuous")
    dae.eq(dae.der(x1), a * x1 + u)
    dae.eq(dae.der(x2), x1 - x2)
    dae.eq(y, x1 + 2 * x2)
    return _pack_casadi(dae, "tiny", tmp_path_factory.mktemp("casadi_tiny"))


@pytest.fixture(scope="session")
def casadi_ball(tmp_path_factory) -> Path:
    """A bouncing ball (state event, casadi ``when``/``reinit``) as FMI 3.0 ME."""
    ca = pytest.importorskip("casadi")
    dae = ca.DaeBuilder("cball")
    h = dae.add("h", "local", "continuous", dict(start=1.0, initial="exact"))
    v = dae.add("v", "local", "continuous", dict(start=0.0, initial="exact"))
    height = dae.add("height", "output", "continuous")
    dae.eq(dae.der(h), v)
    dae.eq(dae.der(v), -9.81)
    dae.eq(height, h)
    dae.when(h < 0, [dae.reinit("v", -0.8 * v)])
    return _pack_casadi(dae, "cball", tmp_path_factory.mktemp("casadi_ball"))


@pytest.fixture()
def tiny_map(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text('[inputs]\nu = "u"\n[outputs]\ny = "y"\nx1 = "x1"\n')
    return path


def _zoh_reference(A, B, C, x0, u, dt):
    n = A.shape[0]
    M = expm(np.block([[A, B[:, None]], [np.zeros((1, n + 1))]]) * dt)
    x, out = np.array(x0, float), []
    for uk in u:
        x = M[:n, :n] @ x + M[:n, n] * uk
        out.append(C @ x)
    return np.array(out)


@pytest.mark.parametrize(
    "solver, kwargs, atol",
    [("cvode", {"rtol": 1e-9}, 1e-6), ("rk4", {"substeps": 200}, 1e-7)],
    ids=["cvode", "rk4-200"],
)
def test_fmi3_me_stiff_linear_matches_matrix_exponential(casadi_fmu, tiny_map, solver, kwargs, atol):
    dt = 1e-3
    u = np.random.default_rng(5).uniform(-100, 100, 200)  # a jump at every sample
    C = np.array([[1.0, 2.0], [1.0, 0.0]])
    ref = _zoh_reference(A_TINY, B_TINY, C, [1.0, 0.0], u, dt)
    with Plant.from_fmu(casadi_fmu, signals=tiny_map, parameters={"a": A_TINY[0, 0]}, solver=solver, **kwargs) as plant:
        assert plant.fmi_version == "3.0" and plant.interface == "ModelExchange"
        got = outputs_of_steps(plant, "u", u, dt)
        stats = plant.stats()
    np.testing.assert_allclose(got, ref, rtol=0, atol=atol * np.abs(ref).max())
    assert stats["steps"] > 0 and stats["rhs_evaluations"] >= stats["steps"]


def test_reset_restarts_from_the_start_values_and_parameters(casadi_fmu, tiny_map):
    u = np.linspace(-5, 5, 30)
    C = np.array([[1.0, 2.0], [1.0, 0.0]])
    ref = _zoh_reference(np.array([[-50.0, 0.0], [1.0, -1.0]]), B_TINY, C, [1.0, 0.0], u, 1e-3)
    with Plant.from_fmu(casadi_fmu, signals=tiny_map, parameters={"a": -50.0}, rtol=1e-10) as plant:
        for t0 in (0.0, 2.5):
            plant.reset(t0)
            assert plant.time == t0
            got = []
            for uk in u:
                plant.set_input_array([uk])
                plant.advance(1e-3)
                got.append(plant.output_array())
            np.testing.assert_allclose(np.array(got), ref, rtol=1e-7, atol=1e-9)
            assert plant.time == pytest.approx(t0 + 0.03, abs=1e-12)


def test_plant_api_errors_and_life_cycle(casadi_fmu, tiny_map):
    plant = Plant.from_fmu(casadi_fmu, signals=tiny_map)
    assert plant.input_names == ("u",) and plant.output_names == ("y", "x1")
    with pytest.raises(PlantStateError, match="call reset"):
        plant.advance(1e-3)
    plant.reset()
    with pytest.raises(KeyError, match="'uu' is not an input signal.*Close matches: u"):
        plant.set_inputs({"uu": 1.0})
    with pytest.raises(ValueError, match="non-finite input value for u"):
        plant.set_inputs({"u": float("nan")})
    with pytest.raises(ValueError, match="dt must be a positive number"):
        plant.advance(0.0)
    out = plant.outputs()
    assert list(out) == ["y", "x1"] and out["x1"] == pytest.approx(1.0)
    unzipped = plant._unzipdir
    assert unzipped.is_dir()
    plant.close()
    assert not unzipped.exists()
    with pytest.raises(PlantStateError, match="closed"):
        plant.reset()
    plant.close()  # idempotent


def test_from_fmu_argument_errors(casadi_fmu, tiny_map, tmp_path):
    with pytest.raises(ValueError, match="solver must be one of cvode, rk4, euler, cs, got 'ode45'"):
        Plant.from_fmu(casadi_fmu, signals=tiny_map, solver="ode45")
    with pytest.raises(FMUFileError, match="has no CoSimulation interface"):
        Plant.from_fmu(casadi_fmu, signals=tiny_map, interface="cs")
    with pytest.raises(
        FMUFileError,
        match="solver 'cs' needs a Co-Simulation interface, and this FMU has Model Exchange only; use solver 'cvode'",
    ):
        Plant.from_fmu(casadi_fmu, signals=tiny_map, solver="cs")
    with pytest.raises(ValueError, match="solver 'cs' integrates inside the FMU"):
        Plant.from_fmu(casadi_fmu, signals=tiny_map, solver="cs", interface="me")
    with pytest.raises(MappingError, match="'tiny' is not one of the fxbench plants"):
        Plant.from_fmu(casadi_fmu)
    not_zip = tmp_path / "x.fmu"
    not_zip.write_text("hello")
    with pytest.raises(FMUFileError, match="not a zip archive"):
        Plant.from_fmu(not_zip, signals=tiny_map)
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("readme.txt", "no model description")
    with pytest.raises(FMUFileError, match="no modelDescription.xml"):
        Plant.from_fmu(empty, signals=tiny_map)


# ------------------------------------------------------------------ signal maps


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "map.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_builtin_maps_are_the_identity_over_the_declared_signals():
    for kind, (ins, outs) in PLANT_SIGNALS.items():
        smap = builtin_map(f"FxBench.{kind}")
        assert smap.input_signals == ins and smap.output_signals == outs
        assert all(b.signal == b.variable and b.is_identity for b in smap.inputs + smap.outputs)
    assert len(PLANT_SIGNALS["Vehicle4WIDEV"][1]) == 25
    with pytest.raises(MappingError, match="no built-in signal map for model 'Vehicle'.*Close matches: Vehicle4WIDEV"):
        builtin_map("Vehicle")


def test_mapping_file_errors_name_file_line_and_key(tmp_path):
    with pytest.raises(MappingFileError, match="mapping file '.*nope.toml' does not exist"):
        load_mapping(tmp_path / "nope.toml")
    with pytest.raises(MappingFileError, match=r"map.toml: not valid TOML: .*line 3"):
        load_mapping(_write(tmp_path, '[inputs]\nU = "a"\nI = \n'))
    utf16 = tmp_path / "utf16.toml"
    utf16.write_bytes('[inputs]\nU = "a"\n'.encode("utf-16"))
    with pytest.raises(MappingFileError, match=r"utf16.toml: saved as UTF-16; TOML files must be UTF-8"):
        load_mapping(utf16)
    with pytest.raises(
        MappingFileError,
        match=(
            r"map\.toml: unknown table \[output\]; valid tables: \['fmu', 'inputs', 'outputs'\] "
            r"\(did you mean 'outputs'\?\)"
        ),
    ):
        load_mapping(_write(tmp_path, '[output]\ni = "a"\n'))
    with pytest.raises(MappingFileError, match=r"\[outputs\.w\]\.scale: expected a non-zero number, got 0"):
        load_mapping(_write(tmp_path, '[outputs]\nw = { variable = "hub.w", scale = 0 }\n'))
    with pytest.raises(
        MappingFileError, match=r"\[outputs\.w\]: unknown key 'sign'; valid keys: \['offset', 'scale', 'variable'\]"
    ):
        load_mapping(_write(tmp_path, '[outputs]\nw = { variable = "hub.w", sign = -1 }\n'))
    with pytest.raises(
        MappingFileError, match=r"\[fmu\]\.plant: unknown plant 'EDWM'; valid plants: \['Vehicle4WIDEV'"
    ):
        load_mapping(_write(tmp_path, '[fmu]\nplant = "EDWM"\n[outputs]\ni = "a"\n'))
    with pytest.raises(
        MappingFileError,
        match=r"\[outputs\]\.w_FL: not an output signal of ElectricDriveWheel.*Close matches: w",
    ):
        load_mapping(_write(tmp_path, '[fmu]\nplant = "ElectricDriveWheel"\n[outputs]\nw_FL = "hub.w"\n'))
    with pytest.raises(MappingFileError, match="signal 'U' is mapped twice"):
        load_mapping(_write(tmp_path, '[inputs]\nU = "a"\n[outputs]\nU = "b"\n'))


def test_mapping_file_scale_offset_and_missing_signals(tmp_path):
    smap = load_mapping(
        _write(
            tmp_path,
            """
        [fmu]
        plant = "ElectricDriveWheel"
        [inputs]
        U = "drive.v"
        [outputs]
        w = { variable = "hub.rpm", scale = 0.10471975511965977, offset = 0.0 }
    """,
        )
    )
    assert smap.plant_kind == "ElectricDriveWheel"
    assert smap.outputs[0].scale == pytest.approx(np.pi / 30)
    assert smap.missing_signals() == ("Fx", "i", "R")


def test_resolve_reports_every_problem_with_close_matches(casadi_fmu):
    md = fmpy.read_model_description(str(casadi_fmu))
    smap = SignalMap(
        inputs=(SignalBinding("U", "y"),),
        outputs=(SignalBinding("i", "x_1"),),
        source="test",
    )
    with pytest.raises(MappingError) as info:
        resolve(smap, md)
    text = str(info.value)
    assert "input signal 'U': variable 'y' has causality 'output', expected 'input'" in text
    assert "FMU inputs: u" in text
    assert "output signal 'i': FMU has no variable 'x_1'. Close matches: x1" in text
    with pytest.raises(MappingError, match="'tiny' is not one of the fxbench plants"):
        default_map(md)


# ------------------------------------------------------------------ our FMUs


@pytest.fixture(scope="module")
def edwm_fmu() -> Path:
    exporter = pytest.importorskip("testbench.exporter")
    return Path(exporter.ensure_fmu("ElectricDriveWheel"))


@pytest.mark.parametrize(
    "solver, kwargs, rtol", [("cvode", {"rtol": 1e-9}, 1e-6), ("rk4", {"substeps": 4}, 1e-6)], ids=["cvode", "rk4-4"]
)
def test_edwm_fmu_with_constant_inputs_matches_the_linear_solution(edwm_fmu, solver, kwargs, rtol):
    # the EDWM with the winding temperature frozen (thermal = 0):
    #   L di/dt = U - R i - Ka w,   J dw/dt = Kt i - b w - r Fx
    p = dict(R20=0.25, L=1e-3, Ka=0.8, Kt=0.8, J=1.2, b=0.05, r=0.3)
    U, Fx, dt, n = 48.0, 150.0, 1e-3, 400
    A = np.array([[-p["R20"] / p["L"], -p["Ka"] / p["L"]], [p["Kt"] / p["J"], -p["b"] / p["J"]]])
    B = np.array([[1 / p["L"], 0.0], [0.0, -p["r"] / p["J"]]])
    M = expm(np.block([[A, B], [np.zeros((2, 4))]]) * dt)
    x, ref = np.zeros(2), []
    for _ in range(n):
        x = M[:2, :2] @ x + M[:2, 2:] @ np.array([U, Fx])
        ref.append(x.copy())
    with Plant.from_fmu(edwm_fmu, parameters={**p, "thermal": 0.0}, solver=solver, **kwargs) as plant:
        assert plant.input_names == ("U", "Fx") and plant.output_names == ("i", "w", "R")
        plant.reset(0.0, inputs={"U": U, "Fx": Fx})
        got = []
        for _ in range(n):
            plant.advance(dt)
            y = plant.outputs()
            got.append([y["i"], y["w"]])
            assert y["R"] == pytest.approx(p["R20"], rel=1e-12)
    ref = np.array(ref)
    scale = np.abs(ref).max(axis=0)  # compare each signal relative to its own range
    np.testing.assert_allclose(np.array(got) / scale, ref / scale, rtol=0, atol=rtol)


# ------------------------------------------------------------------ FMI 2.0 wrapper


@pytest.fixture(scope="session")
def casadi_fmi2(casadi_fmu, tmp_path_factory) -> Path:
    from testbench.exporter.fmi2 import fmi3_to_fmi2

    return fmi3_to_fmi2(casadi_fmu, tmp_path_factory.mktemp("fmi2") / "tiny2.fmu")


@pytest.mark.parametrize(
    "options, atol",
    [({"interface": "cs", "rtol": 1e-9}, 1e-6), ({"interface": "me", "rtol": 1e-9}, 1e-6)],
    ids=["co-simulation", "model-exchange"],
)
def test_fmi2_wrapper_of_a_casadi_fmu_matches_matrix_exponential(casadi_fmi2, tiny_map, options, atol):
    dt = 1e-3
    u = np.random.default_rng(9).uniform(-100, 100, 200)
    C = np.array([[1.0, 2.0], [1.0, 0.0]])
    ref = _zoh_reference(A_TINY, B_TINY, C, [1.0, 0.0], u, dt)
    with Plant.from_fmu(casadi_fmi2, signals=tiny_map, parameters={"a": A_TINY[0, 0]}, **options) as plant:
        assert plant.fmi_version == "2.0"
        got = outputs_of_steps(plant, "u", u, dt)
    np.testing.assert_allclose(got, ref, rtol=0, atol=atol * np.abs(ref).max())


def test_fmi2_wrapper_input_errors(casadi_fmu, tmp_path):
    from testbench.exporter.fmi2 import Fmi2WrapError, fmi3_to_fmi2

    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip")
    with pytest.raises(Fmi2WrapError, match="not an FMU"):
        fmi3_to_fmi2(bad, tmp_path / "out.fmu")
    no_src = tmp_path / "nosrc.fmu"
    with zipfile.ZipFile(casadi_fmu) as zin, zipfile.ZipFile(no_src, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("sources/"):
                zout.writestr(item, zin.read(item.filename))
    with pytest.raises(Fmi2WrapError, match=r"has no sources/tiny.c"):
        fmi3_to_fmi2(no_src, tmp_path / "out.fmu")
    assert not (tmp_path / "out.fmu").exists()


def test_fmi2_wrapper_log_messages_are_formatted_whole(casadi_fmi2):
    """The wrapper's logger takes printf arguments of any number: no stray characters (an
    earlier logger took exactly two doubles and printed "... s0")."""
    from ctypes import byref

    from fmpy import calloc, free
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        fmi2Error,
    )
    from fmpy.logging import addLoggerProxy

    messages: list[str] = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: messages.append(message.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    md = fmpy.read_model_description(str(casadi_fmi2))
    unzipped = fmpy.extract(str(casadi_fmi2))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier)
    try:
        fmu.instantiate(callbacks=cb, loggingOn=True)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        with pytest.raises(FMICallException, match="fmi2DoStep") as negative_step:
            fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=-1e-3)
        assert negative_step.value.status == fmi2Error
        with pytest.raises(FMICallException, match="fmi2DoStep") as wrong_time:
            fmu.doStep(currentCommunicationPoint=2.5, communicationStepSize=1e-3)
        assert wrong_time.value.status == fmi2Error
        fmu.terminate()
        fmu.freeInstance()
    finally:
        fmu.freeLibrary()
        shutil.rmtree(unzipped, ignore_errors=True)
    assert [m for m in messages if "fmi2DoStep" in m] == [
        "fmi2DoStep: step size must be positive, got -0.001 s",
        "fmi2DoStep: communication point 2.5 s differs from the FMU time 0 s",
    ]


@pytest.fixture(scope="module")
def edwm_fmi2(edwm_fmu, tmp_path_factory) -> Path:
    from testbench.exporter.fmi2 import fmi3_to_fmi2

    return fmi3_to_fmi2(edwm_fmu, tmp_path_factory.mktemp("edwm2") / "ElectricDriveWheel.fmu")


def test_fmi2_edwm_validates_and_links_only_libc_and_libm(edwm_fmi2, tmp_path):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(edwm_fmi2)) == []
    md = fmpy.read_model_description(str(edwm_fmi2))
    assert md.fmiVersion == "2.0" and md.modelExchange and md.coSimulation
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    with zipfile.ZipFile(edwm_fmi2) as zf:
        zf.extract("binaries/linux64/ElectricDriveWheel.so", tmp_path)
        assert "resources/fxbench.json" in zf.namelist()
    binary = tmp_path / "binaries/linux64/ElectricDriveWheel.so"
    readelf = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True, check=True).stdout
    needed = sorted(line.split("[")[1].rstrip("]") for line in readelf.splitlines() if "NEEDED" in line)
    assert needed == ["libc.so.6", "libm.so.6"]


def _edwm_reference(p, U, Fx, dt, n):
    A = np.array([[-p["R20"] / p["L"], -p["Ka"] / p["L"]], [p["Kt"] / p["J"], -p["b"] / p["J"]]])
    B = np.array([[1 / p["L"], 0.0], [0.0, -p["r"] / p["J"]]])
    M = expm(np.block([[A, B], [np.zeros((2, 4))]]) * dt)
    x, ref = np.zeros(2), []
    for k in range(n):
        x = M[:2, :2] @ x + M[:2, 2:] @ np.array([U[k], Fx])
        ref.append(x.copy())
    return np.array(ref)


@pytest.mark.slow
def test_fmi2_edwm_co_simulation_matches_linear_solution_and_rebuilds_from_sources(edwm_fmi2, tmp_path):
    p = dict(R20=0.25, L=1e-3, Ka=0.8, Kt=0.8, J=1.2, b=0.05, r=0.3)
    n, dt, Fx = 300, 1e-3, 120.0
    U = 40 + 10 * np.sign(np.sin(np.arange(n) * 0.1))  # square wave: a jump every 31 ms
    ref = _edwm_reference(p, U, Fx, dt, n)
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(edwm_fmi2) as zin, zipfile.ZipFile(rebuilt, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    subprocess.run([sys.executable, "-m", "fmpy", "compile", str(rebuilt)], check=True, capture_output=True)
    with zipfile.ZipFile(rebuilt) as zf:
        assert "binaries/linux64/ElectricDriveWheel.so" in zf.namelist()
    for fmu in (edwm_fmi2, rebuilt):
        with Plant.from_fmu(fmu, parameters={**p, "thermal": 0.0}, interface="cs", rtol=1e-8) as plant:
            plant.reset(0.0, inputs={"Fx": Fx})
            got = []
            for k in range(n):
                plant.set_inputs({"U": float(U[k])})
                plant.advance(dt)
                y = plant.outputs()
                got.append([y["i"], y["w"]])
        scale = np.abs(ref).max(axis=0)
        np.testing.assert_allclose(np.array(got) / scale, ref / scale, rtol=0, atol=1e-7)


@pytest.fixture(scope="module")
def vehicle_fmu() -> Path:
    exporter = pytest.importorskip("testbench.exporter")
    return Path(exporter.ensure_fmu("Vehicle4WIDEV"))


def _drive(plant: Plant, n: int, steer: bool) -> np.ndarray:
    """Launch from standstill (the stiff low-speed tire), then accelerate and steer."""
    t = np.arange(n) * 1e-3
    out = []
    plant.reset(0.0)
    for k in range(n):
        U = 30.0 + 20.0 * min(t[k] / 0.5, 1.0)
        delta = 0.04 * np.sin(2 * np.pi * 1.0 * t[k]) if steer else 0.0
        plant.set_inputs({"U_FL": U, "U_FR": U, "U_RL": U, "U_RR": U, "delta": delta})
        plant.advance(1e-3)
        out.append(plant.output_array())
    return np.array(out)


@pytest.mark.slow
def test_vehicle_fmu_steps_alike_with_three_independent_integrators(vehicle_fmu, tmp_path):
    from testbench.exporter.fmi2 import fmi3_to_fmi2

    n = 1500
    with Plant.from_fmu(vehicle_fmu, solver="cvode", rtol=1e-9) as plant:
        names = plant.output_names
        bdf = _drive(plant, n, steer=True)
    with Plant.from_fmu(vehicle_fmu, solver="rk4", substeps=10) as plant:
        rk4 = _drive(plant, n, steer=True)
    cs_fmu = fmi3_to_fmi2(vehicle_fmu, tmp_path / "Vehicle4WIDEV.fmu")
    with Plant.from_fmu(cs_fmu, interface="cs", rtol=1e-9) as plant:
        dopri = _drive(plant, n, steer=True)
    scale = np.maximum(np.abs(bdf).max(axis=0), 1e-9)
    for other in (rk4, dopri):
        worst = np.abs(other - bdf).max(axis=0) / scale
        assert worst.max() < 5e-5, dict(zip(names, worst))  # of each signal's range
    col = {s: j for j, s in enumerate(names)}
    assert bdf[-1, col["vx"]] > 1.0  # it drove off
    assert np.abs(bdf[:, col["yaw_rate"]]).max() > 1e-3  # and turned


def test_vehicle_fmu_symmetric_drive_has_no_yaw_and_carries_its_weight(vehicle_fmu):
    with Plant.from_fmu(vehicle_fmu, solver="rk4", substeps=4) as plant:
        y = _drive(plant, 400, steer=False)
        col = {s: j for j, s in enumerate(plant.output_names)}
    assert np.abs(y[:, col["yaw_rate"]]).max() < 1e-9
    assert np.abs(y[:, col["vy"]]).max() < 1e-9
    fz = y[:, [col[f"Fz_{w}"] for w in ("FL", "FR", "RL", "RR")]].sum(axis=1)
    np.testing.assert_allclose(fz, 1200.0 * 9.81, rtol=1e-9)  # default m = 1200 kg


def test_ensure_fmi2_builds_once_and_rebuilds_when_the_fmi3_fmu_changes(tmp_path):
    exporter = pytest.importorskip("testbench.exporter")
    from testbench.exporter import ensure_fmi2

    src = Path(exporter.ensure_fmu("ElectricDriveWheel"))
    fmu_dir = tmp_path / "fmu"
    fmu_dir.mkdir()
    (fmu_dir / src.name).write_bytes(src.read_bytes())
    first = ensure_fmi2("ElectricDriveWheel", fmu_dir)
    assert first == fmu_dir / "fmi2" / "ElectricDriveWheel.fmu"
    stamp = first.stat().st_mtime_ns
    assert ensure_fmi2("ElectricDriveWheel", fmu_dir).stat().st_mtime_ns == stamp  # reused
    assert not exporter.is_stale(first)  # carries the Modelica hash of its original
    # a changed FMI 3 original (same model, other bytes) -> rebuilt
    with zipfile.ZipFile(fmu_dir / src.name, "a") as zf:
        zf.writestr("documentation/note.txt", "changed")
    again = ensure_fmi2("ElectricDriveWheel", fmu_dir)
    assert again.stat().st_mtime_ns != stamp
    with Plant.from_fmu(again, interface="cs") as plant:
        plant.reset(0.0, inputs={"U": 10.0})
        plant.advance(0.01)
        assert plant.outputs()["i"] > 0.0


@pytest.mark.parametrize("directional", [True, False], ids=["directional-derivatives", "difference-quotients"])
def test_cvode_jacobian_of_the_edwm_is_the_analytic_one(edwm_fmu, directional):
    # at i = 0 the winding-temperature coupling vanishes: the Jacobian of (i, w, T) is
    #   [[-R/L, -Ka/L, 0], [Kt/J, -b/J, 0], [0, 0, -1/(Cth Rth)]]  (thermal model on)
    p = dict(R20=0.25, L=1e-3, Ka=0.8, Kt=0.8, J=1.2, b=0.05, Cth=2000.0, Rth=0.1)
    with Plant.from_fmu(edwm_fmu, parameters=p, directional_derivatives=directional) as plant:
        plant.reset(0.0)
        integ = plant._integrator
        assert (plant._model.directional is not None) == directional
        integ._fresh_jacobian(0.0, integ.y_addr, None)
        names = [d.variable.derivative.name for d in plant.model_description.derivatives]
        J = integ.jac_cache.copy()
    order = [names.index(n) for n in ("i", "w", "T")]
    want = np.array(
        [
            [-p["R20"] / p["L"], -p["Ka"] / p["L"], 0.0],
            [p["Kt"] / p["J"], -p["b"] / p["J"], 0.0],
            [0.0, 0.0, -1.0 / (p["Cth"] * p["Rth"])],
        ]
    )
    np.testing.assert_allclose(J[np.ix_(order, order)], want, rtol=1e-6, atol=1e-6)


def _ball_height(t: float, h0: float = 1.0, g: float = 9.81, e: float = 0.8) -> float:
    t_hit = (2 * h0 / g) ** 0.5
    if t < t_hit:
        return h0 - 0.5 * g * t * t
    v, t0 = e * g * t_hit, t_hit
    while t >= t0 + 2 * v / g:
        t0, v = t0 + 2 * v / g, e * v
    return v * (t - t0) - 0.5 * g * (t - t0) ** 2


@pytest.mark.parametrize(
    "fmi2, interface",
    [(False, None), (True, "cs"), (True, "me")],
    ids=["fmi3-me-cvode", "fmi2-cs-wrapper", "fmi2-me-cvode"],
)
def test_state_events_of_a_casadi_fmu_in_every_path(casadi_ball, tmp_path, fmi2, interface):
    from testbench.exporter.fmi2 import fmi3_to_fmi2

    fmu = fmi3_to_fmi2(casadi_ball, tmp_path / "cball2.fmu") if fmi2 else casadi_ball
    mapping = tmp_path / "ball.toml"
    mapping.write_text('[outputs]\nheight = "height"\n')
    with Plant.from_fmu(fmu, signals=mapping, interface=interface, rtol=1e-9) as plant:
        plant.reset(0.0)
        got, want = [], []
        for k in range(1, 1251):  # bounces at 0.452 s and 1.174 s
            plant.advance(1e-3)
            got.append(plant.outputs()["height"])
            want.append(_ball_height(k * 1e-3))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-7)
