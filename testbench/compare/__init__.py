"""A run against a baseline run: what is comparable, the change of every metric per cell with
its interval and verdict, the comparison page, its JUnit, and the files it writes.

``finish_comparison(baseline_dir, run_dir)`` is the entry point of ``fxbench compare`` and
``fxbench run --baseline`` (docs/report.md, section "Baselines"). The package builds on the
report (its statistics, intervals, figures, page and JUnit builders); the report imports nothing
of it (``tests/test_architecture.py``).

Modules: :mod:`.comparability` (configuration, plants, seeds: whether and how two runs compare),
:mod:`.comparison` (the change per cell, its interval and verdict: pure logic on two runs),
:mod:`.page` (the HTML page), :mod:`.junit` (JUnit and the one-line message of a change),
:mod:`.finish` (reading both runs, refusing unfinished ones, writing the files).
"""

from .comparability import NotComparableError, config_differences
from .comparison import DEFAULT_TOLERANCE, BaselineComparison, CellChange, compare_runs
from .finish import COMPARE_DIR, ComparisonOutcome, UnfinishedRunError, finish_comparison
from .junit import change_message

__all__ = [
    "finish_comparison",
    "ComparisonOutcome",
    "COMPARE_DIR",
    "UnfinishedRunError",
    "compare_runs",
    "config_differences",
    "BaselineComparison",
    "CellChange",
    "NotComparableError",
    "DEFAULT_TOLERANCE",
    "change_message",
]
