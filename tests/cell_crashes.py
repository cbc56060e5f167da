"""Stand-ins for ``execute_cell`` that crash the worker process in one cell of the tiny campaign
(tests/tiny_campaign.py), for the fault tests of worker containment. Module-level functions, so
that a worker process imports them by name."""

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
