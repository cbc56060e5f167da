"""``fxbench report RUN_DIR``: (re)build the report and verdicts of a run directory."""

from __future__ import annotations

import argparse
import sys
from typing import TextIO

from .criteria import CriteriaError
from .finish import RunOutcome, finish_run
from ..rundir import RunDirError


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``fxbench report``."""
    parser.add_argument("run_dir", metavar="RUN_DIR",
                        help="run directory written by 'fxbench run' (reports/<time>-<config>)")
    parser.epilog = ("Exit status: 0 when every acceptance criterion passed and every cell "
                     "completed, 1 when a criterion or a cell failed, 2 for a usage error "
                     "(missing run directory, malformed criteria).")


def print_outcome(outcome: RunOutcome, stream: TextIO | None = None) -> None:
    """Print the verdict lines of a finished run, the report path last (default: stdout)."""
    stream = stream if stream is not None else sys.stdout
    for check in outcome.checks:
        if not check.passed:
            print(f"criterion {check.status.upper()}: {check.test_name}: {check.message}",
                  file=stream)
    if outcome.checks:
        print(f"criteria: {outcome.passed} passed, {outcome.failed} failed "
              f"(JUnit: {outcome.junit_xml})", file=stream)
    for cell in outcome.failed_cells:
        print(f"cell FAILED: {cell}", file=stream)
    print(outcome.index_html, file=stream)


def exit_code(outcome: RunOutcome) -> int:
    """0 when all criteria passed and all cells completed, else 1."""
    return 1 if outcome.failed or outcome.failed_cells else 0


def main(args: argparse.Namespace) -> int:
    """Run ``fxbench report``; returns the exit status."""
    try:
        outcome = finish_run(args.run_dir)
    except (RunDirError, CriteriaError) as exc:
        print(f"fxbench report: error: {exc}", file=sys.stderr)
        return 2
    print_outcome(outcome)
    return exit_code(outcome)
