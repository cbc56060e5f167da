"""``fxbench`` as a child process, and the process listing of ``/proc``, for the fault tests that
kill a run or look for what it leaves behind (test_faults_orphans, test_faults_processes,
test_faults_rundir)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from testbench.campaign.executors import IN_PROCESS_ENV

ROOT = Path(__file__).resolve().parents[1]


def start_cli(*args: str, cells_in_process: bool = True, capture: bool = True) -> subprocess.Popen:
    """``python -m testbench.cli ARGS`` with this tree on ``PYTHONPATH``.

    ``cells_in_process=False`` drops :data:`IN_PROCESS_ENV` (tests/conftest.py sets it), so that
    ``--jobs 1`` runs its cells in a worker process as it does for a user; ``capture``: stdout
    and stderr piped as text, else discarded.
    """
    env = {k: v for k, v in os.environ.items() if cells_in_process or k != IN_PROCESS_ENV}
    out = subprocess.PIPE if capture else subprocess.DEVNULL
    return subprocess.Popen(
        [sys.executable, "-m", "testbench.cli", *args],
        env={**env, "PYTHONPATH": str(ROOT)},
        stdout=out,
        stderr=out,
        text=capture,
    )


def start_run(cfg: Path, reports_dir: Path, jobs: int = 1, **kw) -> subprocess.Popen:
    """``fxbench run CFG --jobs N --no-progress --reports-dir DIR`` (keywords of :func:`start_cli`)."""
    return start_cli("run", str(cfg), "--jobs", str(jobs), "--no-progress", "--reports-dir", str(reports_dir), **kw)


def wait_for_cells(reports_dir: Path, n: int, timeout: float = 300.0) -> int:
    """Wait until ``n`` cells of the run in ``reports_dir`` have written their status (at most
    ``timeout`` [s]); returns how many have."""
    deadline = time.monotonic() + timeout
    while (done := len(list(reports_dir.glob("*/cells/*/status.json")))) < n and time.monotonic() < deadline:
        time.sleep(0.02)
    return done


def live_processes() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, state) of every live process (zombies left out)."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z":
            out[int(entry)] = (int(fields[1]), fields[0])
    return out


def descendants(pid: int) -> set[int]:
    """Live descendants of ``pid``."""
    procs = live_processes()
    found: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {p for p, (ppid, _) in procs.items() if ppid in frontier} - found
        found |= frontier
    return found


def alive_after(pids: set[int], seconds: float) -> set[int]:
    """Those of ``pids`` still alive once ``seconds`` [s] have passed (returns as soon as none is)."""
    deadline = time.monotonic() + seconds
    alive = pids & set(live_processes())
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = pids & set(live_processes())
    return alive
