"""The HTML report of a run, its acceptance criteria and JUnit verdicts.

``finish_run(run_dir)`` is the entry point used by ``fxbench run`` and ``fxbench report``
(contract in docs/architecture.md; user documentation in docs/report.md).
"""

from ..rundir import RunData, RunDirError, load_run
from .criteria import METRICS, Check, CriteriaError, Criterion, evaluate_criteria, parse_criteria
from .finish import RunOutcome, finish_run

__all__ = [
    "finish_run",
    "RunOutcome",
    "load_run",
    "RunData",
    "RunDirError",
    "parse_criteria",
    "evaluate_criteria",
    "Criterion",
    "Check",
    "CriteriaError",
    "METRICS",
]
