"""The typed records of a run directory (testbench/rundir/records.py): round trips, one
definition for writer and reader, runs of another format version refused, runs from before the
version field read."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
from tiny_campaign import write_tiny_campaign

import testbench
from testbench.campaign import load_config, run_campaign
from testbench.campaign.cell_task import CellOutcome
from testbench.rundir import (
    FORMAT_VERSION,
    CellStatus,
    EstimatorsRecord,
    IdentificationQuality,
    IdentifiedModel,
    MethodTuning,
    RecordVersionError,
    RunDirError,
    RunMetadata,
    TuningRecord,
    json_bytes,
    load_run,
    read_estimator_record,
    read_metadata,
    read_status,
    read_tuning,
    write_json,
)

QUALITY = IdentificationQuality(
    eigenvalues_re=[0.91, 0.97],
    eigenvalues_im=[0.0, 0.0],
    reference_eigenvalues_re=[0.9, 0.98],
    reference_eigenvalues_im=[0.0, 0.0],
    eigenvalue_distance=0.0141,
    force_column=[-1.5e-5, 2.0e-6],
    reference_force_column=[-1.4e-5, 2.1e-6],
    force_ratio=[1.0714285714285714, 0.9523809523809523],
    prediction_rmse=[0.02, 0.01],
    reference_prediction_rmse=[0.021, 0.011],
    reference_R={"mean": 0.21, "min": 0.2, "max": 0.22},
)
TUNED = MethodTuning(
    chosen={"f": 0.99, "p": 2},
    points=[{"f": 0.95, "p": 2}, {"f": 0.99, "p": 2}],
    scores=[40.5, 38.25],
    errors={},
    chosen_index=1,
    space={"f": {"low": 0.9, "high": 0.999, "scale": "log1m", "integer": False, "why": "memory"}},
    fixed={"p": 2},
    budget=2,
    seed=12345,
    evaluations=2,
    trials=[{"knobs": {"f": 0.95}, "score": 40.5, "stage": "sobol", "error": None}],
    chosen_knobs={"f": 0.99},
    at_edge={"f": "high"},
    meas_std=[0.05, 0.2],
    model=IdentifiedModel(
        A=[[0.9, 0.01], [-0.02, 0.98]],
        B_U=[0.1, 0.0],
        B_Fx=[0.0, -1e-5],
        eigenvalues_re=[0.9, 0.98],
        eigenvalues_im=[0, 0],
    ),
    quality=QUALITY,
)
STATUS = CellStatus(
    cell_id="jturn__noise__deviated__r2",
    manoeuvre="jturn",
    case="noise",
    kind="validation",
    state="done",
    error=None,
    wall_time_s=1.5,
    variant="deviated",
    repeat=2,
    seed=99,
    samples=2001,
    duration_s=2.0,
    numeric_threads={"openblas 0.3": 1},
    plant_parameters={"motorKT": 0.9},
    error_ratio={"U": 0.01, "i": 0.02, "w": 0.005},
    method_failures={"csir/FL": "ValueError: x"},
    hyperparameters={"csir": {"chosen": {"f": 0.99}}},
    memory_sweep=[{"method": "csir", "delay_s": 0.5}],
    traces_kept=True,
    trace_precision="float32",
    training_hash="sha256:00",
    files={"traces.parquet": "sha256:ab"},
    other={"zoom_window": [0.5, 1.5]},
)
ESTIMATORS = EstimatorsRecord(Ts=1e-3, methods={"kalman": {"FL": {"values": {"q": 1.0}}, "FR": {"refused": "no"}}})
METADATA = RunMetadata(
    fxbench="fxbench run",
    config_name="paper",
    quick=True,
    state="done",
    methods=["cffsir", "kalman"],
    method_labels={"cffsir": "CFF-SIR", "kalman": "Kalman"},
    seeds={"campaign": 1, "jturn__noise": 5},
    repeats=1,
    runs=[{"start": "2026-01-01T00:00:00", "state": "done", "wall_time_s": 3.0}],
    wall_time_s=3.0,
    cells={"jturn__noise": "done"},
)


def _through_json(obj):
    return json.loads(json_bytes(obj))


@pytest.mark.parametrize(
    "record",
    [STATUS, TUNED, QUALITY, ESTIMATORS, METADATA, TuningRecord({"csir": TUNED, "rls": MethodTuning(chosen=None)})],
    ids=lambda r: type(r).__name__,
)
def test_every_record_survives_its_file(record):
    raw = _through_json(record.to_json())
    back = type(record).from_json(raw, "f.json")
    assert back == record
    assert _through_json(back.to_json()) == raw


def test_the_file_holds_the_declared_fields_and_the_version_of_the_top_record():
    raw = _through_json(STATUS.to_json())
    assert raw["format_version"] == FORMAT_VERSION == 1
    assert set(raw) == set(CellStatus.json_keys()) | {"zoom_window"}
    assert "format_version" not in TUNED.to_json()  # nested records: the file's version
    assert list(TuningRecord({"csir": TUNED}).to_json()) == ["format_version", "csir"]
    lean = CellStatus("c", "m", "k", "validation", "failed", error="boom")
    assert _through_json(lean.to_json()) == {  # unset optional fields are absent, not null
        "cell_id": "c",
        "manoeuvre": "m",
        "case": "k",
        "kind": "validation",
        "state": "failed",
        "error": "boom",
        "wall_time_s": None,
        "variant": "nominal",
        "repeat": 0,
        "format_version": 1,
    }


def test_a_status_key_the_record_does_not_declare_is_refused_by_the_writer():
    out = CellOutcome("c", "m", "k", "validation", "done", None, None, 1.0, info={"seeed": 3})
    with pytest.raises(TypeError, match="seeed"):
        out.status()


def test_a_record_of_another_version_is_refused_with_one_line(tmp_path):
    raw = {**_through_json(STATUS.to_json()), "format_version": 2}
    write_json(tmp_path / "cells" / STATUS.cell_id / "status.json", raw)
    with pytest.raises(RecordVersionError) as err:
        load_run(tmp_path)
    msg = str(err.value)
    assert msg == (
        f"{tmp_path / 'cells' / STATUS.cell_id / 'status.json'}: written in run-directory format version 2; "
        f"this fxbench ({testbench.__version__}) reads version 1: use the fxbench that wrote the run"
    )
    assert "\n" not in msg


@pytest.mark.parametrize("name", ["metadata.json", "tuning.json", "estimators.json"])
def test_every_file_of_another_version_is_refused(tmp_path, name):
    cell = tmp_path / "cells" / "c"
    raw = {
        "metadata.json": METADATA.to_json(),
        "tuning.json": TuningRecord({"csir": TUNED}).to_json(),
        "estimators.json": ESTIMATORS.to_json(),
    }[name]
    path = (tmp_path if name == "metadata.json" else cell) / name
    write_json(path, {**raw, "format_version": 7})
    read = {
        "metadata.json": lambda: read_metadata(tmp_path),
        "tuning.json": lambda: read_tuning(tmp_path, "c"),
        "estimators.json": lambda: read_estimator_record(tmp_path, "c"),
    }[name]
    with pytest.raises(
        RecordVersionError, match=rf"{name}: written in run-directory format version 7; .* reads version 1"
    ):
        read()
    if name == "metadata.json":
        with pytest.raises(RecordVersionError, match="format version 7"):
            load_run(tmp_path)


def test_files_from_before_the_version_field_read_as_version_1(tmp_path):
    cell = tmp_path / "cells" / "c"
    old_status = {k: v for k, v in _through_json(STATUS.to_json()).items() if k != "format_version"}
    old_status["cell_id"] = "c"
    write_json(cell / "status.json", old_status)
    tuning = TuningRecord({"csir": TUNED}).to_json()
    write_json(cell / "tuning.json", {k: v for k, v in tuning.items() if k != "format_version"})
    est = ESTIMATORS.to_json()
    write_json(cell / "estimators.json", {"format": 1, **{k: v for k, v in est.items() if k != "format_version"}})
    write_json(tmp_path / "metadata.json", {k: v for k, v in METADATA.to_json().items() if k != "format_version"})
    assert read_status(tmp_path, "c") == dataclasses.replace(STATUS, cell_id="c")
    assert read_tuning(tmp_path, "c") == TuningRecord({"csir": TUNED})
    assert read_estimator_record(tmp_path, "c") == ESTIMATORS
    run = load_run(tmp_path)
    assert run.record == METADATA and run.cells == [dataclasses.replace(STATUS, cell_id="c")]
    old_est = {k: v for k, v in est.items() if k != "format_version"}
    write_json(cell / "estimators.json", {"format": 2, **old_est})  # the old key's version counts
    with pytest.raises(RecordVersionError, match="format version 2"):
        read_estimator_record(tmp_path, "c")


def test_every_problem_of_a_record_is_named_in_one_message():
    with pytest.raises(RunDirError) as err:
        CellStatus.from_json({"cell_id": 3, "manoeuvre": "m", "kind": "validation", "samples": "many"}, "s.json")
    msg = str(err.value)
    assert msg.startswith("s.json: missing key(s) ['case', 'state']")
    assert "'cell_id' must be a string, got 3" in msg and "'samples' must be an integer or null" in msg
    with pytest.raises(RunDirError) as err:  # every method's problems, the file named once
        TuningRecord.from_json({"csir": {"points": []}, "rls": {"chosen": None, "budget": "all"}}, "t.json")
    assert str(err.value) == (
        "t.json: methods.csir: missing key(s) ['chosen']; keys present: ['points']; "
        "methods.rls: 'budget' must be an integer or null, got 'all'"
    )
    with pytest.raises(RunDirError, match=r"unknown key\(s\) \['extra'\]"):
        EstimatorsRecord.from_json({"Ts": 1e-3, "methods": {}, "extra": 1}, "e.json")
    with pytest.raises(RunDirError, match="'Ts' must be a number, got 'fast'"):
        EstimatorsRecord.from_json({"Ts": "fast", "methods": {}}, "e.json")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("records")
    return run_campaign(load_config(write_tiny_campaign(base)), reports_dir=base / "r", jobs=1, progress=False)


def _read(path: Path):
    return json.loads(path.read_text(encoding="utf-8"))


def test_what_the_campaign_writes_is_what_the_records_read(tiny):
    """Writer and reader share one definition: every key of every record file of a run is a
    declared field (nothing left to ``other``), and reading and writing again gives the file."""
    kinds = {"status.json": CellStatus, "tuning.json": TuningRecord, "estimators.json": EstimatorsRecord}
    seen = set()
    for path in sorted((tiny / "cells").glob("*/*.json")):
        kind = kinds[path.name]
        raw = _read(path)
        record = kind.from_json(raw, str(path))
        assert _through_json(record.to_json()) == raw, path
        if kind is CellStatus:
            assert record.other == {} and set(raw) <= set(CellStatus.json_keys()), path
        if kind is TuningRecord:
            for m, t in record.methods.items():
                assert t.other == {}, (path, m)
                assert t.quality is None or t.quality.other == {}, (path, m)
        seen.add(path.name)
    assert seen == set(kinds)
    raw = _read(tiny / "metadata.json")
    meta = RunMetadata.from_json(raw, "metadata.json")
    assert meta.other == {} and _through_json(meta.to_json()) == raw
    assert (
        meta.format_version == 1
        and meta.state == "done"
        and set(meta.cells) == {c.cell_id for c in load_run(tiny).cells}
    )


def test_the_tuning_result_is_typed_and_is_the_file(tiny):
    ident = [c for c in load_run(tiny).cells if c.kind == "identification"]
    assert ident
    for c in ident:
        rec = read_tuning(tiny, c.cell_id)
        for m, t in rec.methods.items():
            assert isinstance(t, MethodTuning)
            if t.chosen is not None:
                assert t.chosen == t.points[t.chosen_index] and t.chosen_score == min(
                    s for s in t.scores if s is not None and math.isfinite(s)
                )
                assert c.hyperparameters[m] == {"chosen": t.chosen, "score": t.chosen_score}


@pytest.mark.parametrize("command", ["report", "run --resume"])
def test_a_run_of_another_version_is_refused_by_report_and_resume(tiny, tmp_path, capsys, command):
    import shutil

    from testbench import cli

    run = tmp_path / tiny.name
    shutil.copytree(tiny, run)
    meta = _read(run / "metadata.json")
    (run / "metadata.json").write_text(json.dumps({**meta, "format_version": 2}))
    assert cli.main([*command.split(), str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        f"fxbench {command.split()[0]}: error: {run / 'metadata.json'}: written in run-directory format version 2; "
        f"this fxbench ({testbench.__version__}) reads version 1: use the fxbench that wrote the run"
    )
