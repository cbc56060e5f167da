"""``fxbench check-fmu``: output and exit codes for good, broken, foreign and stale FMUs."""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from third_party_fmus import build_fmus

from testbench.cli import check_fmu


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    parser = argparse.ArgumentParser(prog="fxbench check-fmu")
    check_fmu.configure_parser(parser)
    code = check_fmu.main(parser.parse_args([str(a) for a in argv]))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _rewrite(src: Path, dst: Path, member: str, transform) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == member:
                data = transform(data)
            zout.writestr(item, data)
    return dst


def test_third_party_fmu_without_mapping_is_described_validated_and_simulated(fmus, capsys):
    code, out, err = run([fmus["stiff_me"], "--input", "drive.u=0.5", "--stop-time", "0.03"], capsys)
    assert code == 0, err
    assert "FMI version    2.0" in out
    assert "Interfaces     Model Exchange" in out
    assert "linux64" in out
    assert "p.a11" in out and "-10000" in out  # parameter with its start value
    assert "Validation     0 problem(s)" in out
    assert "30 steps of 0.001 s, inputs held at drive.u=0.5" in out
    assert "sensor.y" in out.split("Simulation")[1]
    assert out.rstrip().endswith("OK")


def test_co_simulation_fmu_through_a_mapping_file(fmus, tmp_path, capsys):
    mapping = tmp_path / "mass.toml"
    mapping.write_text('[inputs]\nforce = "push.F"\n[outputs]\nposition = "body.s"\n')
    code, out, err = run(
        [fmus["mass_cs3"], "--mapping", mapping, "--input", "force=4", "--stop-time", "1", "--step", "0.01"], capsys
    )
    assert code == 0, err
    assert "FMI version    3.0" in out and "Co-Simulation" in out
    assert f"Signal map     mapping file {mapping}" in out
    # s(1) = v0 t + F t^2 / (2 m) = 1 + 4 / 4 = 2 m (closed form; default m = 2 kg)
    last_row = [line for line in out.splitlines() if line.strip().startswith("position")][0]
    assert last_row.split()[-1] == "2"


@pytest.mark.parametrize("interface", ["me", "cs"])
def test_array_variables_are_shown_with_dimensions_and_simulated_element_wise(fmus, capsys, interface):
    """FMI 3.0 arrays: states counted per element, variables listed with their dimensions,
    every element of an array input/output a signal of the built-in inspection map."""
    code, out, err = run(
        [fmus["array_ss3"], "--interface", interface, "--input", "u[1]=2", "--input", "u[2]=-1", "--stop-time", "0.01"],
        capsys,
    )
    assert code == 0, err
    assert "States         3 continuous (3 of them in 1 array variable)" in out
    assert "Inputs (1, 2 elements)" in out and "Parameters (3, 21 elements)" in out
    assert re.search(r"\n  A\s+Float64\[3x3\]\s+-\s+-1 2 0 -2 -1 0 \.\.\. \(9 values\)", out)
    assert re.search(r"\n  u\s+Float64\[2\]\s+-\s+0 0\s+inputs", out)
    assert "inputs held at u[1]=2, u[2]=-1" in out
    rows = {
        line.split()[0]: line.split()[1:]
        for line in out.split("\nSimulation (")[1].splitlines()
        if line.startswith("  y[")
    }
    assert set(rows) == {"y[1]", "y[2]"}
    # t = 0: y = C x0 = (1, -1); after 10 ms the closed form (expm) with u = (2, -1) held
    from scipy.linalg import expm

    A = np.array([[-1.0, 2.0, 0.0], [-2.0, -1.0, 0.0], [0.0, 0.0, -3.0]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    M = expm(np.block([[A, B], [np.zeros((2, 5))]]) * 0.01)
    x = M[:3, :3] @ [1.0, 0.0, -1.0] + M[:3, 3:] @ [2.0, -1.0]
    y = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]) @ x
    assert [float(rows["y[1]"][0]), float(rows["y[2]"][0])] == [1.0, -1.0]
    np.testing.assert_allclose([float(rows["y[1]"][-1]), float(rows["y[2]"][-1])], y, rtol=1e-5)
    assert out.rstrip().endswith("OK")


def test_mistyped_mapped_variable_is_named_with_close_matches(fmus, tmp_path, capsys):
    mapping = tmp_path / "typo.toml"
    mapping.write_text('[inputs]\nu = "drive.uu"\n[outputs]\ny = "sensor.y"\n')
    code, out, err = run([fmus["stiff_me"], "--mapping", mapping], capsys)
    assert code == 2
    assert "FMU has no variable 'drive.uu'" in err
    assert "Close matches: drive.u" in err
    assert "Traceback" not in err


def test_bad_options_are_usage_errors(fmus, capsys):
    code, out, err = run([fmus["stiff_me"], "--step", "-0.001"], capsys)
    assert code == 2 and out == ""
    assert "--step must be a positive number of seconds, got -0.001" in err
    code, out, err = run([fmus["stiff_me"], "--input", "drive.u:1"], capsys)
    assert code == 2 and "--input expects SIGNAL=VALUE with a number, got 'drive.u:1'" in err
    code, out, err = run([fmus["stiff_me"], "--input", "U=1"], capsys)
    assert code == 2  # a usage error, as a malformed --input is
    assert "--input: U not an input signal; inputs are drive.u" in err


def test_not_a_zip_and_missing_file(tmp_path, capsys):
    bad = tmp_path / "broken.fmu"
    bad.write_bytes(b"this is not a zip archive")
    code, _, err = run([bad], capsys)
    assert code == 2 and "not a zip archive" in err
    code, _, err = run([tmp_path / "nothing.fmu"], capsys)
    assert code == 2 and "FMU not found" in err


def test_fmu_without_binary_for_this_platform_suggests_compiling(tmp_path, capsys):
    fmu = build_fmus.build_fmu("ball_me", tmp_path, binary=False, sources=True)
    code, out, err = run([fmu], capsys)
    assert code == 1
    assert "no binary for this platform (linux64" in err
    assert "python -m fmpy compile" in err
    assert "Platforms      c-code" in out


def test_validation_problems_are_listed_and_fail(fmus, tmp_path, capsys):
    broken = _rewrite(
        fmus["lag_cs"],
        tmp_path / "lag_bad_unit.fmu",
        "modelDescription.xml",
        lambda xml: xml.replace(b'unit="s" min', b'unit="ms" min'),
    )
    code, out, _ = run([broken, "--no-simulate"], capsys)
    assert code == 1
    assert "Validation     1 problem(s)" in out
    assert 'unit "ms"' in out
    assert "1 problem(s) found" in out


def test_stale_fxbench_fmu_is_reported(tmp_path, capsys):
    exporter = pytest.importorskip("testbench.exporter")
    fmu = Path(exporter.ensure_fmu("ElectricDriveWheel"))

    def other_hash(raw: bytes) -> bytes:
        meta = json.loads(raw)
        meta["modelica_sha256"] = "0" * 64
        return json.dumps(meta).encode()

    stale = _rewrite(fmu, tmp_path / "ElectricDriveWheel.fmu", "resources/fxbench.json", other_hash)
    code, out, _ = run([stale, "--no-simulate"], capsys)
    assert code == 1
    assert "STALE" in out and "fxbench export" in out

    fresh = shutil.copy(fmu, tmp_path / "fresh.fmu")
    code, out, err = run([fresh, "--input", "U=10", "--stop-time", "0.01"], capsys)
    assert code == 0, err
    assert "up to date with modelica/" in out
    assert "built-in map of ElectricDriveWheel" in out


def test_fxbench_command_line_exit_codes_without_traceback(fmus, tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.fmu"
    bad.write_text("not an FMU")
    for path, code, text in ((bad, 2, "not a zip archive"), (fmus["lag_cs"], 0, "OK")):
        proc = subprocess.run(
            [sys.executable, "-m", "testbench.cli", "check-fmu", str(path), "--stop-time", "0.01"],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == code, proc.stderr
        assert text in proc.stdout + proc.stderr
        assert "Traceback" not in proc.stderr


def test_a_segfaulting_fmu_binary_is_a_failure_of_that_fmu_not_of_check_fmu(fmus, capsys):
    """crash_cs writes through a null pointer in DoStep after 20 ms: the simulation runs in a
    child process, so check-fmu reports it in one line and exits 1 (it used to die, exit 139)."""
    code, out, err = run([fmus["crash_cs"]], capsys)
    assert code == 1
    assert "Validation     0 problem(s)" in out
    assert "Simulation (CoSimulation, 100 steps of 0.001 s" in out  # printed before the crash
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == [
        "error: simulation failed: the simulation of crash_cs.fmu crashed in native "
        "code (SIGSEGV, in the child process that ran it)"
    ]
    # stopping before the crash time, the same FMU checks out
    code, out, err = run([fmus["crash_cs"], "--stop-time", "0.015"], capsys)
    assert code == 0, err
    assert out.rstrip().endswith("OK")


def test_a_segfaulting_fmu_through_the_command_line(fmus):
    proc = subprocess.run(
        [sys.executable, "-m", "testbench.cli", "check-fmu", str(fmus["crash_cs"])],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1
    assert "crashed in native code (SIGSEGV" in proc.stderr and "Traceback" not in proc.stderr


def test_what_would_run_for_hours_is_refused_or_bounded(fmus, capsys):
    code, out, err = run([fmus["array_ss3"], "--stop-time", "1e9"], capsys)
    assert code == 2 and out == ""
    assert err.strip() == (
        "error: --stop-time 1e+09 s at --step 0.001 s is 1e+12 steps; the test "
        "simulation of check-fmu takes at most 1,000,000 (lower --stop-time or "
        "raise --step)"
    )
    code, out, err = run([fmus["array_ss3"], "--stop-time", "900", "--timeout", "0.3"], capsys)
    assert code == 1
    assert err.strip() == (
        "error: simulation failed: the simulation of array_ss3.fmu did not finish "
        "within 0.3 s (--timeout; or shorten --stop-time)"
    )
    code, out, err = run([fmus["array_ss3"], "--timeout", "0"], capsys)
    assert code == 2 and "--timeout must be a positive number of seconds" in err
