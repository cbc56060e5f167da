"""Fault injection, dying helper processes: the pool's manager, the run itself (SIGTERM).

The local pool reports progress through a ``multiprocessing`` manager process. Its death used
to kill every worker that unpickled a task afterwards, so all remaining cells failed as
"a crash in native code" with a traceback per worker; now the cells go on and the run says
once that progress within cells stopped. SIGTERM (a cancelled CI job) stops a run as Ctrl-C
does: finished cells kept, exit 143, and ``--resume`` completes it.
(A worker dying in native code is tested in test_campaign.py: only its cell fails.)
"""

from __future__ import annotations

import json
import os
import signal
import time

import pandas as pd
import pytest
from cell_crashes import run_with_a_segfaulting_cell
from cli_process import start_cli, start_run, wait_for_cells
from tiny_campaign import TINY_CELLS, write_tiny_campaign

from testbench.campaign import executors as executors_mod
from testbench.campaign import load_config, run_campaign
from testbench.campaign import runner as runner_mod
from testbench.campaign import scheduler as scheduler_mod


def _put_progress(channel) -> str:
    """A task run in a worker: reports progress through the channel it was given."""
    channel.put(("cell", 5))
    return "ran"


def test_a_dead_manager_costs_progress_not_the_task(capsys):
    ex = executors_mod.ProcessExecutor(1)
    try:
        channel = ex.progress_channel(lambda cid, n: None)
        assert ex.submit(_put_progress, channel).result(timeout=120) == "ran"
        deadline = time.monotonic() + 10
        got = []
        while not got and time.monotonic() < deadline:
            got = ex.poll_progress()
        assert got == [("cell", 5)]
        ex._manager._process.kill()  # the helper process, not a worker
        ex._manager._process.join(10)
        # the next task still unpickles and runs (was: the worker died connecting the proxy)
        assert ex.submit(_put_progress, channel).result(timeout=120) == "ran"
        assert ex.poll_progress() == [] and ex.poll_progress() == []
    finally:
        ex.shutdown()
    err = capsys.readouterr().err
    assert err.count("the worker pool's manager process died") == 1
    assert "progress within cells is no longer shown; the cells go on" in err


@pytest.mark.slow
def test_killing_the_manager_mid_run_leaves_every_cell_done(tmp_path, monkeypatch, capsys):
    pools = []
    real_make = runner_mod.make_executor

    def capture(jobs, scheduler):
        ex = real_make(jobs, scheduler)
        pools.append(ex)
        return ex

    real_record = scheduler_mod.CellScheduler._record

    def record_then_kill(self, out):
        real_record(self, out)
        manager = getattr(pools[-1], "_manager", None)
        if manager is not None and manager._process.is_alive():
            os.kill(manager._process.pid, signal.SIGKILL)  # after the first finished cell

    monkeypatch.setattr(runner_mod, "make_executor", capture)
    monkeypatch.setattr(scheduler_mod.CellScheduler, "_record", record_then_kill)
    run_dir = run_campaign(
        load_config(write_tiny_campaign(tmp_path)), reports_dir=tmp_path / "r", jobs=2, progress=False
    )
    assert isinstance(pools[-1], executors_mod.ProcessExecutor)
    states = {c: json.loads((run_dir / "cells" / c / "status.json").read_text())["state"] for c in TINY_CELLS}
    assert states == {c: "done" for c in TINY_CELLS}
    err = capsys.readouterr().err
    assert "Traceback" not in err and "crash in native code" not in err
    assert err.count("the worker pool's manager process died") == 1


def test_sigterm_stops_the_run_like_ctrl_c_and_resume_completes_it(tmp_path):
    cfg = write_tiny_campaign(tmp_path)
    proc = start_run(cfg, tmp_path / "r")
    wait_for_cells(tmp_path / "r", 1)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 143 and "Traceback" not in err, err
    (run_dir,) = (tmp_path / "r").iterdir()
    assert f"fxbench run: terminated (SIGTERM); finished cells are kept in {run_dir}" in err
    assert f"resume with: fxbench run --resume {run_dir}" in err
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert meta["state"] == "interrupted" and set(meta["cells"]) == set(TINY_CELLS)
    resumed = start_cli("run", "--resume", str(run_dir), "--jobs", "1", "--no-progress")
    out, err = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, err
    assert json.loads((run_dir / "metadata.json").read_text())["state"] == "done"
    assert len(pd.read_parquet(run_dir / "metrics.parquet")) > 0


def test_a_bug_is_one_line_and_exit_3_with_the_traceback_in_a_file(tmp_path, monkeypatch, capsys):
    """The last guard of the command line: an unexpected exception (a bug) is not a user error
    (2) nor a failed check (1); one line names it and where its traceback was written."""
    from testbench import cli
    from testbench.cli import report as report_cli

    def broken(run_dir):
        raise ZeroDivisionError("injected\nbug")

    monkeypatch.setattr(report_cli, "finish_run", broken)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.delenv("FXBENCH_TRACEBACK", raising=False)
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    code = cli.main(["report", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 3 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("fxbench report: internal error: ZeroDivisionError: injected bug (traceback in ")
    (saved,) = tmp_path.glob("fxbench-report-*.traceback.txt")
    assert "Traceback (most recent call last)" in saved.read_text() and str(saved) in err
    monkeypatch.setenv("FXBENCH_TRACEBACK", "1")
    assert cli.main(["report", str(tmp_path)]) == 3
    assert "Traceback (most recent call last)" in capsys.readouterr().err


@pytest.mark.slow
def test_a_segfault_in_native_code_fails_its_cell_alone_and_names_the_signal(tmp_path, monkeypatch, capsys):
    _, bad, states = run_with_a_segfaulting_cell(tmp_path, monkeypatch, jobs=2)
    assert bad["state"] == "failed"
    assert bad["error"].startswith(
        "the worker process died while running this cell alone, killed by "
        "SIGSEGV (Segmentation fault) (a crash in native code, e.g. the FMU)"
    )
    assert all(s["state"] == "done" for s in states.values())
    assert "Traceback" not in capsys.readouterr().err


class _ReapedElsewhere:
    """A dead worker whose exit code shows only on a later poll: the pool's manager thread
    reaped it first (a waitpid that loses that race sees ECHILD and reports nothing)."""

    def __init__(self, polls_before: int, code: int) -> None:
        self.polls, self.code, self.joins = polls_before, code, 0

    @property
    def exitcode(self):
        if self.polls > 0:
            self.polls -= 1
            return None
        return self.code

    def join(self, timeout=None):
        self.joins += 1


def test_the_crash_detail_waits_for_an_exit_code_another_thread_reaped():
    from testbench.campaign.executors import ProcessExecutor

    ex = ProcessExecutor(1)
    try:
        late = _ReapedElsewhere(polls_before=3, code=-signal.SIGSEGV)
        ex._seen = {1: late}
        ex._pool = type("NoTable", (), {"_processes": {}})()
        assert ex.crash_detail() == "SIGSEGV (Segmentation fault)"
        assert late.joins >= 2  # polled again after the first join found nothing
    finally:
        ex._pool = ex._new_pool()
        ex.shutdown()
