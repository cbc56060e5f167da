"""What a run directory keeps: traces stored losslessly (zstd, byte-stream-split), the
``[campaign] traces`` setting, ``--resume`` verifying every kept cell by its stored metrics and
content hashes under each setting, and the lock file's life."""

from __future__ import annotations

import io
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from tiny_campaign import write_tiny_campaign

from testbench.campaign import ConfigError, load_config, run_campaign
from testbench.cli import main as cli_main
from testbench.rundir import TRACES, content_hash, keeps_traces, load_run, parquet_bytes, run_dir_lock


# ----------------------------------------------------------------------------- encoding
def _awkward_frame(n: int = 3000) -> pd.DataFrame:
    rng = np.random.default_rng(3)
    x = rng.standard_normal(n).cumsum() * 1234.5
    x[[5, 17, 40]] = [np.nan, np.inf, -np.inf]
    x[50] = -0.0
    x[51] = 5e-324  # the smallest subnormal
    x[52] = struct.unpack("<d", struct.pack("<Q", 0x7FF8000000000123))[0]  # a NaN with payload
    return pd.DataFrame(
        {
            "t": np.arange(n) * 1e-3,
            "fx_cffsir_FL": x,
            "i_FL": rng.standard_normal(n),
            "segment": np.arange(n) // 1000,
            "scored": np.arange(n) % 3 > 0,
        }
    )


def test_traces_read_back_bit_for_bit():
    df = _awkward_frame()
    data = parquet_bytes(df, float_dictionary=False)
    back = pd.read_parquet(io.BytesIO(data))
    assert list(back.columns) == list(df.columns)
    for c in df.columns:
        assert back[c].dtype == df[c].dtype, c
        assert back[c].to_numpy().tobytes() == df[c].to_numpy().tobytes(), c  # every bit, NaN payloads too


def test_float_columns_are_byte_stream_split_and_zstd():
    df = _awkward_frame()
    meta = pq.ParquetFile(io.BytesIO(parquet_bytes(df, float_dictionary=False))).metadata
    names = [meta.schema.column(i).name for i in range(meta.num_columns)]
    col = meta.row_group(0).column
    for i, name in enumerate(names):
        assert col(i).compression == "ZSTD", name
        if df[name].dtype.kind == "f":
            assert "BYTE_STREAM_SPLIT" in col(i).encodings, (name, col(i).encodings)


def test_smooth_signal_compresses_losslessly():
    """A smooth float64 channel: byte-stream-split + zstd needs fewer bytes than its raw 8 per
    sample (the sign, exponent and leading mantissa bytes of neighbours repeat)."""
    t = np.arange(20000) * 1e-3
    df = pd.DataFrame({"x": 3000 * np.sin(2 * np.pi * 0.5 * t) + 0.01 * t})
    assert len(parquet_bytes(df, float_dictionary=False)) < 0.8 * 8 * len(t)


def test_keeps_traces():
    assert [keeps_traces(s, r) for s in TRACES for r in (0, 1)] == [True, True, True, False, False, False]
    with pytest.raises(ValueError, match="traces must be one of"):
        keeps_traces("some", 0)


def test_config_rejects_an_unknown_traces_value(tmp_path):
    cfg = write_tiny_campaign(tmp_path)
    cfg.write_text(cfg.read_text().replace("repeats = 1", 'repeats = 1\ntraces = "half"'))
    with pytest.raises(ConfigError, match=r"\[campaign\]\.traces: expected one of \['all', 'first', 'none'\]"):
        load_config(cfg)


def test_default_campaign_keeps_the_first_repeat():
    assert load_config(None).traces == "first"


# ----------------------------------------------------------------------------- campaigns
def _campaign(folder: Path, traces: str) -> Path:
    cfg = write_tiny_campaign(folder, repeats=2)
    cfg.write_text(cfg.read_text().replace("repeats = 2", f'repeats = 2\ntraces = "{traces}"'))
    return cfg


@pytest.fixture(scope="module", params=TRACES)
def finished(request, tmp_path_factory):
    base = tmp_path_factory.mktemp(f"traces-{request.param}")
    cfg = load_config(_campaign(base, request.param))
    assert cfg.traces == request.param
    return request.param, run_campaign(cfg, reports_dir=base / "r", jobs=1, progress=False)


def _statuses(run_dir: Path) -> dict[str, bytes]:
    return {p.parent.name: p.read_bytes() for p in sorted((run_dir / "cells").glob("*/status.json"))}


def test_cells_keep_traces_as_configured(finished):
    setting, run_dir = finished
    for d in sorted((run_dir / "cells").iterdir()):
        status = json.loads((d / "status.json").read_text())
        kept = keeps_traces(setting, status["repeat"])
        assert (d / "traces.parquet").is_file() == kept, d.name
        # an identification cell without traces records the hash of its training data (what
        # --resume simulates again to fit from)
        assert ("training_hash" in status) == (status["kind"] == "identification" and not kept)
        assert status["traces_kept"] == kept
        # every kept file is recorded with its content hash, the cell's metrics always
        assert set(status["files"]) == {p.name for p in d.iterdir() if p.name not in ("status.json", "error.txt")}
        assert "metrics.parquet" in status["files"]
        for name, digest in status["files"].items():
            assert content_hash((d / name).read_bytes()) == digest
    assert not (run_dir / ".lock").exists()  # removed when the run ended


def test_stored_cell_metrics_are_the_rows_of_metrics_csv(finished):
    _, run_dir = finished
    table = load_run(run_dir).metrics
    parts = [pd.read_parquet(p) for p in sorted((run_dir / "cells").glob("*/metrics.parquet"))]
    stored = pd.concat(parts, ignore_index=True)
    key = ["manoeuvre", "case", "variant", "repeat", "method", "wheel", "metric"]
    a = table.sort_values(key).reset_index(drop=True)
    b = stored[list(table.columns)].sort_values(key).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b, check_dtype=False, check_exact=True)


def test_the_report_accepts_cells_without_traces(finished, tmp_path):
    setting, run_dir = finished
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    assert cli_main(["report", str(copy)]) == 0
    html = (copy / "index.html").read_text()
    assert "damaged" not in html


def _corrupt_metrics(path: Path) -> None:
    """Change one value of a stored metrics table, keeping it a valid Parquet file (only the
    content hash can tell)."""
    df = pd.read_parquet(path)
    df.loc[0, "value"] = df.loc[0, "value"] * 1.5 + 1.0
    path.write_bytes(parquet_bytes(df))


def _corrupt_traces(path: Path) -> None:
    """Change one sample of an estimate, keeping a valid Parquet file with every column."""
    df = pd.read_parquet(path)
    col = next(c for c in df.columns if c.startswith("fx_csir_"))
    df.loc[len(df) // 2, col] += 100.0
    path.write_bytes(parquet_bytes(df, float_dictionary=False))


@pytest.mark.parametrize("what", ["metrics", "traces"])
def test_resume_runs_exactly_the_corrupt_cell_again(finished, tmp_path, capsys, what):
    setting, run_dir = finished
    repeat = 1 if what == "metrics" or keeps_traces(setting, 1) else 0
    cell = f"tiny_turn__noise__r{repeat}"
    kept = keeps_traces(setting, repeat)
    if what == "traces" and not kept:
        pytest.skip(f"traces = {setting!r} keeps no traces")
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    before = _statuses(copy)
    csv = (copy / "metrics.csv").read_bytes()
    d = copy / "cells" / cell
    (_corrupt_metrics if what == "metrics" else _corrupt_traces)(d / f"{what}.parquet")
    code = cli_main(["run", "--resume", str(copy), "--jobs", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0, err
    damaged = [ln for ln in err.splitlines() if " is damaged (" in ln]
    assert len(damaged) == 1 and f"cell {cell} of" in damaged[0] and "content hash differs" in damaged[0], err
    after = _statuses(copy)
    rerun = sorted(c for c in before if after[c] != before[c])
    assert rerun == [cell]  # every other cell kept as it was (its status.json untouched)
    assert (copy / "metrics.csv").read_bytes() == csv  # deterministic: the same metrics again
    assert (d / "traces.parquet").is_file() == kept


def test_resume_runs_a_missing_cell_from_the_training_data(finished, tmp_path, capsys):
    setting, run_dir = finished
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    before = _statuses(copy)
    csv = (copy / "metrics.csv").read_bytes()
    shutil.rmtree(copy / "cells" / "tiny_dyno__clean__r1")  # never finished
    code = cli_main(["run", "--resume", str(copy), "--jobs", "1", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    after = _statuses(copy)
    rerun = sorted(c for c in before if after.get(c) != before[c])
    # fitted from its identification cell's kept traces, or from its training data simulated
    # again and checked against the recorded hash: nothing else runs
    assert rerun == ["tiny_dyno__clean__r1"]
    assert (copy / "metrics.csv").read_bytes() == csv


def test_resume_runs_an_identification_cell_whose_training_data_differ(finished, tmp_path, capsys):
    setting, run_dir = finished
    if keeps_traces(setting, 1):
        pytest.skip(f"traces = {setting!r} keeps the identification traces of repeat 1")
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    csv = (copy / "metrics.csv").read_bytes()
    ident = copy / "cells" / "tiny_ident__clean__r1" / "status.json"
    status = json.loads(ident.read_text())
    status["training_hash"] = "sha256:" + "0" * 64  # as if the plant now gave other samples
    ident.write_text(json.dumps(status))
    before = _statuses(copy)
    shutil.rmtree(copy / "cells" / "tiny_dyno__clean__r1")
    code = cli_main(["run", "--resume", str(copy), "--jobs", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "cell tiny_ident__clean__r1 of" in err and "training data simulated again differ" in err
    after = _statuses(copy)
    assert sorted(c for c in before if after.get(c) != before[c]) == ["tiny_dyno__clean__r1", "tiny_ident__clean__r1"]
    assert (copy / "metrics.csv").read_bytes() == csv


# ----------------------------------------------------------------------------- the lock
def test_lock_file_is_removed_at_the_end_and_held_meanwhile(tmp_path):
    with run_dir_lock(tmp_path):
        assert (tmp_path / ".lock").read_text().strip().startswith("pid ")
        assert run_dir_lock.holder(tmp_path) is not None
        assert run_dir_lock.stale(tmp_path) is None
    assert not (tmp_path / ".lock").exists()
    assert run_dir_lock.holder(tmp_path) is None and run_dir_lock.stale(tmp_path) is None


def test_a_stale_lock_is_recognised_and_taken_over(finished, tmp_path, capsys):
    _, run_dir = finished
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    (copy / ".lock").write_text("pid 4194999\n")  # left by a killed run: nobody holds its lock
    assert run_dir_lock.holder(copy) is None
    assert run_dir_lock.stale(copy) == "pid 4194999"
    code = cli_main(["run", "--resume", str(copy), "--jobs", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "is stale (left by pid 4194999" in err
    assert not (copy / ".lock").exists()


def test_float32_estimates_keep_the_metrics_and_round_only_the_estimates(tmp_path):
    runs = {}
    for precision in ("float64", "float32"):
        base = tmp_path / precision
        cfg = write_tiny_campaign(base)
        cfg.write_text(cfg.read_text().replace("repeats = 1", f'repeats = 1\ntrace_precision = "{precision}"'))
        runs[precision] = run_campaign(load_config(cfg), reports_dir=base / "r", jobs=1, progress=False)
    a, b = runs["float64"], runs["float32"]
    # the metrics are computed from the float64 values either way
    assert (a / "metrics.csv").read_bytes() == (b / "metrics.csv").read_bytes()
    cell = "tiny_turn__noise"
    full = pd.read_parquet(a / "cells" / cell / "traces.parquet")
    rounded = pd.read_parquet(b / "cells" / cell / "traces.parquet")
    assert json.loads((b / "cells" / cell / "status.json").read_text())["trace_precision"] == "float32"
    estimates = [c for c in full.columns if c.startswith("fx_") and not c.startswith(("fx_true_", "fx_meas_"))]
    assert estimates
    for c in full.columns:
        if c in estimates:
            assert rounded[c].dtype == np.float32, c
            x, y = full[c].to_numpy(), rounded[c].to_numpy(dtype=float)
            fin = np.isfinite(x)
            assert np.array_equal(fin, np.isfinite(y))
            # round to nearest: within half a float32 ulp, 2**-24 relative
            assert np.all(np.abs(y[fin] - x[fin]) <= 2.0**-24 * np.abs(x[fin])), c
        else:
            assert rounded[c].to_numpy().tobytes() == full[c].to_numpy().tobytes(), c
    assert (b / "cells" / cell / "traces.parquet").stat().st_size < (
        a / "cells" / cell / "traces.parquet"
    ).stat().st_size
    assert cli_main(["report", str(b)]) == 0


def test_compare_works_on_runs_without_every_trace(finished, tmp_path):
    setting, run_dir = finished
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    assert cli_main(["compare", str(run_dir), str(copy)]) == 0  # the same run: nothing worse
    csv = pd.read_csv(copy / "compare" / "compare.csv")
    assert len(csv) > 0 and set(csv.verdict) == {"unchanged"}
    # the overlays come from the lowest repeat's traces, which "first" keeps
    assert (copy / "compare" / "index.html").is_file()


def test_a_run_from_before_the_storage_keys_resumes_and_compares(finished, tmp_path, capsys):
    """A run directory written before [campaign] traces existed (its recorded configuration
    without the key, which the default now adds) is resumed and compared as before."""
    setting, run_dir = finished
    old = tmp_path / run_dir.name
    shutil.copytree(run_dir, old)
    cfg = (old / "config.toml").read_text()
    (old / "config.toml").write_text(
        "\n".join(ln for ln in cfg.splitlines() if not ln.startswith(("traces =", "trace_precision ="))) + "\n"
    )
    meta = json.loads((old / "metadata.json").read_text())
    for key in ("traces", "trace_precision"):
        meta["config"]["campaign"].pop(key, None)
    (old / "metadata.json").write_text(json.dumps(meta))
    csv = (old / "metrics.csv").read_bytes()
    shutil.rmtree(old / "cells" / "tiny_turn__clean__r0")
    code = cli_main(["run", "--resume", str(old), "--jobs", "1", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    assert (old / "metrics.csv").read_bytes() == csv
    assert cli_main(["compare", str(old), str(run_dir)]) == 0, capsys.readouterr().err


def test_a_cell_run_again_leaves_no_file_of_its_earlier_try(finished, tmp_path, capsys):
    setting, run_dir = finished
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    d = copy / "cells" / "tiny_turn__clean__r1"
    (d / "status.json").unlink()  # interrupted before its status: it runs again
    (d / "traces.parquet").write_bytes(b"left by an earlier try")
    (d / "stale.txt").write_text("x")
    assert cli_main(["run", "--resume", str(copy), "--jobs", "1", "--no-progress"]) == 0, capsys.readouterr().err
    status = json.loads((d / "status.json").read_text())
    assert {p.name for p in d.iterdir()} == set(status["files"]) | {"status.json"}
    assert (d / "traces.parquet").is_file() == keeps_traces(setting, 1)


def test_resume_runs_an_identification_cell_whose_plant_fails_to_replay(finished, tmp_path, capsys, monkeypatch):
    setting, run_dir = finished
    if keeps_traces(setting, 1):
        pytest.skip(f"traces = {setting!r} keeps the identification traces of repeat 1")
    from testbench.campaign import runner

    def broken(task):
        raise RuntimeError("the FMU could not be loaded")

    monkeypatch.setattr(runner, "replay_training", broken)
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    csv = (copy / "metrics.csv").read_bytes()
    shutil.rmtree(copy / "cells" / "tiny_dyno__noise__r1")
    assert cli_main(["run", "--resume", str(copy), "--jobs", "1", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert (
        "cell tiny_ident__noise__r1 of" in err
        and "cannot simulate its training data again (RuntimeError: the FMU could not be loaded); it runs again" in err
    ), err
    assert (copy / "metrics.csv").read_bytes() == csv
