"""Exporter: FMU validity, binary hygiene, rebuild from sources, tunable parameters, initial
values, staleness detection, and the user errors of ``fxbench export``."""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import reference_models as ref
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_stepper import Cs3Stepper, Me3Stepper

from testbench.cli import export as cli
from testbench.exporter import (
    MODELS,
    AlgebraicLoopError,
    BackendUnavailableError,
    FmuFileError,
    ModelicaSourceError,
    ModelicaSyntaxError,
    UnknownModelError,
    UnsupportedConstructError,
    ensure_fmi2,
    ensure_fmu,
    export_model,
    fmu_metadata,
    fmu_source_hash,
    is_stale,
    openmodelica,
    source_hash,
)
from testbench.exporter.sources import default_modelica_dir

REAL_PACKAGE = default_modelica_dir() / "FxBench" / "package.mo"


def write_package(folder: Path, body: str) -> Path:
    """A Modelica package FxBench holding ``body`` in ``folder/FxBench/package.mo``."""
    pkg = folder / "FxBench"
    pkg.mkdir(parents=True, exist_ok=True)
    path = pkg / "package.mo"
    path.write_text(f'package FxBench "test package"\n{body}\nend FxBench;\n')
    return path


def _when_model(name: str, description: str) -> str:
    """Package text of model ``name``: a state that a when-equation reinitialises (unsupported)."""
    return f"""  model {name} "{description}"
    Real x(start = 0, fixed = true) "x";
  equation
    der(x) = 1;
    when x > 1 then
      reinit(x, 0);
    end when;
  end {name};"""


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fxbench export")
    cli.configure_parser(parser)
    return cli.main(parser.parse_args(argv))


# ---------------------------------------------------------------------------- FMU validity
@pytest.mark.parametrize("name", MODELS)
def test_validate_fmu_reports_no_problem(exported_fmus, name):
    assert validate_fmu(str(exported_fmus[name])) == []


@pytest.mark.parametrize("name", MODELS)
def test_model_description_contract(exported_fmus, name):
    md = read_model_description(str(exported_fmus[name]))
    assert md.fmiVersion == "3.0" and md.modelExchange is not None
    assert md.coSimulation is not None
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == name
    assert md.variableNamingConvention == "structured"
    names = {v.name for v in md.modelVariables}
    assert not [n for n in names if n.startswith("__")]
    time_var = [v for v in md.modelVariables if v.causality == "independent"]
    assert [(v.name, v.valueReference) for v in time_var] == [("time", 0)]
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    assert params and all(v.variability == "tunable" and v.start is not None for v in params)
    assert all(v.description for v in params), "every parameter carries its description"
    assert all(v.unit for v in params), "every parameter carries its unit"
    exact_states = {
        v.valueReference for v in md.modelVariables if v.initial == "exact" and v.causality in ("local", "output")
    }
    assert not exact_states & {u.variable.valueReference for u in md.initialUnknowns}


def test_signal_names_are_the_testbench_names(exported_fmus):
    """Top-level inputs/outputs equal docs/architecture.md, so the built-in mapping is identity."""
    expected = {
        "Vehicle4WIDEV": (
            {f"U_{w}" for w in ref.WHEELS} | {"delta"},
            {f"{s}_{w}" for s in ("i", "w", "Fx", "Fz", "R") for w in ref.WHEELS}
            | {"vx", "vy", "yaw_rate", "ax", "ay"},
        ),
        "ChassisDynamometer": ({"U", "T_load"}, {"i", "w", "Fx", "Fx_sensor", "w_roller", "R"}),
        "ElectricDriveWheel": ({"U", "Fx"}, {"i", "w", "R"}),
    }
    for name, (inputs, outputs) in expected.items():
        md = read_model_description(str(exported_fmus[name]))
        assert {v.name for v in md.modelVariables if v.causality == "input"} == inputs
        assert {v.name for v in md.modelVariables if v.causality == "output"} == outputs


@pytest.mark.parametrize("name", MODELS)
def test_binary_needs_only_libc_and_libm_and_exports_only_fmi3(exported_fmus, name, tmp_path):
    with zipfile.ZipFile(exported_fmus[name]) as zf:
        zf.extractall(tmp_path)
    so = tmp_path / "binaries" / "x86_64-linux" / f"{name}.so"
    dyn = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True)
    needed = {line.split("[")[1].rstrip("]") for line in dyn.stdout.splitlines() if "NEEDED" in line}
    assert needed and needed <= {"libc.so.6", "libm.so.6"}
    syms = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True)
    exported = [line.split()[-1] for line in syms.stdout.splitlines() if line.strip()]
    assert exported and all(s.startswith("fmi3") for s in exported), exported


def test_vehicle_binary_links_libm_for_its_math(exported_fmus, tmp_path):
    with zipfile.ZipFile(exported_fmus["Vehicle4WIDEV"]) as zf:
        zf.extractall(tmp_path)
    dyn = subprocess.run(
        ["readelf", "-d", str(tmp_path / "binaries/x86_64-linux/Vehicle4WIDEV.so")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "libm.so.6" in dyn


@pytest.mark.parametrize("name", MODELS)
def test_fmu_carries_sources_and_source_hash(exported_fmus, name):
    with zipfile.ZipFile(exported_fmus[name]) as zf:
        files = set(zf.namelist())
        meta = json.loads(zf.read("resources/fxbench.json"))
    assert {f"sources/{name}.c", f"sources/{name}_wrap.c", "sources/buildDescription.xml"} <= files
    assert meta["modelica_sha256"] == source_hash() == fmu_source_hash(exported_fmus[name])
    assert meta["model"] == f"FxBench.{name}" and meta["fmi_version"] == "3.0"
    assert not is_stale(exported_fmus[name])


def _strip_binaries(src: Path, dst: Path) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))


def _fmpy_compile_and_compare(src: Path, tmp_path: Path, start, inputs, names, t_end):
    rebuilt = tmp_path / src.name
    _strip_binaries(src, rebuilt)
    with zipfile.ZipFile(rebuilt) as zf:
        assert not [n for n in zf.namelist() if n.startswith("binaries/")]
    proc = subprocess.run([sys.executable, "-m", "fmpy", "compile", str(rebuilt)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    results = []
    for path in (src, rebuilt):
        s = Me3Stepper(path, start)
        s.set(inputs)
        for k in range(1, int(round(t_end / 1e-3)) + 1):
            s.advance(k * 1e-3)
        results.append(s.get(names))
        s.close()
    np.testing.assert_allclose(results[1], results[0], rtol=1e-10, atol=1e-12)


def test_fmpy_compile_rebuilds_binary_from_carried_sources(exported_fmus, tmp_path):
    _fmpy_compile_and_compare(
        exported_fmus["ElectricDriveWheel"], tmp_path, {}, {"U": 80.0, "Fx": 100.0}, ["i", "w", "R"], 0.2
    )


@pytest.mark.slow
def test_fmpy_compile_rebuilds_vehicle(exported_fmus, tmp_path):
    u = {"U_FL": 50.0, "U_FR": 60.0, "U_RL": 50.0, "U_RR": 60.0, "delta": 0.02}
    _fmpy_compile_and_compare(
        exported_fmus["Vehicle4WIDEV"], tmp_path, {"vx0": 8.0}, u, ["vx", "yaw_rate", "Fx_FL", "w_RR", "Fz_FR"], 0.3
    )


# ------------------------------------------------------------------- runtime behaviour
def test_start_value_parameters_change_the_dynamics(exported_fmus):
    """R20, L, J set through start values: the FMU follows the matrix exponential of the new A."""
    import scipy.linalg

    params = {"R20": 0.4, "L": 2e-3, "J": 0.8, "thermal": 0.0}
    s = Me3Stepper(exported_fmus["ElectricDriveWheel"], params, rtol=1e-10)
    s.set({"U": 120.0, "Fx": 150.0})
    s.advance(0.05)
    x = s.get(["i", "w", "R"])
    s.close()
    A, B, D = ref.edwm_matrices(R=0.4, L=2e-3, J=0.8)
    ex = scipy.linalg.expm(A * 0.05)
    exact = np.linalg.solve(A, (ex - np.eye(2)) @ (B * 120.0 + D * 150.0))
    np.testing.assert_allclose(x[:2], exact, rtol=1e-6)
    assert x[2] == pytest.approx(0.4, abs=1e-15)
    A0, B0, D0 = ref.edwm_matrices()
    default = np.linalg.solve(A0, (scipy.linalg.expm(A0 * 0.05) - np.eye(2)) @ (B0 * 120 + D0 * 150))
    assert abs(x[0] - default[0]) > 0.1 * abs(default[0])


@pytest.mark.parametrize("vx0,r", [(0.0, 0.3), (12.0, 0.3), (12.0, 0.28)])
def test_vehicle_initial_wheel_speed_follows_parameters(exported_fmus, vx0, r):
    """Calculated initial states: every wheel starts rolling at vx0 / rWheel."""
    s = Me3Stepper(exported_fmus["Vehicle4WIDEV"], {"vx0": vx0, "rWheel": r})
    y = s.get(["vx", "w_FL", "w_FR", "w_RL", "w_RR"])
    s.close()
    np.testing.assert_allclose(y, [vx0] + [vx0 / r] * 4, rtol=1e-15)


def test_time_readable_and_unknown_value_reference_rejected(exported_fmus, capsys):
    s = Me3Stepper(exported_fmus["ElectricDriveWheel"])
    s.set({"U": 1.0, "Fx": 0.0})
    s.advance(0.25)
    assert s.fmu.getFloat64([0], 1)[0] == pytest.approx(0.25, abs=0)
    with pytest.raises(Exception, match="fmi3GetFloat64"):
        s.fmu.getFloat64([10**6], 1)
    assert "fmi3GetFloat64: invalid value reference 1000000" in capsys.readouterr().out
    with pytest.raises(Exception, match="fmi3SetFloat64"):
        s.fmu.setFloat64([0], [3.0])
    assert "fmi3SetFloat64: invalid value reference 0" in capsys.readouterr().out
    s.close()


def test_do_step_rejects_wrong_communication_point(exported_fmus, capsys):
    s = Cs3Stepper(exported_fmus["ElectricDriveWheel"])
    s.advance(1e-3)
    with pytest.raises(Exception, match="fmi3DoStep"):
        s.fmu.doStep(currentCommunicationPoint=0.5, communicationStepSize=1e-3)
    assert "communication point the current time" in capsys.readouterr().out
    s.close()


@pytest.mark.parametrize("rtol, tol", [(None, 2e-6), (1e-9, 2e-9)], ids=["default", "tight"])
def test_co_simulation_integrates_a_fast_mode_accurately(tmp_path, rtol, tol):
    """fmi3DoStep (embedded Dormand-Prince 5(4)) on a lag of 0.2 ms, far faster than the 1 ms
    communication step (as the dynamometer's torque flange in the identification runs), with
    an input jump at every sample: the exact zero-order-hold solution to ``tol`` of its range.
    A fixed-step RK4 of 0.5 ms (the earlier fmi3DoStep) was off by 20 % here."""
    write_package(
        tmp_path / "mo",
        """  model FastLag "fast first-order lag"
    parameter Real tau = 2e-4 "time constant [s]";
    input Real u(start = 0) "input";
    output Real y(start = 0, fixed = true) "output";
  equation
    tau * der(y) = u - y;
  end FastLag;""",
    )
    path = export_model("FastLag", out_dir=tmp_path / "out", modelica_dir=tmp_path / "mo")
    s = Cs3Stepper(path, tolerance=rtol)
    dt, e = 1e-3, math.exp(-1e-3 / 2e-4)
    u = np.random.default_rng(5).uniform(-100.0, 100.0, 300)
    y, got, want = 0.0, [], []
    for k, uk in enumerate(u):
        s.set({"u": float(uk)})
        s.advance((k + 1) * dt)
        y = y * e + uk * (1.0 - e)
        got.append(s.get(["y"])[0])
        want.append(y)
    s.close()
    np.testing.assert_allclose(got, want, rtol=0, atol=tol * np.abs(want).max())


def test_wrong_instantiation_token_is_refused(exported_fmus, tmp_path, capsys):
    from fmpy import extract
    from fmpy.fmi3 import FMU3Model

    extract(str(exported_fmus["ElectricDriveWheel"]), str(tmp_path))
    fmu = FMU3Model(
        guid="{not-this-model}",
        unzipDirectory=str(tmp_path),
        modelIdentifier="ElectricDriveWheel",
        instanceName="wrong",
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate()
    assert "instantiationToken does not match this binary" in capsys.readouterr().out


def test_directional_derivatives_are_the_edwm_matrices(exported_fmus):
    """fmi3GetDirectionalDerivative of (der(i), der(w)) w.r.t. (i, w) and (U, Fx) gives A, B, D."""
    s = Me3Stepper(exported_fmus["ElectricDriveWheel"], {"thermal": 0.0})
    s.set({"U": 30.0, "Fx": 50.0})
    s.advance(0.01)
    vr = s.vr
    unknowns = [vr["der(i)"], vr["der(w)"]]
    A, B, D = ref.edwm_matrices()
    for col, known in enumerate(["i", "w"]):
        got = s.fmu.getDirectionalDerivative(unknowns, [vr[known]], [1.0])
        np.testing.assert_allclose(got, A[:, col], rtol=1e-12)
    np.testing.assert_allclose(s.fmu.getDirectionalDerivative(unknowns, [vr["U"]], [1.0]), B, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s.fmu.getDirectionalDerivative(unknowns, [vr["Fx"]], [1.0]), D, rtol=1e-12, atol=1e-12)
    s.close()


@pytest.mark.parametrize("name", MODELS)
def test_state_nominals_from_modelica(exported_fmus, name):
    md = read_model_description(str(exported_fmus[name]))
    expected = [float(d.variable.derivative.nominal or 1.0) for d in md.derivatives]
    s = Me3Stepper(exported_fmus[name])
    buf = (ctypes.c_double * len(expected))()
    s.fmu.getNominalsOfContinuousStates(buf, len(expected))
    got = list(buf)
    s.close()
    assert list(got) == pytest.approx(expected, rel=1e-15)
    assert any(v != 1.0 for v in expected)


def test_event_indicators_and_completed_step_are_not_errors(exported_fmus):
    s = Me3Stepper(exported_fmus["ChassisDynamometer"])
    s.fmu.getEventIndicators((ctypes.c_double * 1)(), 0)  # fatal in the raw casadi export
    enter, terminate = s.fmu.completedIntegratorStep()
    assert (enter, terminate) == (False, False)
    s.close()


# --------------------------------------------------------- translation of Modelica constructs
def test_division_atan_noevent_smooth_and_initial_equation(tmp_path):
    """x(0) from an initial equation, der(x) = -a x + noEvent(atan(1))/c + smooth(1, 0):
    closed form x(t) = (x0 - q/a) e^{-a t} + q/a with q = pi/(4 c)."""
    write_package(
        tmp_path / "mo",
        """
  model Closed "closed-form test"
    constant Real two(unit = "1") = 2.0 "a constant: substituted, not tunable";
    parameter Real a(unit = "1/s") = two "rate";
    parameter Real c(unit = "1") = 0.5 "divisor";
    parameter Real xInit(unit = "1") = 1.5 "initial value";
    output Real x(start = 0.0, fixed = false) "state";
  initial equation
    x = two * xInit;
  equation
    der(x) = -a * x + noEvent(atan(1.0)) / c + smooth(1, 0.0);
  end Closed;""",
    )
    fmu = export_model("Closed", out_dir=tmp_path / "out", modelica_dir=tmp_path / "mo")
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert {v.name for v in md.modelVariables if v.causality == "parameter"} == {"a", "c", "xInit"}
    for xinit in (1.5, -0.5):
        s = Me3Stepper(fmu, {"xInit": xinit}, rtol=1e-11)
        x = [s.get(["x"])[0]]
        for k in range(1, 501):
            s.advance(k * 1e-3)
            x.append(s.get(["x"])[0])
        s.close()
        t = np.arange(501) * 1e-3
        q = math.pi / 4 / 0.5
        exact = (2 * xinit - q / 2.0) * np.exp(-2.0 * t) + q / 2.0
        np.testing.assert_allclose(x, exact, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize(
    "body,match",
    [
        (_when_model("M", "m"), "when-equation"),
        (
            """  model M "m"
    Real x(start = 0, fixed = true) "x";
    discrete Real y(start = 0) "y";
  equation
    der(x) = pre(y);
    y = 1;
  end M;""",
            r"pre\(\)",
        ),
        (
            """  function f "f"
    input Real u;
    output Real y;
  algorithm
    y := 2 * u;
  end f;
  model M "m"
    Real x(start = 0, fixed = true) "x";
  equation
    der(x) = f(x);
  end M;""",
            r"function 'FxBench.f\(\)'",
        ),
    ],
    ids=["when", "pre", "user-function"],
)
def test_unsupported_construct_is_named(tmp_path, body, match):
    write_package(tmp_path, body)
    with pytest.raises(UnsupportedConstructError, match=match):
        export_model("M", out_dir=tmp_path / "out", modelica_dir=tmp_path)


def test_nonlinear_algebraic_loop_is_named(tmp_path):
    write_package(
        tmp_path,
        """  model M "m"
    input Real u "u";
    Real a "a";
    Real b "b";
    Real x(start = 0, fixed = true) "x";
  equation
    a = b ^ 3 + u;
    b = sin(a);
    der(x) = a;
  end M;""",
    )
    with pytest.raises(AlgebraicLoopError, match=r"nonlinear algebraic loop in (a, b|b, a)"):
        export_model("M", out_dir=tmp_path / "out", modelica_dir=tmp_path)


def test_self_referential_modifier_is_reported(tmp_path):
    write_package(
        tmp_path,
        """  model S "s"
    parameter Real k = 1 "k";
    Real x(start = 0, fixed = true) "x";
  equation
    der(x) = -k * x;
  end S;
  model M "m"
    parameter Real k = 2 "k";
    S s(k = k) "sub";
  end M;""",
    )
    with pytest.raises(UnsupportedConstructError, match=r"s\.k"):
        export_model("M", out_dir=tmp_path / "out", modelica_dir=tmp_path)


# -------------------------------------------------------------------- bad input, errors
def test_missing_modelica_folder(tmp_path):
    with pytest.raises(ModelicaSourceError, match=r"does not exist"):
        export_model("ElectricDriveWheel", out_dir=tmp_path, modelica_dir=tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ModelicaSourceError, match=r"no \.mo file"):
        source_hash(tmp_path / "empty")


def test_syntax_error_names_file_and_line(tmp_path):
    path = write_package(
        tmp_path,
        """  model M "m"
    Real x(start = 0, fixed = true) "x";
  equation
    der(x) = -x
  end M;""",
    )
    with pytest.raises(ModelicaSyntaxError, match=rf"{path}:6"):
        export_model("M", out_dir=tmp_path / "out", modelica_dir=tmp_path)


def test_unknown_model_name(tmp_path):
    with pytest.raises(UnknownModelError, match=r"unknown model 'Nope'.*ElectricDriveWheel"):
        export_model("Nope", out_dir=tmp_path)
    with pytest.raises(UnknownModelError, match=r"known models"):
        ensure_fmu("Nope", fmu_dir=tmp_path)
    other = tmp_path / "other" / "Other"
    other.mkdir(parents=True)
    (other / "package.mo").write_text('package Other "o"\nend Other;\n')
    with pytest.raises(UnknownModelError, match=r"package 'FxBench' not found.*Other"):
        export_model("M", out_dir=tmp_path, modelica_dir=tmp_path / "other")


def test_fmi2_hook_wraps_the_fmi3_sources(tmp_path):
    """fmi_version="2.0" hands the FMI 3 tree to testbench.exporter.fmi2 (ME + CS, FMI 2.0)."""
    path = export_model("ElectricDriveWheel", out_dir=tmp_path, fmi_version="2.0")
    assert path == tmp_path / "fmi2" / "ElectricDriveWheel.fmu"
    md = read_model_description(str(path))
    assert md.fmiVersion == "2.0" and md.modelExchange and md.coSimulation
    assert validate_fmu(str(path)) == []
    meta = fmu_metadata(path)
    assert meta["fmi_version"] == "2.0" and meta["modelica_sha256"] == source_hash()
    assert not is_stale(path, fmi_version="2.0") and is_stale(path, fmi_version="3.0")


def test_fmi2_export_keeps_the_fmi3_file_in_place(tmp_path):
    """`fxbench export && fxbench export --fmi-version 2.0`: fmu/<Model>.fmu is still FMI 3.0."""
    assert run_cli(["ElectricDriveWheel", "--out", str(tmp_path)]) == 0
    fmi3 = tmp_path / "ElectricDriveWheel.fmu"
    before = fmi3.read_bytes()
    assert run_cli(["ElectricDriveWheel", "--out", str(tmp_path), "--fmi-version", "2.0"]) == 0
    assert fmi3.read_bytes() == before, "an up-to-date FMI 3.0 file is reused, not rewritten"
    assert read_model_description(str(fmi3)).fmiVersion == "3.0"
    fmi2_path = tmp_path / "fmi2" / "ElectricDriveWheel.fmu"
    assert read_model_description(str(fmi2_path)).fmiVersion == "2.0"
    # each file is fresh for its own version, and ensure_fmu / ensure_fmi2 reuse both
    assert ensure_fmu("ElectricDriveWheel", fmu_dir=tmp_path) == fmi3
    assert fmi3.read_bytes() == before
    stamp = fmi2_path.stat().st_mtime_ns
    assert ensure_fmi2("ElectricDriveWheel", fmu_dir=tmp_path) == fmi2_path
    assert fmi2_path.stat().st_mtime_ns == stamp


def test_fmi2_file_in_the_fmi3_place_is_stale_for_ensure_fmu(tmp_path):
    """An FMI 2.0 file where the FMI 3.0 one belongs (older exporters wrote it there) is
    rebuilt by ensure_fmu, not returned."""
    fmi2_path = export_model("ElectricDriveWheel", out_dir=tmp_path, fmi_version="2.0")
    fmi3 = tmp_path / "ElectricDriveWheel.fmu"
    fmi3.write_bytes(fmi2_path.read_bytes())
    assert is_stale(fmi3, fmi_version="3.0")
    assert ensure_fmu("ElectricDriveWheel", fmu_dir=tmp_path) == fmi3
    assert read_model_description(str(fmi3)).fmiVersion == "3.0"


# ---------------------------------------------------------------------------- staleness
def test_staleness_detection_and_rebuild(tmp_path):
    mo = tmp_path / "mo" / "FxBench"
    mo.mkdir(parents=True)
    shutil.copy(REAL_PACKAGE, mo / "package.mo")
    out = tmp_path / "fmu"
    path = ensure_fmu("ElectricDriveWheel", fmu_dir=out, modelica_dir=tmp_path / "mo")
    first = fmu_source_hash(path)
    assert first == source_hash(tmp_path / "mo") and not is_stale(path, tmp_path / "mo")
    mtime = path.stat().st_mtime_ns
    assert ensure_fmu("ElectricDriveWheel", fmu_dir=out, modelica_dir=tmp_path / "mo") == path
    assert path.stat().st_mtime_ns == mtime, "a fresh FMU is not rebuilt"
    with open(mo / "package.mo", "a") as f:
        f.write("\n// edited\n")
    assert is_stale(path, tmp_path / "mo")
    ensure_fmu("ElectricDriveWheel", fmu_dir=out, modelica_dir=tmp_path / "mo")
    assert fmu_source_hash(path) == source_hash(tmp_path / "mo") != first
    assert not is_stale(path, tmp_path / "mo")


def _ensure_in_process(fmu_dir):
    """Worker: count the exports it runs in builds.log, then ensure the FMU."""
    from testbench.exporter import api

    original = api.export_model

    def counting(*args, **kwargs):
        with open(Path(fmu_dir) / "builds.log", "a") as log:
            log.write("build\n")
        return original(*args, **kwargs)

    api.export_model = counting
    path = ensure_fmu("ElectricDriveWheel", fmu_dir=fmu_dir)
    return str(path)


def test_parallel_ensure_fmu_builds_once(tmp_path):
    """Workers starting together: one builds under the lock, the others reuse its FMU."""
    import multiprocessing

    out = tmp_path / "fmu"
    out.mkdir()
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        results = pool.map(_ensure_in_process, [str(out)] * 2)
    assert set(results) == {str(out / "ElectricDriveWheel.fmu")}
    assert (out / "builds.log").read_text().count("build") == 1
    assert validate_fmu(str(out / "ElectricDriveWheel.fmu")) == []
    assert not list(out.glob("*.tmp"))


def test_fmu_without_metadata_or_corrupt_is_stale(exported_fmus, tmp_path):
    foreign = tmp_path / "foreign.fmu"
    with zipfile.ZipFile(exported_fmus["ElectricDriveWheel"]) as zin, zipfile.ZipFile(foreign, "w") as zout:
        for item in zin.infolist():
            if item.filename != "resources/fxbench.json":
                zout.writestr(item, zin.read(item.filename))
    assert fmu_source_hash(foreign) is None and fmu_metadata(foreign) is None
    assert is_stale(foreign)
    corrupt = tmp_path / "corrupt.fmu"
    corrupt.write_text("not a zip")
    with pytest.raises(FmuFileError, match=r"not a zip archive"):
        fmu_source_hash(corrupt)
    assert is_stale(corrupt)
    with pytest.raises(FmuFileError, match=r"does not exist"):
        fmu_source_hash(tmp_path / "missing.fmu")
    assert is_stale(tmp_path / "missing.fmu")


# ------------------------------------------------------------------------------ CLI errors
def test_cli_exports_and_reports(tmp_path, capsys):
    assert run_cli(["ElectricDriveWheel", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "ElectricDriveWheel.fmu").is_file()
    assert str(tmp_path / "ElectricDriveWheel.fmu") in capsys.readouterr().out


@pytest.mark.parametrize(
    "setup,argv,code,match",
    [
        (None, ["Nope"], 2, r"unknown model\(s\) Nope; known models: ElectricDriveWheel"),
        (None, ["ElectricDriveWheel", "--modelica-dir", "{tmp}/missing"], 2, r"does not exist"),
        ("syntax", ["ElectricDriveWheel", "--modelica-dir", "{tmp}/mo"], 1, r"syntax error in .*package\.mo:4"),
        ("when", ["ElectricDriveWheel", "--modelica-dir", "{tmp}/mo"], 1, r"when-equation"),
        (None, ["ElectricDriveWheel", "--backend", "openmodelica", "--out", "{tmp}"], 1, r"omc"),
    ],
    ids=["unknown-model", "missing-mo", "syntax-error", "unsupported", "no-omc"],
)
def test_cli_user_errors_exit_nonzero_without_traceback(tmp_path, capsys, monkeypatch, setup, argv, code, match):
    monkeypatch.setattr(openmodelica.shutil, "which", lambda name: None)
    if setup == "syntax":
        write_package(tmp_path / "mo", '  model ElectricDriveWheel "e"\n  Real x\n  end ElectricDriveWheel;')
    elif setup == "when":
        write_package(tmp_path / "mo", _when_model("ElectricDriveWheel", "e"))
    rc = run_cli([a.replace("{tmp}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert rc == code
    assert "Traceback" not in err
    assert __import__("re").search(match, err), err


def test_without_the_modelica_sources_each_command_says_what_is_missing(tmp_path, capsys, monkeypatch, exported_fmus):
    """An install with neither a clone's modelica/ nor the wheel's copy (package data removed):
    export and run give one line naming the missing folder and the remedy, exit 2; check-fmu
    still checks an FMU, leaving out only its staleness."""
    from testbench.cli import main as fxbench
    from testbench.exporter import sources

    site = tmp_path / "site-packages"  # where REPO_ROOT points in an installed package
    monkeypatch.setattr(sources, "REPO_ROOT", site)
    monkeypatch.setattr(sources, "PACKAGED_MODELICA_DIR", site / "testbench/exporter/modelica")
    monkeypatch.setattr(sources, "PACKAGED_FMU_DIR", site / "testbench/exporter/fmu")
    monkeypatch.chdir(tmp_path)
    want = (
        f"the Modelica sources of the plant FMUs are missing: {site / 'modelica'} does not "
        "exist; fxbench is installed without its Modelica sources"
    )
    for argv in (["export", "ElectricDriveWheel"], ["run", "--quick"]):
        assert fxbench(argv) == 2, argv
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and want in err and "pip install -e ." in err, err
    assert fxbench(["check-fmu", str(exported_fmus["ElectricDriveWheel"])]) == 0
    out = capsys.readouterr().out
    assert "not checked: the Modelica sources of the plant FMUs are missing" in out


def test_console_script_user_error_has_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "testbench.cli", "export", "Nope"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "unknown model(s) Nope" in proc.stderr and "Traceback" not in proc.stderr


# ---------------------------------------------------------------------- OpenModelica backend
def test_openmodelica_backend_without_omc_says_how_to_get_it(tmp_path, monkeypatch):
    monkeypatch.setattr(openmodelica.shutil, "which", lambda name: None)
    with pytest.raises(BackendUnavailableError, match=r"'omc'.*not on PATH.*openmodelica\.org"):
        export_model("Vehicle4WIDEV", out_dir=tmp_path, backend="openmodelica")


class _FakeOmc:
    """Stands in for OMPython's session: records the commands, writes an FMU on buildModelFMU."""

    def __init__(self, build_dir_holder):
        self.commands = []
        self.cwd = None

    def sendExpression(self, expr):
        self.commands.append(expr)
        if expr.startswith("loadFile("):
            return True
        if expr.startswith("cd("):
            self.cwd = Path(expr[4:-2])
            return str(self.cwd)
        if expr.startswith("buildModelFMU("):
            fmu = self.cwd / "Vehicle4WIDEV.fmu"
            with zipfile.ZipFile(fmu, "w") as zf:
                zf.writestr("modelDescription.xml", '<fmiModelDescription fmiVersion="2.0"/>')
            return str(fmu)
        return ""


def test_openmodelica_backend_up_to_calling_omc(tmp_path, monkeypatch):
    fake = _FakeOmc(None)
    monkeypatch.setattr(openmodelica, "default_session", lambda: fake)
    path = export_model("Vehicle4WIDEV", out_dir=tmp_path, backend="openmodelica")
    load, cd, build = fake.commands[:3]
    assert load == f'loadFile("{REAL_PACKAGE.as_posix()}")'
    assert cd.startswith("cd(") and ".build" in cd
    assert build.startswith("buildModelFMU(FxBench.Vehicle4WIDEV, ")
    assert 'version="2.0"' in build and 'fmuType="me_cs"' in build
    meta = fmu_metadata(path)
    assert meta["backend"] == "openmodelica" and meta["fmi_version"] == "2.0"
    assert meta["modelica_sha256"] == source_hash()
