"""Fault injection, false successes: a run directory that lacks what it claims, a comparison
with an unfinished run, a lookup of a metric that is not there, a method that failed.

Each of these used to pass (exit 0, an empty table): ``fxbench report`` on a metrics table cut
to its header, deleted or full of NaN; ``fxbench compare`` on a run that lacks a cell ("66
unchanged"); ``MilResult.table("nope")`` (an empty DataFrame); a run in which a method failed in
every cell.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny_campaign import write_tiny_campaign

from testbench import cli
from testbench.campaign import cells as cells_mod
from testbench.campaign import load_config, run_campaign
from testbench.campaign import methods as methods_mod
from testbench.mil import MilLookupError, MilResult
from testbench.rundir import run_dir_lock, write_csv


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("tiny")
    return run_campaign(load_config(write_tiny_campaign(base)), reports_dir=base / "r", jobs=1, progress=False)


def _copy(run: Path, tmp_path: Path) -> Path:
    out = tmp_path / run.name
    shutil.copytree(run, out)
    return out


def _report(run: Path, capsys) -> tuple[int, str]:
    capsys.readouterr()
    code = cli.main(["report", str(run)])
    cap = capsys.readouterr()
    return code, cap.err + cap.out


def _metrics_csv_only(run: Path) -> pd.DataFrame:
    (run / "metrics.parquet").unlink()
    return pd.read_csv(run / "metrics.csv")


def test_report_refuses_a_metrics_table_cut_to_its_header(tiny, tmp_path, capsys):
    run = _copy(tiny, tmp_path)
    m = _metrics_csv_only(run)
    write_csv(run / "metrics.csv", m.iloc[:0])
    code, text = _report(run, capsys)
    assert code == 2 and "Traceback" not in text, text
    assert f"{run / 'metrics.csv'} has no rows of 6 finished cell(s): tiny_ident__clean" in text
    assert f"'fxbench run --resume {run}' writes them again" in text


def test_report_refuses_a_deleted_metrics_table_and_resume_writes_it_again(tiny, tmp_path, capsys):
    run = _copy(tiny, tmp_path)
    for name in ("metrics.csv", "metrics.parquet"):
        (run / name).unlink()
    code, text = _report(run, capsys)
    assert code == 2, text
    assert f"{run / 'metrics.csv'} does not exist: no metrics of 6 finished cell(s)" in text
    run_campaign(None, resume=run, jobs=1, progress=False)  # what the message advises
    assert _report(run, capsys)[0] == 0
    pd.testing.assert_frame_equal(pd.read_csv(run / "metrics.csv"), pd.read_csv(tiny / "metrics.csv"))


def test_report_refuses_a_run_that_ended_before_its_tables(tiny, tmp_path, capsys):
    """Every cell finished, metadata.json still 'running', nobody holds the directory, no
    tables: the run was killed while assembling them."""
    run = _copy(tiny, tmp_path)
    for name in ("metrics.csv", "metrics.parquet"):
        (run / name).unlink()
    meta = json.loads((run / "metadata.json").read_text())
    (run / "metadata.json").write_text(json.dumps({**meta, "state": "running"}))
    code, text = _report(run, capsys)
    assert code == 2, text
    assert (
        f"{run / 'metrics.csv'}: the run ended before it wrote its tables (metadata.json "
        "still says 'running' and no run holds the directory)"
    ) in text


def test_report_refuses_nan_metrics_that_no_failure_explains(tiny, tmp_path, capsys):
    run = _copy(tiny, tmp_path)
    m = _metrics_csv_only(run)
    m.loc[(m.method == "kalman") & (m.manoeuvre == "tiny_turn") & (m.case == "noise"), "value"] = np.nan
    write_csv(run / "metrics.csv", m)
    code, text = _report(run, capsys)
    assert code == 1, text  # a result the page states ("Non-finite metrics"): a failed check
    assert (
        "metrics NaN: 1 method(s) of finished cells with NaN errors and no recorded failure "
        "(kalman in tiny_turn/noise/nominal/repeat 0): the run fails"
    ) in text
    m["value"] = np.nan  # the whole table
    write_csv(run / "metrics.csv", m)
    code, text = _report(run, capsys)
    assert code == 1 and "metrics NaN: 12 method(s)" in text, text


def _drop_cell(run: Path, cell: str, manoeuvre: str, case: str) -> None:
    shutil.rmtree(run / "cells" / cell)
    m = pd.read_parquet(run / "metrics.parquet")
    m = m[~((m.manoeuvre == manoeuvre) & (m.case == case))].reset_index(drop=True)
    m.to_parquet(run / "metrics.parquet", index=False)
    write_csv(run / "metrics.csv", m)


def test_compare_does_not_call_a_run_that_lacks_a_cell_unchanged(tiny, tmp_path, capsys):
    run = _copy(tiny, tmp_path)
    _drop_cell(run, "tiny_turn__noise", "tiny_turn", "noise")
    code, text = _report(run, capsys)
    assert code == 1 and "run INCOMPLETE: 1 of 6 cells missing (tiny_turn__noise)" in text
    code = cli.main(["compare", str(tiny), str(run)])
    err = capsys.readouterr().err
    assert code == 1, err  # was: 0, "66 unchanged"
    assert err.strip() == (
        f"fxbench compare: run {run} is INCOMPLETE: 1 of 6 cells missing "
        f"(tiny_turn__noise); complete it with 'fxbench run --resume {run}', "
        "then compare"
    )
    assert cli.main(["compare", str(run), str(tiny)]) == 1  # as a baseline too
    assert f"baseline {run} is INCOMPLETE" in capsys.readouterr().err


def test_compare_with_a_run_still_running_says_so(tiny, tmp_path, capsys):
    run = _copy(tiny, tmp_path)
    with run_dir_lock(run):
        code = cli.main(["compare", str(tiny), str(run)])
    err = capsys.readouterr().err
    assert code == 1, err
    assert f"fxbench compare: run {run} is still running (pid " in err
    assert "compare it when it has finished" in err and len(err.strip().splitlines()) == 1


def test_compare_refuses_a_damaged_metrics_table(tiny, tmp_path, capsys):
    run = _copy(tiny, tmp_path)
    m = _metrics_csv_only(run)
    write_csv(run / "metrics.csv", m.iloc[:0])
    assert cli.main(["compare", str(tiny), str(run)]) == 2
    assert f"run {run}: damaged files: {run / 'metrics.csv'} has no rows" in capsys.readouterr().err


def test_mil_table_of_an_unknown_metric_raises(tiny):
    result = MilResult.from_run_dir(tiny)
    assert not result.table("mae").empty
    with pytest.raises(
        MilLookupError,
        match=r"no value for metric='nope', wheel='mean', "
        r"variant='nominal'; present: \{'metric': \[",
    ):
        result.table("nope")
    with pytest.raises(MilLookupError, match="variant='deviated'"):
        result.table("mae", variant="deviated")


def _kalman_fails_everywhere(monkeypatch) -> None:
    real = methods_mod.build_estimator

    class Failing:
        def __init__(self, est):
            self.est = est

        def update(self, U, i, w):
            raise RuntimeError("injected estimator failure")

        def eigenvalues(self):
            return self.est.eigenvalues()

    def build(method, *a, **k):
        est = real(method, *a, **k)
        return Failing(est) if method == "kalman" else est

    monkeypatch.setattr(cells_mod, "build_estimator", build)


@pytest.mark.parametrize("optional, code", [(None, 1), ('["kalman"]', 0)])
def test_a_method_that_failed_fails_the_run_unless_optional(tmp_path, monkeypatch, capsys, optional, code):
    """Was: exit 0 with "method FAILED" lines (only a cell whose every method failed counted)."""
    _kalman_fails_everywhere(monkeypatch)
    cfg = write_tiny_campaign(tmp_path)
    if optional:
        text = cfg.read_text()
        cfg.write_text(text.replace("repeats = 1\n", f"repeats = 1\n    optional = {optional}\n", 1))
    got = cli.main(["run", str(cfg), "--jobs", "1", "--no-progress", "--reports-dir", str(tmp_path / "r")])
    out = capsys.readouterr()
    assert got == code, out.err
    assert "method FAILED: kalman in cell tiny_dyno__clean" in out.out
    line = "method(s) failed: kalman in 4 cell(s): the run fails"
    assert (line in out.out) == (optional is None)
    (run,) = (tmp_path / "r").iterdir()
    assert json.loads((run / "metadata.json").read_text())["state"] == "done"
    assert cli.main(["report", str(run)]) == code  # the report judges alike


def test_junit_lists_a_failed_method_unless_optional(tmp_path, monkeypatch, capsys):
    import xml.etree.ElementTree as ET

    _kalman_fails_everywhere(monkeypatch)
    cfg = write_tiny_campaign(tmp_path, extra='[[criteria]]\nmetric = "mae"\nmethod = "pio_model"\nmax = 1e12\n')
    assert cli.main(["run", str(cfg), "--jobs", "1", "--no-progress", "--reports-dir", str(tmp_path / "r")]) == 1
    (run,) = (tmp_path / "r").iterdir()
    root = ET.parse(run / "junit.xml").getroot()
    (cells,) = [s for s in root.iter("testsuite") if s.get("name").endswith(".cells")]
    names = sorted(c.get("name") for c in cells.iter("testcase"))
    assert names == [f"tiny_{m}__{c} kalman" for m in ("dyno", "turn") for c in ("clean", "noise")]
    msg = next(cells.iter("error")).get("message")
    assert msg.startswith("method kalman failed in cell tiny_dyno__clean (wheel FL): ")
    assert "injected estimator failure" in msg
    capsys.readouterr()


def test_optional_names_a_method_of_the_campaign(tmp_path, capsys):
    cfg = write_tiny_campaign(tmp_path)
    cfg.write_text(cfg.read_text().replace("repeats = 1\n", "repeats = 1\n    optional = ['nope']\n", 1))
    assert cli.main(["run", str(cfg), "--jobs", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert (
        "[campaign].optional: 'nope' is not a method of this campaign; its methods: "
        "['csir', 'pio_model', 'kalman']" in err
    )
