"""Fault injection, the run killed with SIGKILL, and a crash with ``--jobs 1``.

``kill -9`` of ``fxbench run`` (the OOM killer, a CI runner ending a job) runs no clean-up. The
local pool's manager and workers used to live on for good with parent pid 1, holding the run's
stdout and stderr, so a reader of its output (``| tee``, CI, ``communicate()``) never finished.
Checked here with a process listing (``/proc``) after the kill. ``--jobs 1`` used to run the
cells in the ``fxbench run`` process itself, so a segfaulting FMU ended the run (exit 139, no
report); now one worker process contains it as ``--jobs N`` does.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from cell_crashes import run_with_a_segfaulting_cell
from cli_process import alive_after, descendants, start_run
from tiny_campaign import write_tiny_campaign

from testbench.campaign import executors as executors_mod

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _kill_mid_run(tmp_path: Path, jobs: int, helpers: int) -> tuple[set[int], subprocess.Popen]:
    cfg = write_tiny_campaign(tmp_path)
    proc = start_run(cfg, tmp_path / "r", jobs, cells_in_process=False)
    deadline = time.monotonic() + 300
    kids: set[int] = set()
    while time.monotonic() < deadline and proc.poll() is None:
        kids = descendants(proc.pid)
        if len(kids) >= helpers:
            break
        time.sleep(0.05)
    assert proc.poll() is None and len(kids) >= helpers, (kids, proc.poll())
    time.sleep(0.5)  # the workers are in their warm-up or a first cell
    kids = descendants(proc.pid)
    proc.send_signal(signal.SIGKILL)
    return kids, proc


@pytest.mark.parametrize("jobs, helpers", [(2, 3), (1, 2)])
def test_kill_9_of_a_run_takes_its_pool_with_it(tmp_path, jobs, helpers):
    """Manager, workers (and the resource tracker) are gone within seconds, and the output
    pipes reach their end."""
    kids, proc = _kill_mid_run(tmp_path, jobs, helpers)
    proc.communicate(timeout=30)  # was: never returned, the orphans held the pipes open
    alive = alive_after(kids, 20)
    what = {}
    for pid in alive:  # orphans of a failed check: described, then ended (they are ours)
        with contextlib.suppress(OSError):
            what[pid] = Path(f"/proc/{pid}/cmdline").read_bytes()[:200]
            os.kill(pid, signal.SIGKILL)
    assert not alive, what


def test_jobs_1_contains_a_segfault_in_its_cell(tmp_path, monkeypatch, capsys):
    """Was: the run died with the cell (exit 139, no report)."""
    monkeypatch.delenv(executors_mod.IN_PROCESS_ENV, raising=False)
    run_dir, bad, states = run_with_a_segfaulting_cell(tmp_path, monkeypatch, jobs=1)
    assert bad["state"] == "failed"
    # the containment is what is tested here; the signal's name (test_faults_processes) needs
    # the dead worker's exit status, which a loaded machine may not have reaped in time
    assert bad["error"].startswith("the worker process died while running this cell alone")
    assert "SIGSEGV" in bad["error"] or "crash in native code" in bad["error"], bad["error"]
    assert all(s["state"] == "done" for s in states.values())
    meta = json.loads((run_dir / "metadata.json").read_text())
    assert meta["state"] == "failed" and meta["executor"] == {"kind": "processes", "jobs": 1}
    assert "Traceback" not in capsys.readouterr().err


def test_the_in_process_switch_runs_jobs_1_in_this_process(monkeypatch):
    monkeypatch.setenv(executors_mod.IN_PROCESS_ENV, "1")
    assert isinstance(executors_mod.make_executor(1, None), executors_mod.InlineExecutor)
    monkeypatch.delenv(executors_mod.IN_PROCESS_ENV)
    ex = executors_mod.make_executor(1, None)
    try:
        assert isinstance(ex, executors_mod.ProcessExecutor) and ex.slots == 1
    finally:
        ex.shutdown()


def test_kill_9_takes_an_estimator_fmus_child_with_it(tmp_path):
    """The child that steps estimator FMUs (a grandchild of the run, started by the worker)
    follows the worker, which follows the run: a hanging FMU's child does not stay behind."""
    from estimator_fmu_run import write_one_cell
    from third_party_fmus import build_fmus

    fmus = build_fmus.build_all(tmp_path / "fmus")
    hangs = {"fmu": fmus["bad_est"], "parameters": {"fault_mode": 4, "fault_after": 0.0, "fault_wheel": 1}}
    cfg = write_one_cell(tmp_path, "est_turn", "pio_model", {"hangs": {**hangs, "timeout_s": 600.0}})
    proc = start_run(cfg, tmp_path / "r", 1, cells_in_process=False)

    def child_of_fmus() -> set[int]:
        out = set()
        for pid in descendants(proc.pid):
            with contextlib.suppress(OSError):
                if b"testbench.estimator_fmu.child" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    out.add(pid)
        return out

    deadline = time.monotonic() + 300
    while not child_of_fmus() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    kids = descendants(proc.pid)
    assert child_of_fmus() and proc.poll() is None, proc.poll()
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    alive = alive_after(kids, 20)
    for pid in alive:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    assert not alive
