"""Fixtures shared by several test modules."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The session fixtures of the support modules, registered once for the whole suite (a test
# module names the fixture as an argument; it does not import it).
pytest_plugins = ["third_party_fmus", "exported_fmus", "estimator_fmu_run"]

# ``--jobs 1`` runs its cells in a worker process (a crash is contained); the suite runs them in
# the test process, where its monkeypatches reach them. The tests of the worker itself
# (tests/test_faults_orphans.py, test_faults_debris.py) remove this variable.
os.environ.setdefault("FXBENCH_CELLS_IN_PROCESS", "1")


@dataclass(frozen=True)
class QuickRun:
    """One ``fxbench run --quick`` of the built-in configuration, from the command line."""

    proc: subprocess.CompletedProcess
    reports_dir: Path

    @property
    def lines(self) -> list[str]:
        return self.proc.stdout.strip().splitlines()


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory) -> QuickRun:
    """The quick campaign, run once per test session in a temporary reports folder.

    Shared by the end-to-end CLI test and the browser test of its report (each used to run
    its own, about 15-20 s apiece). Tests read it and must not modify it.
    """
    work = tmp_path_factory.mktemp("quick")
    reports = work / "reports"
    proc = subprocess.run(
        [sys.executable, "-m", "testbench.cli", "run", "--quick", "--no-progress", "--reports-dir", str(reports)],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=900,
    )
    return QuickRun(proc=proc, reports_dir=reports)
