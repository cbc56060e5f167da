"""Injected faults in one cell of the tiny campaign (tests/tiny_campaign.py): stand-ins for
``execute_cell`` that crash the worker process (module-level functions, so that a worker process
imports them by name), and a validation cell that raises."""

from __future__ import annotations

import ctypes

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
