"""fxbench export-estimator: the exported FMU, stepped by fmpy's own FMI classes, reproduces the
estimate a run recorded (trace column) and the Python estimator it was made from; the FMU
validates, carries its sources, links only libc and libm; online estimators are refused."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from estimator_fmu_host import FmuStepError, run_estimator_fmu
from estimator_fmu_run import FIXED, ONLINE
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from estimators.edwm import EDWMParams, discretize
from estimators.pipeline import identify, make_estimator
from testbench.cli import main as fxbench
from testbench.estimator_fmu import KINDS, build_fmu, describe
from testbench.estimator_fmu.record import select_model
from testbench.signals import WHEELS

TOL = 1e-9  # of the estimate's range, as required of an exported estimator


def _export(capsys, run_dir: Path, method: str, *extra: str) -> tuple[int, list[str], str]:
    code = fxbench(["export-estimator", str(run_dir), "--method", method, *extra])
    cap = capsys.readouterr()
    return code, cap.out.strip().splitlines(), cap.err


def _replay(fmu: Path, traces: pd.DataFrame, wheel: str) -> np.ndarray:
    """The FMU over a cell's recorded measurements, a fresh instance per run (segment)."""
    out = np.empty(len(traces))
    seg = traces["segment"].to_numpy()
    for s in np.unique(seg):
        rows = np.flatnonzero(seg == s)
        out[rows] = run_estimator_fmu(
            fmu,
            traces[f"U_{wheel}"].to_numpy()[rows],
            traces[f"i_{wheel}"].to_numpy()[rows],
            traces[f"w_{wheel}"].to_numpy()[rows],
        )
    return out


def _relative_error(fmu: Path, run_dir: Path, cell: str, method: str, wheel: str) -> float:
    traces = pd.read_parquet(run_dir / "cells" / cell / "traces.parquet")
    ref = traces[f"fx_{method}_{wheel}"].to_numpy()
    assert np.all(np.isfinite(ref)), "the run's estimate must be complete for this check"
    got = _replay(fmu, traces, wheel)
    return float(np.max(np.abs(got - ref)) / np.ptp(ref))


@pytest.mark.parametrize("fmi_version", ["3.0", "2.0"])
@pytest.mark.parametrize("method", FIXED)
def test_exported_fmu_reproduces_the_runs_recorded_estimate(est_run, capsys, tmp_path, method, fmi_version):
    out = tmp_path / f"{method}.fmu"
    code, lines, err = _export(capsys, est_run.run_dir, method, "--fmi-version", fmi_version, "--out", str(out))
    assert code == 0, err
    assert lines[-1] == str(out) and "  fmpy validation: 0 problem(s)" in lines
    assert validate_fmu(str(out)) == []
    md = read_model_description(str(out))
    assert md.fmiVersion == fmi_version and md.coSimulation is not None
    assert md.modelExchange is None
    assert float(md.defaultExperiment.stepSize) == 1e-3
    # both validation cells of the case: the dynamometer (two runs) and the J-turn wheel FL
    for cell in ("est_dyno__clean__nominal", "est_turn__clean__nominal"):
        assert _relative_error(out, est_run.run_dir, cell, method, "FL") <= TOL, cell


def test_each_wheel_and_case_exports_its_own_estimator(est_run, capsys, tmp_path):
    out = tmp_path / "kalman_rr.fmu"
    code, lines, err = _export(capsys, est_run.run_dir, "kalman", "--case", "noise", "--wheel", "RR", "--out", str(out))
    assert code == 0, err
    assert "kalman, case noise, variant nominal, wheel RR (from est_turn__noise__nominal)" in lines[0]
    assert _relative_error(out, est_run.run_dir, "est_turn__noise__nominal", "kalman", "RR") <= TOL


def test_default_path_is_in_the_run_directory(est_run, capsys):
    code, lines, err = _export(capsys, est_run.run_dir, "pio_model", "--fmi-version", "2.0")
    assert code == 0, err
    assert Path(lines[-1]) == est_run.run_dir / "estimator_fmus" / "fmi2" / "pio_model__clean__FL.fmu"
    assert "from est_dyno__clean__nominal, est_turn__clean__nominal" in lines[0]  # both agree


@pytest.mark.parametrize("method", ONLINE)
def test_an_online_estimator_is_refused_in_one_line(est_run, capsys, tmp_path, method):
    code, lines, err = _export(capsys, est_run.run_dir, method, "--out", str(tmp_path / "x.fmu"))
    assert code == 2 and lines == []
    assert len(err.strip().splitlines()) == 1
    assert "online (mode 3" in err and method in err
    assert not (tmp_path / "x.fmu").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--method", "nope"], "method 'nope' did not run"),
        (["--method", "kalman", "--case", "rain"], "no case 'rain' in the run; cases: clean, noise"),
        (["--method", "kalman", "--wheel", "XL"], "no wheel 'XL'"),
        (["--method", "kalman", "--variant", "worn"], "no variant 'worn' in the run; variants: deviated, nominal"),
        (["--method", "kalman", "--manoeuvre", "jturn"], "no manoeuvre 'jturn'"),
        (["--method", "kalman", "--repeat", "1"], "no repeat '1' in the run; repeats: 0"),
        (["--method", "kalman", "--out", "model.txt"], "expected a .fmu file name or a folder"),
    ],
)
def test_user_errors_exit_2_with_one_line(est_run, capsys, args, needle):
    code = fxbench(["export-estimator", str(est_run.run_dir), *args])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err


def test_a_run_without_records_is_refused(tmp_path, est_run, capsys):
    import shutil

    old = tmp_path / "old_run"
    shutil.copytree(est_run.run_dir, old, ignore=shutil.ignore_patterns("estimator_fmus"))
    for f in old.glob("cells/*/estimators.json"):
        f.unlink()
    code = fxbench(["export-estimator", str(old), "--method", "kalman"])
    err = capsys.readouterr().err
    assert code == 2 and "predates recorded estimator models" in err
    code = fxbench(["export-estimator", str(tmp_path / "nothing"), "--method", "kalman"])
    assert code == 2 and "does not exist" in capsys.readouterr().err


def test_the_record_holds_what_every_validation_cell_started_from(est_run):
    for cell in ("est_dyno__clean__nominal", "est_turn__noise__deviated"):
        rec = json.loads((est_run.run_dir / "cells" / cell / "estimators.json").read_text())
        wheels = ["FL"] if cell.startswith("est_dyno") else list(WHEELS)
        assert rec["format_version"] == 1 and rec["Ts"] == 1e-3
        assert sorted(rec["methods"]) == sorted(FIXED + ONLINE)
        for m in FIXED:
            assert list(rec["methods"][m]) == wheels
            assert all("values" in rec["methods"][m][w] for w in wheels)
        assert "online (mode 3" in rec["methods"]["cffsir"]["FL"]["refused"]
    sel = select_model(est_run.run_dir, "csir", case="noise")
    assert sel.cells == ("est_dyno__noise__nominal", "est_turn__noise__nominal")
    assert sel.model.info["hyperparameters"]["online"] is False


# ------------------------------------------------------------- the FMU against Python
def _signals(n: int, seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    U = 100 + 20 * np.sin(0.01 * k) + rng.normal(0, 2, n)
    i = 50 + 10 * np.cos(0.003 * k) + rng.normal(0, 1, n)
    w = 30 + 0.01 * k + rng.normal(0, 0.1, n)
    return U, i, w


def _python(est, U, i, w) -> np.ndarray:
    return np.array([est.update(U[k], i[k], w[k]) for k in range(len(U))])


def _identified(method: str, online: bool = False, **kw):
    """An identification of a planted EDWM from noise-free simulated data (mode-2 estimator)."""
    p = EDWMParams()
    d = discretize(p, 1e-3)
    rng = np.random.default_rng(7)
    n = 3000
    U = 120 + 40 * np.sign(np.sin(np.arange(n) * 0.013)) + rng.normal(0, 5, n)
    F = 300 + 150 * np.sin(np.arange(n) * 0.004) + rng.normal(0, 20, n)
    x = np.zeros((n, 2))
    for k in range(n - 1):
        x[k + 1] = d.Ad @ x[k] + d.Bd.reshape(-1) * U[k] + d.Dd.reshape(-1) * F[k]
    ident = identify(method, U, F, x[:, 0], x[:, 1], 1e-3, **kw)
    return make_estimator(method, 1e-3, identification=ident, online=online, kp_scale=0.3)


ESTIMATORS = {
    "pio_model": lambda: make_estimator("pio_model", 1e-3, params=EDWMParams(), kp_scale=0.05),
    "pi_classic": lambda: make_estimator("pi_classic", 1e-3, params=EDWMParams()),
    "kalman": lambda: make_estimator("kalman", 1e-3, params=EDWMParams(), fx_rate_std=800.0),
    "cffsir": lambda: _identified("cffsir", beta=0.999, block_rows=5, window=400),
    "csir": lambda: _identified("csir", block_rows=5, window=400),
    "rls": lambda: _identified("rls", beta=0.999),
}


@pytest.mark.parametrize("method", ["cffsir", "rls"])
def test_an_online_estimator_is_refused_by_describe(method):
    from testbench.estimator_fmu import ExportRefused

    kw = {"beta": 0.999} if method == "rls" else {"block_rows": 5, "window": 400}
    est = _identified(method, online=True, **kw)
    with pytest.raises(ExportRefused, match="online"):
        describe(est, method, 1e-3)


def test_the_adapted_pio_is_refused_as_adapting_its_resistance():
    """pio_adapt has no identifier (no mode 3): the refusal says what adapts and what exports."""
    from testbench.estimator_fmu import ExportRefused

    est = make_estimator("pio_adapt", 1e-3, params=EDWMParams())
    with pytest.raises(ExportRefused, match=r"winding resistance follows the data.*pio_model") as info:
        describe(est, "pio_adapt", 1e-3)
    assert "mode 3" not in str(info.value)


@pytest.mark.parametrize("fmi_version", ["3.0", "2.0"])
@pytest.mark.parametrize("method", sorted(ESTIMATORS))
def test_fmu_equals_the_python_estimator(tmp_path, method, fmi_version):
    est = ESTIMATORS[method]()
    model = describe(est, method, 1e-3)
    fmu = build_fmu(model, tmp_path / f"{method}.fmu", fmi_version)
    assert validate_fmu(str(fmu)) == []
    U, i, w = _signals(2000)
    ref = _python(est, U, i, w)
    got = run_estimator_fmu(fmu, U, i, w)
    # the C is the Python recursion operation for operation (c/fxb_pio.c, c/fxb_kalman.c):
    # the same doubles, not merely close ones
    assert np.array_equal(got, ref), np.max(np.abs(got - ref)) / np.ptp(ref)


def test_parameters_are_tunable_start_values(tmp_path):
    """The PIO FMU given the classic observer's gains is the classic observer."""
    pio = describe(ESTIMATORS["pio_model"](), "pio_model", 1e-3)
    classic = ESTIMATORS["pi_classic"]()
    fmu = build_fmu(pio, tmp_path / "pio.fmu")
    start = {name: v for name, v, _ in describe(classic, "pi_classic", 1e-3).flat_parameters()}
    U, i, w = _signals(1500)
    got = run_estimator_fmu(fmu, U, i, w, start=start)
    assert np.array_equal(got, _python(classic, U, i, w))
    assert not np.array_equal(run_estimator_fmu(fmu, U, i, w), got)


@pytest.mark.parametrize("method", ["pio_model", "kalman"])
def test_nonfinite_samples_follow_the_estimators_policy(tmp_path, method):
    U, i, w = _signals(600)
    i[100] = math.nan
    U[300] = math.inf
    w[301] = math.nan
    skip = make_estimator(method, 1e-3, params=EDWMParams(), nonfinite="skip")
    fmu = build_fmu(describe(skip, method, 1e-3), tmp_path / "skip.fmu")
    ref = _python(skip, U, i, w)
    # the observer's skip path predicts with a numpy product (BLAS may fuse multiply-adds)
    assert np.max(np.abs(run_estimator_fmu(fmu, U, i, w) - ref)) <= TOL * np.ptp(ref)
    strict = make_estimator(method, 1e-3, params=EDWMParams())
    fmu = build_fmu(describe(strict, method, 1e-3), tmp_path / "raise.fmu", "2.0")
    with pytest.raises(FmuStepError, match="non-finite input sample at t = 0.1 s"):
        run_estimator_fmu(fmu, U, i, w)


def test_a_wrong_communication_step_is_an_error(tmp_path):
    fmu = build_fmu(describe(ESTIMATORS["kalman"](), "kalman", 1e-3), tmp_path / "k.fmu")
    with pytest.raises(FmuStepError, match="differs from the estimator's sample time"):
        run_estimator_fmu(fmu, *_signals(5), step=2e-3)


def test_the_fmu_is_self_contained(tmp_path):
    fmu = build_fmu(
        describe(ESTIMATORS["csir"](), "csir", 1e-3), tmp_path / "c.fmu", model_identifier="fxbench_csir_test"
    )
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
        meta = json.loads(zf.read("resources/fxbench_estimator.json"))
    kind = KINDS["pi_observer"]
    assert {
        "sources/fxb_fmi3.c",
        "sources/fxb_core.c",
        f"sources/{kind.source}",
        "sources/fxb_config.h",
        "sources/buildDescription.xml",
        "binaries/x86_64-linux/fxbench_csir_test.so",
    } <= names
    assert not [n for n in names if n.endswith(".py")]
    from fmpy import supported_platforms

    assert "c-code" in supported_platforms(str(fmu))
    assert meta["estimator"]["kind"] == "pi_observer"
    # the binary needs only libc and libm, and exports only the FMI API
    work = tmp_path / "x"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(work)
    so = work / "binaries" / "x86_64-linux" / "fxbench_csir_test.so"
    ldd = subprocess.run(["ldd", str(so)], capture_output=True, text=True).stdout
    libs = {line.split()[0] for line in ldd.splitlines() if "=>" in line}
    assert libs <= {"libc.so.6", "libm.so.6"}, ldd
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True)
    symbols = [line.split()[-1] for line in nm.stdout.splitlines()]
    assert symbols and all(s.startswith("fmi3") for s in symbols), symbols


def test_fmpy_compile_rebuilds_the_binary_from_the_sources(tmp_path):
    est = ESTIMATORS["kalman"]()
    fmu = build_fmu(describe(est, "kalman", 1e-3), tmp_path / "k.fmu")
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(rebuilt, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    proc = subprocess.run([sys.executable, "-m", "fmpy", "compile", str(rebuilt)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    U, i, w = _signals(800)
    assert np.array_equal(run_estimator_fmu(rebuilt, U, i, w), _python(est, U, i, w))


@pytest.mark.parametrize("fmi_version", ["3.0", "2.0"])
def test_fmu_state_get_set_and_serialise_restore_the_estimator(tmp_path, fmi_version):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    fmu_path = build_fmu(describe(ESTIMATORS["kalman"](), "kalman", 1e-3), tmp_path / "k.fmu", fmi_version)
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    three = fmi_version == "3.0"
    fmu = (FMU3Slave if three else FMU2Slave)(
        guid=md.guid,
        unzipDirectory=extract(str(fmu_path), str(tmp_path / "x")),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="state",
    )
    fmu.instantiate()
    if three:
        fmu.enterInitializationMode()
    else:
        fmu.setupExperiment()
        fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    setr, getr = (fmu.setFloat64, fmu.getFloat64) if three else (fmu.setReal, fmu.getReal)
    U, i, w = _signals(300)
    t = [0.0]

    def steps(a, b):
        out = []
        for k in range(a, b):
            setr([vr["U"], vr["i"], vr["w"]], [U[k], i[k], w[k]])
            fmu.doStep(t[0], 1e-3)
            t[0] += 1e-3
            out.append(getr([vr["Fx_hat"]])[0])
        return out

    steps(0, 100)
    state = fmu.getFMUState() if three else fmu.getFMUstate()
    blob = fmu.serializeFMUState(state) if three else fmu.serializeFMUstate(state)
    first = steps(100, 200)
    fmu.setFMUState(state) if three else fmu.setFMUstate(state)
    t[0] = 0.1
    assert steps(100, 200) == first
    restored = fmu.deserializeFMUState(blob) if three else fmu.deSerializeFMUstate(blob)
    fmu.setFMUState(restored) if three else fmu.setFMUstate(restored)
    t[0] = 0.1
    assert steps(100, 200) == first
    fmu.terminate()
    fmu.freeInstance()


def test_the_deviated_variant_exports_its_own_identification(est_run, capsys, tmp_path):
    out = tmp_path / "csir_dev.fmu"
    code, lines, err = _export(capsys, est_run.run_dir, "csir", "--variant", "deviated", "--out", str(out))
    assert code == 0, err
    assert "csir, case clean, variant deviated, wheel FL" in lines[0]
    for cell in ("est_dyno__clean__deviated", "est_turn__clean__deviated"):
        assert _relative_error(out, est_run.run_dir, cell, "csir", "FL") <= TOL, cell
    nominal = select_model(est_run.run_dir, "csir").model
    deviated = select_model(est_run.run_dir, "csir", variant="deviated").model
    assert nominal.digest() != deviated.digest()  # identified on another plant
    code, lines, _ = _export(capsys, est_run.run_dir, "pio_model", "--variant", "deviated")
    assert code == 0 and Path(lines[-1]).name == "pio_model__clean__deviated__FL.fmu"


def test_repeat_selects_its_own_cells(est_run, capsys, tmp_path):
    """A run with repeats (made here from est_run: the clean nominal cells copied as repeat 1,
    with another initial force recorded)."""
    import shutil

    run = tmp_path / "repeats_run"
    shutil.copytree(est_run.run_dir, run, ignore=shutil.ignore_patterns("estimator_fmus"))
    for cell in ("est_dyno__clean__nominal", "est_turn__clean__nominal"):
        new = run / "cells" / f"{cell}__r1"
        shutil.copytree(run / "cells" / cell, new)
        st = json.loads((new / "status.json").read_text())
        st.update(cell_id=new.name, repeat=1)
        (new / "status.json").write_text(json.dumps(st))
        rec = json.loads((new / "estimators.json").read_text())
        for entry in rec["methods"]["pio_model"].values():
            entry["values"]["fx0"] = 123.0
        (new / "estimators.json").write_text(json.dumps(rec))
    code, lines, err = _export(capsys, run, "pio_model", "--repeat", "1")
    assert code == 0, err
    assert Path(lines[-1]).name == "pio_model__clean__r1__FL.fmu"
    md = read_model_description(lines[-1])
    assert {v.name: v.start for v in md.modelVariables}["fx0"] == "123.0"
    code, lines, err = _export(capsys, run, "pio_model")  # default: repeat 0
    assert code == 0 and Path(lines[-1]).name == "pio_model__clean__FL.fmu", err


def test_check_fmu_takes_an_exported_estimator_as_a_third_party_fmu(tmp_path, capsys):
    fmu = build_fmu(describe(ESTIMATORS["pio_model"](), "pio_model", 1e-3), tmp_path / "p.fmu")
    code = fxbench(["check-fmu", str(fmu), "--input", "U=100", "--input", "i=40", "--input", "w=30"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "Validation     0 problem(s)" in out and "STALE" not in out
    assert "Fx_hat" in out.split("Simulation")[1]
