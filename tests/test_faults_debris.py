"""Fault injection, temporary FMU folders after a native crash: none may stay in ``$TMPDIR``.

An FMU is extracted to a temporary folder by the process that loads it; one that dies in
native code (SIGSEGV, abort, ``_exit``) cannot remove it. The folder used to stay for good (a
check-fmu simulation, a plant in a pool worker, an estimator FMU's child); now each such child
writes its temporary files into a folder its parent removes after the child ended.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import pytest
from cell_crashes import extract_then_segfault
from estimator_fmu_run import write_one_cell
from tiny_campaign import write_tiny_campaign

from testbench.campaign import executors as executors_mod
from testbench.campaign import load_config, run_campaign
from testbench.campaign import scheduler as scheduler_mod
from testbench.cli import check_fmu


@pytest.fixture
def tmpdir_(tmp_path, monkeypatch) -> Path:
    """A fresh, empty ``$TMPDIR`` for this process and the processes it starts."""
    d = tmp_path / "TMPDIR"
    d.mkdir()
    monkeypatch.setenv("TMPDIR", str(d))
    monkeypatch.setattr(tempfile, "tempdir", None)
    return d


def _left(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def test_check_fmu_leaves_nothing_after_a_segfault(fmus, tmpdir_, capsys):
    parser = argparse.ArgumentParser()
    check_fmu.configure_parser(parser)
    assert check_fmu.main(parser.parse_args([str(fmus["crash_cs"])])) == 1
    assert "crashed in native code (SIGSEGV" in capsys.readouterr().err
    assert _left(tmpdir_) == []  # was: the extracted crash_cs folder


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_worker_that_dies_leaves_nothing(tmp_path, tmpdir_, monkeypatch, jobs):
    monkeypatch.delenv(executors_mod.IN_PROCESS_ENV, raising=False)
    monkeypatch.setattr(scheduler_mod, "execute_cell", extract_then_segfault)
    run_dir = run_campaign(
        load_config(write_tiny_campaign(tmp_path)), reports_dir=tmp_path / "r", jobs=jobs, progress=False
    )
    status = json.loads((run_dir / "cells" / "tiny_turn__noise" / "status.json").read_text())
    assert status["state"] == "failed" and "worker process died" in status["error"], status
    assert _left(tmpdir_) == []


def test_an_estimator_fmu_child_that_dies_leaves_nothing(fmus, tmp_path, tmpdir_):
    bad = fmus["bad_est"]
    tables = {
        "segfault": {"fmu": bad, "parameters": {"fault_mode": 1, "fault_after": 0.1, "fault_wheel": 2}},
        "exits": {"fmu": bad, "parameters": {"fault_mode": 5, "fault_after": 0.15, "fault_wheel": 1}},
    }
    cfg = load_config(write_one_cell(tmp_path, "est_turn", "pio_model", tables))
    run_dir = run_campaign(cfg, reports_dir=tmp_path / "r", jobs=1, progress=False)
    status = (run_dir / "cells" / "est_turn__clean" / "status.json").read_text()
    assert "SIGSEGV" in status and "exited with status 7" in status
    assert _left(tmpdir_) == []  # was: the FMU folders the dead children extracted
