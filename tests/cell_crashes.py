"""Injected faults in one cell of the tiny campaign (tests/tiny_campaign.py): stand-ins for
``execute_cell`` that crash the worker process (module-level functions, so that a worker process
imports them by name), a run of the campaign with one of them, and a validation cell that raises."""

from __future__ import annotations

import ctypes
import json
from pathlib import Path

#: the cell that crashes (the last of the tiny campaign's cells)
CRASHING_CELL = "tiny_turn__noise"


def segfault_in_one_cell(task):
    """Native code reads address 0 in :data:`CRASHING_CELL` (a real SIGSEGV, as a defective plant
    binary would); every other cell runs as usual."""
    from testbench.campaign import cells

    if task.cell_id == CRASHING_CELL:
        ctypes.string_at(0)
    return cells.execute_cell(task)


def extract_then_segfault(task):
    """As :func:`segfault_in_one_cell`, after extracting the cell's plant FMU (as loading it
    does), so the crash leaves the extracted folder behind unless something removes it."""
    import fmpy

    from testbench.campaign import cells

    if task.cell_id == CRASHING_CELL:
        fmpy.extract(str(task.fmu_path))
        ctypes.string_at(0)
    return cells.execute_cell(task)


def run_with_a_segfaulting_cell(tmp_path: Path, monkeypatch, jobs: int) -> tuple[Path, dict, dict]:
    """Run the tiny campaign of ``tmp_path`` on ``jobs`` worker processes with
    :func:`segfault_in_one_cell` as the cell executor. Returns the run directory, the status.json
    of :data:`CRASHING_CELL` and those of the other cells (cell id -> status)."""
    from tiny_campaign import TINY_CELLS, write_tiny_campaign

    from testbench.campaign import load_config, run_campaign
    from testbench.campaign import scheduler as scheduler_mod

    monkeypatch.setattr(scheduler_mod, "execute_cell", segfault_in_one_cell)
    run_dir = run_campaign(
        load_config(write_tiny_campaign(tmp_path)), reports_dir=tmp_path / "r", jobs=jobs, progress=False
    )
    states = {c: json.loads((run_dir / "cells" / c / "status.json").read_text()) for c in TINY_CELLS}
    return run_dir, states.pop(CRASHING_CELL), states


def fail_validation_cell(monkeypatch, cell_id: str, error: Exception) -> None:
    """Validation cell ``cell_id`` raises ``error`` (as a plant failure would), the other cells
    run as usual; for cells run in the test process (``FXBENCH_CELLS_IN_PROCESS``)."""
    from testbench.campaign import cells

    real = cells._validation

    def failing(task, progress):
        if task.cell_id == cell_id:
            raise error
        return real(task, progress)

    monkeypatch.setattr(cells, "_validation", failing)
